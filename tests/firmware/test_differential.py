"""The compiled firmware core against its Python model (mcu_emulator/firmware/model.py): the same
random command streams, line faults, servo faults and resets must give the same bytes out to the
companion, the same servo registers, magnet pulse and flash page."""

from __future__ import annotations

import os
import random
from dataclasses import dataclass

from hypothesis import example, given, settings
from hypothesis import strategies as st

from mcu_emulator.ax12 import Addr
from mcu_emulator.board import BoardModel
from mcu_emulator.bus import ServoBus
from mcu_emulator.faults import LineFaults
from mcu_emulator.firmware import FirmwareConfig
from payload_ctrl.board.framing import encode
from payload_ctrl.board.protocol import (
    MIN_TORQUE_LIMIT,
    ArmCommand,
    InfoRequest,
    LimitCommand,
    MagnetCommand,
    MagnetOp,
    ParkCommand,
    Ping,
)


@dataclass(frozen=True)
class Send:
    data: bytes


@dataclass(frozen=True)
class Brownout:
    pass


@dataclass(frozen=True)
class ServoFault:
    index: int
    what: str
    on: bool


@dataclass(frozen=True)
class WrongId:
    """Servo ``index`` answers to ``ident`` from now on (0..253; its own id puts it right)."""

    index: int
    ident: int


CONFIG = FirmwareConfig.for_arm()
PARK = CONFIG.park_ticks

SEQS = st.sampled_from([0, 1, 2, 3, 0x7FFF, 0xFFFE])
TICK = st.one_of(st.integers(0, 1023), st.sampled_from([170, 171, 511, 512, 819, 853, 854]))
SPEED = st.one_of(st.just(0), st.integers(0, 1023))
OP = st.sampled_from(list(MagnetOp))
TORQUE = st.one_of(st.just(0), st.integers(MIN_TORQUE_LIMIT, 1023))
COMMAND = st.one_of(
    st.builds(
        LimitCommand, SEQS, st.tuples(TORQUE, TORQUE, TORQUE), st.tuples(SPEED, SPEED, SPEED)
    ),
    st.just(InfoRequest()),
    st.builds(ArmCommand, SEQS, st.tuples(TICK, TICK, TICK), st.tuples(SPEED, SPEED, SPEED), OP),
    st.builds(ParkCommand, SEQS),
    st.builds(MagnetCommand, SEQS, OP),
    st.just(Ping()),
)


def _damaged(frame: bytes, pos: int, value: int) -> bytes:
    b = bytearray(frame)
    b[pos % len(b)] = value
    return bytes(b)


SEND = st.one_of(
    COMMAND.map(lambda c: Send(encode(c))),
    st.builds(
        lambda c, p, v: Send(_damaged(encode(c), p, v)),
        COMMAND,
        st.integers(0, 40),
        st.integers(0, 255),
    ),
    st.binary(min_size=1, max_size=12).map(Send),
)
EVENT = st.one_of(
    SEND,
    SEND,
    SEND,
    st.just(Brownout()),
    st.builds(
        ServoFault,
        st.integers(0, 2),
        st.sampled_from(["silent", "stalled", "overload"]),
        st.booleans(),
    ),
    st.builds(WrongId, st.integers(0, 2), st.sampled_from([1, 2, 3, 4, 9])),
)
# (microseconds to wait, then the event or None: just a main-loop pass)
SCRIPT = st.lists(
    st.tuples(st.integers(100, 400_000), st.one_of(st.none(), EVENT, EVENT)),
    min_size=5,
    max_size=40,
)


def _pair(
    start: tuple[int, int, int], seed: int, fault_rate: float
) -> tuple[BoardModel, BoardModel]:
    def board(kind: str) -> BoardModel:
        return BoardModel(
            start_ticks=start,
            firmware_kind=kind,  # type: ignore[arg-type]
            rx_faults=LineFaults(fault_rate, fault_rate, seed),
            tx_faults=LineFaults(fault_rate / 2, fault_rate / 2, seed + 1),
        )

    return board("native"), board("model")


@settings(
    max_examples=int(os.environ.get("DIFF_EXAMPLES", "40")),
    derandomize="DIFF_EXAMPLES" not in os.environ,  # seeded in the suite; random on a long run
    deadline=None,
)
@example(  # one byte ends a false start and shows three frames: a PING among bad checksums
    [
        (100, None),
        (67611, Send(b"b)\xa3\x06")),
        (100, Send(b"b\x10\xa0" + bytes(15) + b"\x12")),
        (100, Send(b"b\x01\xa3\x06")),
        (100, Send(b"b\x10\xa0" + bytes(15) + b"\x12")),
        (100, Send(b"b\x10\xa0" + bytes(15) + b"\x12")),
        (6518, None),
    ],
    (0, 0, 0),
    133,
    0.01,
)
@given(
    SCRIPT,
    st.tuples(st.integers(0, 1023), st.integers(0, 1023), st.integers(0, 1023)),
    st.integers(0, 2**16),
    st.sampled_from([0.0, 0.0, 0.01]),
)
def test_core_and_model_send_the_same_bytes(script, start, seed, fault_rate):
    native, model = _pair(start, seed, fault_rate)
    us = 0
    for wait_us, event in script:
        # main-loop passes every few ms while waiting, on a half-microsecond grid (no time is on a
        # deadline exactly, where float and integer clocks could round apart)
        end = us + wait_us
        while us < end:
            us = min(end, us + 4_000)
            now = (us + 0.5) / 1e6
            assert native.step(now) == model.step(now), f"at {now} s"
        now = (us + 0.5) / 1e6
        for b in (native, model):
            if isinstance(event, Send):
                b.receive(event.data, now)
            elif isinstance(event, Brownout):
                b.brownout(now)
            elif isinstance(event, ServoFault):
                setattr(b.servos[event.index], event.what, event.on)
            elif isinstance(event, WrongId):
                b.servos[event.index].table[Addr.ID] = event.ident
        assert native.step(now) == model.step(now), f"at {now} s"
    for x, y in zip(native.servos, model.servos, strict=True):
        assert x.table == y.table
    assert native.epm.pulse_us == model.epm.pulse_us
    assert native.flash.page == model.flash.page
    assert native.firmware.counters == model.firmware.counters
    assert native.firmware.magnet == model.firmware.magnet


