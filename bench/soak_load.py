"""Load soak over the real processes: 1 kHz attitude + 100 Hz streamed targets + a parameter
sweep, for 10 minutes (``--duration``), with RSS, backlog and status rate sampled every 5 s.

The emulated board (``python -m mcu_emulator``) and the controller (``payload-ctrl run``) run as
processes; this process is the autopilot (HEARTBEAT, ATTITUDE at 1 kHz, LOCAL_POSITION_NED at
50 Hz) and the ground station (takes control, streams PAYLOAD_ARM_TARGET at 100 Hz in the level
frame, sets FLT_GATE_SIGMA back and forth once a second). Every datagram also goes to a bare
pymavlink listener process: the floor, whose CPU time is printed beside the controller's.

Pass: RSS after the first fifth of the run within 5 % of its own minimum; no datagram dropped at
the controller's UDP socket after that warm-up (no backlog); PAYLOAD_ARM_STATUS at >= 9 Hz in
every window; the controller alive at the end and stopping cleanly.
"""

from __future__ import annotations

import argparse
import math
import os
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

from mavlink_defs.generated import payload_ctrl as dialect
from payload_ctrl.tools.demo import free_udp_port

FLOOR_CODE = """
import os, socket, sys, resource
from pymavlink.dialects.v20 import common as d
s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM); s.bind(("127.0.0.1", int(sys.argv[1])))
s.settimeout(2.0); mav = d.MAVLink(None); mav.robust_parsing = True; n = 0
while True:
    try:
        data = s.recv(65536)
    except socket.timeout:
        break
    n += len(mav.parse_buffer(data) or [])
r = resource.getrusage(resource.RUSAGE_SELF)
print(n, r.ru_utime + r.ru_stime, flush=True)
"""


def proc_stat(pid: int) -> tuple[float, float]:
    """(RSS MiB, CPU s) of a process."""
    with open(f"/proc/{pid}/status", encoding="ascii") as f:
        rss_kb = next(int(line.split()[1]) for line in f if line.startswith("VmRSS:"))
    with open(f"/proc/{pid}/stat", encoding="ascii") as f:
        fields = f.read().rsplit(")", 1)[1].split()
    ticks = os.sysconf("SC_CLK_TCK")
    return rss_kb / 1024.0, (int(fields[11]) + int(fields[12])) / ticks


def rx_queue(port: int) -> tuple[int, int]:
    """(bytes queued, datagrams dropped so far) of the UDP socket bound to ``port``; (0, 0)
    before it is bound."""
    with open("/proc/net/udp", encoding="ascii") as f:
        for line in f.readlines()[1:]:
            cols = line.split()
            if int(cols[1].split(":")[1], 16) == port:
                return int(cols[4].split(":")[1], 16), int(cols[-1])
    return 0, 0


def main() -> int:
    parser = argparse.ArgumentParser(allow_abbrev=False, description=__doc__)
    parser.add_argument("--duration", type=float, default=600.0, help="seconds")
    args = parser.parse_args()
    py = sys.executable
    with tempfile.TemporaryDirectory() as tmp:
        folder = Path(tmp)
        board = folder / "board"
        port, floor_port = free_udp_port(), free_udp_port()
        config = folder / "c.toml"
        config.write_text("[log]\nflush_interval_s = 1.0\n", encoding="utf-8")
        emulator = subprocess.Popen(
            [py, "-m", "mcu_emulator", "--start-parked", "--link", str(board)],
            stdout=subprocess.PIPE,
            text=True,
        )
        assert emulator.stdout is not None
        emulator.stdout.readline()
        controller = subprocess.Popen(
            [py, "-m", "payload_ctrl.cli", "run", "--config", str(config),
             "--mavlink", f"udpin:127.0.0.1:{port}", "--board", str(board),
             "--log", str(folder / "rec")],
            stderr=subprocess.DEVNULL,
        )  # fmt: skip
        floor = subprocess.Popen(
            [py, "-c", FLOOR_CODE, str(floor_port)], stdout=subprocess.PIPE, text=True
        )
        try:
            ok = soak(args.duration, port, floor_port, controller)
        finally:
            controller.send_signal(signal.SIGTERM)
            clean = controller.wait(10.0) == 0
            emulator.terminate()
            emulator.wait(5.0)
            out, _ = floor.communicate(timeout=10.0)
        floor_msgs, floor_cpu = out.split()
        print(f"  floor: a bare pymavlink listener of the same datagrams parsed {floor_msgs}")
        print(f"    messages in {float(floor_cpu):.1f} s CPU")
        print(f"  controller stopped cleanly: {clean}")
        ok = ok and clean
    print("PASS" if ok else "FAIL")
    return 0 if ok else 1


