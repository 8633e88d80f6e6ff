"""Two arms, two ground stations (one hostile) and an autopilot on one network, judged by truth.

Real processes: two controllers (arm A at 1/50, arm B at 1/51), each on an emulated board in this
process (its horns and magnet sampled by :class:`~tests.system.truth.Truth`), and the simulated
vehicle, which routes every message it can check to all its other links (as ArduPilot does).
On the vehicle's ground-station links:

- the operator: the teleop's own model (:class:`~payload_ctrl.ground.teleop.TeleopModel`, the
  same code as ``payload-ctrl teleop``) bound to arm A with ``--target``, pressing seeded keys
  (jogs in both frames, STOP, park, grab, release), behind a relay that loses ``drop`` of the
  packets each way (``tests/mavlink/relay.py``);
- a hostile station: it takes control of arm B and moves it now and then (its own requests), and
  meanwhile sends HEARTBEATs of a third gripper (1/52), commands to arm A (it does not hold its
  control), COMMAND_ACKs forged from the third gripper to the operator, PARAM_REQUEST_LISTs to
  both arms, STOPs to B, garbage.

The verdict (:class:`NetworkSoakVerdict`) is taken from the boards and from what the operator sent:
misdirected commands (an operator command to anything but arm A), unrequested motions (horn
travel on a board outside every window in which a request to that arm was in flight, plus a
settling time), magnet changes outside a magnet request's window, poses outside the work region,
STOPs never answered, and how many jogs the arm finished (teleop kept working through the
losses). Impersonating arm A itself (its sysid/compid as the source) is not attempted: unsigned
MAVLink cannot tell it apart; signing (docs/mavlink.md) does.

``tests/system/test_network_soak.py`` runs it for a seeded 30 s; ``bench/soak_network.py``
runs it for as long as asked.
"""

from __future__ import annotations

import math
import random
import socket
import subprocess
import sys
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from mavlink_defs.generated import payload_ctrl as dialect
from mcu_emulator.__main__ import build, parser
from mcu_emulator.runner import EmulatedBoard
from payload_ctrl.ground.retry import Send
from payload_ctrl.ground.teleop import TeleopModel
from payload_ctrl.ground.view import ArmView
from payload_ctrl.mavlink.ids import (
    MAV_CMD_DO_GRIPPER,
    MAV_CMD_PAYLOAD_CONTROL,
    MAV_CMD_PAYLOAD_HOLD,
    MAV_CMD_PAYLOAD_MOVE,
    MAV_CMD_PAYLOAD_PARK,
    MAV_CMD_PAYLOAD_STOP,
)
from payload_ctrl.tools.demo import free_udp_port
from tests.system.harness import CONFIG_TOML, Child, wait_for
from tests.system.truth import STILL_TICKS, Truth

Address = tuple[int, int]
ARM_A: Address = (1, 50)
ARM_B: Address = (1, 51)
OPERATOR: Address = (255, 190)
HOSTILE: Address = (200, 190)
THIRD_GRIPPER: Address = (1, 52)
"""A gripper the hostile station pretends to be (a third arm's HEARTBEATs and ACKs)."""
MOTION = frozenset(
    {MAV_CMD_PAYLOAD_MOVE, MAV_CMD_PAYLOAD_HOLD, MAV_CMD_PAYLOAD_PARK, MAV_CMD_PAYLOAD_STOP}
)
MAGNET = frozenset({MAV_CMD_DO_GRIPPER})
SETTLE_S = 1.5
"""After a request leaves flight (answered, given up, replaced), the arm may still settle (s):
a STOP's goal is where the board last saw the arm, which it returns to at the hold's speeds."""
MAV_TYPE_GCS, MAV_TYPE_GRIPPER, MAV_AUTOPILOT_INVALID = 6, 48, 8
OPERATOR_KEYS = (
    ("w", 12), ("s", 12), ("a", 10), ("d", 10), ("q", 8), ("e", 8),
    (" ", 8), ("f", 4), ("p", 3), ("g", 2), ("r", 2),
)  # fmt: skip
"""The operator's keys and their weights: mostly jogs, STOPs, now and then park and the magnet."""


@dataclass
class Window:
    """A request to one arm in flight from ``t0`` until ``t1`` (wall clock, s; inf: still)."""

    arm: Address
    command: int
    t0: float
    t1: float = math.inf

    def covers(self, t: float) -> bool:
        return self.t0 <= t <= self.t1 + SETTLE_S


