"""The board's identity (its INFO frame) judged against the arm: one rule for the live core and
the preflight check, and the core's trust in it (:class:`IdentityTrust`), which fails closed."""

from __future__ import annotations

import math
from dataclasses import dataclass

from payload_ctrl.core.events import BoardIdentity, BoardStatus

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


AWAITING_INFO = "waiting for the board's INFO (what it drives)"
"""Why nothing moves before the first INFO of a run: not a fault, the arm is still booting."""


def servos_news(
    previous_boot: int,
    previous_answering: tuple[bool, bool, bool],
    boot: int,
    answering: tuple[bool, bool, bool],
) -> str:
    """Why the board's servos may have changed between two STATUSes (its last INFO no longer
    confirms them): a reset (a new boot count), or a servo that was silent answering again (the
    board read its model anew; it may be another servo); "" if neither. ``answering`` says, per
    joint, whether its servo reports a position. The core's trust and the board link (which
    asks for a new INFO then) both ask this."""
    if boot != previous_boot:
        return "the board reset: its servos are not confirmed until its next INFO"
    for k, (was, now) in enumerate(zip(previous_answering, answering, strict=True), 1):
        if not was and now:
            return f"servo {k} answers again: not confirmed until the board's next INFO"
    return ""


def _answering(status: BoardStatus) -> tuple[bool, bool, bool]:
    """Per joint, whether its servo reports a position (a silent one reports NaN)."""
    q1, q2, q3 = status.joints_rad
    return (not math.isnan(q1), not math.isnan(q2), not math.isnan(q3))


@dataclass(slots=True)
class IdentityTrust:
    """Whether the board's servos are confirmed to be the arm's, failing closed (sans-I/O).

    Nothing is confirmed until an INFO shows the configured servo ids, in joint order, each an
    AX-12A; a board reset or a silent servo answering again un-confirms it until the next INFO.
    A firmware that refuses INFO_REQUEST (older than 1.1.0) is confirmed only when
    ``allow_no_info`` says so, and never once the board has reported an INFO: a refusal after an
    INFO is a fault (a confused or forged frame), not an old firmware. A servo that answers while
    the INFO has no model for it (0) is not confirmed either.
    """

    servo_ids: tuple[int, int, int]
    """The Dynamixel ids the configuration gives joints 1..3."""
    allow_no_info: bool = False
    """Run a firmware that reports no identity (its servos unchecked)."""
    identity: BoardIdentity | None = None
    """The latest INFO (``firmware`` set), or None before one."""
    unconfirmed: str = AWAITING_INFO
    """Why the latest INFO does not, or no longer, confirm the servos; "" when it does (or when
    an allowed old firmware cannot tell)."""
    no_info_firmware: bool = False
    """The board refused INFO_REQUEST before reporting an INFO: a firmware older than 1.1.0."""

    def on_identity(self, identity: BoardIdentity) -> None:
        """Take an INFO (or an old firmware's refusal)."""
        if identity.firmware is not None:
            self.identity = identity
            self.no_info_firmware = False
            self.unconfirmed = ""
        elif self.identity is not None:
            self.unconfirmed = (
                "the board refused INFO_REQUEST after it reported an INFO: not confirmed until"
                " its next INFO"
            )
        else:
            self.no_info_firmware = True
            self.unconfirmed = (
                ""
                if self.allow_no_info
                else "the firmware reports no INFO (older than 1.1.0): its servos cannot be"
                " checked; board.allow_firmware_without_info = true runs it"
            )

    def on_status(self, previous: BoardStatus | None, status: BoardStatus) -> None:
        """Take a STATUS: a reset or a servo back un-confirms an INFO (an allowed old firmware
        cannot be asked again: it stays as it is)."""
        if previous is not None and self.identity is not None and not self.unconfirmed:
            self.unconfirmed = servos_news(
                previous.boot_count, _answering(previous), status.boot_count, _answering(status)
            )

    @property
    def waiting(self) -> bool:
        """No INFO (nor an old firmware's refusal) yet this run: the arm is still booting."""
        return self.unconfirmed is AWAITING_INFO

    def fault(self, status: BoardStatus | None) -> str:
        """Why the board's servos may not be moved ("" when confirmed); ``status`` is the board's
        latest STATUS (a servo answering there needs its model in the INFO)."""
        if self.unconfirmed:
            return self.unconfirmed
        identity = self.identity
        if identity is None:
            return ""  # an old firmware, allowed to run unchecked
        why = identity_fault(identity, self.servo_ids)
        if why or status is None:
            return why
        for k, (model, q) in enumerate(
            zip(identity.servo_models, status.joints_rad, strict=True), 1
        ):
            if model == 0 and not math.isnan(q):
                return f"servo {k} answers but the board's INFO has no model for it: not confirmed"
        return ""