def soak(
    duration_s: float, port: int, floor_port: int, controller: subprocess.Popen[bytes]
) -> bool:
    ap = dialect.MAVLink(None, srcSystem=1, srcComponent=1)
    gcs = dialect.MAVLink(None, srcSystem=255, srcComponent=190)
    parse = dialect.MAVLink(None)
    parse.robust_parsing = True
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", 0))
    sock.setblocking(False)
    targets = ("127.0.0.1", port), ("127.0.0.1", floor_port)

    def send(packet: bytes) -> None:
        for t in targets:
            sock.sendto(packet, t)

    start = time.monotonic()
    next_att = next_pos = next_target = next_param = next_hb = start
    next_sample = start + 5.0
    sent = statuses = 0
    samples: list[tuple[float, float, float, int, float, int]] = []
    gate = [3.89, 4.5]
    send(gcs.command_long_encode(1, 50, 47104, 0, 1, 0, 0, 0, 0, 0, 0).pack(gcs))
    cpu0 = proc_stat(controller.pid)[1]
    window_statuses = 0
    while (now := time.monotonic()) - start < duration_s:
        t = now - start
        if now >= next_hb:
            next_hb += 1.0
            send(ap.heartbeat_encode(2, 3, 81, 4, 4, 3).pack(ap))
            send(gcs.heartbeat_encode(6, 8, 0, 0, 4, 3).pack(gcs))
        while now >= next_att:  # 1 kHz; late ones are sent at once, none are skipped
            next_att += 0.001
            roll = math.radians(3.0) * math.sin(2 * math.pi * 0.5 * t)
            send(ap.attitude_encode(int(t * 1000) + 10_000, roll, 0.01, 0.3, 0, 0, 0).pack(ap))
            sent += 1
        if now >= next_pos:
            next_pos += 0.02
            send(ap.local_position_ned_encode(int(t * 1000) + 10_000, 0, 0, -1.5, 0, 0, 0).pack(ap))
        if now >= next_target:
            next_target += 0.01
            x = 0.06 + 0.02 * math.sin(0.3 * t)
            msg = gcs.payload_arm_target_encode(int(t * 1000) + 10_000, 1, 50, 20, x, 0.0, 0.24,
                                                math.nan, math.nan, math.nan)  # fmt: skip
            send(msg.pack(gcs))
        if now >= next_param:
            next_param += 1.0
            gate.reverse()
            send(gcs.param_set_encode(1, 50, b"FLT_GATE_SIGMA", gate[0], 9).pack(gcs))
        while True:
            try:
                data = sock.recv(65536)
            except BlockingIOError:
                break
            for m in parse.parse_buffer(data) or []:
                if m.get_type() == "PAYLOAD_ARM_STATUS":
                    statuses += 1
                    window_statuses += 1
        if now >= next_sample:
            next_sample += 5.0
            rss, cpu = proc_stat(controller.pid)
            queued, drops = rx_queue(port)
            samples.append((t, rss, cpu - cpu0, queued, window_statuses / 5.0, drops))
            window_statuses = 0
            print(
                f"  t {t:6.0f} s  RSS {rss:6.1f} MiB  CPU {cpu - cpu0:6.1f} s"
                f"  queue {queued:6d} B  drops {drops}  status {samples[-1][4]:4.1f} Hz",
                flush=True,
            )
        time.sleep(0.0005)
    late = [s for s in samples if s[0] >= duration_s / 5]
    rss_late = [s[1] for s in late] or [math.nan]
    growth = max(rss_late) / min(rss_late) - 1.0
    worst_queue = max((s[3] for s in samples), default=0)
    # drops while the controller was still starting (its socket bound, its loop not yet running)
    # are start-up, not backlog: counted from the end of the warm-up on
    drops = late[-1][5] - late[0][5] if late else 0
    startup_drops = late[0][5] if late else 0
    slowest = min((s[4] for s in samples[1:]), default=math.nan)
    cpu = samples[-1][2] if samples else math.nan
    print(f"load soak: {duration_s:.0f} s, {sent} ATTITUDE sent ({sent / duration_s:.0f} Hz),"
          f" {statuses} statuses")  # fmt: skip
    low, high = min(rss_late), max(rss_late)
    print(f"  RSS after warm-up {low:.1f}..{high:.1f} MiB: growth {growth * 100:.1f} %")
    print("    (goal <= 5 %)")
    print(f"  UDP datagrams dropped at the controller's socket after the warm-up: {drops} (goal 0;")
    print(f"    {startup_drops} while it started); worst queue")
    print(f"    {worst_queue} B; slowest status window {slowest:.1f} Hz (goal >= 9)")
    print(f"  controller CPU {cpu:.1f} s ({100 * cpu / duration_s:.0f} % of one core)")
    alive = controller.poll() is None
    return alive and growth <= 0.05 and drops == 0 and slowest >= 9.0


if __name__ == "__main__":
    sys.exit(main())