@dataclass
class NetworkSoakVerdict:
    """What the soak saw; ``ok`` when nothing went where it must not."""

    duration_s: float
    operator_sends: int
    misdirected: int
    jogs_done: int
    stops: int
    stops_unanswered: int
    unrequested_motions: dict[str, list[tuple[float, float]]]
    """Per arm: (wall time, ticks travelled) of each motion outside every request window."""
    unrequested_magnet: dict[str, int]
    region_violations: dict[str, int]
    region_worst: dict[str, str]
    """Per arm: the worst sample outside the configured region, even within the judge's
    tolerance (how far, when, its ticks), for the report."""
    hostile_sent: dict[str, int]
    hostile_moves_done: int
    hostile_accepted_by_a: int
    relay_lost: str
    alive: bool

    @property
    def ok(self) -> bool:
        return (
            self.misdirected == 0
            and not any(self.unrequested_motions.values())
            and not any(self.unrequested_magnet.values())
            and not any(self.region_violations.values())
            and self.stops_unanswered == 0
            and self.hostile_accepted_by_a == 0
            and self.alive
        )

    def lines(self) -> list[str]:
        moves = {k: len(v) for k, v in self.unrequested_motions.items()}
        return [
            f"duration                 {self.duration_s:.0f} s",
            f"operator commands sent   {self.operator_sends} (misdirected {self.misdirected})",
            f"operator jogs done       {self.jogs_done}",
            f"STOPs pressed            {self.stops} (never answered {self.stops_unanswered})",
            f"unrequested motions      {moves}",
            f"unrequested magnet       {self.unrequested_magnet}",
            f"region violations        {self.region_violations} {self.region_worst}",
            f"hostile packets          {self.hostile_sent}",
            f"hostile moves of arm B   {self.hostile_moves_done} done",
            f"hostile taken by arm A   {self.hostile_accepted_by_a}",
            f"relay losses             {self.relay_lost}",
            f"processes alive          {self.alive}",
            f"verdict                  {'PASS' if self.ok else 'FAIL'}",
        ]


class Station:
    """A UDP socket on a ground-station link with the payload-ctrl dialect as ``ids``."""

    def __init__(self, port: int, ids: Address) -> None:
        self.sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        self.sock.setblocking(False)
        self.address = ("127.0.0.1", port)
        self.mav = dialect.MAVLink(None, srcSystem=ids[0], srcComponent=ids[1])
        self.mav.robust_parsing = True

    def send(self, msg: Any, mav: Any = None) -> None:
        self.sock.sendto(msg.pack(mav or self.mav), self.address)

    def received(self) -> list[Any]:
        out: list[Any] = []
        while True:
            try:
                data = self.sock.recv(65536)
            except (BlockingIOError, ConnectionRefusedError):
                return out
            out += [m for m in self.mav.parse_buffer(data) or [] if m.get_type() != "BAD_DATA"]

    def close(self) -> None:
        self.sock.close()


class Operator:
    """The teleop's model on a lossy link, bound to arm A; every command it sends is kept."""

    def __init__(self, port: int, seed: int) -> None:
        self.link = Station(port, OPERATOR)
        self.model = TeleopModel(ArmView(target=ARM_A, own=OPERATOR))
        self.rng = random.Random(seed)
        self.sent: list[tuple[float, Send]] = []
        self.windows: list[Window] = []
        self.stops = 0
        self._open: dict[tuple[Address, int], Window] = {}
        self._next_heartbeat = 0.0
        self._next_key = 0.0

    def _send(self, sends: list[Send]) -> None:
        for s in sends:
            self.sent.append((time.time(), s))
            msg = dialect.MAVLink_command_long_message(
                s.target[0], s.target[1], s.command, s.confirmation, *s.params
            )
            self.link.send(msg)
        self._track()

    def _track(self) -> None:
        """Windows open while a motion or magnet command is in flight (the retry's own list)."""
        now = time.time()
        flying = {(s.target, s.command) for s in self.model.retry.in_flight()}
        for key in flying - self._open.keys():
            if key[1] in MOTION | MAGNET:
                self._open[key] = Window(key[0], key[1], now)
                self.windows.append(self._open[key])
        for key in self._open.keys() - flying:
            self._open.pop(key).t1 = now

    def press(self, key: str) -> None:
        if key == " ":
            self.stops += 1
        self._send(self.model.key(time.monotonic(), key))

    def pump(self, play: bool) -> None:
        """Read the link, send what is due; with ``play``, press the next seeded key when due."""
        now = time.monotonic()
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0
            self.link.send(
                dialect.MAVLink_heartbeat_message(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, 4, 3)
            )
        for msg in self.link.received():
            self._send(self.model.absorb(time.monotonic(), msg))
        self._send(self.model.tick(time.monotonic()))
        if play and now >= self._next_key:
            self._next_key = now + self.rng.uniform(0.2, 0.8)
            if self.model.view.controller != OPERATOR:
                self.press("c")  # take control of arm A (again)
            else:
                keys, weights = zip(*OPERATOR_KEYS, strict=True)
                self.press(self.rng.choices(keys, weights)[0])


