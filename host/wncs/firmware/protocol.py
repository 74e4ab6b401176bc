"""The plant <-> controller link protocol and the firmware log-line formats.

One declarative definition (:data:`PROTOCOL`) is the single source of truth
for the frames that cross the HC-05 Bluetooth link (thesis 3.9-3.11 and 4.3).
From it this module generates

* the C header ``wncs_protocol.h`` (:func:`render_c`, Jinja2 template
  ``templates/protocol/wncs_protocol.h.j2``): explicit little-endian byte
  packing, ``wncs_encode_<msg>`` / ``wncs_decode_<msg>`` per message and the
  byte-wise streaming parser ``wncs_parser_feed(parser, byte)``;
* the Python codec: :func:`encode`, :func:`decode` and :class:`Parser`, which
  follow exactly the same rules and keep exactly the same counters.

Frame layout (all multi-byte values little endian)::

    +------+--------------------+-----------------+--------+--------+
    | SYNC | HDR = id<<4 | len  | payload (len B) | CRC lo | CRC hi |
    +------+--------------------+-----------------+--------+--------+
      0xA5   1 byte                                  CRC-16/CCITT-FALSE

The CRC covers ``HDR + payload`` and then one *CRC-extra* byte that is not
sent: it is derived from the protocol version and the message's field list
(the MAVLink ``crc_extra`` idea), so two builds with a different protocol
version or message layout reject each other's frames instead of silently
misreading them.  The length nibble is checked against the message id, so a
false sync byte is followed by a valid header with probability 2/256 only.

Why CRC-16 and not CRC-8: the frames are short (8 and 10 bytes, at most
64 covered bits), so both CRCs have Hamming distance 4 here; the difference is
in what gets through when more is wrong.  The thesis (3.11.1) saw "several bit
errors" per run with SoftwareSerial on the Uno; SoftwareSerial errors are
timing slips that garble whole bytes, often several per frame, which a CRC-8
lets through with probability 1/256 and a CRC-16 with 1/65536.  A frame that
slips through sets the motor duty for a sample, so the extra byte per frame
(link load +0.4 % per direction) is worth it.  Polynomial 0x1021 has the
factor (x + 1) (every odd number of flipped bits is caught) and catches every
burst up to 16 bits; :func:`binascii.crc_hqx` computes it in Python.

Sequence numbers: each message names its sequence field (``sample`` for
``sensor``, ``seq`` for ``control``).  A frame whose CRC is good is accepted if
it is the first of its type since reset, or if ``(seq - last) mod 256`` is in
``1..127``; 0 counts as ``duplicate``, ``128..255`` as ``stale`` (reordered or
replayed).  The sequence window is the receivers' first filter only: it is
restarted when a node's link watchdog re-initialises its parser (so a rebooted
peer is not rejected for ever). What stops stale actuation by design is the
control frame's ``answer`` field, the sample number of the sensor frame it
answers: the plant applies a frame only if it answers one of its recent
samples, newer than the last one answered, and sent after a failsafe stop
(``firmware/wncs_fresh.h``), whatever state its parser is in.

Resynchronisation: the parser keeps the bytes of the candidate frame; when the
header or the CRC is bad it drops only the first byte (the false sync) and
rescans the rest, so a real frame hidden behind a truncated one or after a
stray ``0xA5`` is still found.  Counters: ``frames`` (accepted), ``bad_header``
(sync followed by an unknown header), ``bad_crc``, ``resync`` (times the parser
lost sync, i.e. started dropping bytes after a good frame or at start-up),
``skipped`` (bytes dropped), ``duplicate``, ``stale``.

The log lines of ``docs/formats.md`` ("Log lines") are defined in
:mod:`wncs.firmware.logformat` (re-exported here).
"""

from __future__ import annotations

import binascii
import re
from dataclasses import dataclass, field
from typing import Iterable, Mapping

from wncs import __version__
from wncs.errors import WncsError
from wncs.fileio import atomic_write_text
from wncs.firmware.templating import TEMPLATES_DIR, get_template  # TEMPLATES_DIR: re-exported
from wncs.firmware.logformat import (  # noqa: F401  (re-exported: the log lines were defined here)
    LOG_FIELD_DEFS,
    LOG_ROLES,
    LOG_VERSION,
    LogField,
    LogStream,
    log_fields,
    log_header,
    log_print_c,
    log_spec,
    parse_log_header,
    parse_log_line,
)
from wncs.registry import LinkAuth, Role

