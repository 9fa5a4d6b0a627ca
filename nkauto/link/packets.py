"""What travels over the link, as CCSDS space packets built with ``spacepackets``.

Every link frame is one CCSDS space packet (CCSDS 133.0-B). Two APIDs:

- ``APID_OLCS``: ECSS PUS-C telecommands (up) and telemetry (down) of the on-lander control
  system, each with the PUS CRC-16 (``PusTc``/``PusTm`` from ``spacepackets``);
- ``APID_CFDP``: CFDP PDUs (file downlink, their NAK/ACK/Finished replies up), carried as the
  user data of a plain space packet.

PUS services used (128..255 are mission-specific in ECSS-E-ST-70-41C):

==========  =========  ==============================================================
service     subtype    meaning
==========  =========  ==============================================================
1           1/2, 7/8   TM: acceptance success/failure, completion success/failure of a TC
3           25         TM: housekeeping report (telemetry dict as JSON)
130         1          TC: one segment of a compound task (name + YAML text as JSON)
131         1          TM: operator request (the ISC asks the operator; JSON)
131         2          TC: operator answer (JSON)
==========  =========  ==============================================================

A message larger than one packet is split into segments; each segment's application data
starts with ``SEG_HEADER`` (message id, segment index, segment count, total length, CRC-32
of the whole message) and the CCSDS sequence flags say first/continuation/last/unsegmented.
:class:`Reassembler` rejects packets whose PUS CRC fails and messages whose CRC-32 fails.
"""
from __future__ import annotations

import json
import struct
import zlib
from dataclasses import dataclass, field
from typing import Any

from spacepackets.ccsds.spacepacket import (
    SPACE_PACKET_HEADER_SIZE,
    PacketType,
    SequenceFlags,
    SpacePacket,
    SpacePacketHeader,
)
from spacepackets.ccsds.time import CdsShortTimestamp
from spacepackets.ecss.tc import InvalidTcCrc16Error, PusTc
from spacepackets.ecss.tm import InvalidTmCrc16Error, PusTm

APID_OLCS = 0x0A1
APID_CFDP = 0x0A2

SVC_VERIFICATION = 1
SVC_HOUSEKEEPING = 3
ST_HK_REPORT = 25
SVC_COMPOUND_TASK = 130
ST_TASK_SEGMENT = 1
SVC_OPERATOR = 131
ST_OPERATOR_REQUEST = 1
ST_OPERATOR_ANSWER = 2

#: message id, segment index, segment count, total message length, CRC-32 of the whole message
SEG_HEADER = struct.Struct("!HHHII")
MAX_PACKET_LEN = 1024          # bytes, whole space packet (a TC transfer frame carries <= 1024)
PUS_TC_OVERHEAD = SPACE_PACKET_HEADER_SIZE + 5 + 2   # primary + PUS-C TC secondary header + CRC
TIMESTAMP_LEN = 7              # CDS short
PUS_TM_OVERHEAD = SPACE_PACKET_HEADER_SIZE + 7 + TIMESTAMP_LEN + 2
MISSION_EPOCH_CCSDS_DAYS = 26298   # sim t = 0 is 2030-01-01T00:00Z (CCSDS epoch 1958-01-01)


class PacketRejected(Exception):
    """A packet or a reassembled message failed its checks (CRC, length, format)."""


class SeqCounter:
    """14-bit CCSDS source sequence count, one per APID, wrapping at 16384."""

    def __init__(self) -> None:
        self._counts: dict[int, int] = {}

    def next(self, apid: int) -> int:
        c = self._counts.get(apid, 0)
        self._counts[apid] = (c + 1) % 16384
        return c


def cds_timestamp(t_s: float) -> bytes:
    """Sim time (s since the mission epoch) as a 7-byte CCSDS CDS short timestamp."""
    ms = int(round(t_s * 1000.0))
    days, ms_of_day = divmod(ms, 86_400_000)
    return CdsShortTimestamp(ccsds_days=MISSION_EPOCH_CCSDS_DAYS + days, ms_of_day=ms_of_day).pack()


