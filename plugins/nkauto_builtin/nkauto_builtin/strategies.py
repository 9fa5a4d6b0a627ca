"""ISC strategy steps (seed §6.3); the pool in ``nkauto:standard`` (``nkauto/library/standard.yaml``) is built
from these.

Every step keeps the boundary conditions: it stops the rover before it reconfigures or waits,
it drives only short distances (back off, wiggle) under fixes, and it never lays more tether
than it reels back. See docs/isc.md for which strategy uses which step.
"""
from __future__ import annotations

import math
from typing import Any

import numpy as np

from nkauto.api import (
    FIX_KEY,
    Fix,
    KeepsPointingReference,
    KnowsHeadModel,
    Leaf,
    PluginFault,
    PointingImages,
    Registrar,
    Status,
    UserError,
    rotation_command,
    spec,
    track_speeds,
    wrap_angle,
)
from nkauto_builtin._common import DrivingLeaf, fresh_fix, piloting_params


class StopRover(Leaf):
    """Make the rover safe: stop both tracks."""

    level = "action"

    def step(self) -> Status:
        self.ctx.stop()
        return Status.SUCCESS


class Relocalise(Leaf):
    """Off-line localisation: stand still and average ``fixes`` fixes (one per tick) into
    ``nav/fix``, with a covariance that shrinks with the number averaged. With ``robust``,
    the median is used and fixes far from it are discarded (gross outliers, e.g. Imaging Head
    vibration); finding such outliers, or ``gate`` (the pool runs this step because outliers
    were verified), switches on the predictor-corrector's outlier gating."""

    level = "action"
    writes = (FIX_KEY,)

    def initialise(self) -> None:
        self._fixes: list[Fix] = []
        self._tries = 0
        self.ctx.stop()

    def step(self) -> Status:
        self._tries += 1
        fix = self.ctx.take_fix()
        if fix.ok and not fix.source.startswith("predicted"):
            self._fixes.append(fix)
        n = self.args["fixes"]
        if len(self._fixes) >= n:
            fixes = self._fixes
            xs = np.array([[f.x, f.y] for f in fixes])
            if self.args["robust"]:
                med = np.median(xs, axis=0)
                dev = np.hypot(*(xs - med).T)
                mad = max(float(np.median(dev)), 1e-3)
                keep = dev <= 5.0 * mad + 0.01
                if not keep.all() or (self.args["gate"] and not self.ctx.isc.predictor.gate):
                    self.ctx.isc.predictor.gate = True
                    self.ctx.record("isc", f"relocalise: {int((~keep).sum())} of {len(fixes)} fixes were gross "
                                    "outliers; outlier gating on")
                fixes = [f for f, k in zip(fixes, keep) if k]
                xs = xs[keep]
            yaw = math.atan2(sum(math.sin(f.yaw) for f in fixes), sum(math.cos(f.yaw) for f in fixes))
            cov = np.cov(np.column_stack([xs, [wrap_angle(f.yaw - yaw) for f in fixes]]).T) if len(fixes) > 1 \
                else np.eye(3) * 1e-4
            mean = xs.mean(axis=0)
            best = Fix(self.ctx.t_s, float(mean[0]), float(mean[1]), yaw, covariance=cov / len(fixes),
                       source="relocalise")
            self.bb.set(FIX_KEY, best)
            self.ctx.isc.predictor.rebase(self.ctx.t_s, (best.x, best.y, best.yaw))
            return Status.SUCCESS
        return Status.FAILURE if self._tries >= self.args["max_tries_factor"] * n else Status.RUNNING


