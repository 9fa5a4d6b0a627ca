"""Which localisation mode for the next fix: the range policy (seed §6.3, §6.5.2).

Three modes, by what the markers can still give at the predicted range:

- ``am``: one active-marker flashing sequence, the rover driving through it (near: the marker's
  difference-image SNR is high enough in one sequence);
- ``am_stacked``: ``K`` sequences of a standing rover averaged, the seed's off-line
  maximum-precision strategy (mid range: averaging K sequences raises the SNR by sqrt(K));
- ``passive``: the rover's silhouette and edges, no markers (beyond the marker range, where at
  20 m a marker covers 15 % of a pixel).

The thresholds come from the camera model (``StereoRig.marker_snr`` of the head the localiser
believes in), not from tuned distances. Recent fixes move the choice: after ``escalate_after``
failures in a row a mode hands over to the next one out; a mode comes back only with
``hysteresis_m`` to spare, so that fixes near a boundary do not flip between modes.
"""
from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Any

MODES = ("am", "am_stacked", "passive")


@dataclass(frozen=True)
class Mode:
    """A policy decision: the mode and, for ``am_stacked``, how many sequences."""

    name: str
    sequences: int = 1
    why: str = ""


@dataclass
class RangePolicy:
    """See the module docstring. ``rig`` is the believed stereo rig (for ``marker_snr``)."""

    rig: Any
    min_snr: float = 5.0  # marker SNR a fix needs (a single sequence, or K averaged)
    max_sequences: int = 16  # the most sequences stacked for one fix
    hysteresis_m: float = 0.3
    escalate_after: int = 2  # failed fixes in a row before handing over to the next mode out
    retry_after: int = 10  # good fixes in a mode handed over to before the nearer mode is tried again
    passive_only: bool = False  # no markers at all (e.g. the mission chose passive features)
    _failures: dict[str, int] = field(default_factory=dict)
    _successes: dict[str, int] = field(default_factory=dict)  # good fixes in a row, per mode
    _last: Mode | None = None
    _limits: tuple[Any, tuple[float, float]] | None = None  # (what they depend on, limits_m())

    def sequences_needed(self, range_m: float) -> int:
        """How many sequences averaged give ``min_snr`` at ``range_m`` (1 near, more farther)."""
        snr = max(self.rig.marker_snr(max(range_m, 0.3)), 1e-9)
        return max(1, math.ceil((self.min_snr / snr) ** 2))

    def limits_m(self) -> tuple[float, float]:
        """(farthest single-sequence range, farthest stacked range) of this rig; kept while the rig,
        its photometry and focal length and the SNR settings stay the same (two bisections of 60
        steps were 2 % of an image-based dry run, asked for on every fix)."""
        key = (id(self.rig), self.rig.photometry, self.rig.f_px, self.min_snr, self.max_sequences)
        if self._limits is None or self._limits[0] != key:
            single = self.rig.marker_range_m(self.min_snr)
            stacked = self.rig.marker_range_m(self.min_snr / math.sqrt(self.max_sequences))
            self._limits = (key, (single, stacked))
        return self._limits[1]

    def choose(self, range_m: float) -> Mode:
        """The mode for a fix of a rover predicted ``range_m`` from the Imaging Head."""
        if self.passive_only:
            return self._keep(Mode("passive", why="markers off"))
        single, stacked = self.limits_m()
        last = self._last.name if self._last is not None else None
        # hysteresis: a mode nearer in is taken back only with some range to spare
        if range_m <= single - (self.hysteresis_m if last in ("am_stacked", "passive") else 0.0):
            wanted = "am"
        elif range_m <= stacked - (self.hysteresis_m if last == "passive" else 0.0):
            wanted = "am_stacked"
        else:
            wanted = "passive"
        index = MODES.index(wanted)
        while index < len(MODES) - 1 and self._failures.get(MODES[index], 0) >= self.escalate_after:
            index += 1  # this mode keeps failing here: the next one out
        name = MODES[index]
        why = f"{range_m:.1f} m (single sequence to {single:.1f} m, stacked to {stacked:.1f} m)"
        if index != MODES.index(wanted):
            why += f"; {wanted} failed {self._failures[wanted]} times in a row"
        k = min(self.max_sequences, self.sequences_needed(range_m)) if name == "am_stacked" else 1
        return self._keep(Mode(name, max(k, 2) if name == "am_stacked" else 1, why))

    def _keep(self, mode: Mode) -> Mode:
        self._last = mode
        return mode

    def report(self, mode: Mode, ok: bool) -> None:
        """The outcome of a fix made in ``mode``: failures in a row count towards a handover;
        ``retry_after`` good fixes in a mode that was handed over to give the modes nearer in
        another chance (what failed may have been a passing fault, or a shadow)."""
        if ok:
            self._failures[mode.name] = 0
            if mode.name == "am":
                self._failures.clear()
                return
            self._successes[mode.name] = self._successes.get(mode.name, 0) + 1
            if self._successes[mode.name] >= self.retry_after:
                self._successes[mode.name] = 0
                for inner in MODES[:MODES.index(mode.name)]:
                    self._failures.pop(inner, None)
        else:
            self._failures[mode.name] = self._failures.get(mode.name, 0) + 1
            self._successes[mode.name] = 0

    def forget(self) -> None:
        """Start afresh (the rover moved a lot, or a strategy reset the localiser)."""
        self._failures.clear()
        self._successes.clear()
        self._last = None
