"""CFDP class 2 (acknowledged) file transfer with ``cfdp-py`` handlers on the simulated clock.

:class:`CfdpSource` (the lander, OLCS) wraps ``cfdppy.handler.SourceHandler``;
:class:`CfdpDest` (the ground, OGCS) wraps ``cfdppy.handler.DestHandler``. Each entity has its
own ``RestrictedFilestore`` root (a folder), so paths in the Metadata PDU are relative names.
The wrappers feed PDUs in, drain the PDUs the handlers produce into a ``send`` function (the
link), and call the handler again when one of its timers falls due.

Simulated time (how cfdp-py is kept off the wall clock)
-------------------------------------------------------
cfdp-py 0.7 takes a :class:`~cfdppy.mib.CheckTimerProvider` for its check timers, and we give it
one that returns :class:`SimCountdown` objects. Its other timers -- the positive-ACK timer
(EOF / Finished) and the NAK procedure timer -- are built inside the handlers with
``spacepackets.countdown.Countdown.from_seconds``, which reads ``time.time()``. While one of our
entities calls into a handler (and only then), :func:`sim_timers` binds the name ``Countdown``
in ``cfdppy.handler.source`` / ``cfdppy.handler.dest`` to that entity's ``SimCountdown`` class;
it is restored on exit. The handlers touch timers only inside ``state_machine`` calls, and the
sim clock stands still during a call, so every timer they create and test runs on sim time.
Each ``SimCountdown`` also registers itself, so an entity knows its next deadline and the
event queue jumps straight there (no polling).

Other upstream behaviours worked around here (cfdp-py 0.7.0)
-----------------------------------------------------------
- ``dest._AckedModeParams.lost_seg_tracker`` defaults to ONE shared ``LostSegmentTracker``
  instance (a dataclass ``field(default=...)``), so every transaction of every DestHandler in
  the process shares it. :class:`CfdpDest` gives each transaction its own tracker.
- A destination ACKs only the first EOF; a re-sent EOF (its ACK was lost) is ignored, so the
  source would re-send EOF until the positive-ACK limit cancels it. CFDP 4.7.2 says every EOF
  is ACKed: :class:`CfdpDest` answers repeated EOFs with an ACK (EOF) itself.
- A source that has finished ignores a re-sent Finished PDU (its ACK was lost); the
  destination would then re-send Finished until its own limit. :class:`CfdpSource` ACKs a
  Finished PDU of a transaction it has completed (transaction status TERMINATED).
- A destination does not check the transaction number of file data: a late duplicate from a
  finished transaction would open a bogus new one. Such PDUs are dropped and counted.
- Metadata that arrives after the EOF (the first Metadata PDU was lost) sends the destination
  back to plain reception, where it never completes, and the EOF checksum was not kept:
  :meth:`CfdpDest._resume_after_late_metadata` puts it back into the lost-segment procedure.
- Immediate NAK mode storms when the Metadata PDU is lost (see :class:`CfdpParams`); it is off
  by default.
"""
from __future__ import annotations

import contextlib
import copy
import hashlib
import math
import weakref
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from datetime import timedelta
from pathlib import Path

import cfdppy.handler.dest as _dest_mod
import cfdppy.handler.source as _source_mod
from cfdppy import (
    CfdpState,
    CfdpUserBase,
    IndicationConfig,
    LocalEntityConfig,
    PutRequest,
    RemoteEntityConfig,
    RemoteEntityConfigTable,
    RestrictedFilestore,
)
from cfdppy.exceptions import (
    InvalidDestinationId,
    InvalidNakPdu,
    InvalidPduDirection,
    InvalidPduForDestHandler,
    InvalidPduForSourceHandler,
    InvalidSourceId,
    InvalidTransactionSeqNum,
    NoRemoteEntityConfigFound,
    PduIgnoredForDest,
    PduIgnoredForSource,
)
from cfdppy.handler.dest import DestHandler, LostSegmentTracker
from cfdppy.handler.dest import TransactionStep as DestStep
from cfdppy.handler.source import SourceHandler
from cfdppy.mib import CheckTimerProvider, DefaultFaultHandlerBase, EntityType
from spacepackets.cfdp import ChecksumType, ConditionCode, Direction, TransmissionMode
from spacepackets.cfdp.pdu import (
    AckPdu,
    DirectiveType,
    EofPdu,
    FileDataPdu,
    FinishedPdu,
    MetadataPdu,
    NakPdu,
    PduFactory,
    TransactionStatus,
)
from spacepackets.cfdp.pdu.finished import DeliveryCode
from spacepackets.countdown import Countdown
from spacepackets.seqcount import SeqCountProvider
from spacepackets.util import ByteFieldU16

