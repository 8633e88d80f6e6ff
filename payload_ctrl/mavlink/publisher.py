"""What the MAVLink component publishes, and when: HEARTBEAT, PAYLOAD_ARM_STATUS and its standard
mirror at their periods (s), AUTOPILOT_VERSION on request, STATUSTEXT within its budget (Hz).

The status is built from the core's latest :class:`ArmStatusSnapshot` and the component's own
counters; texts longer than 50 characters go out as MAVLink 2 chunks; streamed-target refusals
are digested (:class:`TargetRefusalDigest`).
"""

from __future__ import annotations

import math

from payload_ctrl.core.events import ArmState, Refusal, Severity
from payload_ctrl.mavlink.component_config import (
    ComponentConfig,
    ComponentCounters,
    ComponentOutput,
)
from payload_ctrl.mavlink.control import ControlLock
from payload_ctrl.mavlink.due_time import DueTime
from payload_ctrl.mavlink.ftp import MAV_PROTOCOL_CAPABILITY_FTP
from payload_ctrl.mavlink.ids import (
    MAV_AUTOPILOT_INVALID,
    MAV_PROTOCOL_CAPABILITY_COMMAND_INT,
    MAV_PROTOCOL_CAPABILITY_MAVLINK2,
    MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE,
    MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST,
    MAV_TYPE_GRIPPER,
    MIRROR_IDS,
    MSG_ID_AUTOPILOT_VERSION,
    MSG_ID_HEARTBEAT,
    MSG_ID_PAYLOAD_ARM_STATUS,
)
from payload_ctrl.mavlink.messages import (
    ArmStatusOut,
    AutopilotVersionOut,
    ComponentMetadataOut,
    DebugVectOut,
    HeartbeatOut,
    MavlinkOut,
    NamedValueFloatOut,
    NamedValueIntOut,
    StatusTextOut,
)
from payload_ctrl.mavlink.metadata import MSG_ID_COMPONENT_METADATA
from payload_ctrl.mavlink.params_protocol import ParamEncoding, ParamProtocol
from payload_ctrl.mavlink.rate import TokenBucket
from payload_ctrl.mavlink.refusal_digest import TargetRefusalDigest
from payload_ctrl.mavlink.status import ArmStatusSnapshot, PayloadStatusFlags

_SYSTEM_STATUS = {
    ArmState.BOOTING: 1,  # MAV_STATE_BOOT
    ArmState.PARKED: 3,  # MAV_STATE_STANDBY
    ArmState.IDLE: 3,
    ArmState.MOVING: 4,  # MAV_STATE_ACTIVE
    ArmState.HOLDING: 4,
    ArmState.FAULT: 5,  # MAV_STATE_CRITICAL
}

OWN_STREAMS = frozenset({MSG_ID_PAYLOAD_ARM_STATUS}) | MIRROR_IDS
"""The streams that are ours to pace and to send on request: the status and its mirror."""

_STATUSTEXT_LEN = 50
_STATUSTEXT_MAX_CHUNKS = 5
"""A text is cut to fit this many STATUSTEXT chunks (249 characters: the last one is short)."""
_AGE_UNKNOWN_MS = 65535
_FLIGHT_SW_VERSION = 0x00010000
"""AUTOPILOT_VERSION flight_sw_version: 0.1.0 as major << 24 | minor << 16 | patch << 8."""


