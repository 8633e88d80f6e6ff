"""The STM32 firmware of thesis 4.2 in Python: the oracle of the compiled core (``firmware/core``).

The emulator runs the C core (``mcu_emulator.native``); this model of it is kept so that a
differential test can hold the two to the same bytes out for the same inputs. Change both together.

Boot: count the boot in flash, set the magnet PWM to neutral, read each servo's model and firmware,
set its angle limits, speed and torque limits and torque, and park. Main loop: decode received
frames; re-check the travel limits (refuse, do not move); drive the servos with SYNC_WRITE; set the
magnet PWM; poll the servos; report STATUS periodically and after every command, INFO when asked.
The firmware reaches the servos only through Dynamixel Protocol 1.0 bytes on its ``BusPort``
(``servos``) and the magnet only through its PWM pulse width (``magnet``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from mcu_emulator.bus import BusPort
from mcu_emulator.firmware.config import (
    TX_BUFFER_BYTES,
    TX_RING_BYTES,
    FirmwareConfig,
    FirmwareCounters,
    Ticks3,
    micros,
)
from mcu_emulator.firmware.magnet import MagnetDriver
from mcu_emulator.firmware.reports import info_report, status_report
from mcu_emulator.firmware.servos import ServoMaster
from mcu_emulator.flash import Flash
from payload_ctrl.board.framing import (
    BacaDecoder,
    DropReason,
    Message,
    Rejected,
    encode,
    encode_frame,
    payload_size,
)
from payload_ctrl.board.protocol import (
    COMMAND_IDS,
    FULL_TORQUE,
    ArmCommand,
    InfoRequest,
    LimitCommand,
    MagnetCommand,
    MagnetOp,
    MagnetReport,
    MsgId,
    ParkCommand,
    Ping,
    RefusalReason,
    StatusBits,
)
from payload_ctrl.board.reports import RefusalReport
from payload_ctrl.core.events import NO_SEQ

STATUS_FRAME_BYTES = len(encode_frame(MsgId.STATUS, bytes(payload_size(MsgId.STATUS))))
"""A STATUS frame: 'b', size, id, payload, checksum."""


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
    counters: FirmwareCounters = field(default_factory=FirmwareCounters)
    last_seq: int = NO_SEQ
    flags: StatusBits = StatusBits.NONE
    _servos: ServoMaster = field(init=False)
    _magnet: MagnetDriver = field(init=False)
    _tx_dropped: bool = False
    """A frame was dropped since the last STATUS sent (flag TX_OVERFLOW)."""
    _t: int = 0
    """The time of the current pass, whole microseconds (the core's clock)."""
    _rx_dropped: int = 0
    """Candidate frames dropped, counted as each is handled (STATUS rx_errors): a STATUS answering
    a frame counts only the drops before it, even when one byte completes several frames."""
    _parking_until: float = -math.inf
    _next_status: float = -math.inf
    _next_poll: float = -math.inf
    """Deadlines in microseconds, as integers (or +-inf): the core's integer clock, so the two
    agree to the microsecond."""
    _rx: bytearray = field(default_factory=bytearray)
    _tx: bytearray = field(default_factory=bytearray)
    _booted: bool = False

    def __post_init__(self) -> None:
        self._servos = ServoMaster(self.config, self.bus, self.counters)
        self._magnet = MagnetDriver(
            self.config, self.flash, self.set_pwm_us, self._servos.arrived, self._servos.aside
        )

    @property
    def magnet(self) -> MagnetReport:
        """The magnet as the firmware believes it."""
        return self._magnet.state

    # ------------------------------------------------------------ boot

    def boot(self, now: float) -> None:
        """Power-on or reset at ``now`` (s): thesis 4.2 initialisation, then park."""
        self._t = micros(now)
        self._magnet.boot(self._t, now)
        if self.brownout:
            self.flags |= StatusBits.BROWNOUT_RESET
        self._booted = True
        self._servos.poll(now)
        self._park(now)
        self.flags |= StatusBits.PARKING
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
        self._magnet.update(t, now)
        if not self._servos.polling and self._servos.spoiled and t >= self._next_poll:
            self._servos.poll(now)
            self._next_poll = t + micros(self.config.poll_period_s)
        elif self._servos.polling or t >= self._next_poll:
            if not self._servos.polling:
                self._next_poll = t + micros(self.config.poll_period_s)
            self._servos.poll_step(now)
        self._magnet.try_start(t, now)
        # the boot park ends when every servo stands at its park goal, or on its timeout
        if self.flags & StatusBits.PARKING and (t >= self._parking_until or self._servos.arrived()):
            self.flags &= ~StatusBits.PARKING
        if not self._servos.polling and t >= self._next_status:  # after the poll: the freshest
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
        if self._servos.polling:
            return self._t / 1e6  # the poll's next servo, at once
        due = min(self._next_status, self._next_poll, self._magnet.next_deadline(self._t))
        return due / 1e6

    # ------------------------------------------------------------ commands

    def _handle(self, item: Message | Rejected, now: float) -> None:
        self._servos.aside()  # its time in the loop comes between two of a poll's readings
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
            self._magnet.pending = MagnetOp.KEEP
            self._taken(item.seq)
        elif isinstance(item, MagnetCommand):
            if not self._magnet.may_take(item.action):
                self._refuse(item.seq, RefusalReason.BUSY)  # it would reverse a change under way
            else:
                self._magnet.ask(item.action, False, self._t, now)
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
        if self.flags & StatusBits.PARKING:
            self._refuse(cmd.seq, RefusalReason.BUSY)
            return
        for i, (goal, (lo, hi)) in enumerate(
            zip(cmd.goal_ticks, self.config.limits_ticks, strict=True)
        ):
            if not lo <= goal <= hi:
                self.flags |= StatusBits.LIMIT_REFUSED
                self._refuse(cmd.seq, RefusalReason.OUTSIDE_LIMITS, i + 1)
                return
        s = self._servos.servos
        v = cmd.speed_units
        speeds = (
            _clamp_speed(v[0], s[0].speed_cap),
            _clamp_speed(v[1], s[1].speed_cap),
            _clamp_speed(v[2], s[2].speed_cap),
        )
        self._drive(cmd.goal_ticks, speeds, now)
        # KEEP replaces an earlier ARM_COMMAND's action (that move is superseded), never a
        # MAGNET frame's waiting for the EPM's budget: that one was asked for on its own
        if cmd.magnet != MagnetOp.KEEP or self._magnet.pending_on_arrival:
            self._magnet.ask(cmd.magnet, True, self._t, now)
        self._taken(cmd.seq)

    def _limit_command(self, cmd: LimitCommand, now: float) -> None:
        """Torque and speed caps; nothing moves. Refused BUSY during the boot park and while a
        servo reports errors (writing Torque Limit would end its error shutdown)."""
        if self.flags & StatusBits.PARKING:
            self._refuse(cmd.seq, RefusalReason.BUSY)
            return
        for k, s in enumerate(self._servos.servos):
            if s.error or s.shut_down:
                self._refuse(cmd.seq, RefusalReason.BUSY, k + 1)
                return
        for s, torque, speed, lim in zip(
            self._servos.servos,
            cmd.torque_limits,
            cmd.speed_limits,
            self.config.speed_limit_units,
            strict=True,
        ):
            s.torque_limit = torque or FULL_TORQUE
            s.speed_cap = lim if speed == 0 else min(speed, lim)
        self._servos.write_torque_limits(now)
        self._taken(cmd.seq)

    def _taken(self, seq: int) -> None:
        self.last_seq = seq
        self.flags &= ~StatusBits.LIMIT_REFUSED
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
        s = self._servos
        self._emit(encode(info_report(self.config, s.servos, s.stray_id)))

    def _send_status(self) -> None:
        flags = self.flags
        if self._tx_dropped:
            flags |= StatusBits.TX_OVERFLOW
        if self._magnet.pending != MagnetOp.KEEP:
            flags |= StatusBits.MAGNET_PENDING
        report = status_report(
            self._servos.shown,
            flags,
            last_seq=self.last_seq,
            boot_count=self._magnet.record.boot_count,
            magnet=self._magnet.state,
            rx_errors=self._rx_dropped,
        )
        if self._emit(encode(report)):
            self._tx_dropped = False  # said
        self.counters.statuses_sent += 1

    # ------------------------------------------------------------ servos

    def _park(self, now: float) -> None:
        s = self._servos.servos
        self._drive(self.config.park_ticks, (s[0].speed_cap, s[1].speed_cap, s[2].speed_cap), now)

    def _drive(self, goals: Ticks3, speeds: Ticks3, now: float) -> None:
        self._servos.drive(goals, speeds, now)
        self._next_poll = self._t + micros(self.config.poll_period_s)


def _clamp_speed(units: int, cap: int) -> int:
    """A commanded speed under the board's cap (0 = the cap)."""
    return cap if units == 0 else min(units, cap)
