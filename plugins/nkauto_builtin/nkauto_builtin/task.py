"""Task level: reach a site along a path segment list, or one instrument operation."""
from __future__ import annotations

from nkauto.api import (
    FIX_KEY,
    GOAL_KEY,
    PSL_KEY,
    SITE,
    Leaf,
    PathPlan,
    Registrar,
    Status,
    detour,
    position_sigma,
    spec,
)
from nkauto_builtin._common import distance, patient_fix, unconfirmed


class PlanPath(Leaf):
    """Ask the planner for a PSL from the current fix to ``site``; writes ``nav/psl``,
    ``nav/goal_site`` and ``nav/fix``. FAILURE (ISC event ``no_path``) when it finds none."""

    level = "task"
    writes = (PSL_KEY, GOAL_KEY, FIX_KEY)

    def step(self) -> Status:
        fix, waiting = patient_fix(self)
        if waiting:
            return Status.RUNNING
        if fix.ok and unconfirmed(fix):
            return Status.RUNNING  # never plan from a gross fix the next one has not confirmed
        if not fix.ok:
            self.ctx.post_isc_event("lost", f"no fix to plan from: {fix.status}")
            return Status.FAILURE
        site = self.ctx.mission.sites[self.args["site"]]
        self.ctx.isc.goal_xy = tuple(site.position_m)
        plan = self.ctx.planner.plan((fix.x, fix.y, fix.yaw), site.position_m, self.ctx.mission)
        if plan.status != "ok":
            self.ctx.post_isc_event("no_path", f"to {site.name}: {plan.status}")
            return Status.FAILURE
        if self.ctx.isc.avoid_zones:  # ISC re-routing: a planner-agnostic detour round avoid zones
            waypoints = detour(plan.waypoints, self.ctx.isc.avoid_zones)
            if len(waypoints) != len(plan.waypoints):
                plan = PathPlan(waypoints, status=plan.status, cost=plan.cost, planner=plan.planner,
                                info={**plan.info, "detour_zones": len(self.ctx.isc.avoid_zones)})
        self.ctx.plans.append(plan)
        self.bb.set(PSL_KEY, plan)
        self.bb.set(GOAL_KEY, site.name)
        return Status.SUCCESS


class CheckAtSite(Leaf):
    """SUCCESS when the fix is inside the site's tolerance zone; records the site as reached
    with its true final error (ground truth where the rover interface has one)."""

    level = "task"
    writes = (FIX_KEY,)

    def step(self) -> Status:
        fix, waiting = patient_fix(self)
        if waiting:
            return Status.RUNNING
        site = self.ctx.mission.sites[self.args["site"]]
        sx, sy = site.position_m
        suspect = unconfirmed(fix)  # a gross fix not yet confirmed
        if not fix.ok or suspect or distance(fix.x, fix.y, sx, sy) > self.args["tolerance_m"]:
            self.ctx.post_isc_event("not_at_site", f"{site.name}: fix {fix.status}")
            return Status.FAILURE
        truth = self.ctx.rover.ground_truth()
        x, y = (truth.x, truth.y) if truth is not None else (fix.x, fix.y)
        error = distance(x, y, sx, sy)
        self.ctx.sites_reached[site.name] = error
        sigma = position_sigma(fix)
        self.ctx.arrivals.append({
            "site": site.name, "t_s": round(self.ctx.t_s, 2), "tolerance_m": self.ctx.control.tolerance_m,
            "true_error_m": None if truth is None else round(error, 5),
            "estimated_error_m": round(distance(fix.x, fix.y, sx, sy), 5),
            "sigma_m": None if sigma is None else round(sigma, 5), "systematic_m": round(fix.systematic_m, 5),
            "mode": fix.mode or fix.source})
        self.ctx.record("site_reached", f"{site.name} error {error:.3f} m")
        return Status.SUCCESS


class Measure(Leaf):
    """One instrument operation: stand still for ``seconds`` while ``instrument`` measures."""

    level = "task"

    def initialise(self) -> None:
        self._until = self.ctx.t_s + self.args["seconds"]
        self.ctx.stop()

    def step(self) -> Status:
        if self.ctx.t_s < self._until - 1e-9:
            return Status.RUNNING
        self.ctx.record("measurement", f"{self.args['instrument']} for {self.args['seconds']:g} s")
        return Status.SUCCESS


class Downlink(Leaf):
    """Queue a telemetry product for the next contact with ground (recorded as an event)."""

    level = "task"

    def step(self) -> Status:
        self.ctx.record("downlink", self.args["product"])
        return Status.SUCCESS


def register(registry: Registrar) -> None:
    registry.add("plan_path", PlanPath, level="task", params={"site": SITE})
    registry.add("check_at_site", CheckAtSite, level="task",
                 params={"site": SITE, "tolerance_m": spec.Num(unit="m", min=0, default=0.08)})
    registry.add("measure", Measure, level="task",
                 params={"instrument": spec.Str(), "seconds": spec.Num(unit="s", min=0)})
    registry.add("downlink", Downlink, level="task", params={"product": spec.Str()})


