"""MAVLink in -> decision: the codec plus the component against bare pymavlink parse_buffer.

Both sides get the same bytes in the same chunks in the same run: a stream like a PX4 onboard
link (ATTITUDE at 100 Hz with LOCAL_POSITION_NED, HEARTBEAT and an occasional COMMAND_LONG and
PAYLOAD_ARM_TARGET), fed one packet per datagram (UDP) and in 4 KiB reads (serial / TCP). The
floor is ``MAVLink.parse_buffer`` alone; ours is ``MavlinkCodec.decode`` then
``MavlinkComponent.step`` on every event, with the outputs the core would get. Goal: <= 1.5x.

Then datagrams of one message each, all ATTITUDE (the 100 Hz stream) or all COMMAND_LONG: decode
+ step, and decode alone, per datagram on the codec's lean datagram path and on its pymavlink path
(``_decode_reference``), against the same floor.

    python bench/bench_mavlink.py
"""

from __future__ import annotations

import sys
import time
from collections.abc import Callable
from functools import partial
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))  # tests/, run by path

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.mavlink.adapter import MavlinkCodec
from payload_ctrl.mavlink.component import MavlinkComponent
from payload_ctrl.mavlink.lean import lean_table, read_datagram
from payload_ctrl.mavlink.params_iface import ParamStore
from tests.settings import component_config

N_PACKETS = 10_000
REPEATS = 15
GOAL_RATIO = 1.5


class _NoParams:
    """An empty parameter table (the bench sends no PARAM messages)."""

    def names(self) -> list[str]:
        return []

    def get(self, name: str) -> float:
        raise KeyError(name)

    def param_type(self, name: str) -> int:
        raise KeyError(name)

    def set(self, name: str, value: float) -> tuple[bool, float, str]:
        raise KeyError(name)


