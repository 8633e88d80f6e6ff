"""The OpenGrab EPM v3 electro-permanent magnet, driven by a 50 Hz RC PWM pulse width.

A pulse of 1.75-2.5 ms magnetises, 0.5-1.25 ms demagnetises, any other width (neutral 1.5 ms,
or no pulse at all: 0) changes nothing (SPEC.md). A change takes ``change_s`` (about 1 s) and, once
begun, the magnet's own controller finishes it. Holding needs no power, so nothing but a
demagnetising pulse ever releases the load: a board reset or a lost link leaves the magnet as it is.
"""

from __future__ import annotations

from dataclasses import dataclass

from payload_ctrl.board.protocol import MagnetReport

ON_US = (1750.0, 2500.0)
OFF_US = (500.0, 1250.0)
CHANGE_S = 1.0


@dataclass(slots=True)
class Epm:
    """The magnet's physical state.

    Attributes
    ----------
    state:
        OFF, MAGNETISING, ON or DEMAGNETISING (never UNKNOWN: this is the magnet itself).
    pulse_us:
        The pulse width it last saw (us; 0 = no pulse).
    change_s:
        Time a magnetise or demagnetise cycle takes (s).
    """

    state: MagnetReport = MagnetReport.OFF
    pulse_us: float = 0.0
    change_s: float = CHANGE_S
    _change_ends: float = 0.0

    @property
    def holding(self) -> bool:
        """Whether the magnet holds a load now (on, or on until a demagnetise cycle ends)."""
        return self.state in (MagnetReport.ON, MagnetReport.DEMAGNETISING)

    def set_pulse_width(self, pulse_us: float, now: float) -> None:
        """The PWM pulse width changed at ``now`` (s)."""
        self.step(now)
        self.pulse_us = pulse_us
        if ON_US[0] <= pulse_us <= ON_US[1]:
            target = MagnetReport.ON
        elif OFF_US[0] <= pulse_us <= OFF_US[1]:
            target = MagnetReport.OFF
        else:
            return
        begin = {
            MagnetReport.ON: MagnetReport.MAGNETISING,
            MagnetReport.OFF: MagnetReport.DEMAGNETISING,
        }
        if self.state in (target, begin[target]):
            return
        self.state = begin[target]
        self._change_ends = now + self.change_s

    def step(self, now: float) -> None:
        """Finish a change whose time is up."""
        if now >= self._change_ends:
            if self.state == MagnetReport.MAGNETISING:
                self.state = MagnetReport.ON
            elif self.state == MagnetReport.DEMAGNETISING:
                self.state = MagnetReport.OFF
