"""The model's servo bus master: Dynamixel Protocol 1.0 on its ``BusPort``. At boot and after a
servo comes back it sets each servo up (model and firmware read, status return level, angle,
speed and torque limits, torque on, the goal); each poll reads the servos' state; while a servo
does not answer, every fourth poll PINGs one id the board does not drive (a servo set up with a
wrong id answers)."""

from __future__ import annotations

from dataclasses import dataclass, field, replace

from mcu_emulator.ax12 import Addr
from mcu_emulator.bus import BusPort
from mcu_emulator.dynamixel import Instruction, PacketDecoder, encode_packet, encode_sync_write
from mcu_emulator.firmware.config import FirmwareConfig, FirmwareCounters, Ticks3
from payload_ctrl.board.protocol import FULL_TORQUE, NO_POSITION, NO_SERVO_ID

_POLL_FIRST = Addr.TORQUE_LIMIT
_CHECK_FIRST = Addr.TORQUE_ENABLE
"""The poll reads Torque Limit .. Moving of each servo (an alarm Shutdown sets Torque Limit 0), and
of one servo in turn from Torque Enable on (a restart sets it 0)."""
_SETUP_FIRST = Addr.MODEL_NUMBER
_SETUP_LEN = Addr.STATUS_RETURN_LEVEL - Addr.MODEL_NUMBER + 1
_SCAN_IDS = 254
"""Dynamixel ids 0..253 (0xFE is the broadcast id)."""
_SCAN_EVERY = 4
"""Polls between two scan PINGs (3.5 ms of bus every 80 ms)."""
_POLL_TRIES = 3
"""A poll read in one pass is read again, twice at most, until whole."""


@dataclass(slots=True)
class ServoState:
    """What the firmware knows of one servo from its last poll."""

    answered: bool = False
    configured: bool = False
    position: int = NO_POSITION
    load: int = 0
    error: int = 0
    temperature_c: int = 0
    voltage_dv: int = 0
    moving: bool = False
    model: int = 0
    """Model Number read at set-up (0 = never)."""
    firmware: int = 0
    """Firmware Version read at set-up (0 = never)."""
    torque_limit: int = FULL_TORQUE
    """The Torque Limit the board writes (LIMIT)."""
    speed_cap: int = 0
    """The fastest the board drives it, units (LIMIT; the speed limit from boot)."""
    shut_down: bool = False
    """Its Torque Limit reads 0: its alarm Shutdown stopped it (STATUS SERVO_SHUTDOWN)."""


