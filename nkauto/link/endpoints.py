"""The two ends of the space link on one simulated clock: ground (OGCS) and lander (OLCS).

    link = SpaceLink(LinkConfig(delay_s=1200), LinkConfig(delay_s=1200), seed=1)
    link.lander.on_compound_task(lambda task: start_mission(task.yaml_text))
    link.ground.on_operator_request(lambda req: {"strategy": "retreat"})
    rec = link.ground.uplink_compound_task("excursion_A", yaml_text)
    link.clock.run_until(until=lambda: rec.status == "completed")

Ground API: :meth:`Ground.uplink_compound_task`, :meth:`Ground.on_telemetry`,
:meth:`Ground.on_operator_request`, :meth:`Ground.on_file`.
Lander API: :meth:`Lander.on_compound_task`, :meth:`Lander.send_telemetry`,
:meth:`Lander.send_file`, :meth:`Lander.ask_operator`, :meth:`Lander.run_autonomously`
(the hook where a mission runner executes between contacts: it is stepped on the sim clock
whatever the link does).

Reliability: files use CFDP class 2. A compound task is re-uplinked (up to ``retries`` times)
when its PUS completion report has not come back within the round trip plus a margin; the
lander recognises a repeat by its message id and only reports again. An operator request is
repeated the same way until its answer arrives; the ground answers a repeat with the answer it
already gave. Telemetry is best effort (lost packets stay lost), as housekeeping usually is.
"""
from __future__ import annotations

import itertools
import shutil
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from spacepackets.ccsds.spacepacket import PacketType
from spacepackets.ecss.fields import PacketFieldEnum
from spacepackets.ecss.pus_1_verification import (
    FailureNotice,
    MessageSubtype,
    Service1Tm,
    VerificationParams,
)
from spacepackets.ecss.req_id import RequestId

from nkauto.errors import UserError
from nkauto.link import packets as pk
from nkauto.link.cfdp_transfer import CfdpDest, CfdpParams, CfdpSource, TransferRecord
from nkauto.link.clock import Event, SimClock
from nkauto.link.model import LinkConfig, LinkModel

ERR_REJECTED = 1  # failure code in PUS 1,8 reports: the lander rejected the compound task


@dataclass
class UplinkRecord:
    """A compound task on its way up; ``status``: sent, accepted, completed, failed, timed_out."""

    msg_id: int
    name: str
    sent_s: float
    status: str = "sent"
    accepted_s: float | None = None
    completed_s: float | None = None
    reason: str = ""
    tries: int = 1
    packets: int = 0
    request_ids: set[int] = field(default_factory=set)


@dataclass
class OperatorExchange:
    """An operator request from the lander and its answer (sim times)."""

    req_id: int
    request: dict
    asked_s: float
    answer: dict | None = None
    answered_s: float | None = None
    tries: int = 1


class _Endpoint:
    def __init__(self, clock: SimClock, tx: LinkModel, rtt_s: float, retries: int):
        self.clock = clock
        self.tx = tx
        self.rtt_s = rtt_s
        self.retries = retries
        self.seq = pk.SeqCounter()
        self.reasm = pk.Reassembler()
        self.stats = {"frames_in": 0, "rejected": 0}
        self.rejections: list[str] = []

    def _send_all(self, frames: list[bytes]) -> None:
        for f in frames:
            self.tx.send(f)

    def _timeout_s(self, nbytes: int) -> float:
        """Round trip + both serialisations + margin: after this an answer is overdue."""
        return 1.1 * self.rtt_s + 2 * self.tx.serialise_s(nbytes) + 60.0

    def _reject(self, why: str) -> None:
        self.stats["rejected"] += 1
        self.rejections.append(why)

    def _on_frame(self, frame: bytes) -> None:
        self.stats["frames_in"] += 1
        try:
            apid = pk.apid_of(frame)
            if apid == pk.APID_CFDP:
                self._on_cfdp(pk.unwrap_space_packet(frame))
            elif apid == pk.APID_OLCS:
                self._on_pus(frame)
            else:
                raise pk.PacketRejected(f"unknown APID {apid:#x}")
        except pk.PacketRejected as exc:
            self._reject(str(exc))

    def _on_cfdp(self, pdu: bytes) -> None:  # pragma: no cover - overridden
        raise NotImplementedError

    def _on_pus(self, frame: bytes) -> None:  # pragma: no cover - overridden
        raise NotImplementedError