from nkauto.link.clock import Event, SimClock

LANDER_ENTITY_ID = 1   # OLCS: CFDP source of downlinked files
GROUND_ENTITY_ID = 2   # OGCS: CFDP destination

_IGNORED = (PduIgnoredForSource, PduIgnoredForDest, InvalidTransactionSeqNum, NoRemoteEntityConfigFound,
            InvalidSourceId, InvalidDestinationId, InvalidPduForSourceHandler, InvalidPduForDestHandler,
            InvalidPduDirection, InvalidNakPdu)


# ---------------------------------------------------------------------------------------------
# simulated time for cfdp-py
class SimCountdown(Countdown):
    """A ``spacepackets`` Countdown on a :class:`SimClock`; use :func:`sim_countdown_class`."""

    clock: SimClock
    registry: weakref.WeakSet[SimCountdown]

    def __init__(self, init_timeout: timedelta | None = None):  # noqa: D107 (same as Countdown)
        self._timeout_ms = 0 if init_timeout is None else int(init_timeout / timedelta(milliseconds=1))
        self._start_s = self.clock.now_s if init_timeout is not None else -math.inf
        self.registry.add(self)

    def start(self) -> None:
        self._start_s = self.clock.now_s

    def time_out(self) -> None:
        self._start_s = -math.inf

    @property
    def deadline_s(self) -> float:
        return self._start_s + self._timeout_ms / 1000.0

    def timed_out(self) -> bool:
        return self.clock.now_s >= self.deadline_s - 1e-6

    def remaining_time(self) -> timedelta:
        return timedelta(seconds=max(0.0, self.deadline_s - self.clock.now_s))


def sim_countdown_class(clock: SimClock) -> type[SimCountdown]:
    """A SimCountdown subclass bound to ``clock`` with its own registry of live timers."""
    return type("SimCountdownOnClock", (SimCountdown,), {"clock": clock, "registry": weakref.WeakSet()})


@contextlib.contextmanager
def sim_timers(countdown_cls: type[SimCountdown]) -> Iterator[None]:
    """While inside, cfdp-py's handlers build their internal timers from ``countdown_cls``."""
    saved = (_source_mod.Countdown, _dest_mod.Countdown)
    _source_mod.Countdown = _dest_mod.Countdown = countdown_cls
    try:
        yield
    finally:
        _source_mod.Countdown, _dest_mod.Countdown = saved


class SimCheckTimerProvider(CheckTimerProvider):
    """Check timers (CFDP 4.6.3.3, used by class 1) on simulated time."""

    def __init__(self, countdown_cls: type[SimCountdown], timeout_s: float):
        self.countdown_cls = countdown_cls
        self.timeout_s = timeout_s

    def provide_check_timer(self, local_entity_id, remote_entity_id, entity_type: EntityType) -> Countdown:
        return self.countdown_cls.from_seconds(self.timeout_s)


