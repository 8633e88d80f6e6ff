"""What the capture script's ground station reads from the arm's standard mirror."""

from __future__ import annotations

from typing import Any

from pymavlink.dialects.v20 import common as mavlink2

from payload_ctrl.mavlink.status import StatusFlags
from sitl_scripts.capture_mission import MissionWatch

ARM = (1, 169)


def heard(watch: MissionWatch, msg: Any, src: tuple[int, int]) -> None:
    """``msg`` as it arrives from ``src``: packed, parsed back, observed."""
    sender = mavlink2.MAVLink(None, srcSystem=src[0], srcComponent=src[1])
    parser = mavlink2.MAVLink(None)
    decoded = parser.parse_char(msg.pack(sender))
    assert decoded is not None
    watch._observe(decoded)


def pc_flags(value: int) -> Any:
    return mavlink2.MAVLink_named_value_int_message(1000, b"PC_FLAGS", value)


def test_a_missed_grab_is_read_from_pc_flags_and_only_while_it_shows():
    watch = MissionWatch("udpin:127.0.0.1:0", sysid=1)
    try:
        heard(watch, mavlink2.MAVLink_heartbeat_message(48, 8, 0, 0, 4, 3), ARM)
        assert watch.target == ARM
        watch.current = 5
        heard(watch, pc_flags(int(StatusFlags.BOARD_LINK_OK)), ARM)
        assert watch.missed_at is None
        heard(watch, pc_flags(int(StatusFlags.BOARD_LINK_OK | StatusFlags.GRAB_MISSED)), ARM)
        assert watch.missed_at == 5, "the grab item during which the magnet came on beside it"
        watch.missed_at = None  # the script's release and new grab
        heard(watch, mavlink2.MAVLink_statustext_message(6, b"grab missed: an old text"), ARM)
        assert watch.missed_at is None, "only the flag says the magnet is on beside the object"
        heard(watch, pc_flags(int(StatusFlags.GRAB_MISSED)), (2, 169))
        assert watch.missed_at is None, "another system's arm"
    finally:
        watch.link.close()
