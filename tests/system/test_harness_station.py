"""The scripted station tells a new answer from an old one of the same content: a restarted
controller repeats its seqs, and pymavlink's messages compare equal by content, seq included."""

from pymavlink.dialects.v20 import common

from payload_ctrl.tools.demo import free_udp_port
from tests.system.harness import Station


def _ack_from_a_fresh_sender() -> common.MAVLink_command_ack_message:
    ack = common.MAVLink_command_ack_message(47104, 0, 0, 0, 255, 190)
    ack.pack(common.MAVLink(None, 1, 50))  # seq 0, as each new run of the controller starts
    return ack


def test_an_answer_equal_to_one_before_a_restart_counts_as_new():
    station = Station(f"udpin:127.0.0.1:{free_udp_port()}")
    try:
        old, new = _ack_from_a_fresh_sender(), _ack_from_a_fresh_sender()
        assert old == new  # the trap: list.index finds the old one
        station.received.append(old)
        before = len(station.received)
        station.received.append(new)
        assert station.received_since(before, new)
        assert not station.received_since(before, old)
    finally:
        station.close()