class BackOff(DrivingLeaf):
    """Reverse straight for ``distance_m`` (odometry-free: measured by fixes), e.g. out of a
    sinkage hole or away from a rock under the cab. FAILURE if the rover cannot move."""

    level = "piloting"
    obeys_alarms = False

    def initialise(self) -> None:
        super().initialise()
        self._start: Fix | None = None
        self._t0 = self.ctx.t_s

    def step(self) -> Status:
        fix, status = self.fix_or_status("while backing off")
        if fix is None:
            return status
        rover = self.ctx.rover
        if self._start is None:
            self._start = fix
        moved = math.hypot(fix.x - self._start.x, fix.y - self._start.y)
        if moved >= self.args["distance_m"]:
            if not self.settled(fix):
                return Status.RUNNING
            self.ctx.stop()
            return Status.SUCCESS
        limit = self.args["time_factor"] * self.args["distance_m"] / rover.max_speed_m_s
        if self.ctx.t_s - self._t0 > limit:
            self.ctx.stop()
            return Status.FAILURE
        omega = 2.0 * rover.max_speed_m_s * wrap_angle(self._start.yaw - fix.yaw) / 0.1
        self.ctx.drive(*track_speeds(-rover.max_speed_m_s, omega, rover.track_separation_m, rover.max_speed_m_s))
        return Status.RUNNING


class BackIntoView(DrivingLeaf):
    """Drive straight back the way it came, blind, until the localiser sees the rover again: out
    of a place where a rock or a ridge hides it from the Imaging Head (the fixes stopped, ISC
    event ``lost``). Back the way it came is backwards after driving forwards, and forwards
    when the rover was reversing as it got lost (a back-off into a rock's shadow: reversing
    further went deeper in). The tracks run at full speed for at most ``distance_m`` worth of
    time; SUCCESS on the first fix from the images (not dead-reckoned) after ``min_distance_m``
    worth, FAILURE if none came by then and ``wait_ticks`` more standing ticks."""

    level = "piloting"
    obeys_alarms = False

    def initialise(self) -> None:
        super().initialise()
        self._t0 = self.ctx.t_s
        self._stopped_ticks = 0
        self._direction = -self.ctx.travel_sign

    def step(self) -> Status:
        rover = self.ctx.rover
        elapsed = self.ctx.t_s - self._t0
        fix = fresh_fix(self, allow_dead_reckoning=True)
        seen = fix.ok and not fix.dead_reckoned
        if seen and elapsed >= self.args["min_distance_m"] / rover.max_speed_m_s:
            self.ctx.stop()
            return Status.SUCCESS
        if elapsed < self.args["distance_m"] / rover.max_speed_m_s:
            v = rover.max_speed_m_s
            self.ctx.drive(*track_speeds(self._direction * v, 0.0, rover.track_separation_m, v))
            return Status.RUNNING
        self.ctx.stop()
        self.ctx.want_fix()
        self._stopped_ticks += 1
        return Status.FAILURE if self._stopped_ticks > self.args["wait_ticks"] else Status.RUNNING


class Wiggle(DrivingLeaf):
    """Wiggle free: turn on the spot alternately ``angle_deg`` left and right of the heading it
    started with, ``cycles`` times, then back to it. Turning the payload cab off a narrow rock
    frees it; the turns stay on the spot, so no tether is laid."""

    level = "piloting"
    obeys_alarms = False

    def initialise(self) -> None:
        super().initialise()
        self._yaw0: float | None = None
        self._targets: list[float] = []
        self._t0 = self.ctx.t_s

    def step(self) -> Status:
        fix, status = self.fix_or_status("while wiggling")
        if fix is None:
            return status
        if self._yaw0 is None:
            a = self.args["angle_deg"]
            self._yaw0 = fix.yaw
            self._targets = [self._yaw0 + s * a for _ in range(self.args["cycles"]) for s in (1, -1)] + [self._yaw0]
        params = piloting_params(self.ctx)
        left, right, err = rotation_command(fix.yaw, self._targets[0], params)
        if abs(err) <= max(params.heading_tolerance_rad, math.radians(4)) or \
                self.ctx.t_s - self._t0 > 90.0:
            self._targets.pop(0)
            self._t0 = self.ctx.t_s
            if not self._targets:
                if not self.settled(fix):
                    self._targets.append(self._yaw0)  # the last turn is judged on a fix
                    return Status.RUNNING
                self.ctx.stop()
                return Status.SUCCESS
            return Status.RUNNING
        self.ctx.drive(left, right)
        return Status.RUNNING


