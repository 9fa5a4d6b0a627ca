"""One direction of the space link: one-way delay, a bandwidth limit, random loss, blackouts.

A frame (one CCSDS space packet here) occupies the transmitter for ``8 * len / rate_bps``
seconds; frames are serialised one after another from a FIFO queue, so a 1 MB file at 8 kbit/s
takes ~1050 s to leave the lander. A frame then arrives ``delay_s`` after its last bit left,
unless it is lost:

- **loss**: each frame is dropped with probability ``loss`` (seeded ``random.Random``);
- **blackouts** ``[(start, end), ...]``: unplanned outages (occultation, a ground-station
  fault): a frame whose transmission overlaps one is lost; the sender does not know;
- **contacts** ``[(start, end), ...]`` (optional): planned passes: the transmitter only sends
  inside them and holds its queue in between (a frame that does not fit in the rest of a pass
  waits for the next one). ``None`` means always in contact.

Listeners registered with :meth:`LinkModel.on_idle` are told when the queue has run dry, so a
sender (the CFDP source) can produce its next PDU only when the radio can take it: that is
the flow control a real on-board CFDP entity gets from its link layer.
"""
from __future__ import annotations

import math
import random
from collections import deque
from collections.abc import Callable, Sequence
from dataclasses import asdict, dataclass
from functools import partial

from nkauto.errors import UserError
from nkauto.link.clock import Event, SimClock

MAX_DELAY_S = 1200.0  # 20 minutes: the longest one-way light time the seed allows for


def _windows(name: str, windows: Sequence[Sequence[float]] | None) -> tuple[tuple[float, float], ...]:
    out = []
    for w in windows or ():
        if len(w) != 2:
            raise UserError(f"link {name}: each window must be (start_s, end_s), got {w!r}")
        a, b = float(w[0]), float(w[1])
        if not (math.isfinite(a) and math.isfinite(b)) or b <= a:
            raise UserError(f"link {name}: window ({a}, {b}) must have finite start < end")
        out.append((a, b))
    return tuple(sorted(out))


@dataclass(frozen=True)
class LinkConfig:
    """Parameters of one direction of the link (SI units: seconds, bit/s)."""

    delay_s: float = MAX_DELAY_S
    rate_bps: float = 8000.0
    loss: float = 0.0
    blackouts: tuple[tuple[float, float], ...] = ()
    contacts: tuple[tuple[float, float], ...] | None = None

    def __post_init__(self) -> None:
        if not (math.isfinite(self.delay_s) and 0.0 <= self.delay_s <= MAX_DELAY_S):
            raise UserError(f"link delay: must be within 0..{MAX_DELAY_S:.0f} s, got {self.delay_s}")
        if not (math.isfinite(self.rate_bps) and self.rate_bps > 0):
            raise UserError(f"link rate: must be a positive bit rate, got {self.rate_bps}")
        if not (0.0 <= self.loss < 1.0):
            raise UserError(f"link loss: must be a probability in [0, 1), got {self.loss}")
        object.__setattr__(self, "blackouts", _windows("blackouts", self.blackouts))
        if self.contacts is not None:
            object.__setattr__(self, "contacts", _windows("contacts", self.contacts))


@dataclass
class LinkStats:
    """Counters of one direction; ``busy_s`` is the time the transmitter spent sending."""

    frames_sent: int = 0
    bytes_sent: int = 0
    frames_delivered: int = 0
    bytes_delivered: int = 0
    frames_lost: int = 0
    bytes_lost: int = 0
    frames_blacked_out: int = 0
    bytes_blacked_out: int = 0
    busy_s: float = 0.0
    max_queue: int = 0

    def as_dict(self) -> dict:
        return asdict(self)


@dataclass
class _InFlight:
    frame: bytes
    t0: float
    t1: float


class LinkModel:
    """A simplex link on a :class:`SimClock`; set ``deliver`` to the receiver's frame handler."""

    def __init__(self, clock: SimClock, cfg: LinkConfig, seed: int | str = 0, name: str = "link"):
        self.clock = clock
        self.cfg = cfg
        self.name = name
        self.rng = random.Random(f"{name}:{seed}")
        self.deliver: Callable[[bytes], None] | None = None
        self.stats = LinkStats()
        self._queue: deque[bytes] = deque()
        self._busy = False
        self._wake: Event | None = None
        self._idle_listeners: list[Callable[[], None]] = []

    # -- sending ------------------------------------------------------------------------------
    def send(self, frame: bytes) -> None:
        """Queue one frame for transmission (FIFO)."""
        if not frame:
            raise ValueError("empty frame")
        self._queue.append(bytes(frame))
        self.stats.max_queue = max(self.stats.max_queue, len(self._queue))
        self._kick()

    def on_idle(self, listener: Callable[[], None]) -> None:
        """Call ``listener()`` each time the transmit queue runs dry."""
        self._idle_listeners.append(listener)

    @property
    def queued(self) -> int:
        return len(self._queue) + (1 if self._busy else 0)

    def serialise_s(self, nbytes: int) -> float:
        return 8.0 * nbytes / self.cfg.rate_bps

    def in_contact(self, t: float) -> bool:
        return self.cfg.contacts is None or any(a <= t < b for a, b in self.cfg.contacts)

    def _next_slot(self, t: float, dur: float) -> float | None:
        """Earliest start >= t at which a frame of ``dur`` seconds fits in a contact window."""
        if self.cfg.contacts is None:
            return t
        for a, b in self.cfg.contacts:
            start = max(t, a)
            if start + dur <= b:
                return start
        return None

    def _kick(self) -> None:
        if self._busy or not self._queue:
            return
        now = self.clock.now_s
        dur = self.serialise_s(len(self._queue[0]))
        start = self._next_slot(now, dur)
        if start is None:  # no pass left that can carry it: it waits forever (counted as queued)
            return
        if start > now:
            if self._wake is None or self._wake.cancelled:
                def wake() -> None:
                    self._wake = None
                    self._kick()
                self._wake = self.clock.schedule(start, wake)
            return
        frame = self._queue.popleft()
        self._busy = True
        self.clock.schedule(now + dur, partial(self._sent, _InFlight(frame, now, now + dur)))

    def _blacked_out(self, t0: float, t1: float) -> bool:
        return any(a < t1 and t0 < b for a, b in self.cfg.blackouts)

    def _sent(self, f: _InFlight) -> None:
        st = self.stats
        n = len(f.frame)
        st.frames_sent += 1
        st.bytes_sent += n
        st.busy_s += f.t1 - f.t0
        if self._blacked_out(f.t0, f.t1):
            st.frames_blacked_out += 1
            st.bytes_blacked_out += n
        elif self.cfg.loss > 0.0 and self.rng.random() < self.cfg.loss:
            st.frames_lost += 1
            st.bytes_lost += n
        else:
            self.clock.schedule(f.t1 + self.cfg.delay_s, partial(self._arrive, f.frame))
        self._busy = False
        if self._queue:
            self._kick()
        else:
            for listener in list(self._idle_listeners):
                listener()

    def _arrive(self, frame: bytes) -> None:
        self.stats.frames_delivered += 1
        self.stats.bytes_delivered += len(frame)
        if self.deliver is not None:
            self.deliver(frame)