__all__ = [
    "Field",
    "MessageType",
    "Protocol",
    "PROTOCOL",
    "PROTOCOL_AUTH",
    "PROTOCOLS",
    "protocol_for",
    "TAGS",
    "AUTH_OK",
    "AUTH_FORGED",
    "AUTH_STALE",
    "AUTH_DUPLICATE",
    "CTYPES",
    "Message",
    "Parser",
    "COUNTERS",
    "crc16",
    "encode",
    "decode",
    "tag_ok",
    "frame_len",
    "link_load",
    "render_c",
    "render_py",
    "write_c",
    "TEMPLATES_DIR",
    "LOG_VERSION",
    "LOG_ROLES",
    "LogField",
    "LOG_FIELD_DEFS",
    "log_fields",
    "log_spec",
    "log_print_c",
    "log_header",
    "parse_log_header",
    "parse_log_line",
    "LogStream",
]

#: C type -> size in bytes (only unsigned types: no implementation-defined conversions in C).
CTYPES = {"uint8_t": 1, "uint16_t": 2, "uint32_t": 4}

#: Parser counters, in the order of the C struct ``wncs_counters_t`` (``Protocol.counters``: ``forged`` too
#: with a tag).
COUNTERS = ("frames", "bad_header", "bad_crc", "resync", "skipped", "duplicate", "stale")

#: Frame tags: name -> bytes.
TAGS = {"": 0, LinkAuth.CHASKEY12_32.value: 4}

#: Verdicts of a tagged protocol's receiver on a frame with a good CRC (C ``WNCS_AUTH_*``).
AUTH_OK, AUTH_FORGED, AUTH_STALE, AUTH_DUPLICATE = 0, 1, 2, 3


_IDENT = re.compile(r"^[a-z][a-z0-9_]*$")


def crc16(data: bytes, crc: int = 0xFFFF) -> int:
    """CRC-16/CCITT-FALSE (poly 0x1021, init 0xFFFF) of ``data``, via :func:`binascii.crc_hqx`."""
    return binascii.crc_hqx(bytes(data), crc)


@dataclass(frozen=True)
class Field:
    """One field of a message.

    Parameters
    ----------
    name : str
        C identifier (lower case); also the keyword of :func:`encode`.
    ctype : str
        One of :data:`CTYPES`.
    doc : str
        One line, copied into the C header.
    bits : tuple of (name, doc)
        For a status byte: the name of bit 0, bit 1, ...  Generates
        ``WNCS_<FIELD>_<BIT>`` masks in C and :meth:`Protocol.bit`.
    """

    name: str
    ctype: str
    doc: str
    bits: tuple = ()

    @property
    def size(self) -> int:
        """Size in bytes on the wire."""
        return CTYPES[self.ctype]

    @property
    def max(self) -> int:
        """Largest value the field can carry."""
        return (1 << (8 * self.size)) - 1


@dataclass(frozen=True)
class MessageType:
    """One message (frame type).

    Parameters
    ----------
    name : str
        Lower-case identifier: C type ``wncs_<name>_t``, Python name.
    id : int
        1..15 (0 means "nothing" in ``wncs_parser_feed``), the high nibble of HDR.
    doc : str
        Direction and purpose, one line.
    fields : tuple of Field
        In wire order.
    seq_field : str
        The field holding the sequence number (uint8, mod-256 window).
    tag_len : int
        Bytes of the MAC tag after the payload (0: an unauthenticated protocol).
    mac_binds : tuple of str
        Fields of the frame this one answers that its MAC covers too, though it does not carry them
        (the receiver knows them): a control frame's tag binds the session and the 32-bit index of the
        sensor frame it answers.
    """

    name: str
    id: int
    doc: str
    fields: tuple
    seq_field: str
    tag_len: int = 0
    mac_binds: tuple = ()

    @property
    def payload_len(self) -> int:
        """Payload bytes (the low nibble of HDR)."""
        return sum(f.size for f in self.fields)

    @property
    def frame_len(self) -> int:
        """Bytes on the wire: sync, header, payload, tag, 2 CRC bytes."""
        return 2 + self.payload_len + self.tag_len + 2

    def field(self, name: str) -> Field:
        """The field ``name`` (a programming error if there is none)."""
        return next(f for f in self.fields if f.name == name)

    def offset(self, name: str) -> int:
        """Offset of field ``name`` within the payload."""
        return next(o for f, o in self.offsets() if f.name == name)

    @property
    def header(self) -> int:
        """The HDR byte: ``id << 4 | payload_len``."""
        return (self.id << 4) | self.payload_len

    def offsets(self) -> list[tuple[Field, int]]:
        """(field, offset within the payload) in wire order."""
        out, off = [], 0
        for f in self.fields:
            out.append((f, off))
            off += f.size
        return out


