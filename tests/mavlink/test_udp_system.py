"""The component in its own process, a ground station over real UDP on 127.0.0.1.

The component process is ``tests/mavlink/harness.py`` (its stand-in core's answers are listed
there: a move takes 10 ticks of 20 ms, |target| > 0.5 m is out of reach, ...).
"""

from __future__ import annotations

import itertools
import os
import random
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from payload_ctrl.mavlink.signing import load_timestamp
from tests.mavlink.gcs import NAN, Gcs

pytestmark = pytest.mark.slow

ROOT = Path(__file__).resolve().parents[2]
MOVE, HOLD, PARK, STOP, CONTROL = 47100, 47101, 47102, 47103, 47104
GRIPPER, REQUEST_MESSAGE = 211, 512
ACCEPTED, TEMP_REJECTED, DENIED, UNSUPPORTED, FAILED, IN_PROGRESS = 0, 1, 2, 3, 4, 5
NOT_IN_CONTROL = 2  # DENIED on the wire; the reason is in result_param2
_sysids = itertools.count(200)


class Proc:
    """A helper process that prints ``READY <port>`` and stops when its stdin closes."""

    def __init__(self, module: str, *args: str) -> None:
        self.popen = subprocess.Popen(
            [sys.executable, "-m", module, *args],
            cwd=ROOT,
            stdin=subprocess.PIPE,
            stdout=subprocess.PIPE,
            text=True,
            env={**os.environ, "PYTHONPATH": str(ROOT)},
        )
        assert self.popen.stdout is not None
        line = self.popen.stdout.readline()
        assert line.startswith("READY"), line
        self.port = int(line.split()[1])

    def stop(self) -> str:
        assert self.popen.stdin is not None and self.popen.stdout is not None
        self.popen.stdin.close()
        try:
            self.popen.wait(5)
        except subprocess.TimeoutExpired:
            self.popen.kill()
            self.popen.wait()
        return self.popen.stdout.read()


def harness_proc(*args: str) -> Proc:
    return Proc("tests.mavlink.harness", "--url", "udpin:127.0.0.1:0", *args)


@pytest.fixture(scope="module")
def harness(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Proc]:
    params = tmp_path_factory.mktemp("params") / "params.json"
    proc = harness_proc("--params", str(params))
    yield proc
    proc.stop()


@pytest.fixture
def gcs(harness: Proc) -> Iterator[Gcs]:
    g = Gcs(harness.port, sysid=next(_sysids))
    g.heartbeat()
    yield g
    g.close()


def results(acks: list[Any]) -> list[int]:
    return [a.result for a in acks]


def texts_seen(g: Gcs) -> list[str]:
    return [m.text for m in g.seen if m.get_type() == "STATUSTEXT"]


POINT = (0.2, 0.0, 0.1)


# ---------------------------------------------------------------- identity


def test_heartbeat_and_discovery(gcs: Gcs) -> None:
    beat = gcs.wait(lambda m: m.get_type() == "HEARTBEAT", timeout=2.5)
    assert (beat.get_srcSystem(), beat.get_srcComponent()) == (1, 50)
    assert (beat.type, beat.autopilot) == (48, 8)
    # BOOT (1) until the core's first status, then STANDBY / ACTIVE from the arm state
    assert beat.system_status in (1, 3, 4)
    gcs.wait(lambda m: m.get_type() == "HEARTBEAT" and m.system_status in (3, 4), timeout=2.5)
    status = gcs.wait(lambda m: m.get_type() == "PAYLOAD_ARM_STATUS")
    assert status.joints == pytest.approx([0.0, 0.5, -0.5])


def test_request_message_acked_then_sent(gcs: Gcs) -> None:
    gcs.command_long(REQUEST_MESSAGE, (54101,))
    assert results(gcs.acks(REQUEST_MESSAGE)) == [ACCEPTED]
    gcs.wait(lambda m: m.get_type() == "PAYLOAD_ARM_STATUS", timeout=0.5)
    gcs.command_long(REQUEST_MESSAGE, (9999,))
    assert results(gcs.acks(REQUEST_MESSAGE)) == [DENIED]


