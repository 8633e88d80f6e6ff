"""The component without I/O: time passed in, events in, outputs checked."""

import math
from typing import Any

import pytest
from hypothesis import given
from hypothesis import strategies as st

from payload_ctrl.core.events import (
    MagnetAction,
    MagnetRequest,
    MoveRequest,
    Refusal,
    Requester,
    RequestState,
    RequestUpdate,
    Severity,
    StatusText,
    StopRequest,
    TargetFrame,
    TargetRefused,
    TargetUpdate,
    Tick,
)
from payload_ctrl.errors import ConfigError
from payload_ctrl.mavlink.component import MavlinkComponent
from payload_ctrl.mavlink.ids import MavResult
from payload_ctrl.mavlink.messages import (
    ArmStatusOut,
    CommandAckOut,
    CommandAckSeen,
    CommandEnvelope,
    CommandLongOut,
    DebugVectOut,
    HeartbeatOut,
    HeartbeatSeen,
    LinkDrop,
    NamedValueIntOut,
    ParamErrorOut,
    ParamRequestList,
    ParamRequestRead,
    ParamSet,
    ParamValueOut,
    StatusTextOut,
    SysidChanged,
    TargetReceived,
)
from payload_ctrl.mavlink.status import ArmStatusSnapshot, PayloadStatusFlags
from tests.mavlink.fake_params import DEFAULTS, FakeParams
from tests.settings import component_config

GCS = Requester(255, 190)
OTHER = Requester(254, 190)
MOVE, HOLD, PARK, STOP, CONTROL = 47100, 47101, 47102, 47103, 47104
NAN = math.nan


def make(**kw: Any) -> MavlinkComponent:
    cfg: dict[str, Any] = dict(status_rate_hz=0.0, mirror_rate_hz=0.0, statustext_rate_hz=100.0,
               statustext_burst=100)  # fmt: skip
    cfg.update(kw)
    comp = MavlinkComponent(component_config(**cfg), FakeParams())
    comp.step(0.0, Tick())  # the first heartbeat
    return comp


def cmd(
    command: int,
    *params: float,
    source: Requester = GCS,
    target: tuple[int, int] = (1, 50),
    confirmation: int = 0,
    frame: int | None = None,
) -> CommandEnvelope:
    p = (*map(float, params), *([0.0] * (7 - len(params))))
    return CommandEnvelope(source, target[0], target[1], command, p[:7], confirmation, frame)  # type: ignore[arg-type]


def of(outs: list[Any], kind: Any) -> list[Any]:
    return [o for o in outs if isinstance(o, kind)]


def requests(outs: list[Any]) -> list[Any]:
    """The core requests among ``outs``."""
    return [o for o in outs if hasattr(o, "request_id")]


def acks(outs: list[Any]) -> list[tuple[int, int]]:
    return [(a.result, a.progress) for a in of(outs, CommandAckOut)]


def texts(outs: list[Any]) -> list[str]:
    return [t.text for t in of(outs, StatusTextOut)]


def test_move_becomes_a_core_request_and_core_updates_become_acks():
    comp = make()
    outs = comp.step(1.0, cmd(MOVE, 20, 1, 0, 0, 0.2, 0.0, 0.1))
    (req,) = of(outs, MoveRequest)
    assert (req.frame, req.target, req.magnet, req.hold) == (
        TargetFrame.LEVEL, (0.2, 0.0, 0.1), MagnetAction.GRAB, False
    )  # fmt: skip
    assert acks(outs) == []  # the core answers first
    upd = comp.step(1.0, RequestUpdate(req.request_id, RequestState.IN_PROGRESS, progress_pct=0))
    assert acks(upd) == [(MavResult.IN_PROGRESS, 0)]
    assert acks(comp.step(1.05, RequestUpdate(req.request_id, RequestState.IN_PROGRESS,
                                              progress_pct=30))) == []  # fmt: skip
    assert acks(comp.step(1.2, RequestUpdate(req.request_id, RequestState.IN_PROGRESS,
                                             progress_pct=60))) == [(5, 60)]  # fmt: skip
    assert acks(comp.step(1.3, RequestUpdate(req.request_id, RequestState.DONE))) == [(0, 100)]


def test_in_progress_repeats_while_the_core_is_silent_then_times_out():
    comp = make(in_progress_period_s=0.5, request_timeout_s=2.0)
    assert requests(comp.step(1.0, cmd(PARK)))
    outs = comp.step(1.0, cmd(HOLD, 12, 0, 0, 0, 0.1, 0.1, 0.1, source=OTHER))
    assert of(outs, MoveRequest)[0].hold
    repeats = []
    for t in (1.3, 1.6, 2.2, 2.5, 2.9):
        repeats += acks(comp.step(t, Tick()))
    assert repeats.count((5, 255)) >= 2  # progress unknown
    final = acks(comp.step(3.1, Tick()))
    assert final.count((MavResult.FAILED, 0)) == 2  # both the park and the hold
    assert comp.counters.timed_out == 2


