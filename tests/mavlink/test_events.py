"""The events interface and the component metadata on the component, in-process: numbering,
history and re-requests, what becomes an event, COMPONENT_METADATA and FTP through the
component."""

import json
import lzma
import math
import re
import struct

from hypothesis import given
from hypothesis import strategies as st

from payload_ctrl.core.events import (
    BoardIdentity,
    MagnetState,
    Refusal,
    Requester,
    RequestState,
    RequestUpdate,
    Severity,
    StatusText,
    TargetRefused,
    Tick,
)
from payload_ctrl.core.identity import identity_fault
from payload_ctrl.mavlink.component import MavlinkComponent
from payload_ctrl.mavlink.event_watch import TARGET_REFUSAL_GAP_S, EventWatch
from payload_ctrl.mavlink.events import (
    EVENT_DEFS,
    EVENTS_COMPONENT_ID,
    HISTORY,
    EventKind,
    EventLog,
    event_id,
    events_json,
    pack_arguments,
)
from payload_ctrl.mavlink.ftp import (
    HEADER,
    MAV_PROTOCOL_CAPABILITY_FTP,
    PAYLOAD_LEN,
    Opcode,
    ftp_crc32,
)
from payload_ctrl.mavlink.messages import (
    AutopilotVersionOut,
    CommandAckOut,
    CommandEnvelope,
    ComponentMetadataOut,
    CurrentEventSequenceOut,
    EventOut,
    EventRequestIn,
    FtpReplyOut,
    FtpRequestIn,
    ResponseEventErrorOut,
)
from payload_ctrl.mavlink.metadata import GENERAL_PATH, MSG_ID_COMPONENT_METADATA
from payload_ctrl.mavlink.status import ArmStatusSnapshot, PayloadStatusFlags
from tests.mavlink.fake_params import FakeParams
from tests.settings import component_config

GCS = Requester(255, 190)
NAN = math.nan


def of(outs, kind):
    return [o for o in outs if isinstance(o, kind)]


def kinds(events):
    return [EventKind(e.event_id & 0xFFFFFF) for e in events]


def make() -> MavlinkComponent:
    comp = MavlinkComponent(
        component_config(status_rate_hz=0.0, mirror_rate_hz=0.0, statustext_rate_hz=100.0),
        FakeParams(),
    )
    comp.step(0.0, Tick())
    return comp


# ---------------------------------------------------------------- the log


def test_events_are_numbered_from_0_and_current_says_the_latest_with_reset_until_the_first():
    log = EventLog()
    assert log.current() == CurrentEventSequenceOut(0xFFFF, 1)
    first = log.emit(10, EventKind.MAGNET_ON)
    second = log.emit(20, EventKind.CONTROL_TAKEN, 255, 190)
    assert (first.sequence, second.sequence) == (0, 1)
    assert log.current() == CurrentEventSequenceOut(1, 0)
    assert second.event_id == EVENTS_COMPONENT_ID << 24 | 9
    assert second.arguments == bytes([255, 190])
    assert second.log_levels == 0x55  # NOTICE inside and out


def test_a_request_gets_the_kept_events_again_and_an_error_for_those_gone():
    log = EventLog(history=4)
    sent = [log.emit(i, EventKind.MAGNET_ON) for i in range(6)]  # 0, 1 pushed out
    assert log.request(GCS, 3, 3) == [sent[3]]
    assert log.request(GCS, 2, 5) == sent[2:]
    gone = log.request(GCS, 0, 3)
    assert gone == [ResponseEventErrorOut(GCS, 0, 2), sent[2], sent[3]]
    assert log.request(GCS, 6, 6) == []  # not sent yet: nothing (libevents would step back)
    assert log.counters.gone == 1


@given(st.integers(0, 300), st.integers(0, 0xFFFF), st.integers(0, 0xFFFF))
def test_any_request_is_answered_in_bounds_with_events_of_its_range_only(n, first, last):
    log = EventLog()
    for i in range(n):
        log.emit(i, EventKind.MAGNET_OFF)
    out = log.request(GCS, first, last)
    assert len(out) <= HISTORY + 1
    span = (last - first) % 0x10000
    for event in of(out, EventOut):
        assert (event.sequence - first) % 0x10000 <= span
    assert len(of(out, ResponseEventErrorOut)) <= 1


def test_sequence_numbers_wrap_and_a_wrapped_range_is_served():
    log = EventLog()
    log._next_sequence = 0xFFFE  # as after 65,534 events
    a, b, c = (log.emit(0, EventKind.MAGNET_ON) for _ in range(3))
    assert [a.sequence, b.sequence, c.sequence] == [0xFFFE, 0xFFFF, 0]
    assert log.request(GCS, 0xFFFF, 0) == [b, c]