# ---------------------------------------------------------------------------------------------
@dataclass(frozen=True)
class CfdpParams:
    """Protocol settings (the remote-entity MIB); None means "derived from the round trip".

    - ``nak_timer_s`` (default RTT/4, >= 60 s): cfdp-py restarts the NAK timer at each
      missing segment received and re-NAKs when it runs out. A timer shorter than the round
      trip re-requests segments whose resend is already on its way (duplicate traffic); a
      longer one adds its whole length to every further recovery round. RTT/4 costs ~4 copies
      of the (small) outstanding data and 1.25 round trips per extra round (``nkauto bench
      link --nak-sweep`` measures the trade).
    - ``ack_timer_s`` (default RTT/8, >= 60 s): EOF and Finished are re-sent at this period
      until ACKed; they are tens of bytes, so an early re-send costs nothing.
    - ``nak_limit`` / ``ack_limit`` (default: enough expiries to ride out 3 round trips + 1 h
      without progress, at least 20) before a NAK / positive-ACK limit fault cancels.
    - ``immediate_nak`` (default False): cfdp-py's immediate mode NAKs every gap at once, but
      while the Metadata PDU is missing it sends one NAK for the whole file so far per file-data
      PDU received: a NAK storm (hundreds of MB re-sent for a 1 MB file). Deferred detection
      (NAK after EOF) is the standard alternative and loses little when delay >> file time.
    - ``repeat_directives`` (default 2): the lander sends its Metadata and EOF PDUs this many
      times back to back (tens of bytes each); a lost Metadata PDU otherwise costs a resend of
      the whole file, a lost EOF one ACK-timer period.
    """

    max_pdu_len: int = 1024
    nak_timer_s: float | None = None
    ack_timer_s: float | None = None
    nak_limit: int | None = None
    ack_limit: int | None = None
    immediate_nak: bool = False
    repeat_directives: int = 2
    checksum: ChecksumType = ChecksumType.CRC_32

    def timers(self, rtt_s: float) -> tuple[float, float]:
        """(NAK timer, positive-ACK timer) in seconds for a round trip of ``rtt_s``."""
        return (self.nak_timer_s or max(60.0, rtt_s / 4.0), self.ack_timer_s or max(60.0, rtt_s / 8.0))

    def limits(self, rtt_s: float) -> tuple[int, int]:
        """(NAK limit, positive-ACK limit): expiries tolerated before the fault."""
        nak_s, ack_s = self.timers(rtt_s)
        ride_out = 3.0 * rtt_s + 3600.0
        return (self.nak_limit or max(20, math.ceil(ride_out / nak_s)),
                self.ack_limit or max(20, math.ceil(ride_out / ack_s)))


@dataclass
class TransferRecord:
    """One file transaction as seen from one entity (sim times in seconds)."""

    transaction: tuple[int, int]
    source_file: str
    dest_file: str
    started_s: float
    size: int | None = None
    finished_s: float | None = None
    condition: str | None = None
    delivery: str | None = None
    file_status: str | None = None

    @property
    def ok(self) -> bool:
        return self.condition == "NO_ERROR" and self.delivery == "DATA_COMPLETE"


def _tid(pdu) -> tuple[int, int]:
    return int(pdu.source_entity_id.value), int(pdu.transaction_seq_num.value)


class _User(CfdpUserBase):
    """The CFDP user: records the indications of its entity (quietly; the base class prints)."""

    def __init__(self, vfs, entity: _Entity):
        super().__init__(vfs)
        self.entity = entity

    def transaction_indication(self, params) -> None:
        self.entity._on_transaction(params.transaction_id)

    def eof_sent_indication(self, transaction_id) -> None:
        self.entity.counts["eof_sent"] += 1

    def transaction_finished_indication(self, params) -> None:
        self.entity._on_finished(params.transaction_id, params.finished_params)

    def metadata_recv_indication(self, params) -> None:
        self.entity._on_metadata(params)

    def file_segment_recv_indication(self, params) -> None:
        pass

    def report_indication(self, transaction_id, status_report) -> None:
        pass

    def suspended_indication(self, transaction_id, cond_code) -> None:
        self.entity.faults.append((self.entity.clock.now_s, "suspended", cond_code.name))

    def resumed_indication(self, transaction_id, progress) -> None:
        pass

    def fault_indication(self, transaction_id, cond_code, progress) -> None:
        self.entity.faults.append((self.entity.clock.now_s, "fault", cond_code.name))

    def abandoned_indication(self, transaction_id, cond_code, progress) -> None:
        self.entity.faults.append((self.entity.clock.now_s, "abandoned", cond_code.name))

    def eof_recv_indication(self, transaction_id) -> None:
        self.entity.counts["eof_recv"] += 1