@dataclass(frozen=True)
class Protocol:
    """The whole link protocol.

    Parameters
    ----------
    version : int
        Protocol version (0..255), folded into every frame's CRC-extra byte.
    sync : int
        Start-of-frame byte.
    messages : tuple of MessageType
    crc : str
        Name of the CRC (only ``"crc16-ccitt-false"``: poly 0x1021, init 0xFFFF,
        no reflection, no final xor; check value 0x29B1 for ``b"123456789"``).
    tag : str
        The frames' MAC: ``""`` (none) or ``"chaskey12-32"`` (:mod:`wncs.firmware.linkauth`: Chaskey-12
        truncated to 4 bytes, over :meth:`mac_message`).
    """

    version: int
    sync: int
    messages: tuple
    crc: str = "crc16-ccitt-false"
    tag: str = ""
    _by_name: dict = field(default_factory=dict, init=False, repr=False, compare=False)
    _extra: dict = field(default_factory=dict, init=False, repr=False, compare=False)

    def __post_init__(self):
        self.validate()
        self._by_name.update({m.name: m for m in self.messages})
        self._extra.update({m.id: self.crc_extra(m) for m in self.messages})

    def validate(self) -> None:
        """Check the definition (programming errors, hence ``ValueError``)."""
        if self.crc != "crc16-ccitt-false":
            raise ValueError(f"unsupported CRC {self.crc!r}")
        if self.tag not in TAGS:
            raise ValueError(f"unsupported tag {self.tag!r}")
        for m in self.messages:
            if m.tag_len != TAGS[self.tag]:
                raise ValueError(f"message {m.name}: tag_len must be {TAGS[self.tag]} with tag {self.tag!r}")
            for b in m.mac_binds:
                if not any(b in (f.name for f in o.fields) for o in self.messages if o is not m):
                    raise ValueError(f"message {m.name}: mac_binds {b!r} is no field of another message")
            if self.tag and self.mac_len(m) >= 16:
                raise ValueError(f"message {m.name}: its MAC message must be shorter than one Chaskey block")
        if not (0 <= self.version <= 255 and 0 < self.sync < 255):
            raise ValueError("version must be 0..255 and sync 1..254")
        ids, names = set(), set()
        for m in self.messages:
            if not _IDENT.match(m.name) or m.name in names:
                raise ValueError(f"bad or repeated message name {m.name!r}")
            if not 1 <= m.id <= 15 or m.id in ids:
                raise ValueError(f"message {m.name}: id must be unique in 1..15")
            if not 1 <= m.payload_len <= 15:
                raise ValueError(f"message {m.name}: payload must be 1..15 bytes")
            ids.add(m.id)
            names.add(m.name)
            fnames = [f.name for f in m.fields]
            if len(set(fnames)) != len(fnames) or not all(_IDENT.match(n) for n in fnames):
                raise ValueError(f"message {m.name}: bad or repeated field names")
            for f in m.fields:
                if f.ctype not in CTYPES:
                    raise ValueError(f"{m.name}.{f.name}: C type must be one of {sorted(CTYPES)}")
                if len(f.bits) > 8 * f.size:
                    raise ValueError(f"{m.name}.{f.name}: too many bits")
            seq = [f for f in m.fields if f.name == m.seq_field]
            if len(seq) != 1 or seq[0].ctype != "uint8_t":
                raise ValueError(f"message {m.name}: seq_field must name a uint8_t field")
        # At most one frame can complete per fed byte (C returns one id per byte):
        # two whole frames never fit in the parser buffer together.
        if 2 * min(m.frame_len for m in self.messages) <= self.max_frame_len:
            raise ValueError("frame lengths allow two frames per parser buffer; lengthen the short frames")

    @property
    def max_frame_len(self) -> int:
        """The longest frame (the parser buffer size)."""
        return max(m.frame_len for m in self.messages)

    @property
    def tag_len(self) -> int:
        """Bytes of every frame's tag (0 without one)."""
        return TAGS[self.tag]

    @property
    def counters(self) -> tuple:
        """The parser's counters: :data:`COUNTERS`, and ``forged`` (a good CRC, a wrong tag) with a tag."""
        return COUNTERS + (("forged",) if self.tag else ())

    def bind_field(self, m: MessageType, name: str) -> Field:
        """The field of another message that ``m``'s MAC binds as ``name``."""
        return next(f for o in self.messages if o is not m for f in o.fields if f.name == name)

    def mac_len(self, m: MessageType) -> int:
        """Bytes of :meth:`mac_message` for ``m``."""
        return 1 + m.payload_len + sum(self.bind_field(m, b).size for b in m.mac_binds)

    def mac_message(self, m: MessageType, payload: bytes, binds: Mapping[str, int] | None = None) -> bytes:
        """What the tag of an ``m`` frame authenticates: HDR, the payload, then each of ``m.mac_binds``
        little endian (the answered frame's values the receiver knows). HDR is the domain: the frames of
        the two directions are never the same message."""
        binds = binds or {}
        out = bytearray([m.header]) + bytes(payload)
        for b in m.mac_binds:
            if b not in binds:
                raise WncsError(f"message {m.name}: its tag binds {b}; give it")
            out += int(binds[b]).to_bytes(self.bind_field(m, b).size, "little")
        return bytes(out)

    def message(self, name: str) -> MessageType:
        """The message called ``name``; :class:`WncsError` if there is none."""
        try:
            return self._by_name[name]
        except KeyError:
            raise WncsError(
                f"unknown message {name!r}; the protocol has {', '.join(self._by_name)}"
            ) from None

    def by_header(self) -> dict[int, MessageType]:
        """HDR byte -> message."""
        return {m.header: m for m in self.messages}

    def crc_after_header(self, m: MessageType) -> int:
        """The CRC-16 state after the frame's first CRC'd byte, HDR: :func:`crc16` of ``bytes([m.header])``.

        HDR is a constant per message, so this state is too: the generated C starts each frame's CRC
        from it (``WNCS_<M>_CRC_HDR``) instead of from 0xFFFF, one CRC step fewer per frame; the CRC
        value is the same (``tests/firmware/test_protocol.py`` checks the C constant against this and the frames
        byte for byte against :func:`encode`).
        """
        return crc16(bytes([m.header]))

    def crc_extra(self, m: MessageType) -> int:
        """The CRC-extra byte of ``m``: folds version and layout into the CRC.

        It is the xor of the two bytes of the CRC-16 of the text
        ``"wncs v<version> <name> <id> <field>:<ctype> ..."``.
        """
        text = f"wncs v{self.version} {m.name} {m.id} " + " ".join(f"{f.name}:{f.ctype}" for f in m.fields)
        if self.tag:
            text += f" tag:{self.tag} binds:" + ",".join(m.mac_binds)
        c = crc16(text.encode("ascii"))
        return (c & 0xFF) ^ (c >> 8)

    def bit(self, message: str, field_name: str, bit: str) -> int:
        """Mask of status bit ``bit`` of ``message.field_name``."""
        m = self.message(message)
        for f in m.fields:
            if f.name == field_name:
                names = [b[0] for b in f.bits]
                if bit in names:
                    return 1 << names.index(bit)
        raise WncsError(f"{message}.{field_name} has no bit {bit!r}")


