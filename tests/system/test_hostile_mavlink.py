"""Hostile MAVLink over the real system: signed replays across a restart, a flood of new
senders, steady senders that fill the peer table, and what is counted.

For the replays the controller runs with a signing key (signing not required: the simulated
vehicle does not sign); a signed ground station talks to its UDP port directly.
"""

from __future__ import annotations

import re
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest

from payload_ctrl.board.protocol import ArmCommand
from tests.mavlink.gcs import Gcs
from tests.mavlink.senders import steady_senders
from tests.system.conftest import MakeSystem
from tests.system.harness import CONFIG_TOML, RunningSystem, wait_for

pytestmark = pytest.mark.slow

KEY = bytes(range(7, 39))
MOVE, PARK = 47100, 47102
ACCEPTED, IN_PROGRESS = 0, 5
PARKED, IDLE = 1, 2
BODY_FRD = 12
STATUS_HZ = 10.0
"""The controller's status rate (the configuration's default)."""


def signed_system(make_system: MakeSystem, folder: Path) -> RunningSystem:
    key = folder / "mavlink.key"
    key.write_text(KEY.hex() + "\n")
    return make_system(config_toml=f'{CONFIG_TOML}\n[mavlink]\nsigning_key_file = "{key}"\n')


def final_result(gcs: Gcs, command: int) -> int:
    return int(gcs.acks(command, timeout=8.0)[-1].result)


@pytest.mark.parametrize("stop", [signal.SIGKILL, signal.SIGTERM], ids=["killed", "stopped"])
def test_a_signed_move_captured_before_a_restart_is_refused_after_it(
    make_system: MakeSystem, tmp_path: Path, stop: int
):
    system = signed_system(make_system, tmp_path)
    obs = system.observer()
    gcs = Gcs(system.companion_port, sysid=240, key=KEY)
    try:
        gcs.heartbeat()
        captured = gcs.command_long(MOVE, (BODY_FRD, 0, 0, 0, 0.05, 0.0, 0.25))
        assert final_result(gcs, MOVE) == ACCEPTED
        gcs.command_long(PARK)
        assert final_result(gcs, PARK) == ACCEPTED

        system.restart_controller(stop)
        restarted = time.time()
        obs.wait_status("the new controller PARKED", lambda s: s.arm_state == PARKED, 10.0)
        gcs.send_raw(captured)
        assert [a.result for a in gcs.acks(MOVE, until_final=False, timeout=1.5)] == []
        counted = obs.wait_status("the replay counted", lambda s: s.link_drop_count >= 1, 3.0)
        assert counted.arm_state == PARKED
        arm_frames = [
            m
            for m in system.commands_sent_between(restarted, time.time())
            if isinstance(m, ArmCommand)
        ]
        assert arm_frames == []
        wait_for(
            "the replay in the log",
            lambda: "1 replayed" in system.controller.stderr(),
            7.0,
            lambda: obs.pump(0.1),
        )

        # the same ground station, taking over the controller's timestamp, is obeyed at once
        gcs.poll(0.5)
        gcs.command_long(MOVE, (BODY_FRD, 0, 0, 0, 0.05, 0.0, 0.25))
        assert final_result(gcs, MOVE) == ACCEPTED
        system.check_alive()
    finally:
        gcs.close()


def test_a_flood_of_20000_new_senders_is_forgotten_and_the_arm_still_answers(
    make_system: MakeSystem,
):
    system = make_system()
    station, obs = system.gcs, system.observer()
    assert station is not None
    controller = ("127.0.0.1", system.companion_port)
    early = [socket.socket(socket.AF_INET, socket.SOCK_DGRAM) for _ in range(20)]
    try:
        for s in early:  # one-shot senders that stay open to see whether they are still answered
            s.setblocking(False)
            s.sendto(b"\x00 one shot", controller)
        obs.fresh_status()
        flood = subprocess.Popen(
            [sys.executable, "-m", "sitl_scripts.flood", "--port", str(system.companion_port),
             "--senders", "20000", "--rate", "8000"],
            stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        during = len(obs.statuses)
        moved = station.run("move", MOVE, (BODY_FRD, 0, 0, 0, 0.05, 0.0, 0.25))
        assert moved is not None and moved.result == ACCEPTED
        out, _ = flood.communicate(timeout=60)
        assert out.startswith("SENT 20000"), out
        obs.pump(0.5)
        assert len(obs.statuses) > during  # the status stream went on through the flood
        parked = station.run("park", PARK, ())
        assert parked is not None and parked.result == ACCEPTED
        obs.wait_status("PARKED", lambda st: st.arm_state == PARKED, 5.0)

        for s in early:  # what reached them until now, then a second of the 10 Hz status
            _drain(s)
        obs.pump(1.0)
        assert [s for s in early if _drain(s)] == []
        system.check_alive()
    finally:
        for s in early:
            s.close()
    system.controller.stop()
    lines = [ln for ln in system.controller.stderr().splitlines() if "UDP peers:" in ln]
    peers = re.search(r"UDP peers: (\d+) in the table, (\d+) new, (\d+) known", lines[-1])
    assert peers is not None, lines[-1]
    in_table, new, known = (int(g) for g in peers.groups())
    assert new + known > 5000, lines[-1]  # the flood was heard
    assert in_table <= 32 + 16


def _drain(sock: socket.socket) -> int:
    """Datagrams waiting on ``sock`` (read and dropped)."""
    n = 0
    while True:
        try:
            sock.recv(65535)
        except BlockingIOError:
            return n
        n += 1


@pytest.mark.parametrize("own_hosts", [False, True], ids=["two_hosts", "a_host_each"])
def test_a_ground_station_joining_a_full_peer_table_gets_every_answer(
    make_system: MakeSystem, own_hosts: bool
):
    """40 valid senders and 24 garbage senders that keep talking fill the peer table; a ground
    station that joins then gets the final ACK of each command (its address kept while the
    command runs). When the senders come from two hosts (their shares of the table used up) it
    also hears the status at its rate."""
    system = make_system()
    gcs = Gcs(system.companion_port, sysid=245)
    commands = [(MOVE, (BODY_FRD, 0, 0, 0, 0.05, 0.0, 0.25)), (PARK, ())] * 2
    commands.append(commands[0])
    try:
        with steady_senders(system.companion_port, own_hosts):
            time.sleep(2.0)  # the table is full of them
            joined = time.monotonic()
            gcs.heartbeat()
            finals = [_final_or_none(gcs, command, params) for command, params in commands]
            heard_s = time.monotonic() - joined
        statuses = sum(m.get_type() == "PAYLOAD_ARM_STATUS" for m in gcs.seen)
        assert finals == [ACCEPTED] * len(commands)
        if not own_hosts:
            assert statuses >= 0.8 * STATUS_HZ * heard_s, f"{statuses} in {heard_s:.1f} s"
        system.check_alive()
    finally:
        gcs.close()


def _final_or_none(gcs: Gcs, command: int, params: tuple[float, ...]) -> int | None:
    """Send ``command`` once and wait up to 10 s for its final ACK, with a heartbeat every
    second as a ground station sends; None when none came."""
    gcs.command_long(command, params)
    deadline = time.monotonic() + 10.0
    next_heartbeat = time.monotonic() + 1.0
    while time.monotonic() < deadline:
        if time.monotonic() >= next_heartbeat:
            gcs.heartbeat()
            next_heartbeat += 1.0
        for msg in gcs.poll(0.05):
            final = msg.get_type() == "COMMAND_ACK" and msg.result != IN_PROGRESS
            if final and msg.command == command:
                return int(msg.result)
    return None