class _FaultHandlers(DefaultFaultHandlerBase):
    """Default fault handlers: log every declared fault with its sim time."""

    def __init__(self, entity: _Entity):
        super().__init__()
        self.entity = entity

    def _log(self, what: str, cond: ConditionCode) -> None:
        self.entity.faults.append((self.entity.clock.now_s, what, cond.name))

    def notice_of_suspension_cb(self, transaction_id, cond, progress) -> None:
        self._log("suspension", cond)

    def notice_of_cancellation_cb(self, transaction_id, cond, progress) -> None:
        self._log("cancellation", cond)

    def abandoned_cb(self, transaction_id, cond, progress) -> None:
        self._log("abandoned", cond)

    def ignore_cb(self, transaction_id, cond, progress) -> None:
        self._log("ignored", cond)


class _Entity:
    """Common part of both entities: handler calls on sim time, PDU draining, timer wake-ups."""

    handler: SourceHandler | DestHandler

    def __init__(self, clock: SimClock, local_id: int, remote_id: int, root: Path, rtt_s: float,
                 send: Callable[[bytes], None], params: CfdpParams | None = None):
        self.clock = clock
        self.params = params or CfdpParams()
        self.local_id, self.remote_id = local_id, remote_id
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.send = send
        self.countdown_cls = sim_countdown_class(clock)
        nak_s, ack_s = self.params.timers(rtt_s)
        nak_limit, ack_limit = self.params.limits(rtt_s)
        self.timers_s = {"nak": nak_s, "ack": ack_s}
        self.user = _User(RestrictedFilestore(self.root), self)
        self.faults: list[tuple[float, str, str]] = []
        self.counts: dict[str, int] = {}
        for k in ("eof_sent", "eof_recv", "pdus_sent", "pdu_bytes_sent", "ignored", "dropped",
                  "handler_calls", "timer_wakes"):
            self.counts[k] = 0
        self.records: dict[tuple[int, int], TransferRecord] = {}
        self.local_cfg = LocalEntityConfig(ByteFieldU16(local_id), IndicationConfig(), _FaultHandlers(self))
        self.remote_cfg = RemoteEntityConfig(
            entity_id=ByteFieldU16(remote_id), max_file_segment_len=None,
            max_packet_len=self.params.max_pdu_len, closure_requested=True, crc_on_transmission=True,
            default_transmission_mode=TransmissionMode.ACKNOWLEDGED, crc_type=self.params.checksum,
            positive_ack_timer_interval_seconds=ack_s,
            positive_ack_timer_expiration_limit=ack_limit,
            nak_timer_interval_seconds=nak_s, nak_timer_expiration_limit=nak_limit,
            immediate_nak_mode=self.params.immediate_nak, check_limit=3)
        self.check_timers = SimCheckTimerProvider(self.countdown_cls, ack_s)
        self._wake: Event | None = None

    # -- driving the handler ------------------------------------------------------------------
    def _call(self, pdu=None) -> None:
        self.counts["handler_calls"] += 1
        with sim_timers(self.countdown_cls):
            try:
                self.handler.state_machine(pdu)
            except _IGNORED:
                self.counts["ignored"] += 1
        self._drain()
        self._arm()

    def _drain(self) -> None:
        while (holder := self.handler.get_next_packet()) is not None:
            pdu = holder.pdu
            raw = bytes(pdu.pack())
            self.counts["pdus_sent"] += 1
            self.counts["pdu_bytes_sent"] += len(raw)
            self._account(pdu, raw)
            for _ in range(self._copies(pdu)):
                self.send(raw)

    def _copies(self, pdu) -> int:
        """How many times to send ``pdu`` (subclasses)."""
        return 1

    def _account(self, pdu, raw: bytes) -> None:
        """Per-PDU statistics (subclasses)."""

    def _arm(self) -> None:
        """Schedule a handler call at the earliest future deadline of this entity's timers."""
        if self.handler.state == CfdpState.IDLE:
            return
        now = self.clock.now_s
        due = [c.deadline_s for c in list(self.countdown_cls.registry) if c.deadline_s > now + 1e-9]
        if not due:
            return
        t = min(due)
        if self._wake is not None and not self._wake.cancelled and now < self._wake.at_s <= t:
            return
        if self._wake is not None:
            self._wake.cancel()
        self._wake = self.clock.schedule(t, self._on_wake)

    def _on_wake(self) -> None:
        self._wake = None
        if self.handler.state != CfdpState.IDLE:
            self.counts["timer_wakes"] += 1
            self._call()

    @staticmethod
    def parse(raw: bytes):
        return PduFactory.from_raw(raw)

    @property
    def busy(self) -> bool:
        return self.handler.state != CfdpState.IDLE

    # -- indications --------------------------------------------------------------------------
    def _on_transaction(self, transaction_id) -> None:
        pass

    def _on_metadata(self, params) -> None:
        pass

    def _on_finished(self, transaction_id, finished) -> None:
        key = (int(transaction_id.source_id.value), int(transaction_id.seq_num.value))
        rec = self.records.get(key)
        if rec is None:
            rec = self.records[key] = TransferRecord(key, "?", "?", self.clock.now_s)
        rec.finished_s = self.clock.now_s
        rec.condition = finished.condition_code.name
        rec.delivery = finished.delivery_code.name
        rec.file_status = finished.file_status.name