def cds_to_s(stamp: bytes) -> float:
    ts = CdsShortTimestamp.unpack(stamp)
    return (ts.ccsds_days - MISSION_EPOCH_CCSDS_DAYS) * 86400.0 + ts.ms_of_day / 1000.0


def _seq_flag(index: int, count: int) -> SequenceFlags:
    if count == 1:
        return SequenceFlags.UNSEGMENTED
    if index == 0:
        return SequenceFlags.FIRST_SEGMENT
    return SequenceFlags.LAST_SEGMENT if index == count - 1 else SequenceFlags.CONTINUATION_SEGMENT


def split_message(msg_id: int, payload: bytes, max_chunk: int) -> list[bytes]:
    """Application data of each segment: ``SEG_HEADER`` + chunk."""
    if max_chunk <= 0:
        raise ValueError("max packet length too small for the segment header")
    crc = zlib.crc32(payload)
    chunks = [payload[i:i + max_chunk] for i in range(0, len(payload), max_chunk)] or [b""]
    if len(chunks) > 0xFFFF:
        raise ValueError(f"message of {len(payload)} bytes needs too many segments")
    return [SEG_HEADER.pack(msg_id & 0xFFFF, k, len(chunks), len(payload), crc) + c
            for k, c in enumerate(chunks)]


def build_tcs(service: int, subtype: int, msg_id: int, payload: bytes, seq: SeqCounter,
              apid: int = APID_OLCS, max_packet_len: int = MAX_PACKET_LEN) -> list[bytes]:
    """A message as one or more PUS-C telecommands (each with its CRC-16)."""
    out = []
    parts = split_message(msg_id, payload, max_packet_len - PUS_TC_OVERHEAD - SEG_HEADER.size)
    for k, app_data in enumerate(parts):
        tc = PusTc(service=service, message_subtype=subtype, apid=apid, app_data=app_data,
                   seq_count=seq.next(apid))
        tc.sp_header.seq_flags = _seq_flag(k, len(parts))
        out.append(bytes(tc.pack()))
    return out


def build_tms(service: int, subtype: int, msg_id: int, payload: bytes, seq: SeqCounter, t_s: float,
              apid: int = APID_OLCS, max_packet_len: int = MAX_PACKET_LEN) -> list[bytes]:
    """A message as one or more PUS-C telemetry packets, time-stamped with sim time."""
    out = []
    parts = split_message(msg_id, payload, max_packet_len - PUS_TM_OVERHEAD - SEG_HEADER.size)
    for k, data in enumerate(parts):
        tm = PusTm(service=service, message_subtype=subtype, apid=apid, source_data=data,
                   timestamp=cds_timestamp(t_s), seq_count=seq.next(apid))
        tm.sp_header.seq_flags = _seq_flag(k, len(parts))
        out.append(bytes(tm.pack()))
    return out


def parse_tc(raw: bytes) -> PusTc:
    """Unpack a telecommand and check its CRC-16; :class:`PacketRejected` otherwise."""
    try:
        return PusTc.unpack(raw)
    except InvalidTcCrc16Error:
        raise PacketRejected("TC CRC-16 check failed") from None
    except Exception as exc:  # too short, wrong PUS version, ...
        raise PacketRejected(f"TC malformed: {exc}") from None


def parse_tm(raw: bytes) -> PusTm:
    """Unpack a telemetry packet and check its CRC-16; :class:`PacketRejected` otherwise."""
    try:
        return PusTm.unpack(raw, timestamp_len=TIMESTAMP_LEN)
    except InvalidTmCrc16Error:
        raise PacketRejected("TM CRC-16 check failed") from None
    except Exception as exc:
        raise PacketRejected(f"TM malformed: {exc}") from None


def apid_of(frame: bytes) -> int:
    if len(frame) < SPACE_PACKET_HEADER_SIZE:
        raise PacketRejected("frame shorter than a space packet header")
    return SpacePacketHeader.unpack(frame).apid


