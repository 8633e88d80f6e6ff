"""The ground tools' "lost N" (``ArmView.lost_text``: the MAVProxy module's status line and
teleop's screen) counts what the link lost of the arm's packets, not the dialect messages an
autopilot drops by design: sequence gaps on a direct link, missing heartbeats through an
autopilot. From encoded packets, and through the real process, the simulated autopilot and a
lossy relay."""

from __future__ import annotations

import os
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.ground.mavproxy import register_dialect
from payload_ctrl.ground.view import ArmView
from payload_ctrl.mavlink.adapter import MavlinkCodec
from payload_ctrl.mavlink.messages import NamedValueIntOut
from tests.clients.system import ArmSystem, arm_system
from tests.clients.test_view import ARM_BEAT, status

MIRROR = NamedValueIntOut(0, "PC_STATE", 1)


def stream(view: ArmView, sent: list[tuple[float, object, bool]]) -> None:
    """Encode every ``(time s, message, delivered)`` in order (one sequence), absorb those
    delivered."""
    codec = MavlinkCodec(1, 50)
    parser = dialect.MAVLink(None)
    for t, out, delivered in sent:
        packet = codec.encode(out)  # type: ignore[arg-type]
        if delivered:
            view.absorb(t, parser.parse_buffer(packet)[0])


def test_through_an_autopilot_the_dropped_status_is_no_loss_and_a_missing_heartbeat_is():
    view = ArmView()
    sent: list[tuple[float, object, bool]] = []
    for second in range(6):
        late = 0.6 if second == 1 else 0.0  # a heartbeat 0.6 s late: jitter, not a loss
        sent.append((second + late, ARM_BEAT, second != 4))  # the one at 4 s is lost
        sent += [(second + k / 10, status(), False) for k in range(1, 10)]  # dropped by design
        sent.append((second + 0.5, MIRROR, True))
    stream(view, sent)
    assert view.seq_gaps == 6 * 9 + 1, "the status the autopilot dropped is in the sequence"
    assert view.lost_text() == "1 heartbeats"
    assert "lost 1 heartbeats" in view.status_line(6.0)


def test_on_a_direct_link_every_sequence_gap_is_a_loss():
    view = ArmView()
    sent = [(0.0, ARM_BEAT, True)] + [(k / 10, status(), k not in (3, 7)) for k in range(1, 10)]
    stream(view, sent)
    assert view.direct and view.lost_text() == "2"


def listened(system: ArmSystem, seconds: float) -> ArmView:
    """An ArmView fed for ``seconds`` by a ground-station link to ``system``'s port."""
    os.environ["MAVLINK20"] = "1"
    link = mavutil.mavlink_connection(
        system.pymavlink_url, source_system=255, source_component=190, dialect="common"
    )
    register_dialect(mavutil.mavlink)
    link.mav.robust_parsing = True
    view = ArmView(own=(255, 190))
    try:
        end = time.monotonic() + seconds
        beat = 0.0
        while time.monotonic() < end:
            if time.monotonic() >= beat:
                beat = time.monotonic() + 1.0
                link.mav.heartbeat_send(6, 8, 0, 0, 4)  # a GCS: the autopilot routes to it
            msg = link.recv_match(blocking=True, timeout=0.05)
            if msg is not None:
                view.absorb(time.monotonic(), msg)
    finally:
        link.close()
    return view


def udp_buffer_drops() -> int:
    """The machine's UDP datagrams dropped for a full receive or send buffer so far
    (/proc/net/snmp's RcvbufErrors + SndbufErrors; 0 where there is no such file)."""
    try:
        lines = [line.split() for line in Path("/proc/net/snmp").read_text().splitlines()]
    except OSError:
        return 0
    names, values = [row for row in lines if row[0] == "Udp:"][:2]
    counts = dict(zip(names[1:], map(int, values[1:]), strict=True))
    return counts["RcvbufErrors"] + counts["SndbufErrors"]


@pytest.mark.slow
@pytest.mark.parametrize(
    ("vehicle", "loss"), [(True, 0.0), (True, 0.5), (False, 0.1)],
    ids=["autopilot", "lossy autopilot", "lossy direct"],
)  # fmt: skip
def test_the_lost_count_through_the_real_links(tmp_path: Path, vehicle: bool, loss: float):
    """A perfect loopback through the simulated autopilot loses nothing (before: every status
    it dropped, about 10 a second, was counted); a relay losing half the packets each way
    loses heartbeats there, and on a direct link the packets it drops."""
    with arm_system(tmp_path, vehicle=vehicle, loss=loss, seed=3) as system:
        kernel_drops = udp_buffer_drops()
        view = listened(system, 12.0)
        kernel_drops = udp_buffer_drops() - kernel_drops
    assert view.heartbeats >= 5, view.status_line(time.monotonic())
    assert view.direct is not vehicle
    if loss == 0.0:
        assert view.lost_text() == "0 heartbeats"
        assert view.seq_gaps > 50, "the autopilot dropped the arm's status all along"
        return
    lost_down = sum(n for k, n in system.lost.items() if k.startswith("down"))
    counted = view.seq_gaps if view.direct else view.heartbeat_gaps
    # on a loaded machine the kernel drops datagrams too, when a socket's buffer is full
    # (machine-wide: other processes' drops make the bound only looser)
    assert 0 < counted <= lost_down + kernel_drops, (counted, kernel_drops, system.lost)
