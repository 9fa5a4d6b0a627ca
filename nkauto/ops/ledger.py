"""What crossed the space link: frames and bytes per direction and per kind of traffic.

The ledger wraps each direction's :meth:`LinkModel.send`, so it counts at the radio, after
segmentation and framing and including every retransmission (CFDP resends, repeated
telecommands). Its totals equal the link's own :class:`~nkauto.link.model.LinkStats`
(``bytes_sent``); a test checks that.
"""
from __future__ import annotations

from collections import Counter
from typing import Any

from nkauto.link import packets as pk

#: traffic kinds by (direction, PUS service)
_PUS_KINDS = {
    ("down", pk.SVC_VERIFICATION): "TC verification (PUS 1)",
    ("down", pk.SVC_HOUSEKEEPING): "telemetry (PUS 3,25)",
    ("down", pk.SVC_OPERATOR): "operator request (PUS 131,1)",
    ("up", pk.SVC_COMPOUND_TASK): "compound task (PUS 130,1)",
    ("up", pk.SVC_OPERATOR): "operator answer (PUS 131,2)",
}


class LinkLedger:
    """Counts every frame handed to the uplink and the downlink of a :class:`SpaceLink`.

    ``tag`` (set by :meth:`tagged`) overrides the kind for frames sent meanwhile, so that the
    caller can tell housekeeping from event reports, which are the same PUS service."""

    def __init__(self, link: Any):
        self.link = link
        self.bytes: dict[str, Counter] = {"up": Counter(), "down": Counter()}
        self.frames: dict[str, Counter] = {"up": Counter(), "down": Counter()}
        self.tag: str | None = None
        for direction, model in (("up", link.uplink), ("down", link.downlink)):
            self._wrap(direction, model)

    def _wrap(self, direction: str, model: Any) -> None:
        send = model.send

        def counted(frame: bytes) -> None:
            kind = self.tag or self.classify(frame, direction)
            self.bytes[direction][kind] += len(frame)
            self.frames[direction][kind] += 1
            send(frame)

        model.send = counted

    @staticmethod
    def classify(frame: bytes, direction: str) -> str:
        try:
            apid = pk.apid_of(frame)
        except Exception:  # pragma: no cover - every frame on this link is a space packet
            return "other"
        if apid == pk.APID_CFDP:
            return "file data (CFDP)" if direction == "down" else "file acknowledgements (CFDP)"
        try:
            pus = pk.parse_tm(frame) if direction == "down" else pk.parse_tc(frame)
        except pk.PacketRejected:
            return "other"
        return _PUS_KINDS.get((direction, pus.service), f"PUS {pus.service}")

    def tagged(self, kind: str) -> _Tag:
        return _Tag(self, kind)

    def total(self, direction: str) -> int:
        return int(sum(self.bytes[direction].values()))

    def as_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {}
        for direction, model in (("up", self.link.uplink), ("down", self.link.downlink)):
            st = model.stats
            out[direction] = {
                "bytes": self.total(direction),
                "frames": int(sum(self.frames[direction].values())),
                "bytes_by_kind": dict(sorted(self.bytes[direction].items())),
                "frames_by_kind": dict(sorted(self.frames[direction].items())),
                "frames_lost": int(st.frames_lost + st.frames_blacked_out),
                "frames_lost_random": int(st.frames_lost),
                "frames_lost_blackout": int(st.frames_blacked_out),
                "bytes_delivered": int(st.bytes_delivered),
                "link_stats": st.as_dict(),
            }
        return out


class _Tag:
    def __init__(self, ledger: LinkLedger, kind: str):
        self.ledger, self.kind = ledger, kind

    def __enter__(self) -> None:
        self.ledger.tag = self.kind

    def __exit__(self, *exc: Any) -> None:
        self.ledger.tag = None
