"""What the companion's way check takes from a STATUS, against the bus: its three positions are one
poll's three readings, one after another at the bus's pace (``READ_GAP_S``) with nothing else on
the bus or the flash between them, read after the write of the last goal it shows taken.

Each firmware (the compiled core, its Python model, the cross-built binary) runs a seeded stream
of moves, magnet actions (each writes the flash record), PINGs, re-sent moves and LIMITs at
random phases of the poll, over a bus that loses a servo's answer now and then (the READ is sent
again). Every STATUS is matched to the bus's log."""

from __future__ import annotations

import random
from collections.abc import Callable
from dataclasses import dataclass, field

import pytest

from mcu_emulator.ax12 import Addr
from mcu_emulator.board import BoardModel
from mcu_emulator.bus import Answer, ServoBus, wire_time_s
from mcu_emulator.dynamixel import BROADCAST_ID, Instruction, PacketDecoder
from mcu_emulator.firmware import FirmwareConfig
from mcu_emulator.flash import Flash
from payload_ctrl.board.framing import BacaDecoder, encode
from payload_ctrl.board.protocol import (
    NO_POSITION,
    REPORT_IDS,
    ArmCommand,
    Command,
    LimitCommand,
    MagnetCommand,
    MagnetOp,
    Ping,
)
from payload_ctrl.board.reports import StatusReport
from payload_ctrl.core.events import NO_SEQ
from payload_ctrl.kinematics.starts import READ_GAP_S
from tests.firmware.test_binary import elf  # noqa: F401  (the fixture)

CONFIG = FirmwareConfig.for_arm()
POLL_FIRST = (Addr.TORQUE_LIMIT, Addr.TORQUE_ENABLE)
FRESH_S = 0.1
"""The oldest a STATUS's poll may be when it comes out (s), the board not overloaded: a
periodic poll spoiled (20 ms), the next read in one pass (20 ms on, 9.4 ms long), the STATUS
sent up to a periodic one later and a queue before it on the wire (seen: 0.05 s at most; 0.5 s
when a spoiled poll was followed by another periodic one)."""


@dataclass(frozen=True)
class Reading:
    """A poll READ: the servo, when the READ went out and when its answer began (s), its Present
    Position."""

    ident: int
    sent: float
    at: float
    position: int


@dataclass
class Log:
    """Everything the firmware did on the bus and the flash, in order: a ``Reading``, or a
    string naming other work (a lost answer, a write, a flash operation)."""

    items: list[Reading | str] = field(default_factory=list)
    goal_writes: list[tuple[int, tuple[int, ...]]] = field(default_factory=list)
    """Where each SYNC_WRITE of goals is in ``items``, and its goals (ticks)."""
    frames: list[float] = field(default_factory=list)
    """When each companion frame's last byte reached the board (s)."""


@dataclass
class LoggedFlash(Flash):
    log: Log | None = None

    def program16(self, offset: int, value: int) -> None:
        if self.log is not None:
            self.log.items.append("flash program")
        super().program16(offset, value)

    def erase(self) -> None:
        if self.log is not None:
            self.log.items.append("flash erase")
        super().erase()


@dataclass
class LossyBus:
    """The servo bus as the firmware's UART meets it (``ServoBus.deliver``), logged; a servo's
    answer is lost now and then (the firmware waits its timeout)."""

    deliver: Callable[..., Answer]
    log: Log
    rng: random.Random
    loss: float

    def __call__(
        self,
        bus: ServoBus,
        decoder: PacketDecoder,
        data: bytes,
        start: float,
        baud_bps: float,
        owner: object = None,
    ) -> Answer:
        answer = self.deliver(bus, decoder, data, start, baud_bps, owner)
        ident, instruction, params = data[2], data[4], data[5:-1]
        items = self.log.items
        if ident == BROADCAST_ID:
            if params[:1] == bytes((Addr.GOAL_POSITION,)):
                rows = [params[2 + 5 * k : 7 + 5 * k] for k in range(3)]
                goals = tuple(int.from_bytes(row[1:3], "little") for row in rows)
                self.log.goal_writes.append((len(items), goals))
            items.append("sync write")
            return answer
        if answer.data and self.rng.random() < self.loss:
            items.append(f"answer of {ident} lost")
            sent = start + wire_time_s(len(data), baud_bps)
            return Answer(b"", sent, sent)
        first = params[0] if params else -1
        packets = PacketDecoder().feed(answer.data)
        if instruction == Instruction.READ and first in POLL_FIRST and packets:
            at = Addr.PRESENT_POSITION - first
            position = int.from_bytes(packets[0].params[at : at + 2], "little")
            items.append(Reading(ident, start, answer.start, position))
        else:
            items.append(f"{Instruction(instruction).name} to {ident}")
        return answer