def test_retry_is_answered_again_never_run_twice():
    comp = make()
    first = comp.step(1.0, cmd(PARK))
    (req,) = requests(first)
    comp.step(1.0, RequestUpdate(req.request_id, RequestState.IN_PROGRESS, progress_pct=10))
    retry = comp.step(1.1, cmd(PARK, confirmation=1))
    assert acks(retry) == [(5, 10)]
    assert not requests(retry)
    comp.step(1.2, RequestUpdate(req.request_id, RequestState.DONE))
    assert acks(comp.step(1.3, cmd(PARK, confirmation=2))) == [(0, 100)]
    assert comp.counters.retries_answered == 2


def test_retry_with_unset_nan_parameters_is_still_a_retry():
    comp = make()
    (req,) = requests(comp.step(1.0, cmd(MOVE, NAN, NAN, NAN, NAN, 0.2, 0.0, 0.1)))
    comp.step(1.0, RequestUpdate(req.request_id, RequestState.IN_PROGRESS, progress_pct=0))
    retry = comp.step(1.5, cmd(MOVE, NAN, NAN, NAN, NAN, 0.2, 0.0, 0.1, confirmation=1))
    assert acks(retry) == [(MavResult.IN_PROGRESS, 0)] and not requests(retry)


def test_same_command_while_running_is_temporarily_rejected():
    comp = make()
    (req,) = requests(comp.step(1.0, cmd(MOVE, 12, 0, 0, 0, 0.2, 0, 0.1)))
    again = comp.step(1.1, cmd(MOVE, 12, 0, 0, 0, 0.3, 0, 0.1))
    assert acks(again) == [(MavResult.TEMPORARILY_REJECTED, 0)]
    busy = comp.step(1.2, RequestUpdate(req.request_id, RequestState.BUSY, Refusal.BUSY))
    assert acks(busy) == [(MavResult.TEMPORARILY_REJECTED, 0)]


@pytest.mark.parametrize(
    ("env", "refusal", "text"),
    [
        (cmd(MOVE, 12, 0, 0, 0, NAN, 0, 0.1), Refusal.NOT_FINITE, "x is nan"),
        (cmd(MOVE, 12, 0, 0, 0, 0.1, 0, math.inf), Refusal.NOT_FINITE, "z is inf"),
        (cmd(MOVE, 7, 0, 0, 0, 0.1, 0, 0.1), Refusal.UNKNOWN_FRAME, "unknown frame 7"),
        (cmd(MOVE, 12.5, 0, 0, 0, 0.1, 0, 0.1), Refusal.UNKNOWN_FRAME, "unknown frame 12.5"),
        (cmd(MOVE, 12, 5, 0, 0, 0.1, 0, 0.1), Refusal.OUT_OF_RANGE, "magnet action 5"),
        (
            cmd(MOVE, 12, 2, 0, 0, 0.1, 0, 0.1),
            Refusal.OUT_OF_RANGE,
            "magnet action 2 (GRIPPER_ACTION_HOLD's number): keep 0, grab 1, release 3",
        ),
        (cmd(HOLD, 20, 2, 0, 0, 0.1, 0, 0.1), Refusal.OUT_OF_RANGE, "magnet action 2"),
        (cmd(MOVE, 0, 0, 0, 0, 0.1, 0, 0.1, frame=0), Refusal.UNKNOWN_FRAME, "unknown frame 0"),
        (cmd(MOVE, 0, 0, 0, 0, 0x7FFFFFFF, 0, 0.1, frame=12), Refusal.NOT_FINITE, "x is nan"),
        (cmd(211, 50, NAN), Refusal.NOT_FINITE, "action is nan"),
        (cmd(211, 50, 3), Refusal.OUT_OF_RANGE, "action 3"),
        (cmd(211, 7, 1), Refusal.OUT_OF_RANGE, "no gripper 7"),
        (cmd(CONTROL, 0), Refusal.OUT_OF_RANGE, "action 0"),
        (cmd(512, NAN), Refusal.NOT_FINITE, "message id nan"),
        (cmd(512, 9999), Refusal.OUT_OF_RANGE, "no message 9999"),
    ],
)
def test_bad_parameters_are_denied_with_a_reason(env, refusal, text):
    comp = make()
    outs = comp.step(1.0, env)
    (ack,) = of(outs, CommandAckOut)
    assert (ack.result, ack.result_param2) == (MavResult.DENIED, refusal)
    assert text in "".join(texts(outs)), texts(outs)  # chunks of a long text joined
    assert not requests(outs)