class CfdpSource(_Entity):
    """The lander's CFDP entity: sends files in class 2, one transaction at a time (a queue).

    Flow control: a new file-data PDU is produced only when the link's transmit queue is empty
    (wire :meth:`on_link_idle` to :meth:`LinkModel.on_idle`)."""

    def __init__(self, clock: SimClock, root: Path, rtt_s: float, send: Callable[[bytes], None],
                 params: CfdpParams | None = None, local_id: int = LANDER_ENTITY_ID,
                 remote_id: int = GROUND_ENTITY_ID):
        super().__init__(clock, local_id, remote_id, root, rtt_s, send, params)
        self.handler = SourceHandler(self.local_cfg, self.user, RemoteEntityConfigTable([self.remote_cfg]),
                                     self.check_timers, SeqCountProvider(16))
        self._pending: list[tuple[str, str, Callable[[TransferRecord], None] | None]] = []
        self._current: tuple[str, str, Callable | None] | None = None
        self._done: set[tuple[int, int]] = set()
        self._offsets_sent: set[int] = set()
        for k in ("metadata_pdus", "fd_pdus_first", "fd_pdus_retx", "fd_bytes_retx", "eof_pdus",
                  "first_pass_pdu_bytes", "first_pass_frames", "acks_sent", "naks_received",
                  "finished_acked_by_wrapper"):
            self.counts[k] = 0
        self.first_eof_s: float | None = None

    def put(self, source_file: str, dest_file: str,
            on_done: Callable[[TransferRecord], None] | None = None) -> None:
        """Queue a file (path relative to this entity's root) for class-2 transfer."""
        if not (self.root / source_file).is_file():
            raise FileNotFoundError(self.root / source_file)
        self._pending.append((source_file, dest_file, on_done))
        self._start_next()

    def _start_next(self) -> None:
        if self.busy or self._current is not None or not self._pending:
            return
        self._current = self._pending.pop(0)
        src, dst, _ = self._current
        req = PutRequest(destination_id=ByteFieldU16(self.remote_id), source_file=Path(src),
                         dest_file=Path(dst), trans_mode=TransmissionMode.ACKNOWLEDGED,
                         closure_requested=True)
        self._offsets_sent = set()
        self.handler.put_request(req)
        self._call()

    def _on_transaction(self, transaction_id) -> None:
        assert self._current is not None
        key = (int(transaction_id.source_id.value), int(transaction_id.seq_num.value))
        src, dst, _ = self._current
        self.records[key] = TransferRecord(key, src, dst, self.clock.now_s,
                                           size=(self.root / src).stat().st_size)

    def _on_finished(self, transaction_id, finished) -> None:
        super()._on_finished(transaction_id, finished)
        key = (int(transaction_id.source_id.value), int(transaction_id.seq_num.value))
        self._done.add(key)
        cur, self._current = self._current, None
        cb = cur[2] if cur else None
        rec = self.records[key]
        # the handler resets itself after this indication: start the next file afterwards
        def next_file() -> None:
            if cb:
                cb(rec)
            self._start_next()

        self.clock.call_later(0.0, next_file)

    def on_link_idle(self) -> None:
        """The radio can take more: let the handler produce its next PDU(s)."""
        if self.busy:
            self._call()

    def receive(self, raw: bytes) -> None:
        """A PDU from the ground (NAK, ACK of EOF, Finished)."""
        pdu = self.parse(raw)
        if pdu is None:
            self.counts["dropped"] += 1
            return
        if isinstance(pdu, NakPdu):
            self.counts["naks_received"] += 1
        tid = _tid(pdu)
        if isinstance(pdu, FinishedPdu) and tid in self._done:
            conf = copy.copy(pdu.pdu_header.pdu_conf)
            conf.direction = Direction.TOWARDS_RECEIVER
            raw_ack = bytes(AckPdu(conf, DirectiveType.FINISHED_PDU, pdu.condition_code,
                                   TransactionStatus.TERMINATED).pack())
            self.counts["finished_acked_by_wrapper"] += 1
            self.counts["pdus_sent"] += 1
            self.counts["pdu_bytes_sent"] += len(raw_ack)
            self.send(raw_ack)
            return
        if not self.busy:
            self.counts["dropped"] += 1
            return
        self._call(pdu)

    def _copies(self, pdu) -> int:
        return max(1, self.params.repeat_directives) if isinstance(pdu, (MetadataPdu, EofPdu)) else 1

    def _account(self, pdu, raw: bytes) -> None:
        c = self.counts
        if isinstance(pdu, FileDataPdu):
            if pdu.offset in self._offsets_sent:
                c["fd_pdus_retx"] += 1
                c["fd_bytes_retx"] += len(pdu.file_data)
            else:
                self._offsets_sent.add(pdu.offset)
                c["fd_pdus_first"] += 1
                c["first_pass_pdu_bytes"] += len(raw)
                c["first_pass_frames"] += 1
        elif isinstance(pdu, MetadataPdu):
            if c["metadata_pdus"] == 0:
                c["first_pass_pdu_bytes"] += len(raw) * self._copies(pdu)
                c["first_pass_frames"] += self._copies(pdu)
            c["metadata_pdus"] += 1
        elif isinstance(pdu, EofPdu):
            if self.first_eof_s is None:  # the file is complete at the first copy
                self.first_eof_s = self.clock.now_s
                c["first_pass_pdu_bytes"] += len(raw)
                c["first_pass_frames"] += 1
            c["eof_pdus"] += 1
        elif isinstance(pdu, AckPdu):
            c["acks_sent"] += 1


