"""What the capture script's ground station reads from the arm's standard mirror, and how it
judges a DO_GRIPPER whose answer did not come by it."""

from __future__ import annotations

import math
import socket
import threading
import time
from collections.abc import Callable
from typing import Any

import pytest
from pymavlink.dialects.v20 import common as mavlink2

from payload_ctrl.core.events import Refusal
from payload_ctrl.mavlink.status import PayloadStatusFlags
from sitl_scripts import capture_mission
from sitl_scripts.capture_mission import CaptureError, MissionWatch, move_on
from tests.sitl.loopback import LoopbackPeer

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
        heard(watch, pc_flags(int(PayloadStatusFlags.BOARD_LINK_OK)), ARM)
        assert watch.missed_at is None
        heard(
            watch,
            pc_flags(int(PayloadStatusFlags.BOARD_LINK_OK | PayloadStatusFlags.GRAB_MISSED)),
            ARM,
        )
        assert watch.missed_at == 5, "the grab item during which the magnet came on beside it"
        watch.missed_at = None  # the script's release and new grab
        heard(watch, mavlink2.MAVLink_statustext_message(6, b"grab missed: an old text"), ARM)
        assert watch.missed_at is None, "only the flag says the magnet is on beside the object"
        heard(watch, pc_flags(int(PayloadStatusFlags.GRAB_MISSED)), (2, 169))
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


MAGNET_OFF, MAGNETISING, MAGNET_ON, DEMAGNETISING = 0, 1, 2, 3  # PAYLOAD_MAGNET_STATE
HOLDING = 4  # PAYLOAD_ARM_STATE
Script = Callable[[float | None], tuple[int, int]]
"""Seconds since the first DO_GRIPPER (None: none yet) -> (magnet state, PC_FLAGS)."""


class SilentArm(LoopbackPeer):
    """An arm on a loopback UDP socket whose DO_GRIPPER answers are all lost: it mirrors
    PC_STATE (HOLDING, the magnet of ``script``) and PC_FLAGS at 20 Hz, never a COMMAND_ACK of
    its own; the first ``stale`` DO_GRIPPER sends meet an ACCEPTED at once (late answers to an
    earlier one)."""

    def __init__(self, script: Script, stale: int = 0) -> None:
        super().__init__(0.02)
        self.script = script
        self.stale = stale
        self.actions: list[float] = []
        """param 2 of every DO_GRIPPER received."""

    def _run(self) -> None:
        parser = mavlink2.MAVLink(None)
        sender = mavlink2.MAVLink(None, srcSystem=ARM[0], srcComponent=ARM[1])
        peer = None
        first: float | None = None
        due = 0.0
        while not self._stop.is_set():
            try:
                data, peer = self.sock.recvfrom(2048)
                for msg in parser.parse_buffer(data) or []:
                    if msg.get_type() == "COMMAND_LONG" and msg.command == 211:
                        first = first or time.monotonic()
                        self.actions.append(msg.param2)
                        if len(self.actions) <= self.stale:
                            ack = mavlink2.MAVLink_command_ack_message(211, 0, 0, 0, 255, 190)
                            self.sock.sendto(ack.pack(sender), peer)
            except TimeoutError:
                pass
            now = time.monotonic()
            if peer is None or now < due:
                continue
            due = now + 0.05
            magnet, flags = self.script(None if first is None else now - first)
            ms = int(now * 1000) & 0xFFFFFFFF
            for name, value in ((b"PC_STATE", HOLDING | magnet << 8), (b"PC_FLAGS", flags)):
                msg = mavlink2.MAVLink_named_value_int_message(ms, name, value)
                self.sock.sendto(msg.pack(sender), peer)


def watching(arm: SilentArm) -> MissionWatch:
    watch = MissionWatch(arm.url, sysid=1)
    watch.target = ARM
    watch.ack_wait_s = 0.1  # four sends unanswered in 0.4 s
    return watch


def magnet_after(switch_s: float, then: int, flags: int = 0) -> Script:
    """MAGNETISING from the command for ``switch_s``, then ``then`` (OFF before the command)."""
    return lambda t: (
        (MAGNET_OFF, 0) if t is None else (MAGNETISING, 0) if t < switch_s else (then, flags)
    )


def judged(watch: MissionWatch) -> list[dict[str, Any]]:
    return [e.detail for e in watch.timeline if e.what == "judged"]


def test_a_grab_whose_answer_is_lost_is_done_when_the_mirror_shows_the_magnet_on():
    with SilentArm(magnet_after(1.2, MAGNET_ON)) as arm:
        watch = watching(arm)
        try:
            started = time.monotonic()
            assert watch.gripper("grab", 1.0) == 0  # as if ACCEPTED
            assert time.monotonic() - started >= 1.2, "waited while it was magnetising"
            assert arm.actions == [1.0] * 4
            (verdict,) = judged(watch)
            assert (verdict["magnet"], verdict["result"]) == ("ON", "ACCEPTED")
        finally:
            watch.link.close()


@pytest.mark.parametrize(
    ("then", "flags", "param2"),
    [
        (MAGNET_ON, int(PayloadStatusFlags.GRAB_MISSED), Refusal.MISSED),
        (MAGNET_OFF, 0, Refusal.NONE),
    ],
    ids=["grab missed", "magnet off"],
)
def test_a_grab_whose_answer_is_lost_failed_when_the_mirror_shows_it_missed_or_off(
    then, flags, param2
):
    with SilentArm(magnet_after(0.3, then, flags)) as arm:
        watch = watching(arm)
        try:
            assert watch.gripper("grab", 1.0) == 4  # as if FAILED: the script asks again
            assert watch.last_result_param2 == param2  # MISSED: asked again, the magnet on
        finally:
            watch.link.close()


def test_a_magnet_that_never_settles_is_waited_for_a_bounded_time(monkeypatch):
    monkeypatch.setattr(capture_mission, "SWITCHING_WAIT_S", 0.5)
    with SilentArm(magnet_after(math.inf, MAGNET_ON)) as arm:
        watch = watching(arm)
        try:
            started = time.monotonic()
            assert watch.gripper("grab", 1.0) == 4
            assert time.monotonic() - started < 0.4 + 0.5 + 0.5
            assert judged(watch)[0]["magnet"] == "MAGNETISING"
        finally:
            watch.link.close()


def test_a_release_whose_answer_is_lost_is_done_when_the_mirror_shows_the_magnet_off():
    with SilentArm(lambda t: (MAGNET_ON, 0) if t is None or t < 0.2 else (MAGNET_OFF, 0)) as arm:
        watch = watching(arm)
        try:
            assert watch.gripper("release", 0.0) == 0
            assert arm.actions == [0.0] * 4
        finally:
            watch.link.close()


def test_an_accepted_the_magnet_does_not_show_is_a_late_answer_and_the_release_is_asked_again():
    # the grab before's answers come late, into the release's wait: the magnet still ON

    def script(t: float | None) -> tuple[int, int]:
        if t is None or t < 0.6:
            return MAGNET_ON, 0
        return (DEMAGNETISING if t < 1.2 else MAGNET_OFF), 0

    with SilentArm(script, stale=2) as arm:
        watch = watching(arm)
        try:
            assert watch.gripper("release", 0.0) == 0
            stale = [e.detail["magnet"] for e in watch.timeline if e.what == "stale answer"]
            assert len(stale) == 2 and "OFF" not in stale
            (verdict,) = judged(watch)
            assert (verdict["why"], verdict["magnet"]) == ("no answer came", "OFF")
        finally:
            watch.link.close()