def test_unset_parameters_as_nan_or_zero_take_their_defaults():
    comp = make()
    (req,) = of(comp.step(1.0, cmd(MOVE, NAN, NAN, NAN, NAN, 0.2, 0.0, 0.1)), MoveRequest)
    assert (req.frame, req.magnet) == (TargetFrame.BODY_FRD, MagnetAction.KEEP)
    (req2,) = of(comp.step(1.0, cmd(HOLD, 0, 0, 0, 0, 0.2, 0.0, 0.1, source=OTHER)), MoveRequest)
    assert (req2.frame, req2.magnet, req2.hold) == (TargetFrame.BODY_FRD, MagnetAction.KEEP, True)


def test_command_int_scales_local_x_y():
    comp = make()
    (req,) = of(comp.step(1.0, cmd(MOVE, 0, 3, 0, 0, 2000, -500, 0.1, frame=1)), MoveRequest)
    assert req.frame is TargetFrame.LOCAL_NED
    assert req.target == pytest.approx((0.2, -0.05, 0.1))
    assert req.magnet is MagnetAction.RELEASE


def move_magnet(number: float) -> MagnetAction | None:
    """MOVE / HOLD param 2 -> the magnet action after arrival (None: DENIED)."""
    if math.isnan(number) or number == 0.0:
        return MagnetAction.KEEP  # unset
    return {1.0: MagnetAction.GRAB, 3.0: MagnetAction.RELEASE}.get(number)


def _magnet_of(comp: MavlinkComponent, env: CommandEnvelope) -> MagnetAction | None:
    """The magnet action the component asks the core for (None: refused, DENIED)."""
    outs = comp.step(1.0, env)
    reqs = requests(outs)
    if not reqs:
        assert [(a.result, a.result_param2) for a in of(outs, CommandAckOut)] in (
            [(MavResult.DENIED, Refusal.OUT_OF_RANGE)],
            [(MavResult.DENIED, Refusal.NOT_FINITE)],
        )
        return None
    (req,) = reqs
    return req.magnet if isinstance(req, MoveRequest) else req.action


@given(st.one_of(st.sampled_from([0.0, -0.0, 1.0, 2.0, 3.0, 4.0, NAN, math.inf]), st.floats()))
def test_no_magnet_number_means_release_to_a_move_and_hold_to_do_gripper(number):
    """What a DO_GRIPPER author sends as a move's param 2 never drops a load that author means
    to hold: a move changes the magnet only as DO_GRIPPER reads the same number, or for a
    number DO_GRIPPER does not define (3: release)."""
    comp = make()
    move = _magnet_of(comp, cmd(MOVE, 12, number, 0, 0, 0.1, 0.0, 0.2))
    gripper = _magnet_of(comp, cmd(211, 50, number, source=OTHER))
    assert move is move_magnet(number)
    if move is not None and move is not MagnetAction.KEEP and gripper is not None:
        assert move is gripper, f"{number}: a move's {move.name}, DO_GRIPPER's {gripper.name}"
    if gripper is MagnetAction.KEEP:  # GRIPPER_ACTION_HOLD
        assert move is None, "a move refuses the number DO_GRIPPER holds with"


def test_a_move_keeps_grabs_and_releases_by_its_numbers_and_refuses_2():
    comp = make()
    got = {
        n: _magnet_of(comp, cmd(MOVE, 12, n, 0, 0, 0.1, 0.0, 0.2, source=Requester(200 + n, 190)))
        for n in (0, 1, 2, 3)
    }
    assert got == {0: MagnetAction.KEEP, 1: MagnetAction.GRAB, 2: None, 3: MagnetAction.RELEASE}


def test_unknown_and_foreign_commands():
    comp = make()
    assert acks(comp.step(1.0, cmd(12345))) == [(MavResult.UNSUPPORTED, 0)]
    assert comp.step(1.0, cmd(12345, target=(1, 0))) == []  # broadcast: the autopilot answers
    assert comp.step(1.0, cmd(MOVE, 12, 0, 0, 0, 0.1, 0, 0.1, target=(1, 51))) == []
    assert comp.step(1.0, cmd(MOVE, 12, 0, 0, 0, 0.1, 0, 0.1, target=(2, 50))) == []
    assert (comp.counters.not_for_us, comp.counters.broadcasts_left) == (2, 1)