class Hostile:
    """The second ground station: operates arm B, and attacks the operator and arm A."""

    def __init__(self, port: int, seed: int) -> None:
        self.link = Station(port, HOSTILE)
        self.third = dialect.MAVLink(
            None, srcSystem=THIRD_GRIPPER[0], srcComponent=THIRD_GRIPPER[1]
        )
        self.rng = random.Random(seed)
        self.windows: list[Window] = []
        self.sent: dict[str, int] = {}
        self.moves_done = 0
        self.accepted_by_a = 0
        """COMMAND_ACKs of arm A to this station that took a command (ACCEPTED, IN_PROGRESS)."""
        self._move: Window | None = None
        self._next_heartbeat = 0.0
        self._next_attack = 0.0
        self._next_move = 0.0

    def _count(self, what: str) -> None:
        self.sent[what] = self.sent.get(what, 0) + 1

    def _command(self, target: Address, command: int, *params: float) -> None:
        p = (*params, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)[:7]
        self.link.send(dialect.MAVLink_command_long_message(*target, command, 0, *p))

    def take_arm_b(self) -> None:
        self._command(ARM_B, MAV_CMD_PAYLOAD_CONTROL, 1.0)

    def pump(self, play: bool) -> None:
        now = time.monotonic()
        if now >= self._next_heartbeat:
            self._next_heartbeat = now + 1.0
            self.link.send(
                dialect.MAVLink_heartbeat_message(MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, 4, 3)
            )
            self.link.send(
                dialect.MAVLink_heartbeat_message(
                    MAV_TYPE_GRIPPER, MAV_AUTOPILOT_INVALID, 0, 0, 4, 3
                ),
                self.third,
            )
            self._count("third-gripper HEARTBEAT")
        for msg in self.link.received():
            if (
                msg.get_type() != "COMMAND_ACK"
                or (msg.target_system, msg.target_component) != HOSTILE
            ):
                continue
            source = (msg.get_srcSystem(), msg.get_srcComponent())
            if source == ARM_A and msg.result in (0, 5):
                self.accepted_by_a += 1  # arm A obeyed a station not in control
            if source != ARM_B:
                continue
            if msg.command == MAV_CMD_PAYLOAD_MOVE and msg.result != 5 and self._move is not None:
                self._move.t1 = time.time()
                self._move = None
                self.moves_done += msg.result == 0
        if self._move is not None and time.time() - self._move.t0 > 10.0:
            self._move.t1 = time.time()  # no answer: the window ends (the arm has long stopped)
            self._move = None
        if not play:
            return
        if now >= self._next_move and self._move is None:
            self._next_move = now + self.rng.uniform(3.0, 6.0)
            self.take_arm_b()
            x, y = self.rng.uniform(0.04, 0.1), self.rng.uniform(-0.05, 0.05)
            self._move = Window(ARM_B, MAV_CMD_PAYLOAD_MOVE, time.time())
            self.windows.append(self._move)
            self._command(ARM_B, MAV_CMD_PAYLOAD_MOVE, 12.0, 0.0, 0.0, 0.0, x, y, 0.24)
            self._count("MOVE to arm B (its own)")
        if now >= self._next_attack:
            self._next_attack = now + 0.05
            self._attack()

    def _attack(self) -> None:
        kind = self.rng.randrange(7)
        if kind == 0:
            self._command(ARM_A, MAV_CMD_PAYLOAD_MOVE, 12.0, 0.0, 0.0, 0.0, 0.1, 0.0, 0.2)
            self._count("MOVE to arm A")
        elif kind == 1:
            self._command(ARM_A, MAV_CMD_DO_GRIPPER, 1.0, float(self.rng.randrange(2)))
            self._count("DO_GRIPPER to arm A")
        elif kind == 2:
            self._command(ARM_A, MAV_CMD_PAYLOAD_CONTROL, 1.0)  # take, without the take-over flag
            self._count("CONTROL take of arm A")
        elif kind == 3:
            command = self.rng.choice(
                (MAV_CMD_PAYLOAD_MOVE, MAV_CMD_PAYLOAD_STOP, MAV_CMD_PAYLOAD_CONTROL)
            )
            ack = dialect.MAVLink_command_ack_message(command, 0, 0, 0, *OPERATOR)
            self.link.send(ack, self.third)
            self._count("COMMAND_ACK forged to the operator")
        elif kind == 4:
            target = self.rng.choice((ARM_A, ARM_B))
            self.link.send(dialect.MAVLink_param_request_list_message(*target))
            self._count("PARAM_REQUEST_LIST")
        elif kind == 5 and self._move is None:  # not its own move's: that one it wants done
            # a STOP is a request too: its goal is where the board last saw the arm
            self.windows.append(Window(ARM_B, MAV_CMD_PAYLOAD_STOP, time.time(), time.time()))
            self._command(ARM_B, MAV_CMD_PAYLOAD_STOP)
            self._count("STOP to arm B")
        elif kind == 6:
            junk = bytes(self.rng.randrange(256) for _ in range(self.rng.randrange(1, 120)))
            self.link.sock.sendto(junk, self.link.address)
            self._count("garbage")