def test_a_long_seeded_session_agrees():
    """A few seconds of the demo's kind of traffic: moves with grabs and releases, re-sends."""
    native, model = _pair((512, 512, 512), 7, 0.0)
    goals = [(512, 819, 205), (600, 700, 300), (450, 600, 400)]
    us = 0
    seq = 0
    for k in range(60):
        us += 50_000
        now = (us + 0.5) / 1e6
        if k % 5 == 0:
            seq += 1
            cmd = ArmCommand(seq, goals[k % 3], (0, 0, 0), MagnetOp((k // 5) % 3))
            for b in (native, model):
                b.receive(encode(cmd) * (1 + k % 2), now)  # every other one re-sent at once
        assert native.step(now) == model.step(now)
    assert native.servos[0].get(Addr.GOAL_POSITION, 2) == model.servos[0].get(Addr.GOAL_POSITION, 2)
    assert native.firmware.counters == model.firmware.counters
    assert native.firmware.counters.resent > 0


def test_commands_at_the_travel_limits_agree():
    """Moves whose goals sit on either side of each travel limit, once the boot park is over (the
    random scripts above mostly meet the park's BUSY): both refuse the same ones the same way."""
    native, model = _pair(PARK, 0, 0.0)
    rng = random.Random(11)
    edges = [(0, 1, 1022, 1023), (511, 512, 853, 854), (170, 171, 853, 854)]
    us = 200_000  # the park is over (the horns start there)
    outside = 0
    for seq in range(120):
        goal = (rng.choice(edges[0]), rng.choice(edges[1]), rng.choice(edges[2]))
        outside += not all(
            lo <= g <= hi for g, (lo, hi) in zip(goal, CONFIG.limits_ticks, strict=True)
        )
        now = (us + 0.5) / 1e6
        for b in (native, model):
            b.receive(encode(ArmCommand(seq, goal, (0, 0, 0), MagnetOp.KEEP)), now)
        for _ in range(10):
            us += 4_000
            now = (us + 0.5) / 1e6
            assert native.step(now) == model.step(now), f"at {now} s, goal {goal}"
    assert outside > 30
    assert native.firmware.counters == model.firmware.counters
    assert native.firmware.counters.refused == outside


def test_core_and_model_agree_over_a_bus_that_loses_answers(monkeypatch):
    """A servo bus that loses 15 % of the answers (READs sent again: polls not whole, read again
    in one pass, servos shown unread), with moves, magnet actions, PINGs and LIMITs at random
    phases: the same bytes out, the same bus traffic."""
    from tests.firmware.test_status_shows_a_whole_poll import Log, LossyBus

    deliver = ServoBus.deliver
    lossy: dict[int, LossyBus] = {}
    monkeypatch.setattr(ServoBus, "deliver", lambda bus, *args: lossy[id(bus)](bus, *args))
    boards = _pair(PARK, 0, 0.0)
    for b in boards:
        lossy[id(b.bus)] = LossyBus(deliver, Log(), random.Random(1), 0.15)
    rng = random.Random(8)
    us, next_us, seq = 0, 600_000, 0
    lo, hi = CONFIG.limits_ticks[1]
    while us < 6_000_000:
        us += 500
        now = (us + 0.5) / 1e6
        if us >= next_us:
            seq += 1
            pick = rng.random()
            if pick < 0.5:
                goal = (rng.randint(300, 700), rng.randint(lo + 20, hi - 20), rng.randint(300, 700))
                command: object = ArmCommand(seq, goal, (0, 0, 0), rng.choice(list(MagnetOp)))
            elif pick < 0.7:
                command = MagnetCommand(seq, rng.choice((MagnetOp.GRAB, MagnetOp.RELEASE)))
            elif pick < 0.9:
                command = Ping()
            else:
                command = LimitCommand(seq, (0, 0, 0), (0, 0, 0))
            for b in boards:
                b.receive(encode(command), now)  # type: ignore[arg-type]
            next_us = us + rng.randint(2_000, 40_000)
        assert boards[0].step(now) == boards[1].step(now), f"at {now} s"
    logs = [lossy[id(b.bus)].log.items for b in boards]
    assert logs[0] == logs[1]
    assert sum("lost" in str(x) for x in logs[0]) > 100
    assert boards[0].firmware.counters == boards[1].firmware.counters
