"""The EPM model against the OpenGrab EPM v3's own firmware (Zubax opengrab_epm_v3,
firmware/src: sys/board.cpp getPwmInput and PIOINT2_IRQHandler, main.cpp
callPollAndResetWatchdog, magnet.cpp turnOn / turnOff / poll) and its datasheet (ON about
0.75 s, OFF about 1.2 s), and the board firmware that drives it."""

from __future__ import annotations

import pytest

from mcu_emulator.board import BoardModel
from mcu_emulator.epm import OFF_S, ON_S, Epm
from payload_ctrl.board.protocol import MagnetCommand, MagnetOp, MagnetReport
from tests.emulator.sim import SimCompanion


def run(epm: Epm, until: float, dt: float = 0.01) -> None:
    t = epm._t or 0.0
    while t < until - 1e-9:
        t = min(until, t + dt)
        epm.step(t)


@pytest.mark.parametrize(
    ("pulse_us", "after"),
    [
        (1750.0, MagnetReport.OFF),  # getPwmInput: High is > 1750, strictly
        (1751.0, MagnetReport.ON),
        (1250.0, MagnetReport.ON),  # Low is < 1250, strictly
        (1249.0, MagnetReport.OFF),
        (1500.0, MagnetReport.ON),  # Neutral
        (0.0, MagnetReport.ON),  # no signal
    ],
)
def test_the_thresholds_are_strict(pulse_us, after):
    epm = Epm(state=MagnetReport.OFF if pulse_us >= 1750.0 else MagnetReport.ON)
    epm.set_pulse_width(pulse_us, 0.0)
    run(epm, 2.0)
    assert epm.state == after


def test_on_takes_three_quarters_of_a_second_and_off_one_point_two():
    epm = Epm()
    epm.set_pulse_width(2125.0, 0.0)
    epm.set_pulse_width(1500.0, 0.1)
    run(epm, ON_S - 0.01)
    assert epm.state == MagnetReport.MAGNETISING
    run(epm, ON_S + 0.01)
    assert epm.state == MagnetReport.ON
    epm.set_pulse_width(870.0, 1.0)
    epm.set_pulse_width(1500.0, 1.1)
    run(epm, 1.0 + OFF_S - 0.01)
    assert epm.state == MagnetReport.DEMAGNETISING and epm.holding
    run(epm, 1.0 + OFF_S + 0.01)
    assert epm.state == MagnetReport.OFF and epm.cycles == 2


def test_a_held_grab_pulse_re_fires_until_the_limiter_ignores_even_a_release():
    epm = Epm()
    epm.set_pulse_width(2125.0, 0.0)
    run(epm, 3.0)  # held for 3 s: cycle after cycle, then the duty-cycle counter runs out
    assert epm.cycles >= 2 and epm.ignored_s > 0.0
    assert epm.duty < 0.0
    fired = epm.cycles
    epm.set_pulse_width(870.0, 3.0)  # a release now is ignored while the limiter recovers
    run(epm, 3.05)
    assert epm.state == MagnetReport.ON and epm.cycles == fired
    run(epm, 12.0)
    assert epm.state == MagnetReport.OFF  # ...and taken once it has (seconds later)


def test_the_board_fires_one_cycle_a_change_and_reports_off_only_when_the_magnet_is_off():
    sim = SimCompanion(BoardModel(start_ticks=(512, 819, 205)))
    sim.run(0.1)
    sim.send(MagnetCommand(1, MagnetOp.GRAB))
    sim.run(3.0)
    assert sim.board.epm.cycles == 1 and sim.board.epm.state == MagnetReport.ON
    sim.send(MagnetCommand(2, MagnetOp.RELEASE))
    seen = sim.statuses(3.0)
    assert sim.board.epm.cycles == 2 and sim.board.epm.ignored_s == 0.0
    off_at = next(t for t, st in seen if st.magnet == MagnetReport.OFF)
    released_at = seen[0][0]
    assert off_at - released_at >= OFF_S  # never OFF while the magnet still holds
    assert sim.board.epm.pulse_us == 1500.0


# ---------------------------------------------------------------- its PWM capture (board.cpp)


@pytest.mark.parametrize(
    ("width_us", "state", "fires"),
    [
        (2501.0, MagnetReport.OFF, False),  # PwmInputPeriodMaxUSec: wider is no signal
        (2500.0, MagnetReport.OFF, True),
        (499.0, MagnetReport.ON, False),  # PwmInputPeriodMinUSec: narrower is no signal
        (500.0, MagnetReport.ON, True),
    ],
)
def test_a_width_outside_500_to_2500_us_is_no_signal(width_us, state, fires):
    epm = Epm(state=state)
    epm.set_pulse_width(width_us, 0.0)
    run(epm, 0.5)
    assert (epm.cycles > 0) == fires
    assert epm.capture.reading_us == (round(width_us) if fires else 0)


def test_a_new_width_is_averaged_in_so_a_step_is_read_halfway_at_first():
    """From a reading of 1600 us a step to 1900 is read 1750 at the next trailing edge (Neutral:
    High is > 1750), 1825 at the one after: the cycle fires a period later than the step."""
    epm = Epm()
    epm.set_pulse_width(1600.0, 0.0)
    run(epm, 1.0)
    assert epm.capture.reading_us == 1600 and epm.cycles == 0
    epm.set_pulse_width(1900.0, 1.0)
    run(epm, 1.0 + 0.0019 + 0.001)
    assert epm.capture.reading_us == 1750 and epm.cycles == 0
    run(epm, 1.0 + 0.0219 + 0.001)
    assert epm.capture.reading_us == 1825 and epm.cycles == 1
    assert epm.state == MagnetReport.MAGNETISING


@pytest.mark.parametrize(("stop_at", "cycles"), [(0.60, 1), (0.70, 2)])
def test_a_pwm_that_stops_is_still_read_for_100_ms(stop_at, cycles):
    """A grab pulse whose PWM stops (a board reset) keeps asking for 100 ms after its last
    trailing edge (PwmInputTimeoutUSec): still High when the cycle ends at 0.752 s, it fires
    another one."""
    epm = Epm()
    epm.set_pulse_width(2125.0, 0.0)
    run(epm, stop_at)
    epm.set_pulse_width(0.0, stop_at)
    last = epm.capture.last_edge
    run(epm, last + 0.099)
    assert epm.capture.reading_us == 2125
    run(epm, last + 0.101)
    assert epm.capture.reading_us == 0
    run(epm, 2.0)
    assert epm.cycles == cycles