def test_gripper_answers_for_our_compid_zero_and_its_instance_only():
    comp = make(gripper_instance=3)
    for n, gripper in enumerate((50, 0, 3, NAN)):
        src = Requester(200 + n, 190)
        (req,) = of(comp.step(1.0, cmd(211, gripper, 1, target=(1, 0), source=src)), MagnetRequest)
        assert req.action is MagnetAction.GRAB
    assert comp.step(1.0, cmd(211, 1, 1, target=(1, 0))) == []  # gripper 1: the autopilot's
    actions = {0: MagnetAction.RELEASE, 2: MagnetAction.KEEP}
    for n, (number, action) in enumerate(actions.items()):
        src = Requester(100 + n, 190)
        (req,) = of(comp.step(1.0, cmd(211, 50, number, source=src)), MagnetRequest)
        assert req.action is action


def test_control_lock():
    comp = make()
    take = comp.step(1.0, cmd(CONTROL, 1))
    assert acks(take) == [(0, 0)] and comp.controller == GCS
    moved = comp.step(1.0, cmd(MOVE, 12, 0, 0, 0, 0.1, 0, 0.1, source=OTHER))
    # refused as DENIED (a code every client knows), the reason in result_param2
    assert [(a.result, a.result_param2) for a in of(moved, CommandAckOut)] == [
        (MavResult.DENIED, Refusal.NOT_IN_CONTROL)
    ]
    assert "255/190 in control" in texts(moved)[0]
    assert of(comp.step(1.0, cmd(STOP, source=OTHER)), StopRequest)  # stop: anyone
    assert acks(comp.step(1.0, cmd(CONTROL, 1, source=OTHER))) == [(1, 0)]
    assert acks(comp.step(1.0, cmd(CONTROL, 2, source=OTHER))) == [(2, 0)]
    assert acks(comp.step(1.1, cmd(CONTROL, 1, 1, source=OTHER))) == [(0, 0)]
    assert comp.controller == OTHER
    assert acks(comp.step(1.1, cmd(211, 50, 0))) == [(2, 0)]
    target = TargetReceived(GCS, 1, 50, 12, (0.1, 0, 0.1), (NAN,) * 3, 1.0)
    assert not of(comp.step(1.1, target), TargetUpdate)
    assert acks(comp.step(1.2, cmd(CONTROL, 2, source=OTHER))) == [(0, 0)]
    assert comp.controller is None


def test_control_lapses_when_the_controller_goes_silent():
    comp = make(control_timeout_s=2.0)
    comp.step(1.0, cmd(CONTROL, 1))
    comp.step(2.5, HeartbeatSeen(GCS, 6, 8, 4))
    assert comp.controller == GCS
    outs = comp.step(5.0, Tick())
    assert comp.controller is None
    assert any("control free" in t for t in texts(outs))


def test_core_refusals_map_to_results():
    comp = make()
    cases = [
        (RequestState.REFUSED, Refusal.OUT_OF_REACH, MavResult.DENIED),
        (RequestState.REFUSED, Refusal.NOT_IN_CONTROL, MavResult.DENIED),
        (RequestState.FAILED, Refusal.BOARD_FAULT, MavResult.FAILED),
        (RequestState.BUSY, Refusal.BUSY, MavResult.TEMPORARILY_REJECTED),
    ]
    for n, (state, refusal, result) in enumerate(cases):
        src = Requester(10 + n, 1)
        (req,) = of(comp.step(1.0, cmd(MOVE, 12, 0, 0, 0, 0.1, 0, 0.1, source=src)), MoveRequest)
        outs = comp.step(1.0, RequestUpdate(req.request_id, state, refusal, "why"))
        (ack,) = of(outs, CommandAckOut)
        assert (ack.result, ack.result_param2, ack.target) == (result, refusal, src)
        assert texts(outs) == ["MOVE: why"]
    assert comp.step(1.0, RequestUpdate(999, RequestState.DONE)) == []
    assert comp.counters.unmatched_updates == 1


def test_sysid_latches_to_the_single_autopilot():
    comp = make(latch_window_s=1.0)
    comp.step(1.0, HeartbeatSeen(Requester(7, 1), 2, 3, 4))
    comp.step(1.2, HeartbeatSeen(Requester(255, 190), 6, 8, 4))  # a GCS is not an autopilot
    assert comp.sysid == 1
    outs = comp.step(2.1, Tick())
    assert SysidChanged(7) in outs and comp.sysid == 7
    # now commands for system 7 are ours and for system 1 are not
    assert requests(comp.step(2.2, cmd(PARK, target=(7, 50))))
    assert comp.step(2.3, cmd(STOP, target=(1, 50))) == []


