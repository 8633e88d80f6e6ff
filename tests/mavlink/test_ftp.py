"""The MAVLink FTP server: every operation of the spec, its bounds, and a short seeded fuzz."""

import struct
import zlib

from hypothesis import given, settings
from hypothesis import strategies as st

from payload_ctrl.core.events import Requester
from payload_ctrl.mavlink.ftp import (
    DATA_MAX,
    HEADER,
    MAX_BURST_PACKETS,
    MAX_SESSIONS,
    SESSION_IDLE_S,
    FtpError,
    FtpServer,
    Opcode,
    VirtualTree,
    ftp_crc32,
)
from tests.mavlink.ftp_fuzz import FILES, fuzz, request

GCS = Requester(255, 190)
OTHER = Requester(1, 195)


def parse(reply):
    seq, session, opcode, size, req, burst, _pad, offset = HEADER.unpack_from(reply)
    return {
        "seq": seq,
        "session": session,
        "op": opcode,
        "size": size,
        "req": req,
        "burst": burst,
        "offset": offset,
        "data": reply[HEADER.size : HEADER.size + size],
    }


def ask(server, opcode, data=b"", *, session=0, offset=0, size=None, seq=1, client=GCS, now=0.0):
    size = len(data) if size is None else size
    return [
        parse(r)
        for r in server.handle(now, client, request(seq, session, opcode, size, offset, data))
    ]


def nak_code(replies):
    assert len(replies) == 1 and replies[0]["op"] == Opcode.NAK, replies
    return replies[0]["data"][0]


def download(server, path, *, burst, client=GCS, session=3):
    """A client's download: open, reads (or bursts) to the end, terminate."""
    seq = 10
    opened = ask(server, Opcode.OPEN_FILE_RO, path, session=session, seq=seq, client=client)
    assert opened[0]["op"] == Opcode.ACK, opened
    size = struct.unpack("<I", opened[0]["data"])[0]
    got = bytearray()
    while len(got) < size:
        seq += 1
        op = Opcode.BURST_READ_FILE if burst else Opcode.READ_FILE
        replies = ask(
            server, op, session=session, offset=len(got), size=DATA_MAX, seq=seq, client=client
        )
        for r in replies:
            assert r["op"] == Opcode.ACK and r["offset"] == len(got)
            got += r["data"]
    seq += 1
    assert (
        ask(server, Opcode.TERMINATE_SESSION, session=session, seq=seq, client=client)[0]["op"]
        == Opcode.ACK
    )
    return bytes(got)


def test_crc32_is_the_one_the_servers_compute():
    # ArduPilot's crc_crc32 / PX4's crc32part: zero seed, no final inversion; MAVProxy's
    # crclocal computes it as zlib's with both inversions cancelled.
    data = b"123456789"
    assert ftp_crc32(data) == zlib.crc32(data, 0xFFFFFFFF) ^ 0xFFFFFFFF
    assert ftp_crc32(data) != zlib.crc32(data)
    assert ftp_crc32(b"") == 0


@settings(max_examples=60, deadline=None)
@given(st.binary(max_size=5000), st.booleans())
def test_any_file_downloads_whole_by_read_and_by_burst(content, burst):
    server = FtpServer(VirtualTree({"d/f.bin": content}))
    assert download(server, b"/d/f.bin\0", burst=burst) == content
    crc = ask(server, Opcode.CALC_FILE_CRC32, b"d/f.bin")[0]
    assert struct.unpack("<I", crc["data"])[0] == ftp_crc32(content)
    assert server.counters.sessions_open == 0


@settings(max_examples=40, deadline=None)
@given(
    st.lists(
        st.from_regex(r"[a-z0-9_]{1,40}", fullmatch=True), min_size=1, max_size=40, unique=True
    )
)
def test_a_listing_pages_through_every_entry_once(names):
    server = FtpServer(VirtualTree({f"dir/{n}.json": n.encode() for n in names}))
    seen, offset = [], 0
    while True:
        reply = ask(server, Opcode.LIST_DIRECTORY, b"/dir", offset=offset, seq=offset + 1)[0]
        if reply["op"] == Opcode.NAK:
            assert reply["data"][0] == FtpError.EOF
            break
        entries = [e for e in reply["data"].split(b"\0") if e]
        assert entries and reply["data"].endswith(b"\0")
        seen += entries
        offset += len(entries)
    assert sorted(seen) == sorted(b"F%s.json\t%d" % (n.encode(), len(n)) for n in names)