def test_status_rate_and_standard_mirror(gcs: Gcs) -> None:
    got = gcs.poll(0.5)
    status = [m for m in got if m.get_type() == "PAYLOAD_ARM_STATUS"]
    assert 2 <= len(status) <= 8  # 10 Hz (loose: the machine may be busy)
    named = {m.name: m.value for m in got if m.get_type() == "NAMED_VALUE_INT"}
    assert named["PC_FLAGS"] & 0b11 == 0b11  # board link and attitude OK (stand-in)
    vectors = {m.name: (m.x, m.y, m.z) for m in got if m.get_type() == "DEBUG_VECT"}
    assert vectors["PC_JOINTS"] == pytest.approx((0.0, 0.5, -0.5))


# ---------------------------------------------------------------- commands and ACKs


def test_move_in_progress_with_progress_then_accepted(gcs: Gcs) -> None:
    gcs.command_long(MOVE, (12, 0, 0, 0, *POINT))
    acks = gcs.acks(MOVE)
    assert results(acks)[-1] == ACCEPTED
    progress = [a.progress for a in acks if a.result == IN_PROGRESS]
    assert progress[0] == 0 and len(progress) >= 2 and progress == sorted(progress)


def test_move_by_command_int_in_the_level_frame(gcs: Gcs) -> None:
    gcs.command_int(MOVE, 20, (0, 1, 0, 0), 2000, 0, 0.1)
    assert results(gcs.acks(MOVE))[-1] == ACCEPTED


def test_retry_is_answered_and_never_runs_twice(gcs: Gcs) -> None:
    gcs.command_long(HOLD, (12, 0, 0, 0, *POINT))
    assert results(gcs.acks(HOLD, until_final=False)) == [IN_PROGRESS]
    gcs.command_long(HOLD, (12, 0, 0, 0, *POINT), confirmation=1)
    assert results(gcs.acks(HOLD))[-1] == ACCEPTED
    gcs.command_long(HOLD, (12, 0, 0, 0, *POINT), confirmation=2)  # e.g. the ACCEPTED was lost
    assert results(gcs.acks(HOLD)) == [ACCEPTED]
    gcs.poll(0.1)
    assert sum(t.startswith("core: MOVE") for t in texts_seen(gcs)) == 1  # ran once


def test_a_repeat_of_the_running_command_is_a_retransmission(gcs: Gcs, harness: Proc) -> None:
    parks_before = sum(t.startswith("core: PARK") for t in texts_seen(gcs))
    gcs.command_long(PARK)
    gcs.command_long(PARK)  # confirmation 0, as MAVSDK re-sends an unanswered command
    answers = results(gcs.acks(PARK))
    assert answers[-1] == ACCEPTED and set(answers[:-1]) == {IN_PROGRESS}
    gcs.poll(0.1)
    assert sum(t.startswith("core: PARK") for t in texts_seen(gcs)) == parks_before + 1


def test_another_command_of_the_kind_while_one_runs_is_rejected(gcs: Gcs, harness: Proc) -> None:
    gcs.command_long(MOVE, (12, 0, 0, 0, *POINT))
    gcs.command_long(MOVE, (12, 0, 0, 0, 0.1, 0.1, 0.1))  # a different move, same sender
    first_final = results(gcs.acks(MOVE))  # up to the first final answer: the rejection
    assert first_final[-1] == TEMP_REJECTED and set(first_final[:-1]) <= {IN_PROGRESS}
    assert results(gcs.acks(MOVE))[-1] == ACCEPTED
    other = Gcs(harness.port, sysid=next(_sysids))
    gcs.command_long(MOVE, (12, 0, 0, 0, *POINT))
    other.command_long(MOVE, (12, 0, 0, 0, 0.1, 0.1, 0.1))  # the core is busy
    assert results(other.acks(MOVE)) == [TEMP_REJECTED]
    assert results(gcs.acks(MOVE))[-1] == ACCEPTED
    other.close()