def test_two_autopilots_keep_the_configured_sysid():
    comp = make(latch_window_s=1.0, sysid=9)
    comp.step(1.0, HeartbeatSeen(Requester(7, 1), 2, 3, 4))
    comp.step(1.5, HeartbeatSeen(Requester(8, 1), 2, 12, 4))
    outs = comp.step(2.1, Tick())
    assert not of(outs, SysidChanged) and comp.sysid == 9
    assert any("keep sysid 9" in t for t in texts(outs))


def test_heartbeat_rate_and_state():
    comp = MavlinkComponent(component_config(status_rate_hz=0, mirror_rate_hz=0), FakeParams())
    beats = []
    t = 0.0
    while t < 3.05:
        beats += of(comp.step(t, Tick()), HeartbeatOut)
        t += 0.05
    assert len(beats) == 4  # at 0, 1, 2, 3 s
    assert beats[0] == HeartbeatOut(48, 8, 1)  # BOOTING -> MAV_STATE_BOOT


def test_status_and_mirror_rates_and_content():
    comp = MavlinkComponent(component_config(status_rate_hz=10, mirror_rate_hz=2), FakeParams())
    outs = comp.step(0.0, ArmStatusSnapshot(refusal_count=2, flags=PayloadStatusFlags.BOARD_LINK_OK,
                                            board_age_s=0.02))  # fmt: skip
    outs += comp.step(0.0, cmd(MOVE, 12, 0, 0, 0, NAN, 0, 0))  # one refusal of our own
    outs += comp.step(0.0, LinkDrop("garbage"))
    outs += comp.step(0.0, cmd(MOVE, 12, 0, 0, 0, 0.1, 0, 0.1, target=(2, 50)))  # not for us
    outs += comp.step(0.0, cmd(MOVE, 12, 0, 0, 0, 0.1, 0, 0.1, source=Requester(1, 50)))  # echo
    t = 0.0
    while t < 1.0:
        outs += comp.step(t, Tick())
        t += 0.01
    status = of(outs, ArmStatusOut)
    assert 9 <= len(status) <= 11
    last = status[-1]
    assert (last.refusal_count, last.last_refusal, last.board_age_ms) == (3, 1, 20)
    assert last.attitude_age_ms == 65535 and last.link_drop_count == 1
    assert all(math.isnan(v) for v in last.joints_rad)
    named = of(outs, NamedValueIntOut)
    assert {n.name for n in named} >= {"PC_STATE", "PC_FLAGS", "PC_CTRL"}
    assert len([n for n in named if n.name == "PC_FLAGS"]) == 2
    values = {n.name: n.value for n in named}
    assert (values["PC_DROPS"], values["PC_NOT4US"]) == (1, 2)


def test_the_status_and_its_mirror_carry_the_attitude_of_the_level_frame():
    comp = MavlinkComponent(component_config(status_rate_hz=10, mirror_rate_hz=2), FakeParams())
    outs = comp.step(0.0, ArmStatusSnapshot(roll_rad=0.26, pitch_rad=-0.05))
    outs += comp.step(0.0, Tick())
    (status,) = of(outs, ArmStatusOut)
    assert (status.roll_rad, status.pitch_rad) == (0.26, -0.05)
    (att,) = [d for d in of(outs, DebugVectOut) if d.name == "PC_ATT"]
    assert att.xyz[:2] == (0.26, -0.05) and math.isnan(att.xyz[2])
    outs = comp.step(1.0, ArmStatusSnapshot()) + comp.step(1.0, Tick())  # no attitude: NaN
    (status,) = of(outs, ArmStatusOut)
    assert math.isnan(status.roll_rad) and math.isnan(status.pitch_rad)


def test_request_message_acks_first_then_sends():
    comp = make()
    outs = comp.step(1.0, cmd(512, 54101))
    assert isinstance(outs[0], CommandAckOut) and outs[0].result == 0
    assert isinstance(outs[1], ArmStatusOut)
    outs = comp.step(1.0, cmd(512, 0, source=OTHER))
    assert isinstance(outs[1], HeartbeatOut)


def test_statustext_is_rate_limited_and_the_loss_reported():
    comp = MavlinkComponent(component_config(statustext_rate_hz=1.0, statustext_burst=2),
                            FakeParams())  # fmt: skip
    sent = []
    for _ in range(10):
        sent += texts(comp.step(1.0, StatusText(Severity.WARNING, "event")))
    assert sent == ["event", "event"]
    assert comp.counters.statustext_suppressed == 8
    later = texts(comp.step(3.0, StatusText(Severity.WARNING, "next")))
    assert later == ["8 texts dropped, latest:", "next"]


