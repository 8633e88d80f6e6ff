"""The BaCa codec against docs/board-protocol.md: golden vectors, splits, garbage, corruption."""

from __future__ import annotations

import re
from pathlib import Path

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from payload_ctrl.board.framing import (
    MAX_SIZE,
    START_BYTE,
    BacaDecoder,
    DropReason,
    Message,
    Rejected,
    encode,
    encode_frame,
)
from payload_ctrl.board.protocol import (
    COMMAND_IDS,
    MAX_SEQ,
    REPORT_IDS,
    ArmCommand,
    InfoRequest,
    LimitCommand,
    MagnetCommand,
    MagnetOp,
    MagnetReport,
    MsgId,
    ParkCommand,
    Ping,
    RefusalReason,
    StatusBits,
)
from payload_ctrl.board.reports import (
    InfoReport,
    RefusalReport,
    ServoInfo,
    ServoReport,
    StatusReport,
)
from payload_ctrl.core.events import NO_SEQ
from payload_ctrl.errors import InvalidInputError

DOC = Path(__file__).resolve().parents[2] / "docs" / "board-protocol.md"
ALL_IDS = COMMAND_IDS | REPORT_IDS

# The messages behind the document's golden vectors, by the names the document gives them.
GOLDEN_MESSAGES: dict[str, Message] = {
    "ping": Ping(),
    "park": ParkCommand(seq=1),
    "magnet grab": MagnetCommand(seq=0x0102, action=MagnetOp.GRAB),
    "arm command": ArmCommand(seq=0x0010, goal_ticks=(512, 853, 171), speed_units=(90, 135, 135)),
    "refusal": RefusalReport(seq=0x0010, reason=RefusalReason.OUTSIDE_LIMITS, detail=2),
    "status": StatusReport(
        last_seq=0x0010,
        boot_count=3,
        flags=StatusBits.SERVO_ERROR,
        magnet=MagnetReport.ON,
        moving=(True, False, False),
        voltage_dv=120,
        rx_errors=0,
        servos=(
            ServoReport(512, 100, 0x00, 32),
            ServoReport(853, -50, 0x00, 33),
            ServoReport(171, 0, 0x20, 34),
        ),
    ),
    "status 1.2.0": StatusReport(
        last_seq=0x0011,
        boot_count=4,
        flags=StatusBits.SERVO_SHUTDOWN | StatusBits.TX_OVERFLOW,
        magnet=MagnetReport.OFF,
        moving=(False, False, False),
        voltage_dv=121,
        rx_errors=2,
        servos=(
            ServoReport(512, 0, 0x00, 32),
            ServoReport(819, -40, 0x00, 33),
            ServoReport(205, 0, 0x00, 34),
        ),
    ),
    "info request": InfoRequest(),
    "limit": LimitCommand(seq=0x0011, torque_limits=(409, 409, 0), speed_limits=(9, 9, 0)),
    "info": InfoReport(
        version=(1, 1, 0),
        build_id=0x8A4210E0,
        stray_id=4,
        servos=(
            ServoInfo(servo_id=1, model=12, firmware=24, torque_limit=1023, speed_limit=90),
            ServoInfo(servo_id=2, model=0, firmware=0, torque_limit=1023, speed_limit=135),
            ServoInfo(servo_id=3, model=12, firmware=24, torque_limit=409, speed_limit=9),
        ),
    ),
}


def doc_vectors() -> dict[str, bytes]:
    """The ```golden block of the protocol document: ``name: hex bytes`` a line."""
    text = DOC.read_text()
    block = re.search(r"```golden\n(.*?)```", text, re.S)
    assert block, "docs/board-protocol.md has no golden block"
    vectors = {}
    for line in block.group(1).strip().splitlines():
        name, hex_text = line.split(":", 1)
        vectors[name.strip()] = bytes.fromhex(hex_text)
    return vectors


VECTORS = doc_vectors()


def test_every_document_vector_has_its_message_and_back():
    assert set(VECTORS) == set(GOLDEN_MESSAGES)


@pytest.mark.parametrize("name", sorted(GOLDEN_MESSAGES))
def test_golden_vector_encodes_exactly(name):
    assert encode(GOLDEN_MESSAGES[name]) == VECTORS[name]


