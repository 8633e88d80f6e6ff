"""The OpenGrab EPM v3 electro-permanent magnet, driven by a 50 Hz RC PWM pulse, as its own
firmware (Zubax opengrab_epm_v3, ``firmware/src``) acts on it.

- The pulse is captured at each trailing edge (``sys/board.cpp`` PIOINT2_IRQHandler): a width
  within 500 .. 2500 us is averaged into the reading (the first one taken as it is, then
  ``(reading + width) / 2``, in whole microseconds), one outside it clears the reading; no
  trailing edge for more than 100 ms clears it too (``PwmInputTimeoutUSec``). So a change of
  width reaches the reading at the next trailing edge, halfway at first, and a PWM that stops
  is still read for 100 ms.
- The reading is taken as a *level* (``getPwmInput``): none (0), Low below 1250 us, High above
  1750 us, Neutral otherwise; the thresholds are strict.
- On every pass of its main loop (``main.cpp``) a High level asks for a turn-on and a Low level for
  a turn-off; a request while a switching cycle runs is ignored, so a pulse held past the end of
  a cycle fires another one, for as long as it lasts (``magnet.cpp`` turnOn / turnOff).
- A duty-cycle limiter (``magnet.cpp``): a counter, full at 13000, goes down while the charger
  runs and up by 180 every 200 ms; below 0 every request is ignored, a release included, until it
  has recovered. The sources do not give the charger's poll rate; this model takes 10 kHz, so a
  grab pulse held for seconds fires cycle after cycle and then locks the magnet out for seconds.
- A cycle takes about 0.75 s to magnetise and 1.2 s to demagnetise (datasheet).

Holding needs no power, so nothing but a demagnetising cycle ever releases the load: a board reset
or a lost link leaves the magnet as it is.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from payload_ctrl.board.protocol import MagnetReport

LOW_BELOW_US = 1250.0
HIGH_ABOVE_US = 1750.0
PULSE_MIN_US = 500
PULSE_MAX_US = 2500
"""The widths the EPM takes (``PwmInputPeriodMinUSec`` / ``MaxUSec``); others clear the reading."""
SIGNAL_TIMEOUT_S = 0.1
"""No trailing edge for this long clears the reading: no signal (``PwmInputTimeoutUSec``)."""
PWM_PERIOD_S = 0.020
"""The board's 50 Hz PWM: one trailing edge a period."""
ON_S = 0.75
OFF_S = 1.2
DUTY_FULL = 13000.0
DUTY_REFILL = 180.0
DUTY_REFILL_S = 0.2
"""The counter's refill: 180 units every 200 ms (``magnet.cpp`` poll)."""
DUTY_RECOVER_PER_S = DUTY_REFILL / DUTY_REFILL_S
DUTY_USE_PER_S = 10_000.0
"""Counter units used per second of charging: one a charger poll, at an assumed 10 kHz."""


def level(pulse_us: float) -> MagnetReport | None:
    """What the magnet's firmware asks for at this pulse width: ON, OFF or nothing (None)."""
    if pulse_us <= 0.0:
        return None
    if pulse_us < LOW_BELOW_US:
        return MagnetReport.OFF
    if pulse_us > HIGH_ABOVE_US:
        return MagnetReport.ON
    return None


@dataclass(slots=True)
class PwmCapture:
    """The EPM's capture of its PWM input: the width the board drives (us, 0 = no pulse), the
    averaged reading (whole us, 0 = no signal), the next and the last trailing edge (s)."""

    width_us: float = 0.0
    reading_us: int = 0
    next_edge: float = math.inf
    last_edge: float = -math.inf

    def drive(self, width_us: float, now: float) -> None:
        """The board drives ``width_us`` from ``now`` (s): a pulse starts, its trailing edge
        after the width, then one every period."""
        self.width_us = width_us
        self.next_edge = now + width_us * 1e-6 if width_us > 0.0 else math.inf

    def next_change(self) -> float:
        """When the reading may change next (s): a trailing edge, or the signal timeout."""
        timeout = self.last_edge + SIGNAL_TIMEOUT_S if self.reading_us else math.inf
        return min(self.next_edge, timeout)

    def advance(self, t: float) -> None:
        """Take the edge and the timeout due by ``t`` (s)."""
        if self.next_edge <= t:
            self.last_edge = self.next_edge
            self.next_edge += PWM_PERIOD_S
            width = round(self.width_us)
            if not PULSE_MIN_US <= width <= PULSE_MAX_US:
                self.reading_us = 0
            elif self.reading_us == 0:
                self.reading_us = width
            else:
                self.reading_us = (self.reading_us + width) // 2
        if self.reading_us and t >= self.last_edge + SIGNAL_TIMEOUT_S:
            self.reading_us = 0