def one_pass(log: Log, poll: tuple[Reading, Reading, Reading]) -> bool:
    """Whether ``poll`` may have been read in one pass, where frames wait for its end: the one
    after a SYNC_WRITE of goals (no whole poll between that write and it: a try read again), or
    one after a periodic poll with other work or a frame between its readings."""
    items = log.items
    k = items.index(poll[0])
    write = max((at for at, _ in log.goal_writes if at < k), default=-1)
    if write >= 0 and not whole_polls(log, write, k):
        return True
    first = next((j for j in range(k - 1, -1, -1) if reading_of(items[j], 0)), None)
    if first is None:
        return False
    before = items[first:k]
    readings = [r for r in before if isinstance(r, Reading)]
    return len(readings) < len(before) or frames_between(log, readings[0].sent, readings[-1].sent)


def reading_of(item: Reading | str, servo: int) -> bool:
    """Whether ``item`` is a poll reading of servo ``servo`` (0..2)."""
    return isinstance(item, Reading) and item.ident == CONFIG.servo_ids[servo]


def frames_between(log: Log, begin: float, end: float) -> bool:
    """Whether a companion frame was in between ``begin`` and ``end`` (s), 20 us inside."""
    return any(begin + 20e-6 < t < end - 20e-6 for t in log.frames)


def in_gap(seconds: float) -> bool:
    least, most = READ_GAP_S
    return least - 1e-9 <= seconds <= most + 1e-9


def whole_polls(log: Log, begin: int, end: int) -> list[tuple[Reading, Reading, Reading]]:
    """Three readings of servo 1, 2, 3 one after another in ``log.items[begin:end]``."""
    items = log.items
    found = []
    for k in range(begin, end - 2):
        three = items[k : k + 3]
        if all(reading_of(r, servo) for servo, r in enumerate(three)):
            found.append((three[0], three[1], three[2]))
    return found  # type: ignore[return-value]


def run(
    kind: str,
    seed: int,
    seconds: float,
    monkeypatch: pytest.MonkeyPatch,
    loss: float = 0.03,
    pace_s: tuple[float, float] = (0.004, 0.045),
    move_gap_s: float = 0.0,
    **board: object,
):
    """The stream on a board with ``kind`` firmware; returns the log, each STATUS with the log's
    length and the time (s) when it came out, and each move sent (seqs rising). ``loss``: the
    chance a servo's answer is lost; ``pace_s``: the least and most time between two commands;
    ``move_gap_s``: the least time between two moves (a PING instead)."""
    rng = random.Random(seed)
    log = Log()
    lossy = LossyBus(ServoBus.deliver, log, random.Random(seed + 1), loss)

    def deliver(bus: ServoBus, *args: object) -> Answer:  # a method: the bus comes first
        return lossy(bus, *args)  # type: ignore[arg-type]

    monkeypatch.setattr(ServoBus, "deliver", deliver)
    model = BoardModel(
        start_ticks=CONFIG.park_ticks,
        firmware_kind=kind,  # type: ignore[arg-type]
        flash=LoggedFlash(log=log),
        **board,  # type: ignore[arg-type]
    )
    decoder = BacaDecoder(REPORT_IDS)
    statuses: list[tuple[int, float, StatusReport]] = []
    moves: list[ArmCommand] = []
    last: Command | None = None
    seq, now, next_send, moved_at = 0, 0.0, 1.0, 0.0
    while now < seconds:
        now += 0.0005
        if now >= next_send:
            command: Command
            pick = rng.random()
            seq += 1
            if pick < 0.45 and moves and now - moved_at < move_gap_s:
                command, seq = Ping(), seq - 1
            elif pick < 0.45:
                lo, hi = CONFIG.limits_ticks[1]
                goal = (rng.randint(300, 700), rng.randint(lo + 20, hi - 20), rng.randint(300, 700))
                speeds = (rng.choice((0, 40, 90)), rng.choice((0, 60, 135)), rng.randint(0, 135))
                command = ArmCommand(seq, goal, speeds)
                moves.append(command)
                moved_at = now
            elif pick < 0.6:
                command = MagnetCommand(seq, rng.choice((MagnetOp.GRAB, MagnetOp.RELEASE)))
            elif pick < 0.75:
                command, seq = Ping(), seq - 1
            elif pick < 0.9 and isinstance(last, ArmCommand):
                command, seq = last, seq - 1  # sent again: answered, nothing changes
            else:
                command = LimitCommand(seq, (0, 0, 0), (0, 0, 0))
            frame = encode(command)
            model.receive(frame, now)
            arrived = max(now, log.frames[-1] if log.frames else 0.0)
            log.frames.append(arrived + wire_time_s(len(frame), model.baud_bps))
            last = command
            next_send = now + rng.uniform(*pace_s)
        for item in decoder.feed(model.advance(now)):
            if isinstance(item, StatusReport):
                statuses.append((len(log.items), now, item))
    return log, statuses, moves