def test_the_metadata_describes_every_event_and_its_arguments_fit_the_message():
    doc = json.loads(events_json())
    component = doc["components"][str(EVENTS_COMPONENT_ID)]
    assert component["component_id"] == EVENTS_COMPONENT_ID
    events = component["event_groups"]["default"]["events"]
    assert {int(k) for k in events} == {int(k) for k in EventKind}
    for kind, d in EVENT_DEFS.items():
        entry = events[str(int(kind))]
        assert entry["sub_id"] == int(kind) and entry["name"] == d.name
        n_args = len(entry["arguments"])
        cited = {int(i) for i in re.findall(r"\{(\d+)", d.message + d.description)}
        assert cited <= set(range(1, n_args + 1)), (kind, cited)
        assert len(pack_arguments(kind, (0,) * n_args)) <= 40
    assert event_id(EventKind.BOARD_FAULT) == 0xA0000001


# ---------------------------------------------------------------- what becomes an event


def test_identity_faults_are_events_with_their_numbers_from_the_cores_own_words():
    watch = EventWatch()
    swapped = identity_fault(BoardIdentity((1, 1, 0), 1, (2, 1, 3), (12, 12, 12)), (1, 2, 3))
    model = identity_fault(BoardIdentity((1, 1, 0), 1, (1, 2, 3), (12, 29, 12)), (1, 2, 3))
    a = watch.on_text(5, StatusText(Severity.ERROR, f"board fault: {swapped}"))
    b = watch.on_text(6, StatusText(Severity.ERROR, f"board fault: {model}"))
    assert kinds(a + b) == [EventKind.SERVO_SWAPPED, EventKind.WRONG_SERVO_MODEL]
    assert a[0].arguments[:6] == bytes([2, 1, 3, 1, 2, 3])
    assert b[0].arguments[:3] == bytes([2]) + struct.pack("<H", 29)


def test_a_board_fault_goes_with_the_next_snapshot_naming_its_servo():
    watch = EventWatch()
    assert (
        watch.on_text(1, StatusText(Severity.ERROR, "board fault: a servo does not answer")) == []
    )
    silent = ArmStatusSnapshot(joints_rad=(0.0, NAN, 0.0), error_count=3)
    (fault,) = watch.on_snapshot(2, silent)
    assert kinds([fault]) == [EventKind.BOARD_FAULT]
    assert fault.arguments[:5] == bytes([2]) + struct.pack("<I", 3)
    watch.on_text(3, StatusText(Severity.ERROR, "board fault: servo errors [0, 0, 32]"))
    (errors,) = watch.on_snapshot(4, ArmStatusSnapshot(joints_rad=(0.0, 0.0, 0.0)))
    assert errors.arguments[0] == 3
    assert watch.on_snapshot(5, ArmStatusSnapshot()) == []  # once
    assert watch.on_text(6, StatusText(Severity.WARNING, "board fault: not a fault")) == []
    lost = watch.on_text(7, StatusText(Severity.CRITICAL, "board status lost: FAULT"))
    assert kinds(lost) == [EventKind.BOARD_LOST]


def test_the_magnet_and_a_missed_grab_are_events_when_they_change():
    watch = EventWatch()
    seen = []
    for magnet, flags in (
        (MagnetState.OFF, 0),  # at boot: no "off" news
        (MagnetState.MAGNETISING, 0),
        (MagnetState.ON, PayloadStatusFlags.GRAB_MISSED),
        (MagnetState.ON, PayloadStatusFlags.GRAB_MISSED),
        (MagnetState.DEMAGNETISING, 0),
        (MagnetState.OFF, 0),
    ):
        seen += watch.on_snapshot(
            0, ArmStatusSnapshot(magnet=magnet, flags=PayloadStatusFlags(flags))
        )
    assert kinds(seen) == [EventKind.MAGNET_ON, EventKind.GRAB_MISSED, EventKind.MAGNET_OFF]


def test_region_refusals_are_events_and_a_refused_stream_one_per_run():
    watch = EventWatch()
    assert watch.on_refusal(0.0, 0, Refusal.OUT_OF_REACH, streamed=False) == []
    assert len(watch.on_refusal(0.0, 0, Refusal.WORK_REGION, streamed=False)) == 1
    stream = [watch.on_refusal(t * 0.05, 0, Refusal.WORK_REGION, streamed=True) for t in range(40)]
    assert sum(map(len, stream)) == 1
    later = watch.on_refusal(2.0 + TARGET_REFUSAL_GAP_S, 0, Refusal.WORK_REGION, streamed=True)
    assert len(later) == 1