@pytest.mark.parametrize(
    ("params", "why"),
    [
        ((12, 0, 0, 0, NAN, 0.0, 0.1), "x is nan"),
        ((7, 0, 0, 0, *POINT), "unknown frame 7"),
        ((12, 5, 0, 0, *POINT), "magnet action 5: keep 0, grab 1, release 3"),
        ((12, 0, 0, 0, 0.6, 0.0, 0.3), "out of reach"),  # refused by the core
    ],
)
def test_bad_parameters_denied_with_a_statustext(
    gcs: Gcs, params: tuple[float, ...], why: str
) -> None:
    gcs.command_long(MOVE, params)
    (ack,) = gcs.acks(MOVE)
    assert ack.result == DENIED and ack.result_param2 > 0
    gcs.poll(0.05)
    assert f"MOVE: {why}" in texts_seen(gcs)


def test_unset_parameters_as_nan_like_mavsdk(gcs: Gcs) -> None:
    gcs.command_long(MOVE, (NAN, NAN, NAN, NAN, *POINT))
    assert results(gcs.acks(MOVE))[-1] == ACCEPTED


def test_stop_fails_the_running_move(gcs: Gcs) -> None:
    gcs.command_long(MOVE, (12, 0, 0, 0, *POINT))
    assert results(gcs.acks(MOVE, until_final=False)) == [IN_PROGRESS]
    gcs.command_long(STOP)
    assert results(gcs.acks(STOP)) == [ACCEPTED]
    move_acks = [m for m in gcs.seen if m.get_type() == "COMMAND_ACK" and m.command == MOVE]
    assert move_acks[-1].result == FAILED  # sent just before the STOP's own ACK
    gcs.poll(0.05)
    assert "MOVE: stopped" in texts_seen(gcs)


def test_unknown_command_unsupported_broadcast_and_foreign_ignored(gcs: Gcs) -> None:
    gcs.command_long(31999)
    assert results(gcs.acks(31999)) == [UNSUPPORTED]
    gcs.command_long(31999, target=(1, 0))
    gcs.command_long(MOVE, (12, 0, 0, 0, *POINT), target=(1, 51))
    gcs.command_long(MOVE, (12, 0, 0, 0, *POINT), target=(2, 50))
    assert gcs.acks(31999, until_final=False, timeout=0.3) == []
    assert gcs.acks(MOVE, until_final=False, timeout=0.05) == []


def test_do_gripper_for_our_compid_all_and_instance(gcs: Gcs) -> None:
    for gripper, target, action in ((50, 50, 1), (0, 0, 0), (1, 0, 1), (NAN, 50, 2)):
        gcs.command_long(GRIPPER, (gripper, action), target=(1, target))
        acks = gcs.acks(GRIPPER)
        assert results(acks) == [ACCEPTED], gripper  # gripper_ack "final": no IN_PROGRESS
    gcs.command_long(GRIPPER, (2, 1), target=(1, 0))  # gripper 2: an autopilot's
    assert gcs.acks(GRIPPER, until_final=False, timeout=0.3) == []
    gcs.command_long(GRIPPER, (50, NAN))
    assert results(gcs.acks(GRIPPER)) == [DENIED]