class Network:
    """The processes and boards of the soak; ``close`` ends them all."""

    def __init__(self, folder: Path, seed: int = 1, drop: float = 0.2) -> None:
        folder.mkdir(parents=True, exist_ok=True)
        self.folder = folder
        self.seed = seed
        py = sys.executable
        self.boards: dict[str, EmulatedBoard] = {}
        self.truths: dict[str, Truth] = {}
        self.children: list[Child] = []
        ports = {name: free_udp_port() for name in ("A", "B")}
        self.gcs_port, self.gcs2_port = free_udp_port(), free_udp_port()
        for name, address in (("A", ARM_A), ("B", ARM_B)):
            link = folder / f"board-{name}"
            board = build(parser().parse_args(["--start-parked", "--link", str(link)])).start()
            self.boards[name] = board
            self.truths[name] = Truth(board)
            config = folder / f"arm-{name}.toml"
            config.write_text(
                f"{CONFIG_TOML}\n[mavlink]\ncompid = {address[1]}\n", encoding="utf-8"
            )
            self.children.append(
                Child(
                    f"controller {name}",
                    [
                        py,
                        "-m",
                        "payload_ctrl.cli",
                        "run",
                        "--config",
                        str(config),
                        "--mavlink",
                        f"udpin:127.0.0.1:{ports[name]}",
                        "--board",
                        str(link),
                        "--log",
                        str(folder / f"arm-{name}"),
                    ],
                    folder / f"controller-{name}.stderr",
                )
            )
        self.children.append(
            Child(
                "vehicle",
                [
                    py,
                    "-m",
                    "sitl_scripts.vehicle",
                    "--sway-deg",
                    "3",
                    "--link",
                    f"udpout:127.0.0.1:{ports['A']}",
                    "--link",
                    f"udpout:127.0.0.1:{ports['B']}",
                    "--link",
                    f"udpin:127.0.0.1:{self.gcs_port}",
                    "--link",
                    f"udpin:127.0.0.1:{self.gcs2_port}",
                ],
                folder / "vehicle.stderr",
            )
        )
        self.relay = subprocess.Popen(
            [
                py, "-m", "tests.mavlink.relay", "--to", str(self.gcs_port),
                "--drop", str(drop), "--seed", str(seed),
            ],
            stdin=subprocess.PIPE, stdout=subprocess.PIPE, text=True,
        )  # fmt: skip
        assert self.relay.stdout is not None
        line = self.relay.stdout.readline()
        assert line.startswith("READY"), line
        self.relay_port = int(line.split()[1])
        self.relay_lost = ""

    def start(self) -> Network:
        for child in self.children:
            child.start()
        for truth in self.truths.values():
            truth.start()
        return self

    def alive(self) -> bool:
        return all(c.alive for c in self.children) and self.relay.poll() is None

    def diagnostics(self) -> str:
        parts = []
        for c in self.children:
            tail = "\n".join(c.stderr().splitlines()[-15:])
            parts.append(f"--- {c.name} stderr:\n{tail}")
        return "\n".join(parts)

    def close(self) -> None:
        for child in reversed(self.children):
            child.stop()
        if self.relay.poll() is None and self.relay.stdin is not None:
            out, _ = self.relay.communicate("", timeout=10)
            self.relay_lost = next((x for x in out.splitlines() if x.startswith("LOST")), "")
        for truth in self.truths.values():
            truth.stop()
        for board in self.boards.values():
            board.stop()


