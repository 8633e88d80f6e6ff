"""The lean writer gives pymavlink's packet byte for byte, for any message and any values.

Every message of the dialect, with any field values (NaN, infinities, -0.0, extreme integers,
text of any length, payloads that end in zero bytes or are all zeros), any seq and sender:
``pack_unsigned`` must be ``bytes(msg.pack(mav))`` of an unsigned ``mav``. And the codec, on an
unsigned link, sends those bytes for every output it encodes.
"""

from typing import Any

from hypothesis import given, settings
from hypothesis import strategies as st

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.core.events import Requester
from payload_ctrl.mavlink.adapter import MavlinkCodec
from payload_ctrl.mavlink.lean import pack_unsigned
from payload_ctrl.mavlink.messages import (
    CommandAckOut,
    DebugVectOut,
    HeartbeatOut,
    NamedValueFloatOut,
    NamedValueIntOut,
    StatusTextOut,
)
from tests.mavlink.test_fast_decode import scalar

MSG_IDS = sorted(i for i in dialect.mavlink_map if i >= 0)


def field_values(msg_id: int) -> st.SearchStrategy[list[Any]]:
    """Values for every field of ``msg_id`` in declared order: arrays as lists, text as bytes
    (as the generated ``*_encode`` functions take it), zeros often (trailing zeros are cut)."""
    cls = dialect.mavlink_map[msg_id]
    strategies: list[st.SearchStrategy[Any]] = []
    for declared, field_type in enumerate(cls.fieldtypes):
        length = cls.lengths[cls.orders[declared]]
        if field_type == "char":
            strategies.append(st.binary(max_size=cls.array_lengths[declared] + 2))
            continue
        value = st.one_of(st.just(0), scalar(field_type))
        strategies.append(
            value if length == 1 else st.lists(value, min_size=length, max_size=length)
        )
    return st.tuples(*strategies).map(list)


@st.composite
def message_and_link(draw: st.DrawFn) -> tuple[Any, Any]:
    msg_id = draw(st.sampled_from(MSG_IDS))
    cls = dialect.mavlink_map[msg_id]
    values = draw(st.one_of(field_values(msg_id), st.just(None)))
    if values is None:  # all zeros: the payload is cut to one byte
        values = [
            b"" if t == "char" else [0] * n if (n := cls.lengths[cls.orders[d]]) > 1 else 0
            for d, t in enumerate(cls.fieldtypes)
        ]
    mav = dialect.MAVLink(None, draw(st.integers(1, 255)), draw(st.integers(0, 255)))
    mav.seq = draw(st.integers(0, 255))
    return cls(*values), mav


@settings(max_examples=300)
@given(message_and_link())
def test_the_lean_writer_packs_what_pymavlink_packs(case):
    msg, mav = case
    lean = pack_unsigned(msg, mav.seq, mav.srcSystem, mav.srcComponent)
    assert lean == bytes(msg.pack(mav))


text = st.text(max_size=60)


@given(
    st.lists(
        st.one_of(
            st.builds(HeartbeatOut, st.integers(0, 255), st.integers(0, 255), st.integers(0, 8)),
            st.builds(
                NamedValueIntOut, st.integers(0, 2**32 - 1), text, st.integers(-(2**31), 2**31 - 1)
            ),
            st.builds(NamedValueFloatOut, st.integers(0, 2**32 - 1), text, st.floats(width=32)),
            st.builds(
                DebugVectOut,
                st.integers(0, 2**64 - 1),
                text,
                st.tuples(*[st.floats(width=32)] * 3),
            ),
            st.builds(StatusTextOut, st.integers(0, 7), text),
            st.builds(
                CommandAckOut,
                st.builds(Requester, st.integers(0, 255), st.integers(0, 255)),
                st.integers(0, 65535),
                st.integers(0, 9),
            ),
        ),
        min_size=1,
        max_size=8,
    ),
    st.integers(1, 255),
)
def test_the_codec_sends_pymavlink_s_bytes_on_an_unsigned_link(outs, sysid):
    codec = MavlinkCodec(sysid, 190)
    reference = dialect.MAVLink(None, sysid, 190)
    for out in outs:
        msg = codec._encoders[type(out)](codec._mav, out)
        assert codec.encode(out) == bytes(msg.pack(reference))
        reference.seq = (reference.seq + 1) % 256