def wrap_cfdp(pdu: bytes, seq: SeqCounter, packet_type: PacketType) -> bytes:
    """A CFDP PDU as the user data of a space packet on ``APID_CFDP``."""
    hdr = SpacePacketHeader(packet_type=packet_type, apid=APID_CFDP, seq_count=seq.next(APID_CFDP),
                            data_len=len(pdu) - 1)
    return bytes(SpacePacket(hdr, None, pdu).pack())


def unwrap_space_packet(frame: bytes) -> bytes:
    hdr = SpacePacketHeader.unpack(frame)
    end = SPACE_PACKET_HEADER_SIZE + hdr.data_len + 1
    if len(frame) < end:
        raise PacketRejected(f"space packet truncated: {len(frame)} < {end} bytes")
    return frame[SPACE_PACKET_HEADER_SIZE:end]


def dumps(obj: Any) -> bytes:
    return json.dumps(obj, sort_keys=True, separators=(",", ":")).encode("utf-8")


def loads(data: bytes) -> Any:
    try:
        return json.loads(data.decode("utf-8"))
    except (UnicodeDecodeError, json.JSONDecodeError) as exc:
        raise PacketRejected(f"message is not JSON: {exc}") from None


@dataclass(frozen=True)
class CompoundTask:
    """A compound task as uplinked: a name and the YAML text that defines it."""

    name: str
    yaml_text: str

    def encode(self) -> bytes:
        return dumps({"name": self.name, "yaml": self.yaml_text})

    @classmethod
    def decode(cls, data: bytes) -> CompoundTask:
        obj = loads(data)
        if not isinstance(obj, dict) or not isinstance(obj.get("name"), str) \
                or not isinstance(obj.get("yaml"), str):
            raise PacketRejected("compound task message needs string fields 'name' and 'yaml'")
        import yaml

        try:
            yaml.safe_load(obj["yaml"])
        except yaml.YAMLError as exc:
            raise PacketRejected(f"compound task {obj['name']!r}: YAML does not parse: {exc}") from None
        return cls(obj["name"], obj["yaml"])


def compound_task_tcs(task: CompoundTask, msg_id: int, seq: SeqCounter,
                      max_packet_len: int = MAX_PACKET_LEN) -> list[bytes]:
    """The telecommands that carry one compound task."""
    return build_tcs(SVC_COMPOUND_TASK, ST_TASK_SEGMENT, msg_id, task.encode(), seq,
                     max_packet_len=max_packet_len)


@dataclass
class Reassembler:
    """Collects the segments of PUS messages; ``feed`` returns the whole message once complete.

    Keyed by (service, subtype, message id, message CRC-32), so a repeated message (a ground
    retry) completes again and the caller can recognise it by id."""

    stats: dict[str, int] = field(default_factory=lambda: {
        "packets": 0, "rejected": 0, "duplicate_segments": 0, "messages": 0})
    _parts: dict[tuple, dict[int, bytes]] = field(default_factory=dict)

    def feed(self, service: int, subtype: int, app_data: bytes) -> tuple[int, bytes] | None:
        """Add one segment; ``(msg_id, message)`` when its message is complete, else None."""
        if len(app_data) < SEG_HEADER.size:
            self.stats["rejected"] += 1
            raise PacketRejected("segment shorter than its header")
        msg_id, index, count, total, crc = SEG_HEADER.unpack_from(app_data)
        if count == 0 or index >= count:
            self.stats["rejected"] += 1
            raise PacketRejected(f"segment {index} of {count}: bad index")
        self.stats["packets"] += 1
        key = (service, subtype, msg_id, crc, count, total)
        parts = self._parts.setdefault(key, {})
        if index in parts:
            self.stats["duplicate_segments"] += 1
        parts[index] = bytes(app_data[SEG_HEADER.size:])
        if len(parts) < count:
            return None
        del self._parts[key]
        msg = b"".join(parts[k] for k in range(count))
        if len(msg) != total or zlib.crc32(msg) != crc:
            self.stats["rejected"] += 1
            raise PacketRejected(f"message {msg_id}: length/CRC-32 mismatch after reassembly")
        self.stats["messages"] += 1
        return msg_id, msg

    @property
    def pending(self) -> int:
        return len(self._parts)