class CfdpDest(_Entity):
    """The ground's CFDP entity: receives class-2 files into its root folder."""

    def __init__(self, clock: SimClock, root: Path, rtt_s: float, send: Callable[[bytes], None],
                 params: CfdpParams | None = None, local_id: int = GROUND_ENTITY_ID,
                 remote_id: int = LANDER_ENTITY_ID,
                 on_file: Callable[[Path, TransferRecord], None] | None = None):
        super().__init__(clock, local_id, remote_id, root, rtt_s, send, params)
        self.handler = DestHandler(self.local_cfg, self.user, RemoteEntityConfigTable([self.remote_cfg]),
                                   self.check_timers)
        self.on_file = on_file
        self._eof_seen: set[tuple[int, int]] = set()
        self._eof_crc: dict[tuple[int, int], bytes] = {}
        self._done: set[tuple[int, int]] = set()
        self._shared_tracker = _dest_mod._AckedModeParams().lost_seg_tracker  # the upstream shared default
        for k in ("naks_sent", "nak_issues_immediate", "nak_rounds_deferred", "eof_acked_by_wrapper",
                  "late_duplicates", "fd_pdus_received", "late_metadata_resumed"):
            self.counts[k] = 0

    def receive(self, raw: bytes) -> None:
        """A PDU from the lander (Metadata, file data, EOF, ACK of Finished)."""
        pdu = self.parse(raw)
        if pdu is None:
            self.counts["dropped"] += 1
            return
        tid = _tid(pdu)
        if isinstance(pdu, FileDataPdu):
            self.counts["fd_pdus_received"] += 1
        if isinstance(pdu, EofPdu) and tid in self._eof_seen:
            self._ack_eof(pdu, TransactionStatus.TERMINATED if tid in self._done and not
                          (self.busy and self._current_tid() == tid) else TransactionStatus.ACTIVE)
            return
        if self.busy and self._current_tid() != tid:
            self.counts["late_duplicates"] += 1
            return
        if not self.busy and tid in self._done:
            self.counts["late_duplicates"] += 1
            return
        if isinstance(pdu, EofPdu):
            self._eof_seen.add(tid)
            self._eof_crc[tid] = bytes(pdu.file_checksum)
        was_idle = not self.busy
        if was_idle:
            self._shared_tracker.reset()
        self._call(pdu)
        if was_idle and self.busy:
            self._own_tracker()
        if isinstance(pdu, MetadataPdu) and tid in self._eof_seen:
            self._resume_after_late_metadata(tid)

    def _resume_after_late_metadata(self, tid: tuple[int, int]) -> None:
        """Metadata that arrives after the EOF: cfdp-py 0.7 then goes back to plain reception,
        where the deferred lost-segment procedure is never run again (the transfer hangs), and
        it never stored the EOF checksum (the file would fail verification). Restore both."""
        h = self.handler
        if self.busy and self._current_tid() == tid and h.step == DestStep.RECEIVING_FILE_DATA \
                and h.deferred_lost_segment_procedure_active:
            h._params.fp.crc32 = self._eof_crc[tid]
            h.states.step = DestStep.WAITING_FOR_MISSING_DATA
            self.counts["late_metadata_resumed"] += 1
            self._call()

    def _current_tid(self) -> tuple[int, int] | None:
        t = self.handler.transaction_id
        return None if t is None else (int(t.source_id.value), int(t.seq_num.value))

    def _own_tracker(self) -> None:
        """Give the new transaction its own lost-segment tracker (see the module docstring)."""
        acked = self.handler._params.acked_params
        if acked.lost_seg_tracker is self._shared_tracker:
            mine = LostSegmentTracker()
            mine.lost_segments = list(self._shared_tracker.lost_segments)
            self._shared_tracker.reset()
            acked.lost_seg_tracker = mine

    def _ack_eof(self, eof: EofPdu, status: TransactionStatus) -> None:
        conf = copy.copy(eof.pdu_header.pdu_conf)
        conf.direction = Direction.TOWARDS_SENDER
        raw = bytes(AckPdu(conf, DirectiveType.EOF_PDU, eof.condition_code, status).pack())
        self.counts["eof_acked_by_wrapper"] += 1
        self.counts["pdus_sent"] += 1
        self.counts["pdu_bytes_sent"] += len(raw)
        self.send(raw)

    def _drain(self) -> None:
        before = self.counts["naks_sent"]
        super()._drain()
        if self.counts["naks_sent"] > before:
            tid = self._current_tid()
            key = "nak_rounds_deferred" if tid in self._eof_seen else "nak_issues_immediate"
            self.counts[key] += 1

    def _account(self, pdu, raw: bytes) -> None:
        if isinstance(pdu, NakPdu):
            self.counts["naks_sent"] += 1

    def _on_metadata(self, params) -> None:
        key = (int(params.transaction_id.source_id.value), int(params.transaction_id.seq_num.value))
        self.records[key] = TransferRecord(key, params.source_file_name or "", params.dest_file_name or "",
                                           self.clock.now_s, size=params.file_size)

    def _on_finished(self, transaction_id, finished) -> None:
        super()._on_finished(transaction_id, finished)
        key = (int(transaction_id.source_id.value), int(transaction_id.seq_num.value))
        self._done.add(key)
        rec = self.records[key]
        on_file = self.on_file
        if on_file is not None and finished.delivery_code == DeliveryCode.DATA_COMPLETE:
            path = self.root / rec.dest_file
            self.clock.call_later(0.0, lambda: on_file(path, rec))


