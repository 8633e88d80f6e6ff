"""What the review reads from a .tlog itself (``review_log``): message ids from packet headers,
firmware versions, the arm's counters across its restarts, STATUSTEXT chunks joined."""

from __future__ import annotations

from itertools import pairwise

from hypothesis import assume, given
from hypothesis import strategies as st

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.app.review_log import ArmCounter, FlightLog, firmware_text, packet_msgid


@given(st.integers(0, 255), st.integers(0, 255), st.integers(0, 255), st.integers(1, 255),
       st.sampled_from([1, 2]))  # fmt: skip
def test_the_message_id_is_read_from_either_header(sysid, compid, seq, severity, version):
    mav = dialect.MAVLink(None, srcSystem=sysid, srcComponent=compid)
    mav.seq = seq
    if version == 1:
        mav.WIRE_PROTOCOL_VERSION = "1.0"
    text = dialect.MAVLink_statustext_message(severity % 8, b"x")
    status = dialect.MAVLink_payload_arm_status_message(
        1, 1, 2, 1, [0.0] * 3, [0.0] * 3, [0.0] * 3, 0.0, 0, 0, 0, 0, 0, 0, 0, 0
    )
    assert packet_msgid(bytes(text.pack(mav))) == 253
    if version == 2:  # an id above 255 is MAVLink 2's only
        assert packet_msgid(bytes(status.pack(mav))) == 54101
    assert packet_msgid(b"\x00" * 12) is None and packet_msgid(b"\xfd\x01") is None


@given(st.integers(0, 255), st.integers(0, 255), st.integers(0, 255),
       st.sampled_from([0, 64, 128, 192, 255]))  # fmt: skip
def test_a_firmware_version_reads_as_its_four_bytes(major, minor, patch, kind):
    text = firmware_text(major << 24 | minor << 16 | patch << 8 | kind, [0] * 8)
    names = {0: "dev", 64: "alpha", 128: "beta", 192: "rc", 255: "official"}
    assert text == f"{major}.{minor}.{patch} {names[kind]}"
    assert firmware_text(0x010E03FF, [0xAB, 0xCD, 0, 0, 0, 0, 0, 0]) == "1.14.3 official (abcd)"


@given(st.lists(st.lists(st.integers(0, 50), min_size=1, max_size=6), min_size=1, max_size=5))
def test_the_arms_counter_sums_its_runs(steps):
    """Each run of the arm counts from 0 up; a count lower than the last one seen is the next
    run (a restart seen only after it counted past the old count cannot be told apart)."""
    runs = [[sum(s[: i + 1]) for i in range(len(s))] for s in steps]
    assume(all(run[0] < before[-1] for before, run in pairwise(runs)))
    counter = ArmCounter()
    for t, value in enumerate(v for run in runs for v in run):
        counter.take(float(t), value)
    assert counter.total == sum(run[-1] for run in runs)
    totals = [v for _, v in counter.series]
    assert totals == sorted(totals) and totals[-1] == counter.total


def test_a_chunked_statustext_is_one_message():
    arm = dialect.MAVLink(None, srcSystem=1, srcComponent=50)
    log = FlightLog(0.0, frozenset({(1, 50)}))
    first = "target refused: out of reach: 1.857 m from joint 2"[:50]
    for i, (chunk, text) in enumerate(((0, first), (1, ", links reach"))):
        msg = dialect.MAVLink_statustext_message(4, text.encode(), 7, chunk)
        log.take(float(i), dialect.MAVLink(None).decode(bytearray(msg.pack(arm))))
    alone = dialect.MAVLink_statustext_message(6, b"board up", 0, 0)
    log.take(2.0, dialect.MAVLink(None).decode(bytearray(alone.pack(arm))))
    assert [(x.time_s, x.severity, x.text) for x in log.texts] == [
        (0.0, "WARNING", first + ", links reach"),
        (2.0, "INFO", "board up"),
    ]
