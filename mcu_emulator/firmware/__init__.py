"""The STM32 firmware of thesis 4.2 as the emulator knows it: what its twins share
(``config``) and its Python model (``model``: the oracle of the compiled core in the
differential test, with its servo bus master in ``servos``, its magnet driver and the EPM's duty
budget in ``magnet``, its STATUS and INFO frames in ``reports``)."""

from mcu_emulator.firmware.config import (
    FIRMWARE_VERSION,
    TX_BUFFER_BYTES,
    TX_RING_BYTES,
    FirmwareConfig,
    FirmwareCounters,
    Ticks3,
    micros,
)

__all__ = [
    "FIRMWARE_VERSION",
    "TX_BUFFER_BYTES",
    "TX_RING_BYTES",
    "FirmwareConfig",
    "FirmwareCounters",
    "Ticks3",
    "micros",
]
