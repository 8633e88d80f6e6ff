"""The model's magnet driver: grab and release pulses on the magnet's PWM, held back by the
board's copy of the EPM's duty budget, and the magnet record in flash.

The firmware cannot sense the magnet, so it keeps in flash the last state it drove the magnet to
and whether a change was under way. After a reset it reports that state, or UNKNOWN when a change
was under way (or nothing was ever recorded) until a grab or release ends.

The magnet's own controller acts on the pulse level (it re-fires charge cycles while a grab pulse
lasts), so a grab or release pulse is held for ``epm_pulse_s`` and then returned to neutral; the
state is reported reached after the datasheet's switching time. Times are the core's: whole
microseconds (``t``), beside the emulator's seconds (``now``) the PWM is written at.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

from mcu_emulator.firmware.config import FirmwareConfig, micros
from mcu_emulator.flash import Flash, Record
from payload_ctrl.board.protocol import MagnetOp, MagnetReport


def _target_of(action: MagnetOp) -> MagnetReport:
    return MagnetReport.ON if action == MagnetOp.GRAB else MagnetReport.OFF


@dataclass(slots=True)
class MagnetDriver:
    """The magnet as the firmware believes it (``state``), the action waiting to start
    (``pending``: at once, or once the arm has arrived), the change under way, the duty budget's
    copy, and the record."""

    config: FirmwareConfig
    flash: Flash
    set_pwm_us: Callable[[float, float], None]
    """Writes the magnet PWM pulse width (us) at a time (s)."""
    arrived: Callable[[], bool]
    """Whether the arm stands at its last goal (an action on arrival waits for it)."""
    aside: Callable[[], None]
    """Counts a flash write as work aside from the servo poll (``ServoMaster.aside``)."""
    state: MagnetReport = MagnetReport.UNKNOWN
    pending: MagnetOp = MagnetOp.KEEP
    pending_on_arrival: bool = False
    record: Record = field(default_factory=Record)
    _credit: int = 0
    """The copy of the EPM's duty counter (units); full at boot."""
    _refilled_at: int = 0
    """The copy's last refill step (us)."""
    _target: MagnetReport = MagnetReport.UNKNOWN
    _done_at: float = math.inf
    _pulse_end_at: float = math.inf
    """Deadlines in microseconds, as integers (or inf)."""

    def __post_init__(self) -> None:
        self._credit = self.config.epm_credit_full

    def boot(self, t: int, now: float) -> None:
        """Count the boot in the record, set the PWM to neutral, and believe the recorded state
        (UNKNOWN when a change was under way)."""
        r = self.flash.load()
        self._store(Record((r.boot_count + 1) & 0xFFFF, r.magnet, r.changing))
        self.set_pwm_us(self.config.epm_neutral_us, now)
        self.state = MagnetReport.UNKNOWN if r.changing else r.magnet
        self._refilled_at = t

    def may_take(self, action: MagnetOp) -> bool:
        """False when ``action`` would reverse a change under way (the board refuses it BUSY)."""
        changing = self._done_at < math.inf
        if action == MagnetOp.KEEP or not changing:
            return True
        return _target_of(action) == self._target

    def ask(self, action: MagnetOp, on_arrival: bool, t: int, now: float) -> None:
        """``action`` to start at once, or once the arm has arrived (``on_arrival``)."""
        self.pending = action
        self.pending_on_arrival = on_arrival
        self.try_start(t, now)

    def update(self, t: int, now: float) -> None:
        """A pulse held long enough back to neutral, a change whose time is up reached."""
        if t >= self._pulse_end_at:
            self._pulse_ended(now)
        if t >= self._done_at:
            self._settled(now)

    def next_deadline(self, t: int) -> float:
        """The next time (us) the driver has work: a pulse's end, a change reached, or a waiting
        action's credit refilled."""
        due = min(self._done_at, self._pulse_end_at)
        if self._ready() and self._done_at == math.inf:
            due = min(due, self._credit_at(t))  # a magnet action waiting for the EPM's credit
        return due

    def _ready(self) -> bool:
        """Whether the pending action can start once the EPM's credit allows: not waiting for the
        arm, and no change the other way under way (it waits for that to end)."""
        action = self.pending
        if action == MagnetOp.KEEP or (self.pending_on_arrival and not self.arrived()):
            return False
        changing = self._done_at < math.inf
        return not (changing and _target_of(action) != self._target)

    def try_start(self, t: int, now: float) -> None:
        """The pending action (MAGNET at once, an ARM_COMMAND's on arrival): nothing while a
        change to the same target runs (on the way), else a pulse once the EPM's credit allows."""
        if not self._ready():
            return
        target = _target_of(self.pending)
        if self._done_at < math.inf:
            self.pending = MagnetOp.KEEP  # the same target: on the way
            return
        self._refill(t)
        if self._credit < self.config.epm_credit_reserve:
            return  # the EPM would ignore it: it waits (MAGNET_PENDING)
        self.pending = MagnetOp.KEEP
        self._pulse(target, t, now)

    def _refill(self, t: int) -> None:
        """The credit copy brought up to ``t``: the refill steps since the last."""
        c = self.config
        period = micros(c.epm_refill_s)
        while self._credit < c.epm_credit_full and t >= self._refilled_at + period:
            self._refilled_at += period
            self._credit += c.epm_refill
        if self._credit >= c.epm_credit_full:
            self._credit = c.epm_credit_full
            self._refilled_at = t  # full: the next step counts from now

    def _credit_at(self, t: int) -> int:
        """When the copy has refilled to the reserve (us; ``t`` when it has)."""
        c = self.config
        short_by = c.epm_credit_reserve - self._credit
        if short_by <= 0:
            return t
        steps = -(-short_by // c.epm_refill)
        return self._refilled_at + steps * micros(c.epm_refill_s)

    def _pulse(self, target: MagnetReport, t: int, now: float) -> None:
        """Start a grab or release pulse (the credit was checked). A magnet believed at the target
        already is pulsed again: the EPM's limiter or its button may have left it elsewhere."""
        on = target == MagnetReport.ON
        c = self.config
        self.set_pwm_us(c.epm_on_us if on else c.epm_off_us, now)
        self._credit -= c.epm_on_cost if on else c.epm_off_cost
        self._pulse_end_at = t + micros(c.epm_pulse_s)
        self._target = target
        self.state = MagnetReport.MAGNETISING if on else MagnetReport.DEMAGNETISING
        self._done_at = t + micros(c.epm_on_settle_s if on else c.epm_off_settle_s)
        self._store(Record(self.record.boot_count, self.record.magnet, True))

    def _pulse_ended(self, now: float) -> None:
        self._pulse_end_at = math.inf
        self.set_pwm_us(self.config.epm_neutral_us, now)

    def _settled(self, now: float) -> None:
        if self._pulse_end_at < math.inf:
            self._pulse_ended(now)
        self.state = self._target
        self._target = MagnetReport.UNKNOWN
        self._done_at = math.inf
        self._store(Record(self.record.boot_count, self.state, False))

    def _store(self, record: Record) -> None:
        self.aside()
        self.record = record
        self.flash.store(record)