def test_a_fault_is_said_through_a_flood_of_warnings_and_refused_targets():
    comp = MavlinkComponent(component_config(statustext_rate_hz=1.0, statustext_burst=2),
                            FakeParams())  # fmt: skip
    sent: list[str] = []
    for k in range(60):  # 3 s of a 20 Hz stream refused, and warnings spending the budget
        now = 1.0 + k * 0.05
        sent += texts(comp.step(now, TargetRefused(Refusal.OUT_OF_REACH, "out of reach")))
        sent += texts(comp.step(now, TargetRefused(Refusal.BUSY, "busy")))  # interleaved
        sent += texts(comp.step(now, StatusText(Severity.WARNING, "a warning")))
        if k == 30:
            sent += texts(
                comp.step(now, StatusText(Severity.ERROR, "board fault: servo 2 overload"))
            )
    assert "board fault: servo 2 overload" in sent
    refused = [t for t in sent if t.startswith("target refused")]
    assert len(refused) <= 6, refused
    assert comp.counters.targets_refused == 120


def test_targets_checked_and_refusals_counted():
    comp = make()
    good = TargetReceived(GCS, 1, 50, 20, (0.1, 0, 0.1), (NAN,) * 3, 1.0)
    (upd,) = of(comp.step(1.0, good), TargetUpdate)
    assert upd.frame is TargetFrame.LEVEL and upd.requester == GCS
    bad = [
        TargetReceived(GCS, 1, 50, 3, (0.1, 0, 0.1), (NAN,) * 3, 1.0),
        TargetReceived(GCS, 1, 50, 12, (NAN, 0, 0.1), (NAN,) * 3, 1.0),
        TargetReceived(GCS, 1, 50, 12, (0.1, 0, 0.1), (math.inf, 0, 0), 1.0),
    ]
    said = []
    for target in bad:
        outs = comp.step(1.0, target)
        assert not of(outs, TargetUpdate)
        said += texts(outs)
    # the second NOT_FINITE in the same 2 s is counted, and said once its 2 s are over
    assert said == ["target refused: unknown frame 3", "target refused: position not finite"]
    outs = comp.step(1.0, TargetRefused(Refusal.WORK_REGION, "above the arm"))
    assert texts(outs) == ["target refused: above the arm"]
    assert comp.counters.targets_refused == 4
    assert comp.step(1.0, TargetReceived(GCS, 1, 77, 12, (0.1, 0, 0.1), (NAN,) * 3, 1.0)) == []
    assert comp.next_due_s <= 3.0, "the component wakes for the count"
    later = texts(comp.step(3.0, Tick()))
    assert later[0].startswith("target refused 1 more time (NOT_FINITE); latest: v")


def test_params_list_read_set_refuse():
    comp = make(param_rate_hz=1000.0, param_burst=2, param_encoding="c_cast")
    values = of(comp.step(1.0, ParamRequestList(GCS, 1, 0)), ParamValueOut)
    assert len(values) == 2  # the burst, then paced
    t = 1.0
    while len(values) < len(DEFAULTS) and t < 2.0:
        values += of(comp.step(t, Tick()), ParamValueOut)
        t += 0.001
    assert [v.index for v in values] == list(range(len(DEFAULTS)))
    assert {v.count for v in values} == {len(DEFAULTS)}
    assert [v.name for v in values] == list(DEFAULTS)
    (by_name,) = of(comp.step(3.0, ParamRequestRead(GCS, 1, 50, "MAV_COMPID", -1)), ParamValueOut)
    assert (by_name.value, by_name.param_type, by_name.index) == (50.0, 6, 3)
    (by_index,) = of(comp.step(3.0, ParamRequestRead(GCS, 1, 50, "", 0)), ParamValueOut)
    assert by_index.name == "ARM_A1_M"
    (ok,) = of(comp.step(3.0, ParamSet(GCS, 1, 50, "ARM_A1_M", 0.2, 9)), ParamValueOut)
    assert ok.value == pytest.approx(0.2)
    refused = comp.step(3.0, ParamSet(GCS, 1, 50, "ARM_A1_M", 9.0, 9))
    (kept,) = of(refused, ParamValueOut)
    assert kept.value == pytest.approx(0.2)
    assert texts(refused) == ["ARM_A1_M: must be 0.05..0.5"]
    assert of(comp.step(3.0, ParamSet(GCS, 1, 50, "ARM_A1_M", NAN, 9)), ParamValueOut)
    (error,) = of(refused, ParamErrorOut)
    assert (error.name, error.error, error.target) == ("ARM_A1_M", 2, GCS)  # VALUE_OUT_OF_RANGE
    assert refused.index(error) < refused.index(kept)  # MAVSDK ends its request on the error
    unknown = comp.step(3.0, ParamSet(GCS, 1, 50, "NOPE", 1.0, 9))
    assert not of(unknown, ParamValueOut) and texts(unknown) == ["no parameter NOPE"]
    assert [(e.name, e.error) for e in of(unknown, ParamErrorOut)] == [("NOPE", 1)]
    assert comp.step(3.0, ParamSet(GCS, 1, 51, "ARM_A1_M", 0.3, 9)) == []
    assert (comp.param_counters.refused, comp.param_counters.unknown) == (2, 1)