# ---------------------------------------------------------------- through the component


def test_control_taken_released_and_lapsed_are_events():
    comp = make()
    take = CommandEnvelope(GCS, 1, 50, 47104, (1.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    out = comp.step(1.0, take)
    (taken,) = of(out, EventOut)
    assert kinds([taken]) == [EventKind.CONTROL_TAKEN] and taken.arguments[:2] == bytes([255, 190])
    out = comp.step(1.5, CommandEnvelope(GCS, 1, 50, 47104, (2.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0)))
    assert kinds(of(out, EventOut)) == [EventKind.CONTROL_RELEASED]
    comp.step(2.0, take)
    lapsed = comp.step(30.0, Tick())
    assert kinds(of(lapsed, EventOut)) == [EventKind.CONTROL_LOST]


def test_a_refusal_for_the_region_of_a_core_request_or_a_target_is_an_event():
    comp = make()
    out = comp.step(1.0, TargetRefused(Refusal.WORK_REGION, "outside the region"))
    assert kinds(of(out, EventOut)) == [EventKind.REGION_REFUSED]
    out = comp.step(1.1, RequestUpdate(99, RequestState.REFUSED, Refusal.WORK_REGION, "outside"))
    assert kinds(of(out, EventOut)) == [EventKind.REGION_REFUSED]


def test_current_event_sequence_goes_at_the_heartbeats_pace_and_requests_are_answered():
    comp = make()
    beats = [o for t in range(1, 50) for o in comp.step(t * 0.1, Tick())]
    assert 4 <= len(of(beats, CurrentEventSequenceOut)) <= 6  # 1 Hz heartbeat over 4.9 s
    comp.step(5.0, StatusText(Severity.ERROR, "board fault: a servo does not answer"))
    (fault,) = of(comp.step(5.1, ArmStatusSnapshot()), EventOut)
    again = comp.step(5.2, EventRequestIn(GCS, 1, 50, fault.sequence, fault.sequence))
    assert of(again, EventOut) == [fault]
    assert of(comp.step(5.3, EventRequestIn(GCS, 9, 50, 0, 0)), EventOut) == []  # not for us


def test_component_metadata_is_sent_on_request_with_the_general_files_crc():
    comp = make()
    cfg_metadata = comp.config.metadata
    assert cfg_metadata is not None
    ask = CommandEnvelope(GCS, 1, 50, 512, (float(MSG_ID_COMPONENT_METADATA), 0, 0, 0, 0, 0, 0))
    out = comp.step(1.0, ask)
    ack, meta = of(out, CommandAckOut)[0], of(out, ComponentMetadataOut)[0]
    assert ack.result == 0 and out.index(ack) < out.index(meta)
    general = cfg_metadata.tree.file(GENERAL_PATH)
    assert general is not None and meta.file_crc == ftp_crc32(general)
    assert meta.uri == "mftp://[;comp=50]metadata/general.json"
    # every file the general one names is served, with the CRC it states
    for item in json.loads(general)["metadataTypes"]:
        path = item["uri"].split("]", 1)[1]
        served = cfg_metadata.tree.file(path)
        assert served is not None and ftp_crc32(served) == item["fileCrc"]
        # the xz file named is the plain JSON beside it, compressed
        assert path.endswith(".xz") and lzma.decompress(served) == cfg_metadata.tree.file(path[:-3])


def test_ftp_requests_for_the_component_are_answered_to_their_sender_only():
    comp = make()
    path = GENERAL_PATH.encode()
    request = (HEADER.pack(4, 0, Opcode.CALC_FILE_CRC32, len(path), 0, 0, 0, 0) + path).ljust(
        PAYLOAD_LEN, b"\0"
    )
    (reply,) = of(comp.step(1.0, FtpRequestIn(GCS, 1, 50, request)), FtpReplyOut)
    assert reply.target == GCS and reply.payload[3] == Opcode.ACK
    assert of(comp.step(1.1, FtpRequestIn(GCS, 1, 51, request)), FtpReplyOut) == []


def test_autopilot_version_says_the_component_serves_ftp():
    comp = make()
    ask = CommandEnvelope(GCS, 1, 50, 512, (148.0, 0.0, 0.0, 0.0, 0.0, 0.0, 0.0))
    (version,) = of(comp.step(1.0, ask), AutopilotVersionOut)
    assert version.capabilities & MAV_PROTOCOL_CAPABILITY_FTP