_SENSOR_DOC = "plant -> controller, one per 20 ms sample (clock driven, thesis 3.10)"
_SENSOR_FIELDS = (
    Field("sample", "uint8_t", "sample counter of the plant node, +1 per sample, wraps at 256"),
    Field("counts", "uint16_t", "encoder counts in this sample (saturates at 65535: status enc_overflow)"),
    Field("echo", "uint8_t", "seq of the last control frame applied (the RTT id, thesis 4.3)"),
    Field("hold_ms", "uint8_t", "ms between applying that control frame and sending this one (saturates at 255)"),
    Field(
        "status",
        "uint8_t",
        "status bits WNCS_STATUS_*",
        bits=(
            ("stopped", "motor stopped by the link watchdog (missed_frames_stop control frames missing)"),
            ("enc_overflow", "encoder count saturated in this sample"),
            ("duty_clamped", "the last control duty was above the board maximum and was clamped"),
            ("link_errors", "the plant's parser counted bad or rejected frames since the last sensor frame"),
            ("boot", "first frames after a plant reset (sample counter restarted)"),
            ("fault_stall", "motor fault latched (also STOPPED, PWM 0 until a reset): a stall, no encoder edge at a duty that turns the motor"),
            ("fault_overspeed", "motor fault latched (also STOPPED, PWM 0 until a reset): encoder counts far above the motor's top speed"),
            ("fault_init", "motor fault latched (also STOPPED, PWM 0 until a reset): a board init step failed"),
        ),
    ),
)
_CONTROL_DOC = "controller -> plant, one per received sensor frame (event driven, thesis 3.10)"
_CONTROL_FIELDS = (
    Field("seq", "uint8_t", "sequence number of this control frame, +1 per frame"),
    Field("answer", "uint8_t", "sample number of the sensor frame this frame answers (the plant applies only answers to recent samples)"),
    Field("duty", "uint16_t", "PWM duty as a Q12 fraction of full scale (0..4095), whatever the boards' PWM resolution"),
)