@pytest.mark.parametrize("name", sorted(GOLDEN_MESSAGES))
def test_golden_vector_decodes_whole_and_byte_by_byte(name):
    frame = VECTORS[name]
    whole = BacaDecoder(ALL_IDS)
    assert whole.feed(frame) == [GOLDEN_MESSAGES[name]]
    split = BacaDecoder(ALL_IDS)
    out: list[Message | Rejected] = []
    for k in range(len(frame)):
        out += split.feed(frame[k : k + 1])
        if k < len(frame) - 1:
            assert out == [], "a frame must not complete before its last byte"
    assert out == [GOLDEN_MESSAGES[name]]
    assert split.counters.frames == 1 and split.counters.dropped == 0


def test_all_vectors_with_garbage_before_between_and_after():
    garbage = [b"\x00\xff", b"b", b"b\x00", b"b\xff\x01", b"\x62\x10\xa0\x01", b"zz\x62"]
    stream = bytearray()
    for k, name in enumerate(sorted(GOLDEN_MESSAGES)):
        stream += garbage[k % len(garbage)] + VECTORS[name]
    stream += b"\x13\x37"
    for chunk in (len(stream), 1, 3, 7):
        dec = BacaDecoder(ALL_IDS)
        got = []
        for i in range(0, len(stream), chunk):
            got += [m for m in dec.feed(stream[i : i + chunk]) if not isinstance(m, Rejected)]
        assert got == [GOLDEN_MESSAGES[n] for n in sorted(GOLDEN_MESSAGES)]
        assert dec.counters.garbage_bytes > 0


def _reframe(body: bytes) -> bytes:
    """``body`` (from 'b' to the last payload byte) with its correct checksum."""
    return body + bytes((sum(body) & 0xFF,))


PARK = VECTORS["park"]
CORRUPT = [
    ("checksum off by one", PARK[:-1] + bytes(((PARK[-1] + 1) & 0xFF,)), DropReason.BAD_CHECKSUM),
    ("payload bit flipped", PARK[:3] + b"\x03" + PARK[4:], DropReason.BAD_CHECKSUM),
    ("id flipped", PARK[:2] + b"\xa5" + PARK[3:], DropReason.BAD_CHECKSUM),
    ("unknown id, right checksum", _reframe(b"\x62\x03\xc7\x01\x00"), DropReason.UNKNOWN_ID),
    ("MRS id, right checksum", _reframe(b"\x62\x03\x10\x01\x00"), DropReason.UNKNOWN_ID),
    ("park one byte long", _reframe(b"\x62\x04\xa1\x01\x00\x00"), DropReason.BAD_LENGTH),
    ("park one byte short", _reframe(b"\x62\x02\xa1\x01"), DropReason.BAD_LENGTH),
    ("magnet action 3", _reframe(b"\x62\x04\xa2\x01\x00\x03"), DropReason.BAD_VALUE),
    ("command seq 0xFFFF", _reframe(b"\x62\x03\xa1\xff\xff"), DropReason.BAD_VALUE),
    (
        "goal tick 1024",
        _reframe(b"\x62\x10\xa0\x01\x00\x00\x04" + b"\x00\x02" * 2 + b"\x00\x00" * 3 + b"\x00"),
        DropReason.BAD_VALUE,
    ),
]


@pytest.mark.parametrize(("what", "frame", "reason"), CORRUPT, ids=[c[0] for c in CORRUPT])
def test_corrupt_frame_is_dropped_counted_and_the_next_frame_still_decodes(what, frame, reason):
    dec = BacaDecoder(COMMAND_IDS)
    out = dec.feed(frame + VECTORS["ping"])
    rejected = [m for m in out if isinstance(m, Rejected)]
    assert rejected and rejected[0].reason == reason, what
    assert [m for m in out if not isinstance(m, Rejected)] == [Ping()]
    assert dec.counters.dropped >= 1


def test_rejection_names_the_sequence_number_when_readable():
    dec = BacaDecoder(COMMAND_IDS)
    (r,) = dec.feed(_reframe(b"\x62\x04\xa1\x34\x12\x00"))
    assert r == Rejected(DropReason.BAD_LENGTH, MsgId.PARK, 0x1234)
    (r,) = dec.feed(PARK[:-1] + b"\x00")
    assert isinstance(r, Rejected) and r.seq == NO_SEQ
    (r,) = dec.feed(_reframe(b"\x62\x03\xc7\x34\x12"))  # an unknown id has no seq field
    assert r == Rejected(DropReason.UNKNOWN_ID, 0xC7, NO_SEQ)
    (r,) = dec.feed(_reframe(b"\x62\x03\xa3\x34\x12"))  # nor has a ping
    assert r == Rejected(DropReason.BAD_LENGTH, MsgId.PING, NO_SEQ)