class Lander(_Endpoint):
    """The on-lander control system's end of the link (CFDP source, TC sink, TM source)."""

    def __init__(self, clock: SimClock, tx: LinkModel, root: Path, rtt_s: float,
                 cfdp: CfdpParams | None = None, retries: int = 3):
        super().__init__(clock, tx, rtt_s, retries)
        self.root = Path(root)
        self.cfdp = CfdpSource(clock, self.root, rtt_s, self._send_pdu, cfdp)
        tx.on_idle(self.cfdp.on_link_idle)
        self._task_cb: Callable[[pk.CompoundTask], Any] | None = None
        self._tasks_done: dict[int, tuple[bool, str]] = {}
        self.tasks: list[tuple[float, pk.CompoundTask]] = []
        self._op_ids = itertools.count(1)
        self.exchanges: dict[int, OperatorExchange] = {}
        self._op_cbs: dict[int, Callable[[dict, float], None]] = {}
        self._hk_ids = itertools.count(1)

    # -- public API ---------------------------------------------------------------------------
    def on_compound_task(self, callback: Callable[[pk.CompoundTask], Any]) -> None:
        """``callback(task)`` when a compound task has arrived whole; raising ``ValueError``
        (or a UserError) rejects it and the ground gets a PUS 1,8 report with the message."""
        self._task_cb = callback

    def send_telemetry(self, values: dict) -> None:
        """Downlink a housekeeping report (PUS 3,25; JSON, stamped with sim time)."""
        body = pk.dumps({"t": self.clock.now_s, "values": values})
        self._send_all(pk.build_tms(pk.SVC_HOUSEKEEPING, pk.ST_HK_REPORT, next(self._hk_ids), body,
                                    self.seq, self.clock.now_s))

    def send_file(self, path: str | Path, dest_name: str | None = None,
                  on_done: Callable[[TransferRecord], None] | None = None) -> None:
        """Downlink a file by CFDP class 2; it lands at ``<ground root>/downlink/<name>``.
        A file outside the lander root is copied into ``outbox/`` first."""
        path = Path(path)
        if not path.is_file():
            raise FileNotFoundError(path)
        try:
            rel = path.resolve().relative_to(self.root.resolve())
        except ValueError:
            (self.root / "outbox").mkdir(parents=True, exist_ok=True)
            shutil.copyfile(path, self.root / "outbox" / path.name)
            rel = Path("outbox") / path.name
        self.cfdp.put(rel.as_posix(), f"downlink/{dest_name or path.name}", on_done)

    def ask_operator(self, request: dict, on_answer: Callable[[dict, float], None] | None = None) -> int:
        """Ask the operator (PUS 131,1); ``on_answer(answer, t_s)`` once the answer is back.
        Repeated while unanswered (``retries``). Returns the request id."""
        rid = next(self._op_ids)
        ex = self.exchanges[rid] = OperatorExchange(rid, dict(request), self.clock.now_s)
        if on_answer is not None:
            self._op_cbs[rid] = on_answer
        self._send_request(ex)
        return rid

    def run_autonomously(self, step: Callable[[float], bool | None], dt_s: float) -> Callable[[], None]:
        """Call ``step(now_s)`` every ``dt_s`` of sim time until it returns False; the lander
        executes its compound task this way between contacts. Returns a function that stops it."""
        if dt_s <= 0:
            raise ValueError("dt_s must be positive")
        state: dict[str, Event | None] = {"ev": None}

        def tick() -> None:
            if step(self.clock.now_s) is False:
                state["ev"] = None
                return
            state["ev"] = self.clock.call_later(dt_s, tick)

        state["ev"] = self.clock.call_later(0.0, tick)
        return lambda: state["ev"].cancel() if state["ev"] is not None else None

    # -- internals ----------------------------------------------------------------------------
    def _send_pdu(self, pdu: bytes) -> None:
        self.tx.send(pk.wrap_cfdp(pdu, self.seq, PacketType.TM))

    def _send_request(self, ex: OperatorExchange) -> None:
        body = pk.dumps({"id": ex.req_id, "request": ex.request})
        self._send_all(pk.build_tms(pk.SVC_OPERATOR, pk.ST_OPERATOR_REQUEST, ex.req_id, body,
                                    self.seq, self.clock.now_s))

        def overdue() -> None:
            if ex.answer is None and ex.tries <= self.retries:
                ex.tries += 1
                self._send_request(ex)

        self.clock.call_later(self._timeout_s(len(body)), overdue)

    def _on_cfdp(self, pdu: bytes) -> None:
        self.cfdp.receive(pdu)

    def _verification(self, tc, subtype: MessageSubtype, reason: str = "") -> None:
        notice = None
        if reason:
            notice = FailureNotice(PacketFieldEnum.with_byte_size(1, ERR_REJECTED), reason.encode()[:200])
        tm = Service1Tm(apid=pk.APID_OLCS, message_subtype=subtype, timestamp=pk.cds_timestamp(self.clock.now_s),
                        verif_params=VerificationParams(RequestId.from_sp_header(tc.sp_header), failure_notice=notice),
                        seq_count=self.seq.next(pk.APID_OLCS))
        self.tx.send(bytes(tm.pack()))

    def _on_pus(self, frame: bytes) -> None:
        tc = pk.parse_tc(frame)
        if tc.service == pk.SVC_COMPOUND_TASK and tc.message_subtype == pk.ST_TASK_SEGMENT:
            self._verification(tc, MessageSubtype.TM_ACCEPTANCE_SUCCESS)
            done = self.reasm.feed(tc.service, tc.message_subtype, tc.app_data)
            if done is not None:
                self._on_task_message(tc, *done)
        elif tc.service == pk.SVC_OPERATOR and tc.message_subtype == pk.ST_OPERATOR_ANSWER:
            done = self.reasm.feed(tc.service, tc.message_subtype, tc.app_data)
            if done is not None:
                self._on_answer(pk.loads(done[1]))
        else:
            raise pk.PacketRejected(f"TC[{tc.service},{tc.message_subtype}] not handled by the lander")

    def _on_task_message(self, last_tc, msg_id: int, msg: bytes) -> None:
        if msg_id not in self._tasks_done:
            try:
                task = pk.CompoundTask.decode(msg)
                self.tasks.append((self.clock.now_s, task))
                if self._task_cb is not None:
                    self._task_cb(task)
                self._tasks_done[msg_id] = (True, "")
            except (pk.PacketRejected, ValueError, UserError) as exc:
                self._tasks_done[msg_id] = (False, str(exc))
        ok, why = self._tasks_done[msg_id]
        if ok:
            self._verification(last_tc, MessageSubtype.TM_COMPLETION_SUCCESS)
        else:
            self._verification(last_tc, MessageSubtype.TM_COMPLETION_FAILURE, why)

    def _on_answer(self, obj: Any) -> None:
        if not isinstance(obj, dict) or "id" not in obj:
            raise pk.PacketRejected("operator answer without an id")
        ex = self.exchanges.get(int(obj["id"]))
        if ex is None or ex.answer is not None:
            return
        raw = obj.get("answer")
        answer: dict = raw if isinstance(raw, dict) else {"answer": raw}
        ex.answer = answer
        ex.answered_s = self.clock.now_s
        cb = self._op_cbs.pop(ex.req_id, None)
        if cb is not None:
            cb(answer, self.clock.now_s)


