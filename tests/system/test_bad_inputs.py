"""Bad inputs over the real system: each gets its COMMAND_ACK (or is counted) and nothing moves.

One running system serves the whole table: each case leaves it as it found it (parked, the same
ground station in control), and each checks its own time window of the board recording.
"""

from __future__ import annotations

import math
import random
import time
from collections.abc import Iterator
from dataclasses import dataclass

import pytest

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.recording import TO_BOARD
from payload_ctrl.board.protocol import ArmCommand, MagnetCommand, MagnetOp
from payload_ctrl.board.reports import StatusReport
from sitl_scripts.ground_station import (
    FRAME_BODY_FRD,
    FRAME_LEVEL,
    MAV_CMD_DO_GRIPPER,
    MAV_CMD_PAYLOAD_CONTROL,
    MAV_CMD_PAYLOAD_HOLD,
    MAV_CMD_PAYLOAD_MOVE,
    MAV_CMD_PAYLOAD_PARK,
)
from tests.system.harness import (
    ARM_COMPID,
    Observer,
    RunningSystem,
    Station,
    joints_close,
    magnet_ops,
    wait_for,
)

pytestmark = pytest.mark.slow

NAN, INF = math.nan, math.inf
DENIED, UNSUPPORTED = 2, 3


@dataclass
class Table:
    system: RunningSystem
    gcs: Station
    intruder: Station
    observer: Observer


@pytest.fixture(scope="module")
def table(shared_system: RunningSystem) -> Iterator[Table]:
    gcs = shared_system.gcs
    assert gcs is not None
    ack = gcs.run("take control", MAV_CMD_PAYLOAD_CONTROL, (1.0,))
    assert ack is not None and ack.result == 0
    intruder = shared_system.station(sysid=254, compid=190, second_link=True)
    intruder.target = (1, ARM_COMPID)
    observer = shared_system.observer()
    observer.wait_status("a status with the board alive", lambda s: s.board_age_ms < 500, 5.0)
    yield Table(shared_system, gcs, intruder, observer)
    shared_system.assert_recorded(gcs)  # it took control: it always exchanged a command
    if intruder.command_packets():  # pytest-xdist may have run the intruder's test elsewhere
        shared_system.assert_recorded(intruder)


def assert_nothing_moved(t: Table, before: object, t0: float) -> None:
    """Joints as before, and no board command recorded since Unix time ``t0``."""
    after = t.observer.fresh_status()
    assert joints_close(after.joints, before.joints), (before.joints, after.joints)  # type: ignore[attr-defined]
    t1 = time.time()
    wait_for(
        "the board recording to pass the check window",
        lambda: t.system.board_recorded_up_to(t1),
        3.0,
        lambda: t.observer.pump(0.05),
    )
    assert t.system.commands_sent_between(t0, t1) == []
    t.system.check_alive()