class AvoidHere(Leaf):
    """Re-route round the disturbance: mark a circle of ``radius_m`` centred ``ahead_m`` ahead
    of the rover's last pose as an avoid zone. Every later PSL goes round it (a planner-agnostic
    detour, :func:`nkauto.api.detour`)."""

    level = "action"

    def step(self) -> Status:
        pose = self.ctx.isc.predictor.pose
        if pose is None:
            return Status.FAILURE
        x, y, yaw = pose
        ahead = self.args["ahead_m"]
        zone = (x + ahead * math.cos(yaw), y + ahead * math.sin(yaw), self.args["radius_m"])
        self.ctx.isc.avoid_zones.append(zone)
        self.ctx.record("isc", f"avoid zone ({zone[0]:.2f}, {zone[1]:.2f}) r {zone[2]:.2f} m")
        return Status.SUCCESS


class AdaptParameters(Leaf):
    """Adaptation of system parameters: track-speed compensation of an asymmetry (from the
    predictor's least-squares track factors), a lower speed (overshoot avoidance, less slip),
    more patience for missing fixes (the rover waits, stopped, instead of failing)."""

    level = "action"

    def step(self) -> Status:
        adapt = self.ctx.isc.adapt
        if self.args["compensate_tracks"]:
            fl, fr = self.ctx.isc.predictor.factors()
            adapt.track_factors = (min(max(fl, 0.2), 1.0), min(max(fr, 0.2), 1.0))
            self.ctx.record("isc", f"track-speed compensation: factors {fl:.2f} / {fr:.2f}")
        if self.args["speed_scale"] < 1.0:
            adapt.speed_scale = min(adapt.speed_scale, self.args["speed_scale"])
        if self.args["max_missed_fixes"] > adapt.max_missed_fixes:
            adapt.max_missed_fixes = self.args["max_missed_fixes"]
        return Status.SUCCESS


class SuperviseTendency(Leaf):
    """On-line supervision of the motion tendency: from now on the trajectory control acts on the
    pose that the predictor's filtered drift (slip, sliding on a slope) will carry the rover to
    within ``horizon_s``, so it steers against the drift before the drift shows as an error."""

    level = "action"

    def step(self) -> Status:
        self.ctx.isc.adapt.tendency_horizon_s = max(self.ctx.isc.adapt.tendency_horizon_s, self.args["horizon_s"])
        if self.args["speed_scale"] < 1.0:
            self.ctx.isc.adapt.speed_scale = min(self.ctx.isc.adapt.speed_scale, self.args["speed_scale"])
        return Status.SUCCESS


class ReconfigureView(Leaf):
    """Reconfigure the system to see the markers better: all LEDs on, the payload-cab levers
    raised to ``cab_levers_deg`` (tilts the marker plate towards the Imaging Head), the PTU
    pointed at the last pose; then SUCCESS once a fix is back (FAILURE after ``wait_s``)."""

    level = "action"
    writes = (FIX_KEY,)

    def initialise(self) -> None:
        ctx = self.ctx
        ctx.stop()
        for led in range(4):
            ctx.rover.set_led(led, True)
        ctx.rover.set_cab_levers(self.args["cab_levers_deg"])
        pose = ctx.isc.predictor.pose
        if pose is not None:
            lander = ctx.mission.world.lander.position_m
            dx, dy = pose[0] - lander[0], pose[1] - lander[1]
            ctx.rover.set_ptu(math.atan2(dy, dx), -math.atan2(ctx.mission.world.imaging_head_height_m,
                                                              max(math.hypot(dx, dy), 1e-6)))
        self._t0 = ctx.t_s

    def step(self) -> Status:
        fix = fresh_fix(self)
        if fix.ok:
            return Status.SUCCESS
        return Status.FAILURE if self.ctx.t_s - self._t0 >= self.args["wait_s"] else Status.RUNNING


