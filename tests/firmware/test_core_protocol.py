"""The firmware core's protocol code against docs/board-protocol.md's golden vectors, and its
decoder against the companion's (payload_ctrl.board.framing) on any bytes."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from payload_ctrl.board.framing import BacaDecoder, encode, encode_frame
from payload_ctrl.board.protocol import COMMAND_IDS, MAX_SEQ
from payload_ctrl.board.reports import InfoReport, RefusalReport, StatusReport
from tests.board.test_protocol import GOLDEN_MESSAGES, VECTORS
from tests.firmware.core import CoreDecoder, encode_info, encode_refusal, encode_status

COMMANDS = ("ping", "park", "magnet grab", "arm command", "info request", "limit")


@pytest.mark.parametrize("name", COMMANDS)
def test_the_core_decodes_every_golden_command(name):
    assert CoreDecoder().feed(VECTORS[name]) == [GOLDEN_MESSAGES[name]]


def test_the_core_encodes_the_golden_status_and_refusal():
    status = GOLDEN_MESSAGES["status"]
    refusal = GOLDEN_MESSAGES["refusal"]
    assert isinstance(status, StatusReport) and isinstance(refusal, RefusalReport)
    assert encode_status(status) == VECTORS["status"]
    assert encode_refusal(refusal.seq, refusal.reason, refusal.detail) == VECTORS["refusal"]
    newer = GOLDEN_MESSAGES["status 1.2.0"]
    assert isinstance(newer, StatusReport)
    assert encode_status(newer) == VECTORS["status 1.2.0"]


def test_the_core_encodes_the_golden_info():
    info = GOLDEN_MESSAGES["info"]
    assert isinstance(info, InfoReport)
    assert encode_info(info) == VECTORS["info"]


def _frames() -> st.SearchStrategy[bytes]:
    """Command frames, some with a wrong size, id or value (kept framed, checksum right)."""
    u16 = st.integers(0, 0xFFFF)
    payload = st.one_of(
        st.builds(lambda *v: bytes(v), *([st.integers(0, 255)] * 15)),
        st.binary(min_size=0, max_size=20),
        st.tuples(st.integers(0, MAX_SEQ + 1), u16, u16, u16, st.integers(0, 1100)).map(
            lambda t: b"".join(x.to_bytes(2, "little") for x in t) + bytes(9)
        ),
        # LIMIT-sized: torque limits around the 205 floor and 1023, speeds around 1023
        st.tuples(
            st.integers(0, MAX_SEQ + 1),
            *[st.sampled_from([0, 1, 204, 205, 1023, 1024])] * 3,
            *[st.sampled_from([0, 9, 1023, 1024])] * 3,
        ).map(lambda t: b"".join(x.to_bytes(2, "little") for x in t)),
    )
    ident = st.sampled_from([*sorted(COMMAND_IDS), 0xB0, 0xB1, 0xB2, 0x00, 0x62])
    return st.builds(encode_frame, ident, payload)


@settings(max_examples=300, derandomize=True, deadline=None)
@given(
    st.lists(
        st.one_of(_frames(), st.binary(max_size=8), st.just(b"b"), st.just(b"b\x03")),
        max_size=12,
    ),
    st.lists(st.tuples(st.integers(0, 400), st.integers(0, 255)), max_size=4),
)
def test_the_core_decoder_and_the_companion_codec_agree_on_any_bytes(parts, flips):
    data = bytearray(b"".join(parts))
    for pos, value in flips:
        if data:
            data[pos % len(data)] = value
    py = BacaDecoder(COMMAND_IDS)
    core = CoreDecoder()
    assert core.feed(bytes(data)) == py.feed(bytes(data))
    c = py.counters
    k = core.counters
    assert (k.frames, k.garbage_bytes, k.bad_checksum, k.unknown_id, k.bad_length, k.bad_value) == (
        c.frames,
        c.garbage_bytes,
        c.bad_checksum,
        c.unknown_id,
        c.bad_length,
        c.bad_value,
    )


def test_golden_commands_survive_garbage_in_the_core():
    data = b"\x00b\x00" + b"".join(VECTORS[n] for n in COMMANDS) + b"\xffb"
    assert CoreDecoder().feed(data) == [GOLDEN_MESSAGES[n] for n in COMMANDS]
    assert encode(GOLDEN_MESSAGES["park"]) == VECTORS["park"]