def test_the_root_lists_directories_and_a_file_path_is_not_a_directory():
    server = FtpServer(VirtualTree(FILES))
    root = ask(server, Opcode.LIST_DIRECTORY, b"/")[0]
    assert root["data"] == b"Da\0Dmetadata\0"
    assert (
        nak_code(ask(server, Opcode.LIST_DIRECTORY, b"metadata/general.json"))
        == FtpError.FILE_NOT_FOUND
    )
    assert nak_code(ask(server, Opcode.LIST_DIRECTORY, b"../..")) == FtpError.FILE_NOT_FOUND


def test_write_operations_are_refused_as_protected_and_change_nothing():
    server = FtpServer(VirtualTree(FILES))
    for op in (
        Opcode.CREATE_FILE,
        Opcode.WRITE_FILE,
        Opcode.REMOVE_FILE,
        Opcode.CREATE_DIRECTORY,
        Opcode.REMOVE_DIRECTORY,
        Opcode.OPEN_FILE_WO,
        Opcode.TRUNCATE_FILE,
        Opcode.RENAME,
    ):
        assert (
            nak_code(ask(server, op, b"metadata/general.json", seq=op)) == FtpError.FILE_PROTECTED
        )
    assert server.tree.files == VirtualTree(FILES).files


def test_unknown_opcodes_and_replies_sent_as_requests_are_unknown_commands():
    server = FtpServer(VirtualTree(FILES))
    for seq, op in enumerate((Opcode.NONE, 16, Opcode.ACK, Opcode.NAK, 255)):
        assert nak_code(ask(server, op, seq=seq)) == FtpError.UNKNOWN_COMMAND


def test_reads_need_an_open_session_of_the_same_client():
    server = FtpServer(VirtualTree(FILES))
    assert nak_code(ask(server, Opcode.READ_FILE, session=0, size=10)) == FtpError.INVALID_SESSION
    ask(server, Opcode.OPEN_FILE_RO, b"metadata/general.json", session=0, seq=2)
    assert (
        nak_code(ask(server, Opcode.READ_FILE, session=0, size=10, client=OTHER))
        == FtpError.INVALID_SESSION
    )
    assert ask(server, Opcode.READ_FILE, session=0, size=10, seq=3)[0]["data"] == b'{"version"'
    assert (
        nak_code(ask(server, Opcode.READ_FILE, session=0, size=10, offset=14, seq=4))
        == FtpError.EOF
    )
    assert (
        nak_code(ask(server, Opcode.READ_FILE, session=0, size=0, seq=5))
        == FtpError.INVALID_DATA_SIZE
    )
    assert nak_code(ask(server, Opcode.OPEN_FILE_RO, b"nope", seq=6)) == FtpError.FILE_NOT_FOUND


def test_sessions_are_bounded_and_an_idle_one_gives_its_place():
    server = FtpServer(VirtualTree(FILES))
    for session in range(MAX_SESSIONS):
        assert (
            ask(
                server, Opcode.OPEN_FILE_RO, b"metadata/general.json", session=session, seq=session
            )[0]["op"]
            == Opcode.ACK
        )
    full = ask(
        server,
        Opcode.OPEN_FILE_RO,
        b"metadata/general.json",
        session=9,
        seq=20,
        client=OTHER,
        now=1.0,
    )
    assert nak_code(full) == FtpError.NO_SESSIONS_AVAILABLE
    later = ask(
        server,
        Opcode.OPEN_FILE_RO,
        b"metadata/general.json",
        session=9,
        seq=21,
        client=OTHER,
        now=SESSION_IDLE_S + 0.1,
    )
    assert later[0]["op"] == Opcode.ACK
    assert server.counters.sessions_open == MAX_SESSIONS