class RestartLocaliser(Leaf):
    """Make safe and restart the localisation chain after its plugin failed: stop, call the
    localiser's ``reset()`` if it has one, then poll once a tick until ``good_fixes`` fixes in a
    row come back (FAILURE after ``max_wait_s``)."""

    level = "action"
    writes = (FIX_KEY,)

    def initialise(self) -> None:
        self.ctx.stop()
        self._t0 = self.ctx.t_s
        self._good = 0
        self._reset = False

    def step(self) -> Status:
        if not self._reset:
            self._reset = True
            reset = getattr(self.ctx.localiser, "reset", None)
            if callable(reset):
                try:
                    reset()
                except PluginFault:
                    pass
        try:
            fix = fresh_fix(self)
        except PluginFault:
            fix = None
        self._good = self._good + 1 if fix is not None and fix.ok else 0
        if self._good >= self.args["good_fixes"]:
            return Status.SUCCESS
        return Status.FAILURE if self.ctx.t_s - self._t0 >= self.args["max_wait_s"] else Status.RUNNING


class AskOperator(Leaf):
    """Operator in the loop (seed §6.3: a final decision-maker for risky ambiguities).

    The rover is made safe (stopped) and a request naming the most severe active hypothesis and
    its estimate goes down the link (``ctx.isc.link``: one-way delay, extra delay, blackouts, on
    the simulated clock). For a suspected PTU offset the request carries data: when the rover
    keeps a pointing reference (:class:`nkauto.api.KeepsPointingReference`) and the localiser
    works through a head model (:class:`nkauto.api.KnowsHeadModel`), the head is pointed at the
    reference pointing and one left image is taken; it goes down with the request
    (:class:`nkauto.api.PointingImages`, in ``ctx.isc.downlinks`` under the request's
    ``downlink`` number) and the ground measures the head's pan slip on it.

    The answer arrives after the link's round trip plus the ground's time: the image's downlink
    (its bytes at ``downlink_bit_s``), the ground's computation on it (``ground_compute_s``, a
    fixed charge so that a dry run stays reproducible; the computation's measured wall time is in
    the answer; nothing when no image went down) and the operator's response (``think_s``); the
    request records the parts under ``timing``. The step waits for it (RUNNING, rover stopped), then acts on it:
    ``correct_pan_slip`` (the ground measured the slip ``slip_rad``: every later fix is turned
    back by it), ``apply_fix_rotation`` (a relative correction ``angle_rad``, for operators of
    one's own), ``resume``, or ``abort`` (FAILURE). No answer within ``timeout_s``: FAILURE, the
    rover stays safe. The ground is ``ctx.operator`` (a callable ``(request, ctx) -> answer``;
    the dry run's is :func:`nkauto.ground.operator.answer_request`). When the run has
    ``ctx.space_link`` (``nkauto sol-ops``) the request really crosses the simulated space link
    instead (``ctx.space_link.ask(request)``, then the exchange's ``answer`` is polled) and the
    ground station answers it there.
    """

    level = "action"

    def initialise(self) -> None:
        ctx = self.ctx
        ctx.stop()
        hyps = sorted(ctx.isc.tracker.active(), key=lambda h: -h.severity)
        h = hyps[0] if hyps else None
        isc = ctx.isc
        self.request = {"t_sent_s": round(ctx.t_s, 1), "hypothesis": h.kind if h else None,
                        "estimate": dict(h.estimate) if h else {}, "question": self.args["question"],
                        "event": ctx.isc_events[-1].kind if ctx.isc_events else None,
                        "fix_rotation_rad": isc.adapt.fix_rotation_rad}
        images = self._pointing_images() if self.request["hypothesis"] == "ptu_offset" else None
        downlink_s = 0.0
        if images is not None:
            number = len(isc.downlinks)
            isc.downlinks[number] = images
            downlink_s = images.downlink_s(self.args["downlink_bit_s"])
            self.request["downlink"] = number
            ref = images.reference
            self.request["images"] = (f"left image at the reference pointing (pan {math.degrees(ref.pan_rad):.2f} deg, "
                                      f"tilt {math.degrees(ref.tilt_rad):.2f} deg), {images.bytes} bytes")
        isc.requests.append(self.request)
        ctx.record("operator", f"request sent: {self.request['hypothesis']} ({self.args['question']})"
                   + (" with a pointing image" if images is not None else ""))
        self._answer = None
        # over the simulated space link when the run has one (nkauto sol-ops): the request goes down
        # as PUS 131,1 and the answer comes back as a telecommand, with the link's delay and losses
        link = getattr(ctx, "space_link", None)
        self._ex = link.ask(self.request) if link is not None else None
        if self._ex is None:
            compute_s = self.args["ground_compute_s"] if images is not None else 0.0   # nothing to compute on
            self._ground_s = downlink_s + compute_s + self.args["think_s"]
            self.request["timing"] = {"one_way_s": isc.link.one_way_s, "image_downlink_s": round(downlink_s, 1),
                                      "ground_computation_s": compute_s, "operator_s": self.args["think_s"]}

    def _pointing_images(self) -> PointingImages | None:
        """The left image at the reference pointing, with what the ground needs beside it; None
        when the rover keeps no reference or the localiser has no head model."""
        ctx = self.ctx
        rover: Any = ctx.rover  # the whole rover interface (the checks below narrow ctx.rover only)
        if not isinstance(ctx.rover, KeepsPointingReference) or not isinstance(ctx.localiser, KnowsHeadModel):
            return None
        try:
            head = ctx.localiser.head_model()
            reference = ctx.rover.pointing_reference()
        except (PluginFault, UserError) as exc:
            ctx.record("operator", f"no pointing image: {exc}")
            return None
        rover.set_ptu(reference.pan_rad, reference.tilt_rad)
        now = rover.capture_image("left")
        ground_z = float(head.position_m[2]) - ctx.mission.world.imaging_head_height_m
        return PointingImages(reference, np.asarray(now.image), head, ground_z)

    def step(self) -> Status:
        ctx = self.ctx
        ctx.stop()
        if self._ex is not None:
            arrived = self._ex.answer is not None
        else:   # (asked again each tick: a blackout's end is known only once it has ended)
            arrived = ctx.t_s >= ctx.isc.link.round_trip(self.request["t_sent_s"], self._ground_s)
        if ctx.t_s - self.request["t_sent_s"] >= self.args["timeout_s"] and not arrived:
            self.request["answer"] = "timeout"
            ctx.record("operator", "no answer in time; rover stays safe")
            return Status.FAILURE
        if not arrived:
            return Status.RUNNING
        if self._ex is not None:
            answer = dict(self._ex.answer)
        elif ctx.operator is not None:
            answer = ctx.operator(self.request, ctx)
        else:
            answer = {"action": "resume", "ground": "none in this run (ctx.operator is None)"}
        self.request["answer"] = answer
        self.request["t_answer_s"] = round(ctx.t_s, 1)
        ctx.record("operator", f"answer after {ctx.t_s - self.request['t_sent_s']:.0f} s: {answer.get('action')}"
                   + (f" (slip {math.degrees(answer['slip_rad']):.3f} deg)" if "slip_rad" in answer else ""))
        action = answer.get("action")
        if action in ("correct_pan_slip", "apply_fix_rotation"):
            isc = ctx.isc
            if action == "correct_pan_slip":   # the fixes lag the slip: turn them forward by it
                isc.adapt.fix_rotation_rad = float(answer["slip_rad"])
            else:
                isc.adapt.fix_rotation_rad -= float(answer["angle_rad"])
            isc.tracker.confirm("ptu_offset", ctx.t_s, angle_rad=isc.adapt.fix_rotation_rad)
            isc.predictor.pose = None  # the next (corrected) fix starts the prediction afresh
            isc.tracker.drop("ptu_offset", ctx.t_s)
            isc.alarms_raised.discard("ptu_offset")
            return Status.SUCCESS
        if action == "resume":
            return Status.SUCCESS
        return Status.FAILURE