@dataclass(slots=True)
class ServoMaster:
    """The three servos as the firmware knows them, the goals it last drove them to, and the bus
    scan for a servo with a wrong id (``stray_id``)."""

    config: FirmwareConfig
    bus: BusPort
    counters: FirmwareCounters
    servos: list[ServoState] = field(default_factory=lambda: [ServoState() for _ in range(3)])
    goals: Ticks3 | None = None
    speeds: Ticks3 = (0, 0, 0)
    stray_id: int = NO_SERVO_ID
    _scan_next: int = 0
    _scan_wait: int = 0
    _check_next: int = 0
    """The servo whose poll also reads Torque Enable."""
    polling: bool = False
    """A periodic poll is under way (``poll_step``)."""
    spoiled: bool = False
    """The last periodic poll was not whole: the next is read in one pass (``poll``)."""
    shown: list[ServoState] = field(default_factory=lambda: [ServoState() for _ in range(3)])
    """The servos as the last whole poll read them: what STATUS shows (``aside``)."""
    _poll_next: int = 0
    _poll_missing: bool = False
    _aside: bool = False
    """Work not a poll's own READ since the poll's first reading (``aside``)."""
    _poll_silent: set[int] = field(default_factory=set)
    """The servos the periodic poll's set-up found silent."""

    def __post_init__(self) -> None:
        for s, lim in zip(self.servos, self.config.speed_limit_units, strict=True):
            s.speed_cap = lim

    def arrived(self) -> bool:
        """Every servo answered, stopped, and stands within ``arrive_ticks`` of the last goal,
        as the last whole poll shows it (what the companion sees when the magnet acts)."""
        goals = self.goals
        near = self.config.arrive_ticks
        return goals is not None and all(
            s.answered and not s.moving and abs(s.position - g) <= near
            for s, g in zip(self.shown, goals, strict=True)
        )

    def drive(self, goals: Ticks3, speeds: Ticks3, now: float) -> None:
        """Goal Position and Moving Speed of the three servos in one SYNC_WRITE, then a poll, so
        that the STATUS answering the command already shows the motion."""
        self.goals = goals
        self.speeds = speeds
        rows = [
            (ident, goal.to_bytes(2, "little") + speed.to_bytes(2, "little"))
            for ident, goal, speed in zip(self.config.servo_ids, goals, speeds, strict=True)
        ]
        self.bus.transfer(encode_sync_write(Addr.GOAL_POSITION, rows), now)
        self.poll(now)

    def aside(self) -> None:
        """Count work that is not a poll's own READ: a companion frame handled, a READ sent
        again, a LIMIT's write, the magnet's record (a servo's set-up runs before a poll's first
        reading). STATUS shows a whole poll, one with none of
        it between its first reading and its last, so its readings follow one another at the
        bus's pace; or one with a servo unread, as it is (the companion moves nothing while a
        servo is unread, and the rest must still be seen)."""
        self._aside = True

    def write_torque_limits(self, now: float) -> None:
        """Each servo's Torque Limit as the board keeps it, in one SYNC_WRITE."""
        self.aside()
        rows = [
            (ident, s.torque_limit.to_bytes(2, "little"))
            for s, ident in zip(self.servos, self.config.servo_ids, strict=True)
        ]
        self.bus.transfer(encode_sync_write(Addr.TORQUE_LIMIT, rows), now)

    def request(
        self, ident: int, instruction: int, params: bytes, now: float, retries: int | None = None
    ) -> tuple[int, bytes] | None:
        """One instruction to one servo, re-sent up to ``retries`` times (default
        ``bus_retries``) while no good answer comes: its status packet's (error bits, params), or
        None."""
        packet_bytes = encode_packet(ident, instruction, params)
        expect = 6 + (params[1] if instruction == Instruction.READ else 0)
        for attempt in range(self.config.bus_retries + 1 if retries is None else retries + 1):
            answer = self.bus.transfer(packet_bytes, now, expect, self.config.bus_timeout_s)
            answer = answer[:64]  # the core's receive buffer
            for packet in PacketDecoder().feed(answer):
                if packet.checksum_ok and packet.ident == ident:
                    if attempt:
                        self.aside()
                    return packet.code, packet.params
        return None

    def _setup_read(self, ident: int, now: float) -> bytes | None:
        """The set-up READ of addresses 0..16. Unanswered, the servo is PINGed (answered at every
        Status Return Level): one that answers was set to level 0, so it is set to 2 and read
        again; None when it stays silent."""
        read = bytes((_SETUP_FIRST, _SETUP_LEN))
        setup = self.request(ident, Instruction.READ, read, now, retries=0)
        if setup is not None and len(setup[1]) == _SETUP_LEN:
            return setup[1]
        if self.request(ident, Instruction.PING, b"", now, retries=0) is None:
            return None
        level = bytes((Addr.STATUS_RETURN_LEVEL, 2))
        self.request(ident, Instruction.WRITE, level, now, retries=0)
        setup = self.request(ident, Instruction.READ, read, now)
        return setup[1] if setup is not None and len(setup[1]) == _SETUP_LEN else None

    def _configure(self, index: int, now: float) -> bool | None:
        """Model and firmware read, status return level 2, angle limits (only when they differ:
        EEPROM), speed and torque limits, torque on, and the goal when the board has one (a servo
        set up late, or again after a restart, goes where the others went): True done, False a
        later step unanswered, None the servo did not answer the set-up read (silent). A servo
        whose Torque Limit reads 0 keeps it: its alarm Shutdown set it (the servos keep their
        12 V through a board reset, and the board never sets 0), and writing it would drive that
        servo again."""
        ident = self.config.servo_ids[index]
        s = self.servos[index]
        lo, hi = self.config.limits_ticks[index]
        table = self._setup_read(ident, now)
        if table is None:
            return None
        if table[Addr.STATUS_RETURN_LEVEL - _SETUP_FIRST] != 2:
            # without it the servo never answers a WRITE
            self.request(ident, Instruction.WRITE, bytes((Addr.STATUS_RETURN_LEVEL, 2)), now)
        s.model = table[Addr.MODEL_NUMBER] | table[Addr.MODEL_NUMBER + 1] << 8
        s.firmware = table[Addr.FIRMWARE_VERSION]
        wanted = lo.to_bytes(2, "little") + hi.to_bytes(2, "little")
        at = Addr.CW_ANGLE_LIMIT - _SETUP_FIRST
        if table[at : at + 4] != wanted:
            self.request(ident, Instruction.WRITE, bytes((Addr.CW_ANGLE_LIMIT,)) + wanted, now)
        limit = self.request(ident, Instruction.READ, bytes((Addr.TORQUE_LIMIT, 2)), now)
        if limit is None or len(limit[1]) != 2:
            return False
        s.shut_down = limit[1] == b"\0\0"
        # Moving Speed and Torque Limit, RAM at 32..35 (Moving Speed alone after a Shutdown)
        caps = s.speed_cap.to_bytes(2, "little")
        if not s.shut_down:
            caps += s.torque_limit.to_bytes(2, "little")
        ok = self.request(ident, Instruction.WRITE, bytes((Addr.MOVING_SPEED,)) + caps, now)
        torque = self.request(ident, Instruction.WRITE, bytes((Addr.TORQUE_ENABLE, 1)), now)
        done = ok is not None and torque is not None
        if self.goals is not None:
            # Goal Position and Moving Speed, RAM at 30..33
            goal = self.goals[index].to_bytes(2, "little")
            goal += self.speeds[index].to_bytes(2, "little")
            write = bytes((Addr.GOAL_POSITION,)) + goal
            done &= self.request(ident, Instruction.WRITE, write, now) is not None
        return done

    def _scan(self, now: float) -> None:
        """The bus scan while a servo does not answer: every ``_SCAN_EVERY`` polls, PING the next
        id the board does not drive, once; an answer is a servo set up with a wrong id."""
        self._scan_wait += 1
        if self._scan_wait < _SCAN_EVERY:
            return
        self._scan_wait = 0
        own = self.config.servo_ids
        ident = self._scan_next
        while ident in own:
            ident = (ident + 1) % _SCAN_IDS
        self._scan_next = (ident + 1) % _SCAN_IDS
        if self.request(ident, Instruction.PING, b"", now, retries=0) is not None:
            self.stray_id = ident
        elif self.stray_id == ident:
            self.stray_id = NO_SERVO_ID

    def poll(self, now: float) -> None:
        """The whole poll in one pass (the boot's; the one after a SYNC_WRITE, so that the
        STATUS answering a command shows the servos read after the write; a periodic one after
        one that was not whole), again when a READ was sent again between its readings; a
        periodic poll under way ends with it."""
        missing = False
        whole = 0
        self.spoiled = False
        for _ in range(_POLL_TRIES):
            if whole == 3 or missing:
                break
            silent = self._set_up(now)
            for i in range(3):
                missing |= self._poll_servo(i, i in silent, now)
                if i == 0:
                    self._aside = False  # from the first reading on
                if not self._aside:
                    whole = i + 1
        self._show(3 if missing else whole)
        self._poll_end(missing, now)
        self.polling = False

    def _show(self, whole: int) -> None:
        """What STATUS shows from now: the servos as the poll just read them, the first
        ``whole`` of them read one after another; a servo read after work aside shows unread."""
        for i, s in enumerate(self.servos):
            seen = replace(s)
            if i >= whole:
                seen.answered = False
            self.shown[i] = seen

    def poll_step(self, now: float) -> None:
        """The periodic poll, one servo a main-loop pass (``polling`` until the third): the loop
        takes the companion's bytes between two reads, so a command waits for one servo's read,
        not for the whole poll."""
        if not self.polling:
            self.polling, self._poll_next, self._poll_missing = True, 0, False
            self._poll_silent = self._set_up(now)
        while True:  # a servo found silent has no read to wait for: the next in the same pass
            i = self._poll_next
            self._poll_missing |= self._poll_servo(i, i in self._poll_silent, now)
            if i == 0:
                self._aside = False  # from the first reading on
            self._poll_next += 1
            if self._poll_next == 3 or self._poll_next not in self._poll_silent:
                break
        if self._poll_next == 3:
            self.polling = False
            # not whole: STATUS shows the last whole poll still, and the next is read in one
            # pass (no frame comes between its readings: a stream of frames cannot keep it old)
            self.spoiled = self._aside and not self._poll_missing
            if not self.spoiled:
                self._show(3)
            self._poll_end(self._poll_missing, now)

    def _set_up(self, now: float) -> set[int]:
        """The set-up of each servo that needs one, before a poll's first reading (so that none
        comes between two readings): the servos that stayed silent (their poll reads would time
        out too)."""
        silent = set()
        for i, s in enumerate(self.servos):
            if not s.configured:
                setup = self._configure(i, now)
                s.configured = setup is True
                if setup is None:
                    silent.add(i)
        return silent

    def _poll_servo(self, i: int, silent: bool, now: float) -> bool:
        """Servo ``i``'s READ in the poll (none when its set-up found it ``silent``); True when
        it did not answer."""
        ident = self.config.servo_ids[i]
        s = self.servos[i]
        first = _CHECK_FIRST if i == self._check_next else _POLL_FIRST
        size = Addr.MOVING - first + 1
        answer = (
            None  # its poll read would time out too
            if silent
            else self.request(ident, Instruction.READ, bytes((first, size)), now)
        )
        if answer is None or len(answer[1]) != size:
            if s.answered:
                self.counters.servo_timeouts += 1
            s.answered = False
            s.configured = False
            s.position = NO_POSITION
            s.moving = False
            s.error = 0
            return True
        error, data = answer

        def item(addr: int, n: int = 1) -> int:
            return int.from_bytes(data[addr - first : addr - first + n], "little")

        raw_load = item(Addr.PRESENT_LOAD, 2)
        torque_limit = item(Addr.TORQUE_LIMIT, 2)
        s.answered = True
        s.position = item(Addr.PRESENT_POSITION, 2)
        s.load = -(raw_load & 0x3FF) if raw_load & 0x400 else raw_load & 0x3FF
        s.voltage_dv = item(Addr.PRESENT_VOLTAGE)
        s.temperature_c = item(Addr.PRESENT_TEMPERATURE)
        s.moving = bool(item(Addr.MOVING))
        s.error = error
        s.shut_down = torque_limit == 0  # left so: reported, never rewritten
        if not s.shut_down and (
            torque_limit != s.torque_limit
            or (first == _CHECK_FIRST and item(Addr.TORQUE_ENABLE) != 1)
        ):
            # a restart (RAM back to its defaults: Torque Enable 0) or another master changed
            # it: set it up again at the next poll, goal included
            s.configured = False
        return False

    def _poll_end(self, missing: bool, now: float) -> None:
        """The next servo to check, and the bus scan while one is missing."""
        self._check_next = (self._check_next + 1) % 3
        if missing:
            self._scan(now)
        else:
            self.stray_id = NO_SERVO_ID