def make_packets() -> list[bytes]:
    """``N_PACKETS`` packets of a realistic mix, from the autopilot (1/1) and a GCS (255/190)."""
    ap = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    nan = float("nan")
    packets: list[bytes] = []
    for i in range(N_PACKETS):
        t_ms = 10 * i
        if i % 100 == 0:
            mav, msg = ap, ap.heartbeat_encode(2, 12, 0, 0, 4)
        elif i % 10 == 0:
            mav, msg = ap, ap.local_position_ned_encode(t_ms, 1.0, 2.0, -5.0, 0.1, 0.0, 0.0)
        elif i % 500 == 7:
            mav, msg = gcs, gcs.command_long_encode(1, 50, 47103, 0, 0, 0, 0, 0, 0, 0, 0)
        elif i % 50 == 3:
            mav = gcs
            msg = gcs.payload_arm_target_encode(t_ms, 1, 50, 12, 0.2, 0.0, 0.1, nan, nan, nan)
        else:
            mav = ap
            msg = ap.attitude_encode(t_ms, 0.01 * (i % 7), -0.02, 1.0, 0.1, 0.2, 0.3)
        packets.append(bytes(msg.pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    return packets


def single_message_packets(msg_id: int) -> list[bytes]:
    """``N_PACKETS`` packets of one message: ATTITUDE from the autopilot or COMMAND_LONG (STOP)
    from a GCS, with changing values."""
    ap = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    packets: list[bytes] = []
    for i in range(N_PACKETS):
        if msg_id == dialect.MAVLINK_MSG_ID_ATTITUDE:
            mav = ap
            msg = ap.attitude_encode(10 * i, 0.01 * (i % 7), -0.02, 1.0, 0.1, 0.2, 0.3)
        else:
            mav = gcs
            msg = gcs.command_long_encode(1, 50, 47103, 0, i % 7, 0, 0, 0, 0, 0, 0)
        packets.append(bytes(msg.pack(mav)))
        mav.seq = (mav.seq + 1) % 256
    if read_datagram(packets[0], lean_table([msg_id])) is None:
        raise AssertionError(f"message {msg_id} does not take the lean path")
    return packets


def chunks_of(packets: list[bytes], size: int) -> list[bytes]:
    """The stream cut into ``size``-byte reads (packets split across reads)."""
    stream = b"".join(packets)
    return [stream[i : i + size] for i in range(0, len(stream), size)]


def floor_run(chunks: list[bytes]) -> int:
    """Bare pymavlink: parse every chunk; returns the messages parsed."""
    mav = dialect.MAVLink(None)
    mav.robust_parsing = True
    count = 0
    for chunk in chunks:
        msgs = mav.parse_buffer(chunk)
        if msgs:
            count += len(msgs)
    return count


def ours_run(chunks: list[bytes], datagrams: bool, *, reference: bool = False) -> int:
    """Codec + component; returns the outputs produced (core events and MAVLink messages).

    ``reference``: the codec's pymavlink path only (no lean datagram path)."""
    codec = MavlinkCodec(1, 50)
    comp = MavlinkComponent(component_config(), _NoParams())
    step = comp.step
    decode = codec._decode_reference if reference else codec.decode
    now = 0.0
    count = 0
    for chunk in chunks:
        now += 0.0001
        for event in decode(chunk, packet_boundary=datagrams):
            count += len(step(now, event))
    return count


def datagram_run(packets: list[bytes], reference: bool) -> int:
    """:func:`ours_run` on one packet per datagram."""
    return ours_run(packets, True, reference=reference)


def decode_run(packets: list[bytes], reference: bool) -> int:
    """The codec alone on datagrams; returns the events."""
    codec = MavlinkCodec(1, 50)
    decode = codec._decode_reference if reference else codec.decode
    count = 0
    for packet in packets:
        count += len(decode(packet, packet_boundary=True))
    return count


def interleaved(floor: Callable[[], int], ours: Callable[[], int]) -> tuple[float, int, float, int]:
    """Best-of-``REPEATS`` wall times (s) of both, run alternately so load hits both alike."""
    floor_times, ours_times = [], []
    floor_result = ours_result = 0
    for _ in range(REPEATS):
        start = time.perf_counter()
        floor_result = floor()
        floor_times.append(time.perf_counter() - start)
        start = time.perf_counter()
        ours_result = ours()
        ours_times.append(time.perf_counter() - start)
    return min(floor_times), floor_result, min(ours_times), ours_result


def both_paths(packets: list[bytes], run: Callable[[list[bytes], bool], int]) -> str:
    """``run(packets, reference)`` on the lean and on the pymavlink path, each interleaved with
    the floor: the figures (us per datagram, ratio to the faster floor) as one line."""
    floors, times, results = [], [], set()
    for reference in (False, True):
        floor_s, parsed, ours_s, result = interleaved(
            partial(floor_run, packets), partial(run, packets, reference)
        )
        assert parsed == N_PACKETS, parsed
        floors.append(floor_s)
        times.append(ours_s)
        results.add(result)
    assert len(results) == 1, results  # both paths give as many outputs
    floor_s = min(floors)
    us = 1e6 / N_PACKETS
    lean, pymavlink = (f"{us * t:6.2f} ({t / floor_s:.2f}x)" for t in times)
    return f"floor {us * floor_s:5.2f}   lean path {lean}   pymavlink path {pymavlink}"


def main() -> None:
    _typed: ParamStore = _NoParams()  # the stand-in really is a ParamStore
    del _typed
    packets = make_packets()
    print(
        f"{N_PACKETS} packets, {sum(map(len, packets))} bytes; best of {REPEATS} alternating runs"
    )
    ratios = []
    for label, chunks, datagrams in (
        ("one packet per datagram", packets, True),
        ("4 KiB reads", chunks_of(packets, 4096), False),
    ):
        floor_s, parsed, ours_s, outputs = interleaved(
            lambda c=chunks: floor_run(c),  # type: ignore[misc]
            lambda c=chunks, d=datagrams: ours_run(c, d),  # type: ignore[misc]
        )
        assert parsed == N_PACKETS, parsed
        ratio = ours_s / floor_s
        ratios.append(ratio)
        print(f"{label}:")
        print(
            f"  floor  parse_buffer        {N_PACKETS / floor_s:9.0f} msg/s"
            f"  {1e6 * floor_s / N_PACKETS:6.2f} us/msg"
        )
        print(
            f"  ours   decode + step       {N_PACKETS / ours_s:9.0f} msg/s"
            f"  {1e6 * ours_s / N_PACKETS:6.2f} us/msg  ({outputs} outputs)"
        )
        print(
            f"  ratio  {ratio:.2f}x (goal <= {GOAL_RATIO}x): "
            f"{'met' if ratio <= GOAL_RATIO else 'NOT met'}"
        )
    print(f"worst ratio {max(ratios):.2f}x")
    print("datagrams of one message, us per datagram (ratio to the parse_buffer floor):")
    for msg_id in (dialect.MAVLINK_MSG_ID_ATTITUDE, dialect.MAVLINK_MSG_ID_COMMAND_LONG):
        packets = single_message_packets(msg_id)
        print(f"  {dialect.mavlink_map[msg_id].msgname}:")
        print(f"    decode + step  {both_paths(packets, datagram_run)}")
        print(f"    decode alone   {both_paths(packets, decode_run)}")


if __name__ == "__main__":
    main()