MOVE = MAV_CMD_PAYLOAD_MOVE
HOLD = MAV_CMD_PAYLOAD_HOLD
INTERVAL, REQUEST_MESSAGE = 511, 512
STATUS_ID = 54101.0
FRAME_NED = 1
COMMANDS = {
    "NaN x": (MOVE, (FRAME_BODY_FRD, 0, 0, 0, NAN, 0.0, 0.2), DENIED, "NOT_FINITE"),
    "infinite z": (MOVE, (FRAME_BODY_FRD, 0, 0, 0, 0.1, 0.0, INF), DENIED, "NOT_FINITE"),
    "-inf y, level": (MOVE, (FRAME_LEVEL, 0, 0, 0, 0.1, -INF, 0.2), DENIED, "NOT_FINITE"),
    "out of reach": (MOVE, (FRAME_BODY_FRD, 0, 0, 0, 0.5, 0.0, 0.2), DENIED, "OUT_OF_REACH"),
    "outside the work region": (
        MOVE,
        (FRAME_BODY_FRD, 0, 0, 0, 0.2, 0.0, 0.1),
        DENIED,
        "WORK_REGION",
    ),
    "unknown frame": (MOVE, (7, 0, 0, 0, 0.1, 0.0, 0.2), DENIED, "UNKNOWN_FRAME"),
    "bad magnet action": (MOVE, (FRAME_BODY_FRD, 5, 0, 0, 0.1, 0.0, 0.2), DENIED, None),
    "unknown command": (47199, (1.0,), UNSUPPORTED, None),
    "bad gripper action": (MAV_CMD_DO_GRIPPER, (0.0, 7.0), DENIED, None),
    "NaN y, body": (MOVE, (FRAME_BODY_FRD, 0, 0, 0, 0.1, NAN, 0.2), DENIED, "NOT_FINITE"),
    "NaN z, hold": (HOLD, (FRAME_LEVEL, 0, 0, 0, 0.1, 0.0, NAN), DENIED, "NOT_FINITE"),
    "NaN z, LOCAL_NED": (MOVE, (FRAME_NED, 0, 0, 0, 0.0, 0.0, NAN), DENIED, "NOT_FINITE"),
    "x 3.4e38": (MOVE, (FRAME_BODY_FRD, 0, 0, 0, 3.4e38, 0.0, 0.2), DENIED, "OUT_OF_REACH"),
    "straight down, out of reach": (
        MOVE,
        (FRAME_BODY_FRD, 0, 0, 0, 0.0, 0.0, 0.4),
        DENIED,
        "OUT_OF_REACH",
    ),
    "above the bracket": (MOVE, (FRAME_BODY_FRD, 0, 0, 0, 0.05, 0, -0.05), DENIED, "JOINT_LIMIT"),
    "frame -1": (MOVE, (-1, 0, 0, 0, 0.1, 0.0, 0.2), DENIED, "UNKNOWN_FRAME"),
    "frame 12.5": (MOVE, (12.5, 0, 0, 0, 0.1, 0.0, 0.2), DENIED, "UNKNOWN_FRAME"),
    "frame 1e9": (MOVE, (1e9, 0, 0, 0, 0.1, 0.0, 0.2), DENIED, "UNKNOWN_FRAME"),
    "hold in the body frame": (
        HOLD,
        (FRAME_BODY_FRD, 0, 0, 0, 0.05, 0.0, 0.25),
        DENIED,
        "UNKNOWN_FRAME",
    ),
    "magnet action 2, GRIPPER_ACTION_HOLD's number": (
        MOVE,
        (FRAME_BODY_FRD, 2, 0, 0, 0.05, 0.0, 0.25),
        DENIED,
        "OUT_OF_RANGE",
    ),
    "magnet action 2, hold": (HOLD, (FRAME_LEVEL, 2, 0, 0, 0.1, 0.0, 0.26), DENIED, "OUT_OF_RANGE"),
    "magnet action 4": (MOVE, (FRAME_BODY_FRD, 4, 0, 0, 0.05, 0.0, 0.25), DENIED, "OUT_OF_RANGE"),
    "magnet action -1": (MOVE, (FRAME_BODY_FRD, -1, 0, 0, 0.1, 0, 0.2), DENIED, "OUT_OF_RANGE"),
    "magnet action 1.5": (MOVE, (FRAME_BODY_FRD, 1.5, 0, 0, 0.1, 0, 0.2), DENIED, "OUT_OF_RANGE"),
    "magnet action inf": (MOVE, (FRAME_BODY_FRD, INF, 0, 0, 0.1, 0, 0.2), DENIED, "OUT_OF_RANGE"),
    "gripper action NaN": (MAV_CMD_DO_GRIPPER, (0.0, NAN), DENIED, "NOT_FINITE"),
    "gripper action -1": (MAV_CMD_DO_GRIPPER, (0.0, -1.0), DENIED, "OUT_OF_RANGE"),
    "gripper 99, not ours": (MAV_CMD_DO_GRIPPER, (99.0, 1.0), DENIED, "OUT_OF_RANGE"),
    "control action NaN": (MAV_CMD_PAYLOAD_CONTROL, (NAN,), DENIED, "NOT_FINITE"),
    "control action 7": (MAV_CMD_PAYLOAD_CONTROL, (7.0,), DENIED, "OUT_OF_RANGE"),
    "command 0": (0, (), UNSUPPORTED, None),
    "command 65535": (65535, (), UNSUPPORTED, None),
    "status interval NaN": (INTERVAL, (STATUS_ID, NAN), DENIED, "NOT_FINITE"),
    "status interval -2 us": (INTERVAL, (STATUS_ID, -2.0), DENIED, "OUT_OF_RANGE"),
    "status interval 10 us": (INTERVAL, (STATUS_ID, 10.0), DENIED, "OUT_OF_RANGE"),
    "interval of a message not ours": (INTERVAL, (30.0, 20000.0), DENIED, "OUT_OF_RANGE"),
    "request message 1.5": (REQUEST_MESSAGE, (1.5,), DENIED, "OUT_OF_RANGE"),
    "request message 9999": (REQUEST_MESSAGE, (9999.0,), DENIED, "OUT_OF_RANGE"),
}