def test_reset_ends_only_the_senders_sessions():
    server = FtpServer(VirtualTree(FILES))
    ask(server, Opcode.OPEN_FILE_RO, b"metadata/general.json", session=1, seq=1)
    ask(server, Opcode.OPEN_FILE_RO, b"metadata/general.json", session=1, seq=1, client=OTHER)
    assert ask(server, Opcode.RESET_SESSIONS, seq=2, client=OTHER)[0]["op"] == Opcode.ACK
    assert ask(server, Opcode.READ_FILE, session=1, size=5, seq=3)[0]["op"] == Opcode.ACK


def test_a_repeated_request_gets_the_same_reply_not_a_second_run():
    # a TerminateSession whose ACK was lost, sent again: still an ACK (MAVSDK ends its download
    # on that ACK and fails it on a NAK)
    server = FtpServer(VirtualTree(FILES))
    ask(server, Opcode.OPEN_FILE_RO, b"metadata/general.json", seq=1)
    first = ask(server, Opcode.TERMINATE_SESSION, seq=2)
    again = ask(server, Opcode.TERMINATE_SESSION, seq=2)
    assert first == again and first[0]["op"] == Opcode.ACK
    assert nak_code(ask(server, Opcode.TERMINATE_SESSION, seq=3)) == FtpError.INVALID_SESSION


def test_a_burst_is_bounded_ends_complete_and_skips_the_seq_a_next_reply_takes():
    content = bytes(range(256)) * 200  # 51,200 bytes: more than one burst
    server = FtpServer(VirtualTree({"big.bin": content}))
    ask(server, Opcode.OPEN_FILE_RO, b"big.bin", seq=1)
    burst = ask(server, Opcode.BURST_READ_FILE, size=DATA_MAX, seq=100)
    assert len(burst) == MAX_BURST_PACKETS
    assert [r["burst"] for r in burst] == [0] * (MAX_BURST_PACKETS - 1) + [1]
    seqs = [r["seq"] for r in burst]
    assert seqs[0] == 101 and 102 not in seqs and seqs == sorted(seqs)
    # MAVSDK's next request is the burst's + 1; its reply (+ 2) is no burst packet's seq
    assert ask(server, Opcode.READ_FILE, size=10, seq=101)[0]["seq"] == 102
    tail = ask(server, Opcode.BURST_READ_FILE, size=DATA_MAX, offset=len(content) - 5, seq=200)
    assert len(tail) == 1 and tail[0]["burst"] == 1 and tail[0]["size"] == 5
    assert (
        nak_code(ask(server, Opcode.BURST_READ_FILE, size=DATA_MAX, offset=len(content), seq=201))
        == FtpError.EOF
    )


def test_short_and_long_payloads_are_read_as_the_spec_frames_them():
    server = FtpServer(VirtualTree(FILES))
    assert server.handle(0.0, GCS, b"") != []  # a zero-filled request: opcode NONE
    assert nak_code(
        [parse(r) for r in server.handle(0.0, GCS, b"\x01\x00\x00\x03" + b"\xff" * 400)]
    )


def test_a_short_seeded_fuzz_run_has_no_escape_and_no_violation():
    tally = fuzz(5000, seed=20261223)
    assert tally.first_failures == []
    assert (tally.escapes, tally.violations) == (0, 0)
    assert tally.acks > 500 and tally.naks > 500  # both sides of the checks reached
    assert tally.max_sessions_seen == MAX_SESSIONS


def test_the_fuzz_bench_runs_and_prints_its_figures():
    import subprocess
    import sys
    from pathlib import Path

    bench = Path(__file__).resolve().parents[2] / "bench" / "fuzz_ftp.py"
    done = subprocess.run(
        [sys.executable, str(bench), "--inputs", "300"],
        capture_output=True,
        text=True,
        timeout=60,
        check=False,
    )
    assert done.returncode == 0, done.stdout + done.stderr
    assert "0 escapes (crashes), 0 rule violations" in done.stdout and "peak memory" in done.stdout