class Ground(_Endpoint):
    """The on-ground control system's end of the link (TC source, TM sink, CFDP destination)."""

    def __init__(self, clock: SimClock, tx: LinkModel, root: Path, rtt_s: float,
                 cfdp: CfdpParams | None = None, retries: int = 3):
        super().__init__(clock, tx, rtt_s, retries)
        self.root = Path(root)
        self.cfdp = CfdpDest(clock, self.root, rtt_s, self._send_pdu, cfdp, on_file=self._file_arrived)
        self._msg_ids = itertools.count(1)
        self.uplinks: dict[int, UplinkRecord] = {}
        self._by_request: dict[int, UplinkRecord] = {}
        self.telemetry: list[tuple[float, dict]] = []
        self._tm_cbs: list[Callable[[dict, float], None]] = []
        self._file_cbs: list[Callable[[Path, TransferRecord], None]] = []
        self._operator: Callable[[dict], dict] | None = None
        self._response_s: Callable[[dict, float], float] | None = None
        self._pending: set[int] = set()   # requests whose answer is being worked out
        self._answers: dict[int, dict] = {}

    # -- public API ---------------------------------------------------------------------------
    def uplink_compound_task(self, name: str, yaml_text: str) -> UplinkRecord:
        """Send a compound task as PUS 130,1 telecommands; the record follows its verification."""
        task = pk.CompoundTask(name, yaml_text)
        rec = UplinkRecord(next(self._msg_ids) & 0xFFFF, name, self.clock.now_s)
        self.uplinks[rec.msg_id] = rec
        self._uplink(rec, task)
        return rec

    def on_telemetry(self, callback: Callable[[dict, float], None]) -> None:
        """``callback(values, t_generated_s)`` for each housekeeping report that arrives."""
        self._tm_cbs.append(callback)

    def on_operator_request(self, callback: Callable[[dict], dict],
                            response_s: Callable[[dict, float], float] | None = None) -> None:
        """``callback(request) -> answer``: the operator in the loop; the answer is uplinked
        ``response_s(request, computation_wall_s)`` seconds after the request arrived (the ground's
        computation and the operator's response; default at once). A repeated request while the
        answer is being worked out gets nothing; once it is ready, the answer again."""
        self._operator = callback
        self._response_s = response_s

    def on_file(self, callback: Callable[[Path, TransferRecord], None]) -> None:
        """``callback(path, record)`` when a downlinked file is complete and verified."""
        self._file_cbs.append(callback)

    # -- internals ----------------------------------------------------------------------------
    def _uplink(self, rec: UplinkRecord, task: pk.CompoundTask) -> None:
        frames = pk.compound_task_tcs(task, rec.msg_id, self.seq)
        rec.packets += len(frames)
        for f in frames:
            rec.request_ids.add(RequestId.from_sp_header(pk.parse_tc(f).sp_header).as_u32())
            self._by_request[RequestId.from_sp_header(pk.parse_tc(f).sp_header).as_u32()] = rec
        self._send_all(frames)

        def overdue() -> None:
            if rec.status in ("sent", "accepted"):
                if rec.tries <= self.retries:
                    rec.tries += 1
                    self._uplink(rec, task)
                else:
                    rec.status = "timed_out"

        self.clock.call_later(self._timeout_s(sum(len(f) for f in frames)), overdue)

    def _send_pdu(self, pdu: bytes) -> None:
        self.tx.send(pk.wrap_cfdp(pdu, self.seq, PacketType.TC))

    def _on_cfdp(self, pdu: bytes) -> None:
        self.cfdp.receive(pdu)

    def _file_arrived(self, path: Path, rec: TransferRecord) -> None:
        for cb in self._file_cbs:
            cb(path, rec)

    def _on_pus(self, frame: bytes) -> None:
        tm = pk.parse_tm(frame)
        data = tm.source_data
        if tm.service == pk.SVC_VERIFICATION:
            self._on_verification(tm.message_subtype, data)
        elif tm.service == pk.SVC_HOUSEKEEPING and tm.message_subtype == pk.ST_HK_REPORT:
            done = self.reasm.feed(tm.service, tm.message_subtype, data)
            if done is not None:
                obj = pk.loads(done[1])
                self.telemetry.append((obj["t"], obj["values"]))
                for cb in self._tm_cbs:
                    cb(obj["values"], obj["t"])
        elif tm.service == pk.SVC_OPERATOR and tm.message_subtype == pk.ST_OPERATOR_REQUEST:
            done = self.reasm.feed(tm.service, tm.message_subtype, data)
            if done is not None:
                self._on_request(pk.loads(done[1]))
        else:
            raise pk.PacketRejected(f"TM[{tm.service},{tm.message_subtype}] not handled by the ground")

    def _on_verification(self, subtype: int, data: bytes) -> None:
        if len(data) < 4:
            raise pk.PacketRejected("verification report too short")
        rec = self._by_request.get(RequestId.unpack(data[:4]).as_u32())
        if rec is None:
            return
        now = self.clock.now_s
        if subtype == MessageSubtype.TM_ACCEPTANCE_SUCCESS and rec.accepted_s is None:
            rec.accepted_s = now
            if rec.status == "sent":
                rec.status = "accepted"
        elif subtype == MessageSubtype.TM_COMPLETION_SUCCESS and rec.completed_s is None:
            rec.completed_s, rec.status = now, "completed"
        elif subtype == MessageSubtype.TM_COMPLETION_FAILURE and rec.status not in ("completed", "failed"):
            rec.completed_s, rec.status = now, "failed"
            rec.reason = data[5:].decode("utf-8", "replace")

    def _on_request(self, obj: Any) -> None:
        if not isinstance(obj, dict) or "id" not in obj:
            raise pk.PacketRejected("operator request without an id")
        rid = int(obj["id"])
        if rid in self._pending:
            return   # still being worked out: the answer goes up when it is ready
        if rid not in self._answers:
            request = obj.get("request", {})
            t0 = time.perf_counter()
            answer = self._operator(request) if self._operator else {"answer": None}
            delay = self._response_s(request, time.perf_counter() - t0) if self._response_s else 0.0
            if delay > 0:
                self._pending.add(rid)

                def ready(rid: int = rid, answer: dict = answer) -> None:
                    self._pending.discard(rid)
                    self._answers[rid] = answer
                    self._send_answer(rid)

                self.clock.call_later(delay, ready)
                return
            self._answers[rid] = answer
        self._send_answer(rid)

    def _send_answer(self, rid: int) -> None:
        body = pk.dumps({"id": rid, "answer": self._answers[rid]})
        self._send_all(pk.build_tcs(pk.SVC_OPERATOR, pk.ST_OPERATOR_ANSWER, rid, body, self.seq))


