"""Emulated STM32 arm board: firmware model, AX-12A servos on a Protocol 1.0 bus, EPM magnet."""