@dataclass(slots=True)
class Epm:
    """The magnet's physical state.

    Attributes
    ----------
    state:
        OFF, MAGNETISING, ON or DEMAGNETISING (never UNKNOWN: this is the magnet itself). A cycle
        fired at a magnet already in its target state keeps that state.
    pulse_us:
        The pulse width the board drives (us; 0 = no pulse); ``capture.reading_us`` is what the
        EPM's firmware reads of it.
    cycles:
        Switching cycles fired since power-on.
    ignored_s:
        Time a request was ignored by the duty-cycle limiter (s).
    duty:
        The limiter's counter.
    """

    state: MagnetReport = MagnetReport.OFF
    pulse_us: float = 0.0
    cycles: int = 0
    ignored_s: float = 0.0
    duty: float = DUTY_FULL
    capture: PwmCapture = field(default_factory=PwmCapture)
    _t: float | None = None
    _cycle_end: float = 0.0
    _target: MagnetReport | None = None

    @property
    def holding(self) -> bool:
        """Whether the magnet holds a load now (on, or on until a demagnetise cycle ends)."""
        return self.state in (MagnetReport.ON, MagnetReport.DEMAGNETISING)

    def set_pulse_width(self, pulse_us: float, now: float) -> None:
        """The PWM pulse width changes at ``now`` (s)."""
        self.step(now)
        self.pulse_us = pulse_us
        self.capture.drive(pulse_us, now)
        self.step(now)

    def step(self, now: float) -> None:
        """Run the magnet's firmware up to ``now`` (s): between two changes of its reading, its
        main loop acts on one level."""
        t = now if self._t is None else self._t
        while True:
            change = self.capture.next_change()
            end = min(now, max(change, t))
            self._run(t, end, level(self.capture.reading_us))
            t = end
            if t >= now and change > now:
                break
            self.capture.advance(t)
        self._t = now

    def _run(self, t: float, now: float, wanted: MagnetReport | None) -> None:
        """The main loop from ``t`` to ``now`` (s) with the input at one level."""
        while True:
            if self._target is not None:  # a cycle runs: the charger uses the duty budget
                end = min(now, self._cycle_end)
                self._recover(end - t, DUTY_USE_PER_S)
                t = end
                if t < self._cycle_end:
                    break
                self.state = self._target
                self._target = None
                continue
            if wanted is None:
                self._recover(now - t, 0.0)
                t = now
                break
            if self.duty < 0.0:  # rate limited: ignored until the counter is back at 0
                ready = t - self.duty / DUTY_RECOVER_PER_S
                end = min(now, ready)
                self.ignored_s += end - t
                self._recover(end - t, 0.0)
                t = end
                if t < ready:
                    break
                self.duty = 0.0
            self._fire(wanted, t)

    def _fire(self, target: MagnetReport, t: float) -> None:
        self.cycles += 1
        self._target = target
        self._cycle_end = t + (ON_S if target == MagnetReport.ON else OFF_S)
        if self.state != target:
            on = target == MagnetReport.ON
            self.state = MagnetReport.MAGNETISING if on else MagnetReport.DEMAGNETISING

    def _recover(self, dt: float, use_per_s: float) -> None:
        self.duty = min(DUTY_FULL, self.duty + (DUTY_RECOVER_PER_S - use_per_s) * max(0.0, dt))
