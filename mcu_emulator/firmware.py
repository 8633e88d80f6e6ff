"""The STM32 firmware of thesis 4.2 in Python: the oracle of the compiled core (``firmware/core``).

The emulator runs the C core (``mcu_emulator.native``); this model of it is kept so that a
differential test can hold the two to the same bytes out for the same inputs. Change both together.

Boot: count the boot in flash, set the magnet PWM to neutral, read each servo's model and firmware,
set its angle limits, speed and torque limits and torque, and park. Main loop: decode received
frames; re-check the travel limits (refuse, do not move); drive the servos with SYNC_WRITE; set the
magnet PWM; poll the servos; report STATUS periodically and after every command, INFO when asked;
while a servo does not answer, PING one id it does not drive every fourth poll (a servo set up
with a wrong id answers). The firmware reaches the servos only through
Dynamixel Protocol 1.0 bytes on its ``BusPort`` and the magnet only through its PWM pulse width.

The magnet record: the firmware cannot sense the magnet, so it keeps in flash the last state it
drove the magnet to and whether a change was under way. After a reset it reports that state, or
UNKNOWN when a change was under way (or nothing was ever recorded) until a grab or release ends.

The magnet's own controller acts on the pulse level (it re-fires charge cycles while a grab pulse
lasts), so a grab or release pulse is held for ``epm_pulse_s`` and then returned to neutral; the
state is reported reached after the datasheet's switching time.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from mcu_emulator.ax12 import Addr
from mcu_emulator.bus import BusPort
from mcu_emulator.dynamixel import Instruction, PacketDecoder, encode_packet, encode_sync_write
from mcu_emulator.epm import DUTY_FULL, DUTY_REFILL, DUTY_REFILL_S, DUTY_USE_PER_S, OFF_S, ON_S
from mcu_emulator.flash import Flash, Record
from payload_ctrl.board.convert import board_limits, joint_tick, speed_units
from payload_ctrl.board.protocol import (
    COMMAND_IDS,
    FULL_TORQUE,
    NO_POSITION,
    NO_SEQ,
    NO_SERVO_ID,
    ArmCommand,
    BacaDecoder,
    DropReason,
    InfoReport,
    InfoRequest,
    LimitCommand,
    MagnetCommand,
    MagnetOp,
    MagnetReport,
    Message,
    MsgId,
    ParkCommand,
    Ping,
    RefusalReason,
    RefusalReport,
    Rejected,
    ServoInfo,
    ServoReport,
    StatusFlags,
    StatusReport,
    encode,
    payload_size,
)
from payload_ctrl.kinematics.arm import ArmModel, default_arm

Ticks3 = tuple[int, int, int]
STATUS_FRAME_BYTES = payload_size(MsgId.STATUS) + 4
"""'b', size, id, payload, checksum."""
TX_RING_BYTES = 128
"""The firmware's UART transmit ring buffer (DMA reads from it): four STATUS frames."""
TX_BUFFER_BYTES = 512
"""The core's output buffer; a frame that does not fit is dropped (``tx_overflow``)."""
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
FIRMWARE_VERSION = (1, 2, 0)
"""The firmware's version (firmware/core/version.h), reported in INFO."""