@pytest.mark.parametrize("case", list(COMMANDS))
def test_a_bad_command_is_refused_and_nothing_moves(table: Table, case: str):
    command, params, result, refusal = COMMANDS[case]
    before = table.observer.fresh_status()
    t0 = time.time()
    ack = table.gcs.run(case, command, params)
    assert ack is not None, "no COMMAND_ACK"
    assert ack.result == result
    if refusal is not None:
        assert ack.result_param2 == getattr(dialect, f"PAYLOAD_REFUSAL_{refusal}")
    assert_nothing_moved(table, before, t0)


def test_a_moves_magnet_numbers_keep_0_and_nan_grab_1_release_3_and_refuse_2(table: Table):
    """The numbering no DO_GRIPPER author misreads (GRIPPER_ACTIONS: 0 release, 1 grab, 2 hold):
    the magnet changes only for 1 and 3, 3 releases after arrival, 2 is refused untouched."""
    t, mag_on = table, dialect.PAYLOAD_MAGNET_STATE_ON

    def move(name: str, magnet: float, x: float, result: int = 0) -> None:
        ack = t.gcs.run(name, MOVE, (FRAME_BODY_FRD, magnet, 0, 0, x, 0.0, 0.25))
        assert ack is not None and ack.result == result, (name, ack)

    move("grab", 1, 0.05)
    assert t.observer.fresh_status().magnet_state == mag_on
    before, t0 = t.observer.fresh_status(), time.time()
    move("2, DO_GRIPPER's hold", 2, 0.06, DENIED)
    assert t.gcs.ack(MOVE).result_param2 == dialect.PAYLOAD_REFUSAL_OUT_OF_RANGE
    assert_nothing_moved(t, before, t0)
    assert t.observer.fresh_status().magnet_state == mag_on, "2 released nothing"
    t0 = time.time()
    move("0, keep", 0, 0.06)
    move("NaN, keep", NAN, 0.05)
    assert t.observer.fresh_status().magnet_state == mag_on
    move("3, release", 3, 0.06)
    t1 = time.time()
    t.observer.wait_status(
        "the magnet OFF", lambda s: s.magnet_state == dialect.PAYLOAD_MAGNET_STATE_OFF, 3.0
    )
    wait_for(
        "the board recording to pass the release",
        lambda: t.system.board_recorded_up_to(t1),
        3.0,
        lambda: t.observer.pump(0.05),
    )
    board = [(tm, d, m) for tm, d, m in t.system.recorded_board() if t0 <= tm <= t1]
    sent = [m for _, d, m in board if d == TO_BOARD]
    assert [op for op in magnet_ops(sent) if op is not MagnetOp.KEEP] == [MagnetOp.RELEASE]
    at = next(i for i, (_, d, m) in enumerate(board) if isinstance(m, MagnetCommand))
    goal = [m for _, d, m in board[:at] if isinstance(m, ArmCommand)][-1].goal_ticks
    arrived = [m for _, d, m in board[:at] if isinstance(m, StatusReport)][-1]
    assert not any(arrived.moving), "the release waits for the arm to stop"
    assert all(abs(s.position_ticks - g) <= 3 for s, g in zip(arrived.servos, goal, strict=True))
    park = t.gcs.run("park", MAV_CMD_PAYLOAD_PARK, ())
    assert park is not None and park.result == 0  # as the table found it: parked, magnet off


