"""What the capture script's ground station reads from the arm's standard mirror."""

from __future__ import annotations

import socket
import threading
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from payload_ctrl.mavlink.status import StatusFlags
from sitl_scripts.capture_mission import CaptureError, MissionWatch, move_on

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


def test_moving_the_mission_on_is_sent_again_until_mission_current_shows_it():
    vehicle = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    vehicle.bind(("127.0.0.1", 0))
    vehicle.settimeout(2.0)
    watch = MissionWatch(f"udpout:127.0.0.1:{vehicle.getsockname()[1]}", sysid=1)
    sender = mavlink2.MAVLink(None, srcSystem=1, srcComponent=1)
    asked: list[int] = []

    def autopilot() -> None:  # the first MISSION_SET_CURRENT is lost, the second answered
        parser = mavlink2.MAVLink(None)
        while len(asked) < 2:
            data, peer = vehicle.recvfrom(2048)
            for msg in parser.parse_buffer(data) or []:
                if msg.get_type() == "MISSION_SET_CURRENT":
                    asked.append(msg.seq)
        current = mavlink2.MAVLink_mission_current_message(asked[-1], 9)
        vehicle.sendto(current.pack(sender), peer)

    answering = threading.Thread(target=autopilot)
    try:
        watch.current = 4
        answering.start()
        move_on(watch, 4, tries=3, wait_s=0.3)
        assert (asked, watch.current) == ([5, 5], 5)
        with pytest.raises(CaptureError, match="did not move the mission on from item 5"):
            move_on(watch, 5, tries=2, wait_s=0.1)  # nobody answers now
    finally:
        answering.join()
        watch.link.close()
        vehicle.close()
