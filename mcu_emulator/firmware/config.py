"""What the firmware's twins share (its Python model, the host-compiled core, the binary on the
emulated chip): the compiled-in configuration, the counters since boot, the transmit buffers'
sizes, the version, and the core's microsecond clock."""

from __future__ import annotations

import math
from dataclasses import dataclass

from mcu_emulator.epm import DUTY_FULL, DUTY_REFILL, DUTY_REFILL_S, DUTY_USE_PER_S, OFF_S, ON_S
from payload_ctrl.board.convert import board_limits, joint_tick, speed_units
from payload_ctrl.kinematics.arm import ArmModel, default_arm

Ticks3 = tuple[int, int, int]
TX_RING_BYTES = 128
"""The firmware's UART transmit ring buffer (DMA reads from it): four STATUS frames."""
TX_BUFFER_BYTES = 512
"""The core's output buffer; a frame that does not fit is dropped (``tx_overflow``)."""
FIRMWARE_VERSION = (1, 3, 0)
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


def micros(seconds: float) -> int:
    """Seconds as whole microseconds, as the core's clock counts them (a time computed as
    ``k / 1e6`` counts as ``k``)."""
    return math.floor(seconds * 1e6 + 1e-6)