@dataclass(frozen=True, slots=True)
class FirmwareConfig:
    """What is compiled into the firmware.

    Attributes
    ----------
    servo_ids:
        Dynamixel ids of the servos of joints 1..3.
    limits_ticks:
        The board's own copy of the travel limits, (low, high) ticks per servo.
    speed_limit_units:
        Speed limit per servo, AX-12A units (0.111 RPM).
    park_ticks:
        Parking pose, ticks.
    status_period_s, poll_period_s:
        Periodic STATUS and servo poll intervals (s).
    park_timeout_s:
        The boot park ends when the servos stop or after this long (s).
    epm_on_us, epm_off_us, epm_neutral_us:
        Magnet PWM pulse widths (us): grab, release, change nothing.
    epm_pulse_s:
        How long a grab or release pulse is held before the PWM returns to neutral (s); shorter
        than one charge cycle, so the magnet's controller runs exactly one change.
    epm_on_settle_s, epm_off_settle_s:
        From the pulse's start to reporting ON / OFF (s): the datasheet's switching times (ON
        about 0.75 s, OFF about 1.2 s) with a margin.
    bus_retries:
        Re-sends of a servo instruction that got no good answer.
    bus_timeout_s:
        How long the bus master waits for a servo's answer to begin (s).
    arrive_ticks:
        A stopped servo this close to its goal (ticks) has arrived.
    watchdog_s:
        The watchdog is kicked only while the servo poll ran within this (s).
    build_id:
        Reported in INFO: the first 32 bits of the git commit built from (0 = unknown).
    epm_refill_s, epm_refill, epm_credit_full, epm_on_cost, epm_off_cost:
        The board's copy of the EPM's duty-cycle limiter (``mcu_emulator.epm``): refilled by
        ``epm_refill`` units every ``epm_refill_s`` up to ``epm_credit_full``, charged a cycle's
        use when a pulse starts.
    epm_credit_reserve:
        A pulse starts only while the copy holds at least this (units); an action that comes
        earlier waits (MAGNET_PENDING), so the EPM never ignores a pulse.
    """

    servo_ids: Ticks3
    limits_ticks: tuple[tuple[int, int], tuple[int, int], tuple[int, int]]
    speed_limit_units: Ticks3
    park_ticks: Ticks3
    status_period_s: float = 0.05
    poll_period_s: float = 0.02
    park_timeout_s: float = 8.0
    epm_on_us: float = 2125.0
    epm_off_us: float = 870.0
    epm_neutral_us: float = 1500.0
    epm_pulse_s: float = 0.5
    epm_on_settle_s: float = 1.0
    epm_off_settle_s: float = 1.5
    bus_retries: int = 1
    bus_timeout_s: float = 0.003
    arrive_ticks: int = 8
    watchdog_s: float = 0.25
    build_id: int = 0
    epm_refill_s: float = DUTY_REFILL_S
    epm_refill: int = round(DUTY_REFILL)
    epm_credit_full: int = round(DUTY_FULL)
    epm_on_cost: int = round(DUTY_USE_PER_S * ON_S)
    epm_off_cost: int = round(DUTY_USE_PER_S * OFF_S)
    epm_credit_reserve: int = 2 * round(DUTY_REFILL)
    """Two refill steps: the EPM's refill runs on its own phase."""

    @classmethod
    def for_arm(cls, arm: ArmModel | None = None, status_hz: float = 20.0) -> FirmwareConfig:
        """The configuration for an arm (default: the thesis arm)."""
        arm = arm or default_arm()
        j = arm.joints
        if not status_hz > 0 or not math.isfinite(status_hz):
            raise ValueError(f"status rate {status_hz} Hz: need a finite rate > 0")
        return cls(
            servo_ids=(j[0].servo_id, j[1].servo_id, j[2].servo_id),
            limits_ticks=board_limits(arm),
            speed_limit_units=(
                speed_units(j[0].max_speed_rad_s),
                speed_units(j[1].max_speed_rad_s),
                speed_units(j[2].max_speed_rad_s),
            ),
            park_ticks=(
                joint_tick(j[0], arm.park_rad[0]),
                joint_tick(j[1], arm.park_rad[1]),
                joint_tick(j[2], arm.park_rad[2]),
            ),
            status_period_s=1.0 / status_hz,
        )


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
class FirmwareCounters:
    """Counts since boot."""

    commands_taken: int = 0
    refused: int = 0
    statuses_sent: int = 0
    statuses_skipped: int = 0
    """Periodic statuses not sent because the UART was still busy with earlier bytes."""
    servo_timeouts: int = 0
    resent: int = 0
    """Commands whose seq was the last one taken: answered with a STATUS, nothing else done."""
    tx_overflow: int = 0


