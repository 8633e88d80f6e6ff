"""The board's identity (its INFO frame) judged against the arm: one rule for the live core and
the preflight check."""

from __future__ import annotations

from payload_ctrl.core.events import BoardIdentity

AX12A_MODEL = 12
"""The AX-12A's Model Number (control table address 0)."""


def model_fits(model: int) -> bool:
    """Whether a servo's Model Number is the arm's: an AX-12A, or 0 (not read yet: the servo has
    not answered since the board's boot; a silent servo is a fault of its own)."""
    return model in (0, AX12A_MODEL)


def identity_fault(identity: BoardIdentity, servo_ids: tuple[int, int, int]) -> str:
    """Why the board's servos are not the arm's ("" when they are, or the board cannot tell).

    ``servo_ids`` are the Dynamixel ids the configuration gives joints 1..3. A model of 0 (the
    servo has not answered since the board's boot) is no fault here: a silent servo is one of its
    own (STATUS).
    """
    if identity.firmware is None:
        return ""
    if identity.servo_ids != servo_ids:
        return (
            f"the board drives servo ids {list(identity.servo_ids)}, the configuration has"
            f" {list(servo_ids)}"
        )
    for k, model in enumerate(identity.servo_models, 1):
        if not model_fits(model):
            return f"servo {k} is model {model}, not an AX-12A ({AX12A_MODEL})"
    return ""


def firmware_text(identity: BoardIdentity) -> str:
    """The board firmware in words: ``firmware 1.1.0 (build 8a4210e0)``."""
    if identity.firmware is None:
        return "firmware reports no version (older than 1.1.0: no INFO)"
    major, minor, patch = identity.firmware
    build = f"build {identity.build_id:08x}" if identity.build_id else "build id unknown"
    return f"firmware {major}.{minor}.{patch} ({build})"