def sha256_file(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as f:
        for block in iter(lambda: f.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()


# ---------------------------------------------------------------------------------------------
@dataclass
class TransferResult:
    """Outcome of :func:`run_transfer` (sim seconds; sizes in bytes)."""

    size: int
    delay_s: float
    rate_bps: float
    loss: float
    ok: bool
    byte_identical: bool
    arrival_s: float | None          # file complete and checksum-verified at the ground
    source_done_s: float | None      # the lander got the Finished PDU
    ideal_raw_s: float               # size * 8 / rate + delay
    ideal_overhead_s: float          # first-pass frames (Metadata x repeat + all FD + one EOF, headers)
    first_pass_frame_bytes: int
    source: dict = field(default_factory=dict)
    dest: dict = field(default_factory=dict)
    downlink: dict = field(default_factory=dict)
    uplink: dict = field(default_factory=dict)
    faults: list = field(default_factory=list)
    events_run: int = 0

    @property
    def ratio_raw(self) -> float:
        return math.inf if self.arrival_s is None else self.arrival_s / self.ideal_raw_s

    @property
    def ratio_overhead(self) -> float:
        return math.inf if self.arrival_s is None else self.arrival_s / self.ideal_overhead_s


def run_transfer(data: bytes, delay_s: float = 1200.0, rate_bps: float = 8000.0, loss: float = 0.0,
                 seed: int = 0, blackouts=(), uplink_rate_bps: float | None = None,
                 params: CfdpParams | None = None, workdir: Path | None = None,
                 t_max_s: float | None = None) -> TransferResult:
    """Send ``data`` as a file from the lander to the ground by CFDP class 2 and measure it.

    Both directions share delay, loss and blackouts; the uplink rate defaults to the downlink
    rate. The time counts from the put request (t = 0)."""
    from nkauto.link.endpoints import SpaceLink
    from nkauto.link.model import LinkConfig
    from nkauto.link.packets import SPACE_PACKET_HEADER_SIZE

    down = LinkConfig(delay_s=delay_s, rate_bps=rate_bps, loss=loss, blackouts=tuple(blackouts))
    up = LinkConfig(delay_s=delay_s, rate_bps=uplink_rate_bps or rate_bps, loss=loss,
                    blackouts=tuple(blackouts))
    with SpaceLink(up, down, seed=seed, workdir=workdir, cfdp=params) as link:
        src_path = link.lander.root / "outbox" / "image.bin"
        src_path.parent.mkdir(parents=True, exist_ok=True)
        src_path.write_bytes(data)
        got: list[tuple[Path, TransferRecord]] = []
        link.ground.on_file(lambda p, r: got.append((p, r)))
        link.lander.send_file(src_path)
        ideal = len(data) * 8.0 / rate_bps + delay_s
        limit = t_max_s if t_max_s is not None else 50.0 * ideal + 10 * link.rtt_s
        link.clock.run_until(t_end_s=limit, until=lambda: bool(got) and not link.lander.cfdp.busy
                             and not link.ground.cfdp.busy)
        src, dst = link.lander.cfdp, link.ground.cfdp
        drec = next(iter(dst.records.values()), None)
        srec = next(iter(src.records.values()), None)
        out_path = got[0][0] if got else None
        identical = out_path is not None and out_path.is_file() and sha256_file(out_path) == sha256_file(src_path)
        fp_bytes = src.counts["first_pass_pdu_bytes"] + src.counts["first_pass_frames"] * SPACE_PACKET_HEADER_SIZE
        return TransferResult(
            size=len(data), delay_s=delay_s, rate_bps=rate_bps, loss=loss,
            ok=bool(drec and drec.ok), byte_identical=identical,
            arrival_s=drec.finished_s if drec and drec.ok else None,
            source_done_s=srec.finished_s if srec else None,
            ideal_raw_s=ideal, ideal_overhead_s=fp_bytes * 8.0 / rate_bps + delay_s,
            first_pass_frame_bytes=fp_bytes, source=dict(src.counts), dest=dict(dst.counts),
            downlink=link.downlink.stats.as_dict(), uplink=link.uplink.stats.as_dict(),
            faults=src.faults + dst.faults, events_run=link.clock.events_run)
