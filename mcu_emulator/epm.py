"""The OpenGrab EPM v3 electro-permanent magnet, driven by a 50 Hz RC PWM pulse, as its own
firmware (Zubax opengrab_epm_v3, ``firmware/src``) acts on it.

- The pulse is read as a *level* (``board.cpp`` getPwmInput): none (0), Low below 1250 us, High
  above 1750 us, Neutral otherwise; the thresholds are strict.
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

from dataclasses import dataclass

from payload_ctrl.board.protocol import MagnetReport

LOW_BELOW_US = 1250.0
HIGH_ABOVE_US = 1750.0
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
class Epm:
    """The magnet's physical state.

    Attributes
    ----------
    state:
        OFF, MAGNETISING, ON or DEMAGNETISING (never UNKNOWN: this is the magnet itself). A cycle
        fired at a magnet already in its target state keeps that state.
    pulse_us:
        The pulse width it sees (us; 0 = no pulse).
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
        self.step(now)

    def step(self, now: float) -> None:
        """Run the magnet's firmware up to ``now`` (s)."""
        t = now if self._t is None else self._t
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
            wanted = level(self.pulse_us)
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
        self._t = t

    def _fire(self, target: MagnetReport, t: float) -> None:
        self.cycles += 1
        self._target = target
        self._cycle_end = t + (ON_S if target == MagnetReport.ON else OFF_S)
        if self.state != target:
            on = target == MagnetReport.ON
            self.state = MagnetReport.MAGNETISING if on else MagnetReport.DEMAGNETISING

    def _recover(self, dt: float, use_per_s: float) -> None:
        self.duty = min(DUTY_FULL, self.duty + (DUTY_RECOVER_PER_S - use_per_s) * max(0.0, dt))
