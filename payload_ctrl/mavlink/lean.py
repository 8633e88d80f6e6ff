"""A lean reader of whole MAVLink 2 datagrams, and a lean writer of unsigned packets, for the
codec's fast paths.

:func:`read_datagram` takes a datagram apart without pymavlink's byte-by-byte parser when every
packet in it is plain: MAVLink 2, unsigned (incompat_flags 0), whole, of a message in the table
and with a correct CRC. Anything else gives None and the caller hands the datagram to pymavlink.

The wire layout comes from the generated dialect classes (``unpacker``, ``orders``, ``lengths``,
``crc_extra``, ``fieldnames``), the CRC from the function the generated ``x25crc`` uses
(``fastcrc``'s MCRF4XX), and the payload handling copies pymavlink's ``MAVLink.decode``:
a truncated payload is zero-padded to the unpacker's size, a longer one cut to it, and a
message is its field values in declared order (an array field of length > 1 as a list), the
values a pymavlink message of it holds.

:func:`pack_unsigned` is the generated ``pack`` of a message without its per-packet objects (a
header object, a bytearray grown four times, a CRC object): the payload packed in wire order
from the message's fields, trailing zero bytes cut (one kept), the MAVLink 2 header, the CRC
with CRC_EXTRA. Unsigned only: a signed link packs with pymavlink.
"""

from __future__ import annotations

import struct
from collections.abc import Callable, Iterable, Mapping, Sequence
from functools import cache
from operator import attrgetter, itemgetter
from typing import Any, NamedTuple

from mavlink_defs.generated import payload_ctrl as dialect

_MAGIC = dialect.PROTOCOL_MARKER_V2
_HEADER_LEN = dialect.HEADER_LEN_V2
_CRC_LEN = 2
_SHORTEST = _HEADER_LEN + _CRC_LEN
_CRC_INITIAL = 0xFFFF

_crc: Callable[[Any, int], int] | None = dialect.mcrf4xx
"""The generated module's CRC (None when fastcrc is missing: then there is no fast path)."""

ParsedPacket = tuple[int, int, int, Any]
"""A parsed packet: message id, sender's system id, sender's component id, field values."""


class Layout(NamedTuple):
    """How one message id is read off the wire."""

    crc_extra: bytes
    """The message's CRC_EXTRA byte."""
    size: int
    """The payload size of the full message (with extensions)."""
    unpack_from: Callable[[Any, int], tuple[Any, ...]]
    """The dialect unpacker's ``unpack_from``: wire order, ``size`` bytes."""
    unpack: Callable[[bytes], tuple[Any, ...]]
    """The dialect unpacker's ``unpack``."""
    fields: Callable[[tuple[Any, ...]], Sequence[Any]]
    """The unpacked wire tuple -> the field values in declared order (arrays as lists)."""


def _in_a_tuple(get: Callable[[tuple[Any, ...]], Any]) -> Callable[[tuple[Any, ...]], Any]:
    return lambda wire: (get(wire),)


def _in_declared_order(cls: Any) -> Callable[[tuple[Any, ...]], Sequence[Any]]:
    """pymavlink's field reordering in ``MAVLink.decode``, for the message class ``cls``."""
    lengths: list[int] = list(cls.lengths)  # by wire position
    picks: list[int | slice] = []
    arrays: list[int] = []
    for declared, wire in enumerate(cls.orders):
        start = sum(lengths[:wire])  # the field's first element in the unpacked tuple
        if lengths[wire] == 1:
            picks.append(start)
        else:
            picks.append(slice(start, start + lengths[wire]))
            arrays.append(declared)
    pick: Callable[[tuple[Any, ...]], Any] = itemgetter(*picks)
    if len(picks) == 1:  # itemgetter of one item gives the item, not a 1-tuple
        pick = _in_a_tuple(pick)
    if not arrays:
        return pick

    def with_arrays(wire: tuple[Any, ...]) -> list[Any]:
        values = list(pick(wire))
        for index in arrays:
            values[index] = list(values[index])
        return values

    return with_arrays


@cache
def layout(msg_id: int) -> Layout | None:
    """The lean layout of ``msg_id``; None when pymavlink must read it (unknown id, a char field,
    bytes in the wire format, or no fastcrc)."""
    cls = dialect.mavlink_map.get(msg_id)
    if cls is None or _crc is None or "char" in cls.fieldtypes:
        return None
    unpacker = cls.unpacker
    if any(code in unpacker.format for code in "sc"):  # bytes: pymavlink strips them
        return None
    return Layout(
        bytes([cls.crc_extra]),
        unpacker.size,
        unpacker.unpack_from,
        unpacker.unpack,
        _in_declared_order(cls),
    )


def lean_table(msg_ids: Iterable[int]) -> dict[int, Layout]:
    """The layouts of those of ``msg_ids`` that the lean reader can take."""
    table = {}
    for msg_id in msg_ids:
        entry = layout(msg_id)
        if entry is not None:
            table[msg_id] = entry
    return table


def read_datagram(data: bytes, table: Mapping[int, Layout]) -> list[ParsedPacket] | None:
    """The packets of ``data`` in order, or None unless ALL of ``data`` is plain packets.

    Plain: starts with 0xFD, incompat_flags 0, lies inside ``data``, message id in ``table``,
    correct CRC. No state is kept (a datagram holds whole packets).
    """
    crc = _crc
    assert crc is not None  # no table entries without it
    packets: list[ParsedPacket] = []
    end = len(data)
    start = 0
    while start < end:
        if end - start < _SHORTEST or data[start] != _MAGIC or data[start + 2]:
            return None
        payload_start = start + _HEADER_LEN
        payload_end = payload_start + data[start + 1]
        if payload_end + _CRC_LEN > end:
            return None
        msg_id = data[start + 7] | data[start + 8] << 8 | data[start + 9] << 16
        entry = table.get(msg_id)
        if entry is None:
            return None
        crc_extra, size, unpack_from, unpack, fields = entry
        if crc(crc_extra, crc(data[start + 1 : payload_end], _CRC_INITIAL)) != (
            data[payload_end] | data[payload_end + 1] << 8
        ):
            return None
        if payload_end - payload_start >= size:
            wire = unpack_from(data, payload_start)
        else:  # MAVLink 2 drops trailing zero bytes: put them back
            wire = unpack(bytes(data[payload_start:payload_end]).ljust(size, b"\x00"))
        packets.append((msg_id, data[start + 5], data[start + 6], fields(wire)))
        start = payload_end + _CRC_LEN
    return packets