#: The wncs link, protocol version 2 (v2: the control frame names the sample it answers). No tag: the
#: link of the thesis, and of designs without ``link.auth``.
PROTOCOL = Protocol(
    version=2,
    sync=0xA5,  # 10100101: not 0x00/0xFF (what a noisy or broken line reads), not printable ASCII
    messages=(
        MessageType("sensor", 1, _SENSOR_DOC, _SENSOR_FIELDS, seq_field="sample"),
        MessageType("control", 2, _CONTROL_DOC, _CONTROL_FIELDS, seq_field="seq"),
    ),
)

#: The authenticated link, protocol version 3: every frame ends with a Chaskey-12 tag of 4 bytes
#: (:mod:`wncs.firmware.linkauth`). A sensor frame also carries the plant's session (a number drawn at
#: each boot) and the 32-bit index of its sample, which its tag covers; a control frame's tag covers
#: the session and index of the sample it answers (``mac_binds``), so it is good for that one sample
#: of that one boot of the plant and for nothing else: a recorded frame never applies again, and a
#: frame without the key never applies at all.
PROTOCOL_AUTH = Protocol(
    version=3,
    sync=0xA5,
    tag=LinkAuth.CHASKEY12_32.value,
    messages=(
        MessageType("sensor", 1, _SENSOR_DOC, _SENSOR_FIELDS + (
            Field("session", "uint32_t", "the plant's session: drawn at each boot (a new one for each)"),
            Field("index", "uint32_t", "the 32-bit index of this sample in the session (sample = its low byte)"),
        ), seq_field="sample", tag_len=4),
        MessageType("control", 2, _CONTROL_DOC, _CONTROL_FIELDS, seq_field="seq", tag_len=4,
                    mac_binds=("session", "index")),
    ),
)

#: Protocol by the design's ``link.auth``.
PROTOCOLS = {LinkAuth.NONE.value: PROTOCOL, LinkAuth.CHASKEY12_32.value: PROTOCOL_AUTH}


def protocol_for(design: Mapping | None) -> Protocol:
    """The protocol of a design: :data:`PROTOCOL_AUTH` if its ``link.auth`` asks for tags, else :data:`PROTOCOL`."""
    auth = ((design or {}).get("link") or {}).get("auth", LinkAuth.NONE)
    try:
        return PROTOCOLS[auth]
    except KeyError:
        raise WncsError(f"link.auth = {auth!r} must be one of {', '.join(PROTOCOLS)}") from None