class Publisher:
    """The component's own messages: periodic status, requested messages, rate-limited texts.

    Parameters
    ----------
    config
        Rates (Hz), the heartbeat period (s) and the STATUSTEXT budget.
    counters
        The component's counters (reported in the status; suppressed texts counted here).
    control
        Who holds control (reported in the status).
    params
        The PARAM protocol (its encoding is announced in AUTOPILOT_VERSION).
    due
        The component's due time, woken for the refusal digest's counts.
    """

    def __init__(
        self,
        config: ComponentConfig,
        counters: ComponentCounters,
        control: ControlLock,
        params: ParamProtocol,
        due: DueTime,
    ) -> None:
        self._config = config
        self._counters = counters
        self._control = control
        self._params = params
        self._due = due
        self._text_bucket = TokenBucket(config.statustext_rate_hz, config.statustext_burst)
        self._alarm_bucket = TokenBucket(config.statustext_rate_hz, config.statustext_burst)
        """The STATUSTEXT budget of ERROR and more severe texts (faults), apart from the rest."""
        self._target_texts = TargetRefusalDigest()
        self._next_text_id = 1
        self.snapshot = ArmStatusSnapshot()
        """The core's latest status."""
        self.last_refusal = Refusal.NONE
        """The latest refusal, the core's or the component's (PAYLOAD_ARM_STATUS last_refusal)."""
        self._start_s: float | None = None
        self._next_heartbeat_s = -math.inf
        self._next_status_s = -math.inf
        self._next_mirror_s = -math.inf
        self._status_period_s = 1.0 / config.status_rate_hz if config.status_rate_hz else math.inf
        self._mirror_period_s = 1.0 / config.mirror_rate_hz if config.mirror_rate_hz else math.inf

    # ------------------------------------------------------------ periodic

    def start(self, now: float) -> None:
        """Take ``now`` (s) as the boot time of ``time_boot_ms`` if none is yet."""
        if self._start_s is None:
            self._start_s = now

    def publish_due(self, now: float, out: list[ComponentOutput]) -> None:
        """HEARTBEAT, the status and the mirror, each when its period is up."""
        if now >= self._next_heartbeat_s:
            out.append(self.heartbeat())
            self._next_heartbeat_s = now + self._config.heartbeat_period_s
        if now >= self._next_status_s:
            if self._status_period_s < math.inf:
                out.append(self.status(now))
            self._next_status_s = now + self._status_period_s
        if now >= self._next_mirror_s:
            if self._mirror_period_s < math.inf:
                out.extend(self.mirror(now))
            self._next_mirror_s = now + self._mirror_period_s

    def digest_due(self, now: float, out: list[ComponentOutput]) -> None:
        """The streamed-target refusal counts now due."""
        for text in self._target_texts.due(now):
            self.text(now, Severity.WARNING, text, out)

    @property
    def next_due_s(self) -> float:
        """When the next periodic message or refusal count is due (s)."""
        return min(
            self._next_heartbeat_s,
            self._next_status_s,
            self._next_mirror_s,
            self._target_texts.next_due_s,
        )

    def set_period(self, msg_id: float, period_s: float, now: float) -> None:
        """Pace the status (``msg_id`` PAYLOAD_ARM_STATUS) or the mirror at ``period_s`` (inf:
        off), the next one now."""
        if msg_id == MSG_ID_PAYLOAD_ARM_STATUS:
            self._status_period_s, self._next_status_s = period_s, now
        else:
            self._mirror_period_s, self._next_mirror_s = period_s, now
        self._due.wake_by(now)

    def requested(self, msg_id: int, now: float) -> list[MavlinkOut] | None:
        """MAV_CMD_REQUEST_MESSAGE's answer for ``msg_id``, or None for one we do not send."""
        if msg_id == MSG_ID_HEARTBEAT:
            return [self.heartbeat()]
        if msg_id == MSG_ID_AUTOPILOT_VERSION:
            return [self.autopilot_version()]
        if msg_id == MSG_ID_PAYLOAD_ARM_STATUS:
            return [self.status(now)]
        metadata = self._config.metadata
        if msg_id == MSG_ID_COMPONENT_METADATA and metadata is not None:
            uri, crc = metadata.general_uri, metadata.general_crc
            return [ComponentMetadataOut(self.time_boot_ms(now), crc, uri)]
        if msg_id in MIRROR_IDS:
            return self.mirror(now)
        return None

    # ------------------------------------------------------------ texts

    def text(self, now: float, severity: int, text: str, out: list[ComponentOutput]) -> None:
        """Send a STATUSTEXT within the rate limit; suppressed ones are counted, then reported."""
        counters = self._counters
        bucket = self._alarm_bucket if severity <= Severity.ERROR else self._text_bucket
        if not bucket.take(now):
            counters.statustext_suppressed += 1
            return
        if counters.statustext_suppressed:
            dropped = counters.statustext_suppressed
            counters.statustext_suppressed = 0
            out.append(StatusTextOut(Severity.NOTICE, f"{dropped} texts dropped, latest:"))
        out.extend(self._statustext_chunks(int(severity), text))

    def say_target_refused(
        self, now: float, refusal: Refusal, text: str, out: list[ComponentOutput]
    ) -> None:
        """A refused target in words, digested (``TargetRefusalDigest``); wake for its count."""
        for said in self._target_texts.refused(now, refusal, text):
            self.text(now, Severity.WARNING, said, out)
        self._due.wake_by(self._target_texts.next_due_s)

    def own_refusal(self, refusal: Refusal) -> None:
        """Count a refusal of the component's own (not the core's) and report it as the latest."""
        self._counters.own_refusals += 1
        self.last_refusal = refusal

    def _statustext_chunks(self, severity: int, text: str) -> list[StatusTextOut]:
        """``text`` as one STATUSTEXT, or as MAVLink 2 chunks (one nonzero id, chunk_seq 0..)
        when longer than 50 characters; the last chunk is shorter than 50 (empty if need be),
        which tells MAVProxy and QGroundControl the text is whole."""
        if len(text) <= _STATUSTEXT_LEN:
            return [StatusTextOut(severity, text)]
        text = text[: _STATUSTEXT_LEN * _STATUSTEXT_MAX_CHUNKS - 1]
        text_id = self._next_text_id
        self._next_text_id = text_id % 0xFFFF + 1
        pieces = [text[i : i + _STATUSTEXT_LEN] for i in range(0, len(text), _STATUSTEXT_LEN)]
        if len(pieces[-1]) == _STATUSTEXT_LEN:
            pieces.append("")
        return [StatusTextOut(severity, piece, text_id, seq) for seq, piece in enumerate(pieces)]

    # ------------------------------------------------------------ messages

    @property
    def not_for_us_count(self) -> int:
        """Packets left alone as not ours: other targets, broadcasts left, echoes of our own."""
        c = self._counters
        return c.not_for_us + c.broadcasts_left + c.echoes

    def heartbeat(self) -> HeartbeatOut:
        """HEARTBEAT: a gripper, no autopilot, the system status of the arm's state."""
        status = _SYSTEM_STATUS.get(self.snapshot.arm_state, 0)
        return HeartbeatOut(MAV_TYPE_GRIPPER, MAV_AUTOPILOT_INVALID, status)

    def autopilot_version(self) -> AutopilotVersionOut:
        """AUTOPILOT_VERSION: what we speak (MAVLink 2, COMMAND_INT, FTP), and the parameter
        encoding in force."""
        capabilities = (
            MAV_PROTOCOL_CAPABILITY_MAVLINK2
            | MAV_PROTOCOL_CAPABILITY_COMMAND_INT
            | MAV_PROTOCOL_CAPABILITY_FTP
        )
        if self._params.encoding is ParamEncoding.C_CAST:
            capabilities |= MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST
        else:
            capabilities |= MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_BYTEWISE
        return AutopilotVersionOut(capabilities, _FLIGHT_SW_VERSION)

    def time_boot_ms(self, now: float) -> int:
        """``now`` (s) as the ``time_boot_ms`` of our messages."""
        start = self._start_s if self._start_s is not None else now
        return int((now - start) * 1000.0) & 0xFFFFFFFF

    def _flags(self) -> int:
        flags = self.snapshot.flags
        if self._control.holder is not None:
            flags |= PayloadStatusFlags.CONTROLLED
        if self._config.signing_required:
            flags |= PayloadStatusFlags.SIGNING_REQUIRED
        return int(flags)

    def status(self, now: float) -> ArmStatusOut:
        """PAYLOAD_ARM_STATUS at ``now`` (s)."""
        s = self.snapshot
        controller = self._control.holder
        return ArmStatusOut(
            time_boot_ms=self.time_boot_ms(now),
            arm_state=int(s.arm_state),
            magnet_state=int(s.magnet),
            flags=self._flags(),
            joints_rad=s.joints_rad,
            goal_joints_rad=s.goal_joints_rad,
            end_effector_m=s.end_effector_m,
            phi_c_rad=s.phi_c_rad,
            refusal_count=(s.refusal_count + self._counters.own_refusals) & 0xFFFFFFFF,
            error_count=s.error_count & 0xFFFFFFFF,
            last_refusal=int(self.last_refusal),
            board_age_ms=_age_ms(s.board_age_s),
            attitude_age_ms=_age_ms(s.attitude_age_s),
            controller_sysid=controller.sysid if controller else 0,
            controller_compid=controller.compid if controller else 0,
            link_drop_count=self._counters.link_drops & 0xFFFFFFFF,
            roll_rad=s.roll_rad,
            pitch_rad=s.pitch_rad,
        )

    def mirror(self, now: float) -> list[MavlinkOut]:
        """The status in standard messages that cross an autopilot (see docs/mavlink.md)."""
        st = self.status(now)
        ms = st.time_boot_ms
        usec = ms * 1000
        return [
            NamedValueIntOut(
                ms, "PC_STATE", st.arm_state | st.magnet_state << 8 | st.last_refusal << 16
            ),
            NamedValueIntOut(ms, "PC_FLAGS", st.flags),
            NamedValueIntOut(ms, "PC_CTRL", st.controller_sysid << 8 | st.controller_compid),
            NamedValueIntOut(ms, "PC_REFUSE", _int32(st.refusal_count)),
            NamedValueIntOut(ms, "PC_ERRORS", _int32(st.error_count)),
            NamedValueIntOut(ms, "PC_DROPS", _int32(st.link_drop_count)),
            NamedValueIntOut(ms, "PC_NOT4US", _int32(self.not_for_us_count)),
            NamedValueFloatOut(ms, "PC_PHI_C", st.phi_c_rad),
            DebugVectOut(usec, "PC_JOINTS", st.joints_rad),
            DebugVectOut(usec, "PC_GOAL", st.goal_joints_rad),
            DebugVectOut(usec, "PC_EE", st.end_effector_m),
            DebugVectOut(usec, "PC_ATT", (st.roll_rad, st.pitch_rad, math.nan)),
        ]


def _age_ms(age_s: float) -> int:
    """An age (s) as PAYLOAD_ARM_STATUS milliseconds (65535: none, unknown or older)."""
    if not (age_s >= 0.0 and age_s * 1000.0 < _AGE_UNKNOWN_MS):
        return _AGE_UNKNOWN_MS
    return round(age_s * 1000.0)


def _int32(value: int) -> int:
    """A counter clamped into NAMED_VALUE_INT's int32."""
    return min(value, 0x7FFFFFFF)