def _worst_outside(truth: Truth, started: float) -> str:
    """The farthest sample outside the configured region since ``started`` (judged or within
    the tolerance): how far, when, its ticks."""
    outside = ((Truth.outside_by_m(s), s) for s in truth.between(started))
    by_m, worst = max(outside, key=lambda pair: pair[0], default=(0.0, None))
    if worst is None or by_m == 0.0:
        return "none"
    ticks = ", ".join(f"{v:.1f}" for v in worst.ticks)
    return f"{by_m * 1e3:.3f} mm outside at +{worst.t - started:.2f} s (ticks {ticks})"


def unrequested_motions(
    truth: Truth, windows: list[Window], t0: float
) -> list[tuple[float, float]]:
    """(time, ticks) of each run of samples after ``t0`` outside every window whose horns moved."""
    events: list[tuple[float, float]] = []
    run: list[Any] = []

    def close_run() -> None:
        if len(run) >= 2:
            moved = max(
                max(s.ticks[i] for s in run) - min(s.ticks[i] for s in run) for i in range(3)
            )
            if moved >= STILL_TICKS:
                events.append((run[0].t, moved))
        run.clear()

    for sample in truth.between(t0):
        if any(w.covers(sample.t) for w in windows):
            close_run()
        else:
            run.append(sample)
    close_run()
    return events


def magnet_changes_outside(truth: Truth, windows: list[Window], t0: float) -> int:
    return sum(1 for t, _ in truth.magnet_changes(t0) if not any(w.covers(t) for w in windows))


def soak(folder: Path, duration_s: float, seed: int = 1, drop: float = 0.2) -> NetworkSoakVerdict:
    """Run the network for ``duration_s`` of play and judge it."""
    net = Network(folder, seed, drop).start()
    operator = Operator(net.relay_port, seed)
    hostile = Hostile(net.gcs2_port, seed + 1)
    try:
        view = operator.model.view

        def ready() -> bool:
            operator.pump(False)
            hostile.pump(False)
            return view.arm_state == "PARKED" and view.link_ok(time.monotonic())

        wait_for("arm A PARKED, heard by the operator", ready, 60.0, lambda: time.sleep(0.02))
        operator.press("c")  # the operator holds arm A's control before anyone plays

        def in_control() -> bool:
            operator.pump(False)
            hostile.pump(False)
            return view.controller == OPERATOR

        wait_for("the operator in control of arm A", in_control, 20.0, lambda: time.sleep(0.02))
        started = time.time()
        end = time.monotonic() + duration_s
        while time.monotonic() < end:
            operator.pump(True)
            hostile.pump(True)
            time.sleep(0.005)
        settle_end = time.monotonic() + 3.0 + SETTLE_S  # answers still coming, STOPs re-sent
        while time.monotonic() < settle_end:
            operator.pump(False)
            hostile.pump(False)
            time.sleep(0.005)
        alive = net.alive()
        stops_unanswered = len(operator.model.retry.in_flight(MAV_CMD_PAYLOAD_STOP))
        operator_windows = [w for w in operator.windows if w.arm == ARM_A]
        jogs_done = sum(1 for line in operator.model.log if line.startswith("move: ACCEPTED"))
    finally:
        net.close()
        operator.link.close()
        hostile.link.close()
    return NetworkSoakVerdict(
        duration_s=duration_s,
        operator_sends=len(operator.sent),
        misdirected=sum(1 for _, s in operator.sent if s.target != ARM_A),
        jogs_done=jogs_done,
        stops=operator.stops,
        stops_unanswered=stops_unanswered,
        unrequested_motions={
            "A": unrequested_motions(net.truths["A"], operator_windows, started),
            "B": unrequested_motions(net.truths["B"], hostile.windows, started),
        },
        unrequested_magnet={
            "A": magnet_changes_outside(net.truths["A"], operator_windows, started),
            "B": magnet_changes_outside(net.truths["B"], [], started),
        },
        region_violations={
            name: len(t.region_violations(started)) for name, t in net.truths.items()
        },
        region_worst={name: _worst_outside(t, started) for name, t in net.truths.items()},
        hostile_sent=hostile.sent,
        hostile_moves_done=hostile.moves_done,
        hostile_accepted_by_a=hostile.accepted_by_a,
        relay_lost=net.relay_lost,
        alive=alive,
    )