def frame_len(name: str, protocol: Protocol = PROTOCOL) -> int:
    """Bytes on the wire of message ``name``."""
    return protocol.message(name).frame_len


class Message(dict):
    """A decoded message: a dict of field values with the message name in :attr:`name`."""

    def __init__(self, name: str, values: Mapping[str, int]):
        super().__init__(values)
        self.name = name

    def __repr__(self) -> str:
        return f"Message({self.name!r}, {dict(self)!r})"

    def __eq__(self, other):
        return isinstance(other, Message) and other.name == self.name and dict.__eq__(self, other)

    __hash__ = None


def _frame_crc(protocol: Protocol, m: MessageType, covered: bytes) -> int:
    """The CRC of a frame: over HDR, payload and tag (``covered``), then the CRC-extra byte."""
    return crc16(bytes(covered) + bytes([protocol._extra[m.id]]))


def encode(name: str, protocol: Protocol = PROTOCOL, key: bytes | None = None,
           binds: Mapping[str, int] | None = None, **values: int) -> bytes:
    """Encode one frame.

    Parameters
    ----------
    name : str
        Message name (``"sensor"`` or ``"control"``).
    key : bytes, optional
        The pair's key: needed with a tagged protocol (the frame's tag, :mod:`wncs.firmware.linkauth`).
    binds : dict, optional
        The values of the message's ``mac_binds`` (a control frame: the answered sample's session and index).
    **values : int
        Every field of the message, each within its C type's range.

    Returns
    -------
    bytes
        The whole frame (sync .. CRC).

    Raises
    ------
    WncsError
        Unknown message, missing, unknown or out-of-range field, a tagged protocol without a key.
    """
    from wncs.firmware.linkauth import link_tag  # deferred: only tagged protocols use it

    m = protocol.message(name)
    names = [f.name for f in m.fields]
    missing = [n for n in names if n not in values]
    extra = [n for n in values if n not in names]
    if missing or extra:
        what = f"missing {', '.join(missing)}" if missing else f"unknown {', '.join(extra)}"
        raise WncsError(f"message {name}: {what}; its fields are {', '.join(names)}")
    payload = bytearray()
    for f in m.fields:
        v = values[f.name]
        if isinstance(v, bool) or not isinstance(v, int) or not 0 <= v <= f.max:
            raise WncsError(f"message {name}: {f.name}={v!r} is not an integer in 0..{f.max} ({f.ctype})")
        payload += v.to_bytes(f.size, "little")
    out = bytearray([protocol.sync, m.header]) + payload
    if protocol.tag:
        if key is None:
            raise WncsError(f"protocol v{protocol.version} tags every frame: give the pair's key")
        out += link_tag(key, protocol.mac_message(m, payload, binds))
    out += _frame_crc(protocol, m, out[1:]).to_bytes(2, "little")
    return bytes(out)


def _unpack(m: MessageType, payload: bytes) -> Message:
    return Message(m.name, {f.name: int.from_bytes(payload[o:o + f.size], "little") for f, o in m.offsets()})


def decode(frame: bytes, protocol: Protocol = PROTOCOL) -> Message:
    """Decode one whole frame (no sequence or tag check; see :class:`Parser` for streams, :func:`tag_ok`).

    Raises
    ------
    WncsError
        Wrong sync byte, unknown header, wrong length or bad CRC.
    """
    frame = bytes(frame)
    if len(frame) < 2 or frame[0] != protocol.sync:
        raise WncsError(f"frame does not start with the sync byte 0x{protocol.sync:02X}; is this a wncs link stream?")
    m = protocol.by_header().get(frame[1])
    if m is None:
        raise WncsError(f"frame header 0x{frame[1]:02X} names no message of protocol v{protocol.version}")
    if len(frame) != m.frame_len:
        raise WncsError(f"{m.name} frame has {len(frame)} bytes, expected {m.frame_len}")
    if int.from_bytes(frame[-2:], "little") != _frame_crc(protocol, m, frame[1:-2]):
        raise WncsError(f"{m.name} frame fails its CRC (corrupted, or built for another protocol version)")
    return _unpack(m, frame[2:2 + m.payload_len])


