"""The frame-size edges of docs/board-protocol.md, written as numbers (not as MAX_SIZE).

``size`` must be 1..64: a ``'b'`` followed by 64 starts a candidate frame (67 bytes long); one
followed by 65 (or 0) is line noise, the ``'b'`` is skipped and counted as garbage.
"""

import pytest

from payload_ctrl.board.framing import (
    START_BYTE,
    BacaDecoder,
    DropReason,
    Rejected,
    encode,
    encode_frame,
)
from payload_ctrl.board.protocol import COMMAND_IDS, REPORT_IDS, Ping
from payload_ctrl.errors import InvalidInputError

PING = encode(Ping())
UNUSED_ID = 0xC7


def _frame_of_size(size: int, msg_id: int = UNUSED_ID) -> bytes:
    """A frame with a right checksum whose size byte is ``size`` (any value 0..255)."""
    head = bytes((START_BYTE, size, msg_id)) + bytes(range(1, size))
    return head + bytes((sum(head) & 0xFF,))


def test_size_64_starts_a_frame_and_waits_for_all_67_bytes():
    frame = _frame_of_size(64)
    assert len(frame) == 67
    dec = BacaDecoder(COMMAND_IDS)
    assert dec.feed(frame[:66]) == []
    assert dec.pending == 66  # it waits for the last byte
    assert dec.feed(frame[66:]) == [Rejected(DropReason.UNKNOWN_ID, UNUSED_ID)]
    assert dec.counters.unknown_id == 1
    assert dec.counters.garbage_bytes == 0
    assert dec.pending == 0


def test_size_64_with_a_bad_checksum_is_a_false_start_and_the_frame_after_it_is_found():
    frame = bytearray(_frame_of_size(64))
    frame[-1] ^= 0xFF
    dec = BacaDecoder(COMMAND_IDS)
    out = dec.feed(bytes(frame) + PING)
    assert out[0] == Rejected(DropReason.BAD_CHECKSUM, UNUSED_ID)
    assert out[-1] == Ping()
    assert dec.counters.bad_checksum == 1


@pytest.mark.parametrize("size", [0, 65, 66, 255])
def test_size_0_or_above_64_is_garbage_and_the_next_frame_decodes_at_once(size):
    dec = BacaDecoder(COMMAND_IDS)
    assert dec.feed(bytes((START_BYTE, size)) + PING) == [Ping()]
    assert dec.counters.garbage_bytes == 2  # the 'b' and the size byte
    assert dec.counters.dropped == 0
    assert dec.pending == 0


def test_a_65_byte_frame_with_a_right_checksum_is_still_garbage():
    dec = BacaDecoder(REPORT_IDS)
    frame = _frame_of_size(65)
    out = dec.feed(frame)
    assert all(isinstance(m, Rejected) for m in out)
    assert dec.counters.garbage_bytes >= 2
    assert dec.pending < len(frame)


def test_size_1_is_the_smallest_frame():
    dec = BacaDecoder(COMMAND_IDS)
    assert dec.feed(_frame_of_size(1, 0xA3)) == [Ping()]


def test_the_encoder_frames_sizes_up_to_64_only():
    assert encode_frame(UNUSED_ID, bytes(63))[1] == 64
    with pytest.raises(InvalidInputError):
        encode_frame(UNUSED_ID, bytes(64))
    with pytest.raises(InvalidInputError):
        encode_frame(0x100, b"")