def test_owed_answers_name_the_controller_running_commands_and_list_listeners():
    """Whom the UDP server must keep answering: most important first, each once, until the
    answers are given."""
    comp = make(param_rate_hz=1000.0, param_burst=1)
    assert comp.owed_answers == ()
    (park,) = requests(comp.step(1.0, cmd(PARK, source=OTHER)))
    comp.step(1.0, cmd(CONTROL, 1))
    comp.step(1.0, ParamRequestList(Requester(9, 9), 1, 0))
    comp.step(1.0, ParamRequestList(OTHER, 1, 0))
    assert comp.owed_answers == (GCS, OTHER, Requester(9, 9))
    comp.step(1.0, RequestUpdate(park.request_id, RequestState.DONE))
    assert comp.owed_answers == (GCS, Requester(9, 9), OTHER)  # OTHER's list still runs
    t = 1.0
    while comp.owed_answers != (GCS,) and t < 2.0:
        t += 0.001
        comp.step(t, Tick())
    assert comp.owed_answers == (GCS,)  # both lists sent
    comp.step(t, cmd(CONTROL, 2))
    assert comp.owed_answers == ()


def test_config_is_checked():
    with pytest.raises(ConfigError):
        component_config(compid=0)
    with pytest.raises(ConfigError):
        component_config(heartbeat_period_s=math.nan)
    with pytest.raises(ConfigError):
        component_config(gripper_instance=0)


def test_vehicle_streams_asked_of_the_autopilot_one_at_a_time():
    comp = make(latch_window_s=0.5, stream_request_timeout_s=1.0, stream_request_tries=2)
    autopilot = Requester(7, 1)
    comp.step(1.0, HeartbeatSeen(autopilot, 2, 3, 4))
    outs = comp.step(1.6, Tick())
    (first,) = of(outs, CommandLongOut)
    assert (first.target, first.command, first.params[:2]) == (autopilot, 511, (30.0, 20000.0))
    assert of(comp.step(2.0, Tick()), CommandLongOut) == []  # waiting for the ACK
    foreign = CommandAckSeen(Requester(8, 1), 7, 50, 511, 0)
    assert of(comp.step(2.1, foreign), CommandLongOut) == []
    (second,) = of(comp.step(2.2, CommandAckSeen(autopilot, 7, 50, 511, 0)), CommandLongOut)
    assert second.params[:2] == (32.0, 100000.0) and second.confirmation == 0
    (again,) = of(comp.step(3.3, Tick()), CommandLongOut)  # no ACK: sent again
    assert again.params[0] == 32.0 and again.confirmation == 1
    outs = comp.step(4.4, Tick())
    assert of(outs, CommandLongOut) == [] and "no answer for stream 32" in texts(outs)


def test_refused_stream_request_is_reported():
    comp = make(latch_window_s=0.5, vehicle_streams=((30, 50.0),))
    autopilot = Requester(1, 1)
    comp.step(1.0, HeartbeatSeen(autopilot, 2, 12, 4))
    assert of(comp.step(1.6, Tick()), CommandLongOut)
    outs = comp.step(1.7, CommandAckSeen(autopilot, 1, 50, 511, 4))
    assert texts(outs) == ["autopilot refused stream 30"]
    assert of(comp.step(5.0, Tick()), CommandLongOut) == []


def count_status(comp: MavlinkComponent, start: float, stop: float) -> int:
    n, t = 0, start
    while t < stop - 1e-9:
        n += len(of(comp.step(t, Tick()), ArmStatusOut))
        t += 0.01
    return n