def test_size_zero_or_too_large_is_garbage_and_waits_for_nothing():
    dec = BacaDecoder(ALL_IDS)
    out = dec.feed(bytes((START_BYTE, 0)) + bytes((START_BYTE, MAX_SIZE + 1)) + VECTORS["ping"])
    assert out == [Ping()]
    assert dec.counters.garbage_bytes == 4
    assert dec.pending == 0


def test_a_frame_hidden_after_a_false_start_is_found():
    # the false 'b' claims 5 bytes that run into the real frame; its checksum fails
    dec = BacaDecoder(ALL_IDS)
    assert dec.feed(b"\x62\x05" + VECTORS["refusal"]) == [
        Rejected(DropReason.BAD_CHECKSUM, VECTORS["refusal"][0]),
        GOLDEN_MESSAGES["refusal"],
    ]


def test_each_end_takes_only_its_own_direction():
    board = BacaDecoder(COMMAND_IDS)
    (r,) = board.feed(VECTORS["status"])
    assert isinstance(r, Rejected) and r.reason == DropReason.UNKNOWN_ID
    companion = BacaDecoder(REPORT_IDS)
    (r,) = companion.feed(VECTORS["park"])
    assert isinstance(r, Rejected) and r.reason == DropReason.UNKNOWN_ID


@pytest.mark.parametrize(
    "make",
    [
        lambda: ParkCommand(seq=MAX_SEQ + 1),
        lambda: ParkCommand(seq=-1),
        lambda: ArmCommand(1, (0, 0, 1024), (0, 0, 0)),
        lambda: ArmCommand(1, (0, 0), (0, 0, 0)),  # type: ignore[arg-type]
        lambda: ArmCommand(1, (0, 0, 0), (0, 0, 2000)),
        lambda: MagnetCommand(1, 9),  # type: ignore[arg-type]
        lambda: ArmCommand(1, (0, 0, 0), (0, 0, 0), 3),  # type: ignore[arg-type]
        lambda: LimitCommand(1, (1024, 0, 0), (0, 0, 0)),
        lambda: LimitCommand(1, (0, 0, 0), (0, 1024, 0)),
        lambda: LimitCommand(MAX_SEQ + 1, (0, 0, 0), (0, 0, 0)),
    ],
)
def test_unsendable_command_is_refused_before_any_byte(make):
    with pytest.raises(InvalidInputError):
        encode(make())


@pytest.mark.parametrize("low", [1, 100, 204])
def test_a_torque_limit_too_low_to_hold_the_arm_is_refused_with_the_reason(low):
    with pytest.raises(InvalidInputError, match=f"{low} is below 205 .20 % of the maximum"):
        LimitCommand(1, (1023, low, 0), (0, 0, 0))


@pytest.mark.parametrize(
    "torque, speed", [((204, 0, 0), (0, 0, 0)), ((0, 1, 0), (0, 0, 0)), ((0, 0, 0), (0, 0, 1024))]
)
def test_a_limit_frame_out_of_range_is_dropped_as_bad_value_naming_its_seq(torque, speed):
    payload = LimitCommand.STRUCT.pack(7, *torque, *speed)
    (r,) = BacaDecoder(COMMAND_IDS).feed(encode_frame(MsgId.LIMIT, payload))
    assert r == Rejected(DropReason.BAD_VALUE, MsgId.LIMIT, 7)


def test_an_info_with_a_limit_above_1023_is_dropped_as_bad_value():
    good = encode(GOLDEN_MESSAGES["info"])
    payload = bytearray(good[3:-1])
    payload[12:14] = (1024).to_bytes(2, "little")  # servo 1's torque limit
    (r,) = BacaDecoder(REPORT_IDS).feed(encode_frame(MsgId.INFO, bytes(payload)))
    assert isinstance(r, Rejected) and r.reason == DropReason.BAD_VALUE


def test_unsendable_report_values_raise_invalid_input():
    bad = StatusReport(1, 70000, StatusBits.NONE, MagnetReport.OFF, (False, False, False), 0, 0)
    with pytest.raises(InvalidInputError):
        encode(bad)
    with pytest.raises(InvalidInputError):
        encode_frame(0xA3, bytes(MAX_SIZE))