def test_control_lock(gcs: Gcs, harness: Proc) -> None:
    other = Gcs(harness.port, sysid=next(_sysids))
    try:
        gcs.command_long(CONTROL, (1,))
        assert results(gcs.acks(CONTROL)) == [ACCEPTED]
        status = gcs.wait(lambda m: m.get_type() == "PAYLOAD_ARM_STATUS" and m.controller_sysid)
        assert (status.controller_sysid, status.controller_compid) == (gcs.mav.srcSystem, 190)
        other.command_long(MOVE, (12, 0, 0, 0, *POINT))
        assert results(other.acks(MOVE)) == [NOT_IN_CONTROL]
        other.command_long(GRIPPER, (50, 0))
        assert results(other.acks(GRIPPER)) == [NOT_IN_CONTROL]
        other.command_long(STOP)
        assert results(other.acks(STOP)) == [ACCEPTED]  # stopping is for anyone
        other.command_long(CONTROL, (1,))
        assert results(other.acks(CONTROL)) == [TEMP_REJECTED]
        other.command_long(CONTROL, (1, 1))
        assert results(other.acks(CONTROL)) == [ACCEPTED]
        gcs.command_long(MOVE, (12, 0, 0, 0, *POINT))
        assert results(gcs.acks(MOVE)) == [NOT_IN_CONTROL]
    finally:
        other.command_long(CONTROL, (2,))
        assert results(other.acks(CONTROL)) == [ACCEPTED]
        other.close()


# ---------------------------------------------------------------- targets, parameters


def test_targets_refusals_counted_in_the_status(gcs: Gcs) -> None:
    before = gcs.wait(lambda m: m.get_type() == "PAYLOAD_ARM_STATUS").refusal_count
    gcs.send(gcs.mav.payload_arm_target_encode(0, 1, 50, 12, 0.15, 0.05, 0.12, NAN, NAN, NAN))
    goal = gcs.wait(lambda m: m.get_type() == "PAYLOAD_ARM_STATUS" and m.joints_goal[0] > 0.1)
    assert goal.joints_goal == pytest.approx([0.15, 0.05, 0.12])  # the stand-in echoes it
    gcs.send(gcs.mav.payload_arm_target_encode(0, 1, 50, 3, 0.1, 0.0, 0.1, NAN, NAN, NAN))
    gcs.send(gcs.mav.payload_arm_target_encode(0, 1, 50, 12, 0.1, 0.0, -0.1, NAN, NAN, NAN))
    after = gcs.wait(
        lambda m: m.get_type() == "PAYLOAD_ARM_STATUS" and m.refusal_count >= before + 2
    )
    assert after.last_refusal == 6  # WORK_REGION, from the stand-in core
    assert "target refused: unknown frame 3" in texts_seen(gcs)


def param_list(g: Gcs, target: int = 0) -> dict[str, Any]:
    g.send(g.mav.param_request_list_encode(1, target))
    values: dict[str, Any] = {}
    deadline = time.monotonic() + 2.0
    while time.monotonic() < deadline:
        for m in g.poll(0.05):
            if m.get_type() == "PARAM_VALUE":
                values[m.param_id] = m
        if values and len(values) == next(iter(values.values())).param_count:
            return values
    raise AssertionError(f"incomplete parameter list: {sorted(values)}")


def param_set(g: Gcs, name: str, value: float, target: int = 50) -> Any:
    g.send(g.mav.param_set_encode(1, target, name.encode(), value, 9))
    return g.wait(lambda m: m.get_type() == "PARAM_VALUE" and m.param_id == name)