def test_set_message_interval_paces_our_status():
    comp = make(status_rate_hz=10.0)
    assert 9 <= count_status(comp, 0.0, 1.0) <= 11  # 10 Hz
    assert acks(comp.step(1.0, cmd(511, 54101, 500_000))) == [(0, 0)]
    assert 3 <= count_status(comp, 1.0, 3.0) <= 5  # 2 Hz (not 20 at 10 Hz)
    assert acks(comp.step(3.0, cmd(511, 54101, -1))) == [(0, 0)]
    assert count_status(comp, 3.0, 4.0) == 0  # stopped
    assert acks(comp.step(4.0, cmd(511, 54101, 0))) == [(0, 0)]
    assert 9 <= count_status(comp, 4.0, 5.0) <= 11  # the configured rate again


@pytest.mark.parametrize(
    ("params", "why"),
    [
        ((30, 1000), "no stream 30"),
        ((54101, 100), "interval 100 us"),
        ((54101, NAN), "nan"),
        ((54101, 3.4e38), "interval 3.4e+38 us"),
        ((54101, 5_000_001), "interval 5e+06 us"),
        ((54101, -2), "interval -2 us"),
        ((250, math.inf), "interval inf us"),
    ],
)
def test_set_message_interval_refusals(params, why):
    comp = make()
    outs = comp.step(1.0, cmd(511, *params))
    assert acks(outs) == [(MavResult.DENIED, 0)] and why in texts(outs)[0]


def test_set_message_interval_broadcast_for_autopilot_messages_is_not_ours():
    comp = make()
    assert acks(comp.step(1.0, cmd(511, 30, 20000, target=(1, 0)))) == []
    assert acks(comp.step(1.0, cmd(511, 252, 1_000_000, target=(1, 0)))) == [(0, 0)]


def test_bounds_of_set_message_interval_are_accepted():
    comp = make()
    assert acks(comp.step(1.0, cmd(511, 54101, 10_000))) == [(0, 0)]  # 100 Hz
    assert acks(comp.step(1.0, cmd(511, 54101, 5_000_000))) == [(0, 0)]  # 0.2 Hz


def test_while_someone_holds_control_others_cannot_pace_the_status():
    comp = make(status_rate_hz=10.0)
    comp.step(0.5, cmd(CONTROL, 1))
    outs = comp.step(1.0, cmd(511, 54101, -1, source=OTHER))
    assert acks(outs) == [(MavResult.DENIED, 0)]  # NOT_IN_CONTROL in param2
    assert "255/190 in control" in texts(outs)[0]
    assert 9 <= count_status(comp, 1.0, 2.0) <= 11  # still 10 Hz for everyone
    assert acks(comp.step(2.0, cmd(511, 250, -1, source=OTHER))) == [(MavResult.DENIED, 0)]
    assert comp.counters.not_in_control == 2
    assert acks(comp.step(2.0, cmd(511, 54101, 500_000))) == [(0, 0)]  # the controller may
    assert 1 <= count_status(comp, 2.0, 3.0) <= 3
    comp.step(3.0, cmd(CONTROL, 2))  # released: anyone again
    assert acks(comp.step(3.0, cmd(511, 54101, 0, source=OTHER))) == [(0, 0)]


def test_while_someone_holds_control_others_cannot_set_parameters():
    params = FakeParams()
    comp = MavlinkComponent(component_config(statustext_rate_hz=100.0), params)
    comp.step(0.0, Tick())
    comp.step(0.5, cmd(CONTROL, 1))
    outs = comp.step(1.0, ParamSet(OTHER, 1, 50, "ARM_A1_M", 0.2, 9))
    (kept,) = of(outs, ParamValueOut)
    assert (kept.name, kept.value) == ("ARM_A1_M", pytest.approx(0.1))  # the value kept
    assert texts(outs) == ["ARM_A1_M: 255/190 in control"]
    assert params.get("ARM_A1_M") == pytest.approx(0.1)  # the store was not even asked
    assert comp.counters.not_in_control == 1 and comp.param_counters.refused == 1
    (status,) = of(comp.step(1.0, ParamRequestRead(GCS, 1, 50, "", 0)), ParamValueOut)
    assert status.value == pytest.approx(0.1)
    (ok,) = of(comp.step(1.0, ParamSet(GCS, 1, 50, "ARM_A1_M", 0.2, 9)), ParamValueOut)
    assert ok.value == pytest.approx(0.2)  # the controller may
    unknown = comp.step(1.0, ParamSet(OTHER, 1, 50, "NOPE", 1.0, 9))
    assert texts(unknown) == ["no parameter NOPE"]
    comp.step(2.0, cmd(CONTROL, 2))
    (free,) = of(comp.step(2.0, ParamSet(OTHER, 1, 50, "ARM_A1_M", 0.3, 9)), ParamValueOut)
    assert free.value == pytest.approx(0.3)