# ---------------------------------------------------------------- properties

seqs = st.integers(0, MAX_SEQ)
ticks = st.tuples(*[st.integers(0, 1023)] * 3)
torques = st.tuples(*[st.one_of(st.just(0), st.integers(205, 1023))] * 3)
servo_info = st.builds(
    ServoInfo,
    st.integers(0, 255),
    st.integers(0, 0xFFFF),
    st.integers(0, 255),
    st.integers(0, 1023),
    st.integers(0, 1023),
)
servo = st.builds(
    ServoReport,
    st.integers(0, 0xFFFF),
    st.integers(-32768, 32767),
    st.integers(0, 255),
    st.integers(0, 255),
)
messages = st.one_of(
    st.builds(ArmCommand, seqs, ticks, ticks, st.sampled_from(MagnetOp)),
    st.builds(ParkCommand, seqs),
    st.builds(MagnetCommand, seqs, st.sampled_from(MagnetOp)),
    st.just(Ping()),
    st.just(InfoRequest()),
    st.builds(LimitCommand, seqs, torques, ticks),
    st.builds(
        InfoReport,
        st.tuples(*[st.integers(0, 255)] * 3),
        st.integers(0, 0xFFFFFFFF),
        st.integers(0, 255),
        st.tuples(servo_info, servo_info, servo_info),
    ),
    st.builds(
        StatusReport,
        st.integers(0, 0xFFFF),
        st.integers(0, 0xFFFF),
        st.integers(0, 0x3F).map(StatusBits),
        st.sampled_from(MagnetReport),
        st.tuples(st.booleans(), st.booleans(), st.booleans()),
        st.integers(0, 255),
        st.integers(0, 255),
        st.tuples(servo, servo, servo),
    ),
    st.builds(
        RefusalReport, st.integers(0, 0xFFFF), st.sampled_from(RefusalReason), st.integers(0, 255)
    ),
)


@given(messages)
def test_round_trip_any_message(msg):
    assert BacaDecoder(ALL_IDS).feed(encode(msg)) == [msg]


@given(st.binary(max_size=600))
@settings(max_examples=300)
def test_decoder_never_raises_and_accounts_for_every_byte(data):
    dec = BacaDecoder(ALL_IDS)
    out = dec.feed(data)
    assert all(isinstance(m, (Rejected, *{type(v) for v in GOLDEN_MESSAGES.values()})) for m in out)
    assert dec.pending <= MAX_SIZE + 3


@given(
    st.lists(messages, min_size=1, max_size=8),
    st.lists(st.binary(max_size=12).map(lambda b: b.replace(b"b", b"")), min_size=9, max_size=9),
    st.lists(st.integers(1, 40), min_size=1, max_size=20),
)
@settings(max_examples=200)
def test_any_split_and_any_b_free_garbage_give_the_same_messages(msgs, garbage, cuts):
    stream = bytearray(garbage[0])
    for m, g in zip(msgs, garbage[1:], strict=False):
        stream += encode(m) + g
    dec = BacaDecoder(ALL_IDS)
    got: list[Message | Rejected] = []
    i, k = 0, 0
    while i < len(stream):
        step = cuts[k % len(cuts)]
        got += dec.feed(bytes(stream[i : i + step]))
        i += step
        k += 1
    assert [m for m in got if not isinstance(m, Rejected)] == msgs
    assert dec.counters.garbage_bytes == sum(len(g) for g in garbage[: len(msgs) + 1])


@given(messages, st.integers(0, 40), st.integers(1, 255))
def test_one_corrupted_byte_never_yields_a_different_message(msg, pos, flip):
    frame = bytearray(encode(msg))
    frame[pos % len(frame)] ^= flip
    # zeros after the ping let a corrupted size byte run out without hiding the ping
    out = BacaDecoder(ALL_IDS).feed(bytes(frame) + encode(Ping()) + bytes(MAX_SIZE + 3))
    decoded = [m for m in out if not isinstance(m, Rejected)]
    # a one-byte change always breaks the 8-bit sum: the damaged frame never comes through.
    # (The ping itself may be lost: a false start made by the damage can pass the weak sum by
    # chance, 1 in 256, and swallow it as an unknown id; a lost frame, never a wrong one.)
    assert all(m == Ping() for m in decoded)