def register(registry: Registrar) -> None:
    registry.add("stop_rover", StopRover, level="action")
    registry.add("relocalise", Relocalise, level="action",
                 params={"fixes": spec.Int(min=1, max=100, default=5),
                         "robust": spec.Bool(default=False, doc="median, gross outliers discarded"),
                         "gate": spec.Bool(default=False, doc="switch on outlier gating even if none of these "
                                                               "fixes was an outlier"),
                         "max_tries_factor": spec.Int(min=1, max=100, default=10,
                                                      doc="give up after fixes x this many ticks")})
    registry.add("back_off", BackOff, level="piloting",
                 params={"distance_m": spec.Num(unit="m", min=0.01, default=0.15),
                         "time_factor": spec.Num(min=1, default=3.0,
                                                 doc="give up after this many times the nominal time")})
    registry.add("back_into_view", BackIntoView, level="piloting",
                 params={"distance_m": spec.Num(unit="m", min=0.01, default=0.6,
                                                doc="reverse at most this far (timed at full speed)"),
                         "min_distance_m": spec.Num(unit="m", min=0.0, default=0.05,
                                                    doc="a fix before this much reversing does not end it"),
                         "wait_ticks": spec.Int(min=0, default=10,
                                                doc="standing ticks waiting for a fix at the end")})
    registry.add("wiggle", Wiggle, level="piloting",
                 params={"angle_deg": spec.Num(unit="deg", min=1, max=90, default=20),
                         "cycles": spec.Int(min=1, max=10, default=2)})
    registry.add("avoid_here", AvoidHere, level="action",
                 params={"radius_m": spec.Num(unit="m", min=0.05, default=0.6),
                         "ahead_m": spec.Num(unit="m", default=0.2)})
    registry.add("adapt_parameters", AdaptParameters, level="action",
                 params={"compensate_tracks": spec.Bool(default=False),
                         "speed_scale": spec.Num(min=0.1, max=1, default=1.0),
                         "max_missed_fixes": spec.Int(min=1, max=10000, default=5)})
    registry.add("supervise_tendency", SuperviseTendency, level="action",
                 params={"horizon_s": spec.Num(unit="s", min=0, default=30.0),
                         "speed_scale": spec.Num(min=0.1, max=1, default=1.0)})
    registry.add("reconfigure_view", ReconfigureView, level="action",
                 params={"cab_levers_deg": spec.Num(unit="deg", min=-90, max=90, default=20),
                         "wait_s": spec.Num(unit="s", min=1, default=30)})
    registry.add("restart_localiser", RestartLocaliser, level="action",
                 params={"max_wait_s": spec.Num(unit="s", min=1, default=900),
                         "good_fixes": spec.Int(min=1, default=3)})
    registry.add("ask_operator", AskOperator, level="action",
                 params={"question": spec.Str(default="confirm the fault hypothesis"),
                         "think_s": spec.Num(unit="s", min=0, default=60),
                         "timeout_s": spec.Num(unit="s", min=1, default=7200),
                         "ground_compute_s": spec.Num(unit="s", min=0, default=120,
                                                      doc="the ground's computation on the request, in simulated "
                                                          "time (fixed: reproducible; the answer has its wall time)"),
                         "downlink_bit_s": spec.Num(min=1, default=32000,
                                                    doc="the rate (bit/s) a request's image goes down at")})