def test_params_listed_read_set_refused_and_persisted(tmp_path: Path) -> None:
    store = tmp_path / "params.json"
    proc = harness_proc("--params", str(store))
    g = Gcs(proc.port, sysid=next(_sysids))
    try:
        values = param_list(g, target=0)  # QGC asks compid 0
        assert sorted(v.param_index for v in values.values()) == list(range(len(values)))
        compid = values["MAV_COMPID"]  # no autopilot heard: bytewise, the int32's bits
        assert struct.pack("<f", compid.param_value) == struct.pack("<i", 50)
        assert compid.param_type == 6
        g.send(g.mav.param_request_read_encode(1, 50, b"ARM_A1_M", -1))
        assert g.wait(lambda m: m.get_type() == "PARAM_VALUE").param_value == pytest.approx(0.1)
        assert param_set(g, "ARM_A1_M", 0.2).param_value == pytest.approx(0.2)
        refused = param_set(g, "ARM_A1_M", 3.0, target=0)
        assert refused.param_value == pytest.approx(0.2)  # the kept value
        g.poll(0.05)
        assert "ARM_A1_M: must be 0.05..0.5" in texts_seen(g)
    finally:
        g.close()
        proc.stop()
    proc = harness_proc("--params", str(store))  # restart: the set value is back
    g = Gcs(proc.port, sysid=next(_sysids))
    try:
        assert param_list(g, target=50)["ARM_A1_M"].param_value == pytest.approx(0.2)
    finally:
        g.close()
        proc.stop()


# ---------------------------------------------------------------- robustness


def test_flood_of_random_and_corrupt_bytes_is_counted_and_harmless(gcs: Gcs) -> None:
    before = gcs.wait(lambda m: m.get_type() == "PAYLOAD_ARM_STATUS").link_drop_count
    rng = random.Random(7)
    good = bytes(gcs.mav.command_long_encode(1, 50, MOVE, 0, 12, 0, 0, 0, *POINT).pack(gcs.mav))
    corrupt = 0
    for i in range(300):
        if i % 3 == 0:
            bad = bytearray(good)
            bad[rng.randrange(10, len(bad))] ^= 1 + rng.randrange(255)
            gcs.send_raw(bytes(bad))
            corrupt += 1
        else:
            gcs.send_raw(bytes(rng.randrange(256) for _ in range(rng.randrange(1, 300))))
    assert gcs.acks(MOVE, until_final=False, timeout=0.3) == []  # nothing ran
    after = gcs.wait(
        lambda m: m.get_type() == "PAYLOAD_ARM_STATUS" and m.link_drop_count >= before + corrupt
    )
    assert after.link_drop_count >= before + corrupt
    gcs.command_long(MOVE, (12, 0, 0, 0, *POINT))  # and the link still works
    assert results(gcs.acks(MOVE))[-1] == ACCEPTED


def test_sysid_latches_to_the_single_autopilot() -> None:
    proc = harness_proc("--latch-window", "0.2")
    autopilot = Gcs(proc.port, sysid=7, compid=1)
    try:
        autopilot.heartbeat(mav_type=2, autopilot=3)  # a quadrotor running ArduPilot
        beat = autopilot.wait(
            lambda m: m.get_type() == "HEARTBEAT" and m.get_srcSystem() == 7, timeout=2.5
        )
        assert beat.get_srcComponent() == 50
        for msg_id in (30, 32):  # then it asks the autopilot for attitude and position
            ask = autopilot.wait(lambda m: m.get_type() == "COMMAND_LONG" and m.command == 511)
            assert (ask.target_system, ask.target_component, ask.param1) == (7, 1, msg_id)
            autopilot.send(autopilot.mav.command_ack_encode(511, 0, 0, 0, 7, 50))
        autopilot.command_long(PARK, target=(7, 50))
        assert results(autopilot.acks(PARK))[-1] == ACCEPTED
    finally:
        autopilot.close()
        proc.stop()


# ---------------------------------------------------------------- signing


KEY = bytes(range(100, 132))