def tag_ok(frame: bytes, key: bytes, protocol: Protocol = PROTOCOL_AUTH,
           binds: Mapping[str, int] | None = None) -> bool:
    """Whether a whole frame of a tagged protocol carries the tag of its payload (and ``binds``) under ``key``."""
    from wncs.firmware.linkauth import link_tag

    frame = bytes(frame)
    m = protocol.by_header()[frame[1]]
    payload = frame[2:2 + m.payload_len]
    return link_tag(key, protocol.mac_message(m, payload, binds)) == frame[2 + m.payload_len:2 + m.payload_len + m.tag_len]


class Parser:
    """Byte-stream parser, the twin of the C ``wncs_parser_t`` (same rules and counters).

    Parameters
    ----------
    protocol : Protocol, optional
    auth : callable, optional
        With a tagged protocol: ``auth(message_type, frame) -> verdict`` for every frame whose CRC is
        good (:data:`AUTH_OK`, :data:`AUTH_FORGED`, :data:`AUTH_STALE`, :data:`AUTH_DUPLICATE`); it is the
        receiver's window (the 8-bit one is not used). Without it every frame is refused as forged.

    Attributes
    ----------
    counters : dict
        ``protocol.counters`` -> int, see the module docstring.
    """

    def __init__(self, protocol: Protocol = PROTOCOL, auth=None):
        self.protocol = protocol
        self.auth = auth
        self._headers = protocol.by_header()
        self.reset()

    def reset(self) -> None:
        """Forget buffered bytes, sequence state and counters (``wncs_parser_init``)."""
        self._buf = bytearray()
        self._synced = True
        self._last: dict[int, int] = {}
        self.counters = {k: 0 for k in self.protocol.counters}

    def forget(self, name: str) -> None:
        """Forget the sequence window of message ``name`` (``wncs_parser_forget``): its next frame is accepted."""
        self._last.pop(self.protocol.message(name).id, None)

    def _drop(self, n: int) -> None:
        del self._buf[:n]
        self.counters["skipped"] += n
        if self._synced:
            self.counters["resync"] += 1
            self._synced = False

    def feed_byte(self, b: int) -> Message | None:
        """Feed one byte; the message it completed and accepted, or None."""
        buf, c, sync = self._buf, self.counters, self.protocol.sync
        buf.append(b)
        result = None
        while buf:
            if buf[0] != sync:
                self._drop(1)
                continue
            if len(buf) < 2:
                break
            m = self._headers.get(buf[1])
            if m is None:
                c["bad_header"] += 1
                self._drop(1)
                continue
            n = m.frame_len
            if len(buf) < n:
                break
            if int.from_bytes(buf[n - 2:n], "little") != _frame_crc(self.protocol, m, buf[1:n - 2]):
                c["bad_crc"] += 1
                self._drop(1)
                continue
            frame = bytes(buf[:n])
            msg = _unpack(m, frame[2:2 + m.payload_len])
            del buf[:n]
            self._synced = True
            if self.protocol.tag:
                verdict = self.auth(m, frame) if self.auth is not None else AUTH_FORGED
                if verdict != AUTH_OK:
                    c[{AUTH_FORGED: "forged", AUTH_DUPLICATE: "duplicate"}.get(verdict, "stale")] += 1
                    continue
            else:
                seq = msg[m.seq_field]
                if m.id in self._last:
                    d = (seq - self._last[m.id]) & 0xFF
                    if d == 0:
                        c["duplicate"] += 1
                        continue
                    if d >= 128:
                        c["stale"] += 1
                        continue
                self._last[m.id] = seq
            c["frames"] += 1
            result = msg
        return result

    def feed(self, data: Iterable[int]) -> list[Message]:
        """Feed bytes; the accepted messages, in order."""
        out = []
        for b in bytes(data):
            msg = self.feed_byte(b)
            if msg is not None:
                out.append(msg)
        return out