class SpaceLink:
    """Ground and lander joined by an uplink and a downlink on one :class:`SimClock`.

    ``workdir`` holds ``ogcs/`` and ``olcs/`` (the two CFDP filestores); a temporary folder is
    made (and removed by :meth:`close`) when none is given."""

    def __init__(self, up: LinkConfig, down: LinkConfig, seed: int = 0, workdir: Path | None = None,
                 cfdp: CfdpParams | None = None, clock: SimClock | None = None, retries: int = 3):
        self.clock = clock or SimClock()
        self._tmp = None
        if workdir is None:
            self._tmp = tempfile.mkdtemp(prefix="nkauto-link-")
            workdir = Path(self._tmp)
        self.workdir = Path(workdir)
        self.uplink = LinkModel(self.clock, up, seed, "uplink")
        self.downlink = LinkModel(self.clock, down, seed, "downlink")
        self.rtt_s = up.delay_s + down.delay_s
        self.ground = Ground(self.clock, self.uplink, self.workdir / "ogcs", self.rtt_s, cfdp, retries)
        self.lander = Lander(self.clock, self.downlink, self.workdir / "olcs", self.rtt_s, cfdp, retries)
        self.uplink.deliver = self.lander._on_frame
        self.downlink.deliver = self.ground._on_frame

    def close(self) -> None:
        if self._tmp is not None:
            shutil.rmtree(self._tmp, ignore_errors=True)
            self._tmp = None

    def __enter__(self) -> SpaceLink:
        return self

    def __exit__(self, *exc) -> None:
        self.close()


class RunBridge:
    """Couples a :class:`SpaceLink` to a mission run that keeps its own clock (the rover's).

    Register :meth:`tick_hook` as a run's per-tick hook (``ctx.tick_hooks``): each tick moves
    the link's clock up to the run's time, so requests and answers travel while the run goes
    on. An ISC leaf calls :meth:`ask` once and polls the returned exchange's ``answer``
    (None until it has come back over the link)."""

    def __init__(self, link: SpaceLink, operator: Callable[[dict], dict] | None = None,
                 response_s: Callable[[dict, float], float] | None = None):
        self.link = link
        if operator is not None:
            link.ground.on_operator_request(operator, response_s)

    def advance_to(self, t_s: float) -> None:
        if t_s > self.link.clock.now_s:
            self.link.clock.run_until(t_end_s=t_s)

    def tick_hook(self, ctx: Any) -> None:
        self.advance_to(float(ctx.t_s))

    def ask(self, request: dict) -> OperatorExchange:
        rid = self.link.lander.ask_operator(request)
        return self.link.lander.exchanges[rid]