def test_a_command_from_a_sender_not_in_control_is_denied_with_the_reason(table: Table):
    before = table.observer.fresh_status()
    assert (before.controller_sysid, before.controller_compid) == (255, 190)
    t0 = time.time()
    ack = table.intruder.run(
        "move", MAV_CMD_PAYLOAD_MOVE, (FRAME_BODY_FRD, 0, 0, 0, 0.05, 0.0, 0.25)
    )
    assert ack is not None and ack.result == DENIED  # MAV_RESULT 10 is unknown to MAVSDK 4.1
    assert ack.result_param2 == dialect.PAYLOAD_REFUSAL_NOT_IN_CONTROL
    assert (ack.target_system, ack.target_component) == (254, 190)
    assert_nothing_moved(table, before, t0)


def drops_after(table: Table, datagrams: list[bytes]) -> int:
    """Send the datagrams to the controller's port; how many the controller counted."""
    first = table.observer.fresh_status().link_drop_count
    for d in datagrams:
        table.observer.send(d)
    status = table.observer.wait_status(
        "the drops counted", lambda s: s.link_drop_count > first, 3.0
    )
    time.sleep(0.2)
    return int(table.observer.fresh_status().link_drop_count - first) if status else 0


def test_random_bytes_at_the_udp_port_are_counted_and_change_nothing(table: Table):
    rng = random.Random(7)
    noise = [rng.randbytes(rng.randrange(1, 300)) for _ in range(30)]
    # without a packet start byte anywhere, each datagram is exactly one garbage run
    plain = [bytes(b for b in d if b not in (0xFD, 0xFE)) or b"\x00" for d in noise]
    before = table.observer.fresh_status()
    t0 = time.time()
    assert drops_after(table, plain) == len(plain)
    # with start bytes inside, a datagram may hold several bad runs: at least one each
    assert drops_after(table, noise) >= len(noise)
    assert_nothing_moved(table, before, t0)


def test_a_wrong_checksum_packet_is_counted_and_not_run(table: Table):
    mav = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    good = mav.command_long_encode(
        1, ARM_COMPID, MAV_CMD_PAYLOAD_MOVE, 0, FRAME_BODY_FRD, 0, 0, 0, 0.05, 0.0, 0.25
    ).pack(mav)
    bad = good[:-2] + bytes([good[-2] ^ 0xFF, good[-1]])
    before = table.observer.fresh_status()
    table.gcs.pump(0.2)
    n = len(table.gcs.received)
    t0 = time.time()
    assert drops_after(table, [bad]) == 1
    table.gcs.pump(0.3)
    answers = [
        m
        for m in table.gcs.received[n:]
        if m.get_type() == "COMMAND_ACK" and (m.target_system, m.target_component) == (255, 190)
    ]
    assert answers == []
    assert_nothing_moved(table, before, t0)
    assert bad in table.system.recorded_packets()  # recorded as it arrived


def test_a_truncated_packet_is_counted_and_not_run(table: Table):
    mav = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    good = mav.command_long_encode(
        1, ARM_COMPID, MAV_CMD_PAYLOAD_MOVE, 0, FRAME_BODY_FRD, 0, 0, 0, 0.05, 0.0, 0.25
    ).pack(mav)
    before = table.observer.fresh_status()
    t0 = time.time()
    assert drops_after(table, [good[: len(good) // 2]]) >= 1
    assert_nothing_moved(table, before, t0)


def test_a_command_for_another_system_is_not_answered_and_not_run(table: Table):
    mav = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    other = mav.command_long_encode(
        7, ARM_COMPID, MAV_CMD_PAYLOAD_MOVE, 0, FRAME_BODY_FRD, 0, 0, 0, 0.05, 0.0, 0.25
    ).pack(mav)
    before = table.observer.fresh_status()
    table.gcs.pump(0.2)
    n = len(table.gcs.received)
    t0 = time.time()
    table.observer.send(other)
    table.gcs.pump(0.5)
    assert not [m for m in table.gcs.received[n:] if m.get_type() == "COMMAND_ACK"]
    assert_nothing_moved(table, before, t0)