def link_load(baud: int = 115200, rate_hz: float = 50.0, bits_per_byte: int = 10,
              protocol: Protocol = PROTOCOL) -> dict:
    """Share of the UART link each message takes at ``rate_hz`` frames/s.

    The UART is full duplex, so each direction has the whole ``baud``; 8N1
    costs 10 bit times per byte.

    Returns
    -------
    dict
        name -> {"bytes", "bits_per_s", "percent"}.
    """
    out = {}
    for m in protocol.messages:
        bps = m.frame_len * bits_per_byte * rate_hz
        out[m.name] = {"bytes": m.frame_len, "bits_per_s": bps, "percent": 100.0 * bps / baud}
    return out


# ----------------------------------------------------------------------------- C generation


def _c_context(protocol: Protocol) -> dict:
    msgs = []
    for m in protocol.messages:
        fields = []
        for f, off in m.offsets():
            fields.append({"name": f.name, "ctype": f.ctype, "doc": f.doc, "size": f.size, "offset": off,
                           "bits": [(n.upper(), d, 1 << i) for i, (n, d) in enumerate(f.bits)],
                           "upper": f.name.upper()})
        binds = [{"name": b, "ctype": protocol.bind_field(m, b).ctype, "size": protocol.bind_field(m, b).size}
                 for b in m.mac_binds]
        msgs.append({"name": m.name, "upper": m.name.upper(), "id": m.id, "doc": m.doc, "fields": fields,
                     "payload_len": m.payload_len, "frame_len": m.frame_len, "header": m.header,
                     "crc_extra": protocol.crc_extra(m), "crc_hdr": protocol.crc_after_header(m),
                     "seq_field": m.seq_field, "tag_len": m.tag_len, "binds": binds,
                     "mac_len": protocol.mac_len(m) if protocol.tag else 0})
    max_id = max(m.id for m in protocol.messages)
    return {"p": protocol, "messages": msgs, "counters": protocol.counters, "max_id": max_id,
            "log_roles": [(Role(r).macro, log_header(r)) for r in LOG_ROLES]}


def render_c(protocol: Protocol = PROTOCOL) -> str:
    """The text of ``wncs_protocol.h`` (C99, header-only, ``static inline`` functions).

    Generated names (``<M>`` = message name, ``<F>`` = status field):
    ``WNCS_PROTOCOL_VERSION``, ``WNCS_SYNC``, ``WNCS_MAX_FRAME_LEN``,
    ``WNCS_MSG_<M>``, ``WNCS_<M>_HEADER|PAYLOAD_LEN|FRAME_LEN|CRC_EXTRA|CRC_HDR``,
    ``WNCS_<F>_<BIT>``, ``WNCS_LOG_HEADER_<ROLE>``, ``wncs_<m>_t``,
    ``wncs_crc16_update``, ``wncs_frame_crc_of``, ``wncs_unpack_<m>``,
    ``wncs_encode_<m>``, ``wncs_decode_<m>``, ``wncs_msg_t``,
    ``wncs_counters_t``, ``wncs_parser_t``, ``wncs_parser_init``,
    ``wncs_parser_feed``, ``wncs_seq_fresh``.
    """
    return get_template("protocol/wncs_protocol.h.j2").render(**_c_context(protocol))


def _crc_table() -> list[int]:
    """CRC-16/CCITT-FALSE byte table, derived from the bitwise definition (checked against binascii.crc_hqx in the tests)."""
    out = []
    for i in range(256):
        c = i << 8
        for _ in range(8):
            c = ((c << 1) ^ 0x1021) & 0xFFFF if c & 0x8000 else (c << 1) & 0xFFFF
        out.append(c)
    return out


def render_py(protocol: Protocol = PROTOCOL) -> str:
    """The text of the MicroPython ``wncs_protocol.py`` (encoders and the streaming parser).

    The same for every project (as the C ``wncs_protocol.h``), so its banner names no project.
    """
    banner = (f"# generated by wncs {__version__} from wncs.firmware.protocol.PROTOCOL (protocol v{protocol.version}), "
              "do not edit; regenerate: gen-firmware")
    return get_template("mpy/wncs_protocol.py.j2").render(**_c_context(protocol), crc_table=_crc_table(), banner_py=banner)


def write_c(path, protocol: Protocol = PROTOCOL) -> bool:
    """Write :func:`render_c` to ``path`` atomically; True if the file changed."""
    return atomic_write_text(path, render_c(protocol))