_MAGIC_V1 = dialect.PROTOCOL_MARKER_V1
_HEADER_LEN_V1 = dialect.HEADER_LEN_V1


Sender = tuple[int, int]
"""A MAVLink sender: (sysid, compid)."""


def claimed_sender(data: bytes) -> Sender | None:
    """The (sysid, compid) the header at the start of ``data`` names, unchecked; None when
    ``data`` does not start with a MAVLink 1 or 2 header."""
    magic = data[0] if data else None
    if magic == _MAGIC and len(data) >= _HEADER_LEN:
        return data[5], data[6]
    if magic == _MAGIC_V1 and len(data) >= _HEADER_LEN_V1:
        return data[3], data[4]
    return None


def sender_of(data: bytes) -> Sender | None:
    """The (sysid, compid) of the packet ``data`` starts with, if it is a valid MAVLink packet.

    Valid: MAVLink 1 or 2, whole inside ``data``, a message id the dialect knows, a correct CRC
    (with its CRC_EXTRA), and a sysid of 1-255. A signature is not checked (the codec does).
    """
    sender = claimed_sender(data)
    if sender is None or not sender[0] or len(data) < _HEADER_LEN_V1 + _CRC_LEN:
        return None
    if data[0] == _MAGIC:
        header_len, msg_id = _HEADER_LEN, data[7] | data[8] << 8 | data[9] << 16
    else:
        header_len, msg_id = _HEADER_LEN_V1, data[5]
    cls = dialect.mavlink_map.get(msg_id)
    payload_end = header_len + data[1]
    if cls is None or payload_end + _CRC_LEN > len(data):
        return None
    body = bytes(data[1:payload_end]) + bytes([cls.crc_extra])
    crc = _crc(body, _CRC_INITIAL) if _crc is not None else dialect.x25crc(body).crc
    return sender if crc == data[payload_end] | data[payload_end + 1] << 8 else None


_HEADER_V2 = struct.Struct("<BBBBBBBHB")
_CRC_FORMAT = struct.Struct("<H")


class PackLayout(NamedTuple):
    """How one message is written to the wire."""

    crc_extra: bytes
    """The message's CRC_EXTRA byte."""
    payload: Callable[[Any], bytes]
    """A message object -> its full payload (wire order, before the trailing zeros are cut)."""


def _payload_packer(cls: Any) -> Callable[[Any], bytes]:
    """The generated ``pack``'s payload for ``cls``: its fields in wire order
    (``ordered_fieldnames``; a ``char`` field as the bytes it was given, ``_<name>_raw``), an
    array field of length n as its elements ``[0]..[n-1]``, through the dialect's struct."""
    pack = cls.unpacker.pack
    types = dict(zip(cls.fieldnames, cls.fieldtypes, strict=True))
    names = [f"_{n}_raw" if types[n] == "char" else n for n in cls.ordered_fieldnames]
    lengths: list[int] = list(cls.lengths)
    if all(n == 1 for n in lengths):
        if len(names) == 1:
            name = names[0]
            return lambda msg: pack(getattr(msg, name))
        get = attrgetter(*names)
        return lambda msg: pack(*get(msg))
    plan = list(zip(names, lengths, strict=True))

    def with_arrays(msg: Any) -> bytes:
        values: list[Any] = []
        for name, n in plan:
            value = getattr(msg, name)
            if n == 1:
                values.append(value)
            else:
                values.extend([value[i] for i in range(n)])
        return pack(*values)  # type: ignore[no-any-return]

    return with_arrays


@cache
def pack_layout(msg_id: int) -> PackLayout | None:
    """The lean writer's layout of ``msg_id`` (None: an unknown id, or no fastcrc)."""
    cls = dialect.mavlink_map.get(msg_id)
    if cls is None or _crc is None:
        return None
    return PackLayout(bytes([cls.crc_extra]), _payload_packer(cls))


def pack_unsigned(msg: Any, seq: int, sysid: int, compid: int) -> bytes | None:
    """The unsigned MAVLink 2 packet of the pymavlink message ``msg``, byte for byte what
    ``msg.pack(mav)`` gives for a ``mav`` with that ``seq``, ``srcSystem``, ``srcComponent`` and
    no signing; None when there is no lean writer (no fastcrc)."""
    msg_id: int = msg._header.msgId  # (a field may be called "id": STATUSTEXT)
    layout_ = pack_layout(msg_id)
    if layout_ is None:
        return None
    crc = _crc
    assert crc is not None
    crc_extra, payload_of = layout_
    payload = payload_of(msg)
    body = payload.rstrip(b"\x00") or payload[:1]  # MAVLink 2 cuts trailing zeros, keeps one
    header = _HEADER_V2.pack(
        _MAGIC, len(body), 0, 0, seq, sysid, compid, msg_id & 0xFFFF, msg_id >> 16
    )
    checksum = crc(crc_extra, crc(header[1:] + body, _CRC_INITIAL))
    return header + body + _CRC_FORMAT.pack(checksum)