def goal_write(log: Log, moves: list[ArmCommand], status: StatusReport, upto: int) -> int:
    """Where in the log the goal in force at ``status`` was written: the last move at or before
    the seq it shows taken whose goals were written (a refused one never was), else the boot's
    park."""
    written = log.goal_writes[: sum(at < upto for at, _ in log.goal_writes)]
    for move in reversed(moves):
        if status.last_seq != NO_SEQ and move.seq <= status.last_seq:
            at = [k for k, goals in written if goals == move.goal_ticks]
            if at:
                return at[-1]
    return written[0][0]


def check(
    log: Log,
    statuses: list[tuple[int, float, StatusReport]],
    moves: list[ArmCommand],
    fresh_s: float | None = FRESH_S,
) -> dict[str, int]:
    """Each STATUS's positions against the log, and its poll at most ``fresh_s`` (s) old when
    it came out (None: a wire too busy to tell); counts of what was seen."""
    seen = {"moving": 0, "unread": 0, "shown": 0}
    for upto, came_s, status in statuses:
        ticks = [s.position_ticks for s in status.servos]
        if NO_POSITION in ticks:
            seen["unread"] += 1
            continue
        begin = goal_write(log, moves, status, upto)
        end = next((at for at, _ in log.goal_writes if begin < at < upto), upto)
        polls = whole_polls(log, begin, end)  # after its goal's write, before the next
        read = [p for p in polls if [r.position for r in p] == ticks]
        assert read, f"STATUS (seq {status.last_seq}) shows {ticks}: no whole poll read them"
        # one of them read at the bus's pace with no frame taken between two readings (the
        # board takes frames between two passes, so one in by the first READ's end is handled
        # before the second; a poll read in one pass takes none)
        assert any(
            all(in_gap(b.at - a.at) for a, b in ((p[0], p[1]), (p[1], p[2])))
            and (one_pass(log, p) or not frames_between(log, p[0].sent, p[2].sent))
            for p in read
        ), f"STATUS (seq {status.last_seq}) shows {ticks}: read too far apart or with frames"
        # and not old: a stream of frames cannot hold STATUS on one poll
        age = came_s - max(p[0].at for p in read)
        assert fresh_s is None or age <= fresh_s, f"STATUS (seq {status.last_seq}): {age:.3f} s old"
        seen["shown"] += 1
        seen["moving"] += any(status.moving)
    return seen


@pytest.mark.parametrize("kind", ["native", "model"])
@pytest.mark.parametrize("seed", [11, 12])
def test_every_status_shows_one_whole_poll_read_after_its_goal(kind, seed, monkeypatch):
    log, statuses, moves = run(kind, seed, 6.0, monkeypatch)
    seen = check(log, statuses, moves)
    lost = sum(isinstance(x, str) and "lost" in x for x in log.items)
    flash = sum(isinstance(x, str) and x.startswith("flash") for x in log.items)
    assert seen["shown"] >= 150 and seen["moving"] >= 40, seen  # the stream moved the arm
    assert lost >= 20 and flash >= 20, (lost, flash)  # READs sent again, records written


@pytest.mark.parametrize(
    ("pace_s", "seconds"),
    [((0.004, 0.045), 2.5), ((0.0005, 0.003), 2.0)],  # a frame every 0.5-3 ms: the loop's time
)
def test_the_binary_shows_one_whole_poll_read_after_its_goal(elf, monkeypatch, pace_s, seconds):  # noqa: F811
    log, statuses, moves = run("binary", 13, seconds, monkeypatch, pace_s=pace_s, chip={"elf": elf})
    flood = pace_s[1] < 0.004  # twice what the wire carries back: STATUS waits its turn
    seen = check(log, statuses, moves, None if flood else FRESH_S)
    assert seen["shown"] >= 30 and seen["moving"] >= 10, seen


@pytest.mark.parametrize("kind", ["native", "model"])
def test_a_bus_that_loses_many_answers_shows_late_readings_unread(kind, monkeypatch):
    """A quarter of the answers lost: the poll after a SYNC_WRITE is read again, and a servo
    still read after a READ sent again shows unread rather than late."""
    log, statuses, moves = run(kind, 14, 4.0, monkeypatch, loss=0.25)
    seen = check(log, statuses, moves)
    assert seen["unread"] >= 5 and seen["shown"] >= 20, seen


@pytest.mark.parametrize("kind", ["native", "model"])
def test_a_stream_of_frames_cannot_hold_status_on_an_old_poll(kind, monkeypatch):
    """A frame every 3-8 ms (PINGs, magnet actions and re-sends; a move at most every 0.5 s)
    spoils most periodic polls, one coming between two readings: the next poll is read in one
    pass, so STATUS still shows the arm as it moves."""
    log, statuses, moves = run(kind, 15, 4.0, monkeypatch, pace_s=(0.003, 0.008), move_gap_s=0.5)
    seen = check(log, statuses, moves)
    assert seen["shown"] >= 300 and seen["moving"] >= 100, seen