def test_signing_accepted_refused_replay_refused_timestamp_persisted(tmp_path: Path) -> None:
    key_file = tmp_path / "mavlink.key"
    key_file.write_text(KEY.hex() + "\n")
    proc = harness_proc("--key", str(key_file), "--required")
    signed = Gcs(proc.port, sysid=next(_sysids), key=KEY)
    unsigned = Gcs(proc.port, sysid=next(_sysids))
    forger = Gcs(proc.port, sysid=next(_sysids), key=bytes(32))
    try:
        signed.heartbeat()  # a UDP server answers the peers it has heard
        status = signed.wait(lambda m: m.get_type() == "PAYLOAD_ARM_STATUS")
        assert status._signed and status.flags & 128  # signed, and SIGNING_REQUIRED reported
        before = status.link_drop_count
        packet = signed.command_long(MOVE, (12, 0, 0, 0, *POINT))
        assert results(signed.acks(MOVE))[-1] == ACCEPTED
        signed.send_raw(packet)  # a replay: refused, nothing runs
        unsigned.command_long(PARK)
        forger.command_long(PARK)
        assert signed.acks(MOVE, until_final=False, timeout=0.3) == []
        assert unsigned.acks(PARK, until_final=False, timeout=0.05) == []
        assert forger.acks(PARK, until_final=False, timeout=0.05) == []
        after = signed.wait(
            lambda m: m.get_type() == "PAYLOAD_ARM_STATUS" and m.link_drop_count >= before + 3
        )
        assert after.link_drop_count == before + 3
        last_seen = after._msgbuf[-12:-6]
    finally:
        for g in (signed, unsigned, forger):
            g.close()
        proc.stop()
    seen_timestamp = int.from_bytes(bytes(last_seen), "little")
    assert load_timestamp(key_file) >= seen_timestamp


# ---------------------------------------------------------------- through an autopilot


def test_every_user_function_works_through_a_relay_that_drops_unknown_messages(
    tmp_path: Path,
) -> None:
    proc = harness_proc("--params", str(tmp_path / "params.json"))
    relay = Proc("tests.mavlink.relay", "--to", str(proc.port))
    g = Gcs(relay.port, sysid=next(_sysids))
    try:
        g.heartbeat()
        g.wait(lambda m: m.get_type() == "HEARTBEAT" and m.get_srcComponent() == 50, timeout=2.5)
        g.command_long(CONTROL, (1,))
        assert results(g.acks(CONTROL)) == [ACCEPTED]
        g.command_long(MOVE, (12, 1, 0, 0, *POINT))
        assert results(g.acks(MOVE))[-1] == ACCEPTED
        g.command_int(HOLD, 20, (0, 0, 0, 0), 2000, 0, 0.1)
        assert results(g.acks(HOLD))[-1] == ACCEPTED
        g.command_long(PARK)
        assert results(g.acks(PARK))[-1] == ACCEPTED
        g.command_long(GRIPPER, (50, 0))
        assert results(g.acks(GRIPPER))[-1] == ACCEPTED
        g.command_long(MOVE, (12, 0, 0, 0, NAN, 0, 0.1))
        assert results(g.acks(MOVE)) == [DENIED]
        assert param_set(g, "ARM_A2_M", 0.2).param_value == pytest.approx(0.2)
        assert len(param_list(g)) == 5
        got = g.poll(0.4)
        names = {m.name for m in got if m.get_type() in ("NAMED_VALUE_INT", "DEBUG_VECT")}
        assert {"PC_STATE", "PC_FLAGS", "PC_CTRL", "PC_JOINTS", "PC_EE"} <= names
        ctrl = [m.value for m in got if m.get_type() == "NAMED_VALUE_INT" and m.name == "PC_CTRL"]
        assert ctrl[-1] == g.mav.srcSystem << 8 | 190
        g.command_long(STOP)
        assert results(g.acks(STOP)) == [ACCEPTED]
        g.command_long(CONTROL, (2,))
        assert results(g.acks(CONTROL)) == [ACCEPTED]
        # the dialect's own messages did not cross: no PAYLOAD_ARM_STATUS ever arrived
        assert not [m for m in g.seen if m.get_type() == "PAYLOAD_ARM_STATUS"]
        assert any(t.startswith("MOVE: x is nan") for t in texts_seen(g))
    finally:
        g.close()
        dropped = relay.stop()
        proc.stop()
    assert int(dropped.split()[-1]) > 0