@dataclass(slots=True)
class Firmware:
    """The firmware and its RAM; a reset is a new ``Firmware`` over the same flash, bus and PWM
    (``BoardModel.brownout``)."""

    config: FirmwareConfig
    bus: BusPort
    set_pwm_us: Callable[[float, float], None]
    """Writes the magnet PWM pulse width (us) at a time (s)."""
    flash: Flash = field(default_factory=Flash)
    brownout: bool = False
    decoder: BacaDecoder = field(default_factory=lambda: BacaDecoder(COMMAND_IDS))
    servos: list[ServoState] = field(default_factory=lambda: [ServoState() for _ in range(3)])
    counters: FirmwareCounters = field(default_factory=FirmwareCounters)
    last_seq: int = NO_SEQ
    flags: StatusFlags = StatusFlags.NONE
    magnet: MagnetReport = MagnetReport.UNKNOWN
    _pending_magnet: MagnetOp = MagnetOp.KEEP
    _pending_on_arrival: bool = False
    _goals: Ticks3 | None = None
    _speeds: Ticks3 = (0, 0, 0)
    _tx_dropped: bool = False
    """A frame was dropped since the last STATUS sent (flag TX_OVERFLOW)."""
    _epm_credit: int = 0
    """The copy of the EPM's duty counter (units); full at boot."""
    _epm_refilled_at: int = 0
    """The copy's last refill step (us)."""
    _magnet_target: MagnetReport = MagnetReport.UNKNOWN
    _t: int = 0
    _rx_dropped: int = 0
    """Candidate frames dropped, counted as each is handled (STATUS rx_errors): a STATUS answering
    a frame counts only the drops before it, even when one byte completes several frames."""
    """The time of the current pass, whole microseconds (the core's clock)."""
    _magnet_done_at: float = math.inf
    _pulse_end_at: float = math.inf
    _record: Record = field(default_factory=Record)
    _parking_until: float = -math.inf
    _next_status: float = -math.inf
    _next_poll: float = -math.inf
    """Deadlines in microseconds, as integers (or +-inf): the core's integer clock, so the two
    agree to the microsecond."""
    _rx: bytearray = field(default_factory=bytearray)
    _tx: bytearray = field(default_factory=bytearray)
    _booted: bool = False
    stray_id: int = NO_SERVO_ID
    _scan_next: int = 0
    _scan_wait: int = 0
    _check_next: int = 0
    """The servo whose poll also reads Torque Enable."""

    def __post_init__(self) -> None:
        for s, lim in zip(self.servos, self.config.speed_limit_units, strict=True):
            s.speed_cap = lim
        self._epm_credit = self.config.epm_credit_full

    # ------------------------------------------------------------ boot

    def boot(self, now: float) -> None:
        """Power-on or reset at ``now`` (s): thesis 4.2 initialisation, then park."""
        self._t = micros(now)
        r = self.flash.load()
        self._store(Record((r.boot_count + 1) & 0xFFFF, r.magnet, r.changing))
        self.set_pwm_us(self.config.epm_neutral_us, now)
        self.magnet = MagnetReport.UNKNOWN if r.changing else r.magnet
        if self.brownout:
            self.flags |= StatusFlags.BROWNOUT_RESET
        self._booted = True
        self._epm_refilled_at = self._t
        self._poll(now)
        self._park(now)
        self.flags |= StatusFlags.PARKING
        self._parking_until = self._t + micros(self.config.park_timeout_s)
        self._next_status = self._t

    # ------------------------------------------------------------ I/O with the companion

    def receive(self, data: bytes) -> None:
        """Bytes arrived on the companion UART (the DMA buffer)."""
        self._rx += data

    def step(self, now: float, tx_backlog: int = 0) -> bytes:
        """Run the main loop up to ``now`` (s); returns the bytes to send to the companion.

        ``tx_backlog``: bytes still queued in the UART from before; a periodic STATUS that would
        not fit in the TX_RING_BYTES ring buffer is skipped (counted in ``statuses_skipped``).
        """
        if not self._booted:
            self.boot(now)
        t = self._t = micros(now)
        if self._rx:
            data, self._rx = bytes(self._rx), bytearray()
            for b in data:  # the firmware takes each frame as its last byte arrives
                for item in self.decoder.feed(bytes((b,))):
                    self._handle(item, now)
        if t >= self._pulse_end_at:
            self._pulse_ended(now)
        if t >= self._magnet_done_at:
            self._magnet_settled(now)
        if t >= self._next_poll:
            self._poll(now)
            self._next_poll = t + micros(self.config.poll_period_s)
        self._magnet_try(now)
        # the boot park ends when every servo stands at its park goal, or on its timeout
        if self.flags & StatusFlags.PARKING and (t >= self._parking_until or self._arrived()):
            self.flags &= ~StatusFlags.PARKING
        if t >= self._next_status:
            # keep the rate's phase; a loop late by a whole period starts a new one (no burst)
            period = micros(self.config.status_period_s)
            following = self._next_status + period
            self._next_status = following if following > t else t + period
            if tx_backlog + len(self._tx) + STATUS_FRAME_BYTES <= TX_RING_BYTES:
                self._send_status()
            else:
                self.counters.statuses_skipped += 1
        # the port moves into its transmit ring what fits beside the bytes still in it
        room = max(0, TX_RING_BYTES - tx_backlog)
        out = bytes(self._tx[:room])
        del self._tx[:room]
        return out

    def next_deadline(self) -> float:
        """The next time (s) the main loop has work without new input."""
        due = min(self._next_status, self._next_poll, self._magnet_done_at, self._pulse_end_at)
        if self._magnet_ready() and self._magnet_done_at == math.inf:
            due = min(due, self._credit_at())  # a magnet action waiting for the EPM's credit
        return due / 1e6

    def _handle(self, item: Message | Rejected, now: float) -> None:
        if isinstance(item, Rejected):
            self._rx_dropped += 1
            self._rejected(item)
        elif isinstance(item, Ping):
            self._send_status()
        elif isinstance(item, InfoRequest):
            self._send_info()
        elif (
            isinstance(item, (ArmCommand, ParkCommand, MagnetCommand, LimitCommand))
            and item.seq == self.last_seq
        ):  # a re-send of the command taken: answer, change nothing
            self.counters.resent += 1
            self._send_status()
        elif isinstance(item, ArmCommand):
            self._arm_command(item, now)
        elif isinstance(item, LimitCommand):
            self._limit_command(item, now)
        elif isinstance(item, ParkCommand):
            self._park(now)
            self._pending_magnet = MagnetOp.KEEP
            self._taken(item.seq)
        elif isinstance(item, MagnetCommand):
            if self._magnet_ok(item.action, item.seq):
                self._set_pending_magnet(item.action, False, now)
                self._taken(item.seq)
        else:  # a report: the decoder accepts commands only
            raise AssertionError(f"decoder passed {item!r}")

    def _rejected(self, item: Rejected) -> None:
        """Refuse a damaged frame; the decoder's counters keep the record (STATUS rx_errors)."""
        if item.reason == DropReason.BAD_CHECKSUM:
            # bytes that do not even name a command are line noise: counted, not answered
            if item.msg_id in COMMAND_IDS:
                self._refuse(NO_SEQ, RefusalReason.BAD_CHECKSUM)
            return
        self._refuse(item.seq, RefusalReason(item.reason), item.msg_id)

    def _arm_command(self, cmd: ArmCommand, now: float) -> None:
        if self.flags & StatusFlags.PARKING:
            self._refuse(cmd.seq, RefusalReason.BUSY)
            return
        for i, (goal, (lo, hi)) in enumerate(
            zip(cmd.goal_ticks, self.config.limits_ticks, strict=True)
        ):
            if not lo <= goal <= hi:
                self.flags |= StatusFlags.LIMIT_REFUSED
                self._refuse(cmd.seq, RefusalReason.OUTSIDE_LIMITS, i + 1)
                return
        s = self.servos
        v = cmd.speed_units
        speeds = (
            _clamp_speed(v[0], s[0].speed_cap),
            _clamp_speed(v[1], s[1].speed_cap),
            _clamp_speed(v[2], s[2].speed_cap),
        )
        self._drive(cmd.goal_ticks, speeds, now)
        # KEEP replaces an earlier ARM_COMMAND's action (that move is superseded), never a
        # MAGNET frame's waiting for the EPM's budget: that one was asked for on its own
        if cmd.magnet != MagnetOp.KEEP or self._pending_on_arrival:
            self._set_pending_magnet(cmd.magnet, True, now)
        self._taken(cmd.seq)

    def _limit_command(self, cmd: LimitCommand, now: float) -> None:
        """Torque and speed caps; nothing moves. Refused BUSY during the boot park and while a
        servo reports errors (writing Torque Limit would end its error shutdown)."""
        if self.flags & StatusFlags.PARKING:
            self._refuse(cmd.seq, RefusalReason.BUSY)
            return
        for k, s in enumerate(self.servos):
            if s.error or s.shut_down:
                self._refuse(cmd.seq, RefusalReason.BUSY, k + 1)
                return
        rows = []
        for s, ident, torque, speed, lim in zip(
            self.servos,
            self.config.servo_ids,
            cmd.torque_limits,
            cmd.speed_limits,
            self.config.speed_limit_units,
            strict=True,
        ):
            s.torque_limit = torque or FULL_TORQUE
            s.speed_cap = lim if speed == 0 else min(speed, lim)
            rows.append((ident, s.torque_limit.to_bytes(2, "little")))
        self.bus.transfer(encode_sync_write(Addr.TORQUE_LIMIT, rows), now)
        self._taken(cmd.seq)

    def _taken(self, seq: int) -> None:
        self.last_seq = seq
        self.flags &= ~StatusFlags.LIMIT_REFUSED
        self.counters.commands_taken += 1
        self._send_status()

    def _refuse(self, seq: int, reason: RefusalReason, detail: int = 0) -> None:
        self.counters.refused += 1
        self._emit(encode(RefusalReport(seq, reason, detail)))

    def _emit(self, frame: bytes) -> bool:
        """Queue a frame; False when the output buffer is full and it is dropped."""
        if len(self._tx) + len(frame) > TX_BUFFER_BYTES:
            self.counters.tx_overflow += 1
            self._tx_dropped = True
            return False
        self._tx += frame
        return True

    def _send_info(self) -> None:
        servos = tuple(
            ServoInfo(ident, s.model, s.firmware, s.torque_limit, s.speed_cap)
            for ident, s in zip(self.config.servo_ids, self.servos, strict=True)
        )
        info = InfoReport(
            FIRMWARE_VERSION,
            self.config.build_id,
            self.stray_id,
            (servos[0], servos[1], servos[2]),
        )
        self._emit(encode(info))

    def _send_status(self) -> None:
        s = self.servos
        flags = self.flags
        if any(not x.answered for x in s):
            flags |= StatusFlags.SERVO_TIMEOUT
        if any(x.error for x in s if x.answered):
            flags |= StatusFlags.SERVO_ERROR
        if any(x.shut_down for x in s if x.answered):
            flags |= StatusFlags.SERVO_SHUTDOWN
        if self._tx_dropped:
            flags |= StatusFlags.TX_OVERFLOW
        if self._pending_magnet != MagnetOp.KEEP:
            flags |= StatusFlags.MAGNET_PENDING
        volts = [x.voltage_dv for x in s if x.answered]
        report = StatusReport(
            last_seq=self.last_seq,
            boot_count=self._record.boot_count,
            flags=flags,
            magnet=self.magnet,
            moving=(s[0].moving, s[1].moving, s[2].moving),
            voltage_dv=min(volts) if volts else 0,
            rx_errors=self._rx_dropped & 0xFF,
            servos=(_servo_report(s[0]), _servo_report(s[1]), _servo_report(s[2])),
        )
        if self._emit(encode(report)):
            self._tx_dropped = False  # said
        self.counters.statuses_sent += 1

    # ------------------------------------------------------------ magnet

    def _magnet_ok(self, action: MagnetOp, seq: int) -> bool:
        """False (and refused BUSY) when ``action`` would reverse a change under way."""
        changing = self._magnet_done_at < math.inf
        if action == MagnetOp.KEEP or not changing:
            return True
        if self._target_of(action) == self._magnet_target:
            return True
        self._refuse(seq, RefusalReason.BUSY)
        return False

    def _arrived(self) -> bool:
        """Every servo answered, stopped, and stands within ``arrive_ticks`` of the last goal."""
        goals = self._goals
        near = self.config.arrive_ticks
        return goals is not None and all(
            s.answered and not s.moving and abs(s.position - g) <= near
            for s, g in zip(self.servos, goals, strict=True)
        )

    def _magnet_ready(self) -> bool:
        """Whether the pending action can start once the EPM's credit allows: not waiting for the
        arm, and no change the other way under way (it waits for that to end)."""
        action = self._pending_magnet
        if action == MagnetOp.KEEP or (self._pending_on_arrival and not self._arrived()):
            return False
        changing = self._magnet_done_at < math.inf
        return not (changing and self._target_of(action) != self._magnet_target)

    def _magnet_try(self, now: float) -> None:
        """The pending action (MAGNET at once, an ARM_COMMAND's on arrival): nothing while a
        change to the same target runs (on the way), else a pulse once the EPM's credit allows."""
        if not self._magnet_ready():
            return
        target = self._target_of(self._pending_magnet)
        if self._magnet_done_at < math.inf:
            self._pending_magnet = MagnetOp.KEEP  # the same target: on the way
            return
        self._refill()
        if self._epm_credit < self.config.epm_credit_reserve:
            return  # the EPM would ignore it: it waits (MAGNET_PENDING)
        self._pending_magnet = MagnetOp.KEEP
        self._pulse(target, now)

    def _set_pending_magnet(self, action: MagnetOp, on_arrival: bool, now: float) -> None:
        self._pending_magnet = action
        self._pending_on_arrival = on_arrival
        self._magnet_try(now)

    def _refill(self) -> None:
        """The credit copy brought up to now: the refill steps since the last."""
        c = self.config
        period = micros(c.epm_refill_s)
        while self._epm_credit < c.epm_credit_full and self._t >= self._epm_refilled_at + period:
            self._epm_refilled_at += period
            self._epm_credit += c.epm_refill
        if self._epm_credit >= c.epm_credit_full:
            self._epm_credit = c.epm_credit_full
            self._epm_refilled_at = self._t  # full: the next step counts from now

    def _credit_at(self) -> int:
        """When the copy has refilled to the reserve (us; now when it has)."""
        c = self.config
        short_by = c.epm_credit_reserve - self._epm_credit
        if short_by <= 0:
            return self._t
        steps = -(-short_by // c.epm_refill)
        return self._epm_refilled_at + steps * micros(c.epm_refill_s)

    @staticmethod
    def _target_of(action: MagnetOp) -> MagnetReport:
        return MagnetReport.ON if action == MagnetOp.GRAB else MagnetReport.OFF

    def _pulse(self, target: MagnetReport, now: float) -> None:
        """Start a grab or release pulse (the credit was checked). A magnet believed at the target
        already is pulsed again: the EPM's limiter or its button may have left it elsewhere."""
        on = target == MagnetReport.ON
        c = self.config
        self.set_pwm_us(c.epm_on_us if on else c.epm_off_us, now)
        self._epm_credit -= c.epm_on_cost if on else c.epm_off_cost
        self._pulse_end_at = self._t + micros(c.epm_pulse_s)
        self._magnet_target = target
        self.magnet = MagnetReport.MAGNETISING if on else MagnetReport.DEMAGNETISING
        self._magnet_done_at = self._t + micros(c.epm_on_settle_s if on else c.epm_off_settle_s)
        self._store(Record(self._record.boot_count, self._record.magnet, True))

    def _pulse_ended(self, now: float) -> None:
        self._pulse_end_at = math.inf
        self.set_pwm_us(self.config.epm_neutral_us, now)

    def _magnet_settled(self, now: float) -> None:
        if self._pulse_end_at < math.inf:
            self._pulse_ended(now)
        self.magnet = self._magnet_target
        self._magnet_target = MagnetReport.UNKNOWN
        self._magnet_done_at = math.inf
        self._store(Record(self._record.boot_count, self.magnet, False))

    def _store(self, record: Record) -> None:
        self._record = record
        self.flash.store(record)

    # ------------------------------------------------------------ servos

    def _park(self, now: float) -> None:
        s = self.servos
        self._drive(self.config.park_ticks, (s[0].speed_cap, s[1].speed_cap, s[2].speed_cap), now)

    def _drive(self, goals: Ticks3, speeds: Ticks3, now: float) -> None:
        self._goals = goals
        self._speeds = speeds
        rows = [
            (ident, goal.to_bytes(2, "little") + speed.to_bytes(2, "little"))
            for ident, goal, speed in zip(self.config.servo_ids, goals, speeds, strict=True)
        ]
        self.bus.transfer(encode_sync_write(Addr.GOAL_POSITION, rows), now)
        # read back at once, so the STATUS that answers the command already shows the motion
        self._poll(now)
        self._next_poll = self._t + micros(self.config.poll_period_s)

    def _request(
        self, ident: int, instruction: int, params: bytes, now: float, retries: int | None = None
    ) -> tuple[int, bytes] | None:
        """One instruction to one servo, re-sent up to ``retries`` times (default
        ``bus_retries``) while no good answer comes: its status packet's (error bits, params), or
        None."""
        packet_bytes = encode_packet(ident, instruction, params)
        expect = 6 + (params[1] if instruction == Instruction.READ else 0)
        for _ in range(self.config.bus_retries + 1 if retries is None else retries + 1):
            answer = self.bus.transfer(packet_bytes, now, expect, self.config.bus_timeout_s)
            answer = answer[:64]  # the core's receive buffer
            for packet in PacketDecoder().feed(answer):
                if packet.checksum_ok and packet.ident == ident:
                    return packet.code, packet.params
        return None

    def _setup_read(self, ident: int, now: float) -> bytes | None:
        """The set-up READ of addresses 0..16. Unanswered, the servo is PINGed (answered at every
        Status Return Level): one that answers was set to level 0, so it is set to 2 and read
        again; None when it stays silent."""
        read = bytes((_SETUP_FIRST, _SETUP_LEN))
        setup = self._request(ident, Instruction.READ, read, now, retries=0)
        if setup is not None and len(setup[1]) == _SETUP_LEN:
            return setup[1]
        if self._request(ident, Instruction.PING, b"", now, retries=0) is None:
            return None
        level = bytes((Addr.STATUS_RETURN_LEVEL, 2))
        self._request(ident, Instruction.WRITE, level, now, retries=0)
        setup = self._request(ident, Instruction.READ, read, now)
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
            self._request(ident, Instruction.WRITE, bytes((Addr.STATUS_RETURN_LEVEL, 2)), now)
        s.model = table[Addr.MODEL_NUMBER] | table[Addr.MODEL_NUMBER + 1] << 8
        s.firmware = table[Addr.FIRMWARE_VERSION]
        wanted = lo.to_bytes(2, "little") + hi.to_bytes(2, "little")
        at = Addr.CW_ANGLE_LIMIT - _SETUP_FIRST
        if table[at : at + 4] != wanted:
            self._request(ident, Instruction.WRITE, bytes((Addr.CW_ANGLE_LIMIT,)) + wanted, now)
        limit = self._request(ident, Instruction.READ, bytes((Addr.TORQUE_LIMIT, 2)), now)
        if limit is None or len(limit[1]) != 2:
            return False
        s.shut_down = limit[1] == b"\0\0"
        # Moving Speed and Torque Limit, RAM at 32..35 (Moving Speed alone after a Shutdown)
        caps = s.speed_cap.to_bytes(2, "little")
        if not s.shut_down:
            caps += s.torque_limit.to_bytes(2, "little")
        ok = self._request(ident, Instruction.WRITE, bytes((Addr.MOVING_SPEED,)) + caps, now)
        torque = self._request(ident, Instruction.WRITE, bytes((Addr.TORQUE_ENABLE, 1)), now)
        done = ok is not None and torque is not None
        if self._goals is not None:
            # Goal Position and Moving Speed, RAM at 30..33
            goal = self._goals[index].to_bytes(2, "little")
            goal += self._speeds[index].to_bytes(2, "little")
            write = bytes((Addr.GOAL_POSITION,)) + goal
            done &= self._request(ident, Instruction.WRITE, write, now) is not None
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
        if self._request(ident, Instruction.PING, b"", now, retries=0) is not None:
            self.stray_id = ident
        elif self.stray_id == ident:
            self.stray_id = NO_SERVO_ID

    def _poll(self, now: float) -> None:
        missing = False
        for i, ident in enumerate(self.config.servo_ids):
            s = self.servos[i]
            silent = False
            if not s.configured:
                setup = self._configure(i, now)
                s.configured, silent = setup is True, setup is None
            first = _CHECK_FIRST if i == self._check_next else _POLL_FIRST
            size = Addr.MOVING - first + 1
            answer = (
                None  # its poll read would time out too
                if silent
                else self._request(ident, Instruction.READ, bytes((first, size)), now)
            )
            if answer is None or len(answer[1]) != size:
                if s.answered:
                    self.counters.servo_timeouts += 1
                s.answered = False
                s.configured = False
                s.position = NO_POSITION
                s.moving = False
                s.error = 0
                missing = True
                continue
            error, data = answer

            def item(addr: int, n: int = 1, data: bytes = data, first: int = first) -> int:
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
        self._check_next = (self._check_next + 1) % 3
        if missing:
            self._scan(now)
        else:
            self.stray_id = NO_SERVO_ID


def _clamp_speed(units: int, cap: int) -> int:
    """A commanded speed under the board's cap (0 = the cap)."""
    return cap if units == 0 else min(units, cap)


def micros(seconds: float) -> int:
    """Seconds as whole microseconds, as the core's clock counts them (a time computed as
    ``k / 1e6`` counts as ``k``)."""
    return math.floor(seconds * 1e6 + 1e-6)


def _servo_report(s: ServoState) -> ServoReport:
    if not s.answered:
        return ServoReport(NO_POSITION, 0, 0, 0)
    return ServoReport(s.position, s.load, s.error, s.temperature_c)
