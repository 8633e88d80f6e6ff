"""The serial link to the board: pyserial ``serial_for_url`` + the BaCa codec, for one I/O loop.

The link owns no thread and reads no clock: the caller's loop passes ``now`` (s, monotonic) and
waits on ``fileno()``. ``poll(now)`` reconnects when due (with exponential backoff), reads what
has arrived and returns the board's reports; ``alive(now)`` says whether a STATUS came within
``status_timeout_s``. The link never sends a command on its own: after a (re)connect it sends a
PING only, and once the board has answered it an INFO_REQUEST (neither is a command: the board
changes nothing), asked again (at most once a second) when a STATUS shows a board reset or a
silent servo answering again, since the board has read that servo's model anew; a command
that could not be written is dropped (counted), not kept. Re-sending is the core's decision
(docs/controller.md): it alone knows whether a request still wants it. Every byte written goes
to ``on_bytes_out`` and every byte read to ``on_bytes_in``. URLs are pyserial's: a device path,
a pseudo-terminal, ``loop://``, ``spy://...``. ``BoardLinkThread`` runs the same link in a
reader thread for callers without a loop.
"""

from __future__ import annotations

import contextlib
import errno
import logging
import math
import os
import queue
import select
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import serial

from payload_ctrl.board.convert import info_unknown
from payload_ctrl.board.framing import BacaDecoder, DecoderCounters, Rejected, encode
from payload_ctrl.board.protocol import NO_POSITION, REPORT_IDS, Command, InfoRequest, Ping
from payload_ctrl.board.reports import InfoReport, RefusalReport, Report, StatusReport
from payload_ctrl.core.identity import servos_news
from payload_ctrl.errors import InvalidInputError

log = logging.getLogger(__name__)

SerialFactory = Callable[..., Any]
"""``serial.serial_for_url``-like: ``(url, baudrate=, timeout=, write_timeout=) -> port``."""
_READ_SIZE = 4096
"""Bytes taken from a plain port in one read (about 128 STATUS frames)."""
_MAX_READS = 16
"""Reads of a plain port in one ``read_available``: after a gap in the caller's loop everything
that came meanwhile (up to 64 KB: 100 s of STATUS) is one read's worth for the caller."""
INFO_AGAIN_AFTER_S = 1.0
"""Least time (s) between INFO_REQUESTs a connection sends on the board's own news (a reset, a
silent servo answering again): a servo that comes and goes is not asked about at every poll."""
OPEN_WARNING_PERIOD_S = 60.0
"""A port that keeps failing to open is warned about again this often (s)."""


def _answering(report: StatusReport) -> tuple[bool, bool, bool]:
    """Per joint, whether its servo reports a position in ``report``."""
    s1, s2, s3 = report.servos
    return (
        s1.position_ticks != NO_POSITION,
        s2.position_ticks != NO_POSITION,
        s3.position_ticks != NO_POSITION,
    )


def open_failure_hint(exc: BaseException, setting: str = "board.url (--board)") -> str:
    """What to try when a port (``setting`` names where it is set) does not open, from the
    error."""
    code = getattr(exc, "errno", None)
    if code == errno.ENOENT:
        return (
            f"no such device: check the USB cable and {setting};"
            " `ls -l /dev/serial/by-id/` lists the serial adapters"
        )
    if code in (errno.EACCES, errno.EPERM):
        return (
            "permission denied: add the user to the dialout group"
            " (`sudo usermod -aG dialout $USER`, then log in again)"
        )
    if code == errno.EBUSY:
        return "the port is busy: another program (a console, ModemManager) holds it"
    if code == errno.EADDRINUSE:
        return (
            "the address is taken: another program (a router, a second payload-ctrl) holds it;"
            f" stop it or change {setting}"
        )
    return f"check {setting}, the cable and the other end's power"


@dataclass(slots=True)
class LinkCounters:
    """What the link did since it was made (the decoder's drops are ``BoardLink.decoder``)."""

    bytes_in: int = 0
    bytes_out: int = 0
    statuses: int = 0
    refusals: int = 0
    commands_sent: int = 0
    pings_sent: int = 0
    """PINGs queued after a port opened (to learn the board's state at once)."""
    info_requests_sent: int = 0
    """INFO_REQUESTs queued after the first STATUS of a connection (to learn what the board is),
    after a board reset, after a silent servo answers again (its model read again), and again
    each second until an INFO answers."""
    infos: int = 0
    not_sent: int = 0
    """Commands not written because the port was closed (dropped: never sent later)."""
    unwritten_bytes: int = 0
    """Queued bytes the port never took before it closed (dropped with it)."""
    opens: int = 0
    open_failures: int = 0
    io_errors: int = 0
    timeouts: int = 0
    """Times the link went from alive to not alive (no STATUS within the timeout)."""
    board_resets: int = 0
    """Boot counter changes seen in STATUS (the board reset)."""


class BoardLink:
    """One board on one serial URL.

    The configuration's ``[board]`` sets ``baud``, ``status_timeout_s``, ``backoff_s`` and
    ``backoff_max_s`` (``app/wiring.py``); they have no default here.

    Parameters
    ----------
    url:
        pyserial URL or device path.
    baud:
        UART baud (8N1).
    status_timeout_s:
        The link is alive while a STATUS arrived within this long (s).
    reopen_after_s:
        With the port open but no STATUS for this long (s), close and reopen it.
    backoff_s, backoff_max_s:
        First and largest wait (s) between reconnect attempts; it doubles on each failure.
    serial_factory:
        How to open a port (``serial.serial_for_url``).

    Attributes
    ----------
    on_bytes_in:
        Called with every chunk of bytes read from the port, as read (e.g. to record them),
        before they are decoded; None: nobody is told.
    on_bytes_out:
        Called with every chunk of bytes the port took, as written (PINGs included); None:
        nobody is told.
    """

    def __init__(
        self,
        url: str,
        *,
        baud: int,
        status_timeout_s: float,
        reopen_after_s: float = 1.0,
        backoff_s: float,
        backoff_max_s: float,
        serial_factory: SerialFactory = serial.serial_for_url,
    ) -> None:
        for name, value in (
            ("status_timeout_s", status_timeout_s),
            ("reopen_after_s", reopen_after_s),
            ("backoff_s", backoff_s),
            ("backoff_max_s", backoff_max_s),
        ):
            if not (math.isfinite(value) and value > 0):
                raise InvalidInputError(f"{name} = {value}: need a finite time > 0")
        self.url = url
        self.baud = baud
        self.status_timeout_s = status_timeout_s
        self.reopen_after_s = reopen_after_s
        self.backoff_s = backoff_s
        self.backoff_max_s = backoff_max_s
        self._factory = serial_factory
        self.on_bytes_in: Callable[[bytes], None] | None = None
        self.on_bytes_out: Callable[[bytes], None] | None = None
        self.decoder = BacaDecoder(REPORT_IDS)
        self.counters = LinkCounters()
        self.last_status: StatusReport | None = None
        self.last_status_at = -math.inf
        self._info_owed = False
        """An INFO is wanted: the connection is new, the board reset, a servo came back, or the
        last INFO_REQUEST is not answered yet. The reports arrive in the board's order, so an INFO
        after the STATUS that brought news already tells of it."""
        self._info_known = True
        """False once the board refused INFO_REQUEST before any INFO on this connection (a
        firmware older than 1.1.0)."""
        self._info_seen = False
        """An INFO came on this connection: a later refusal of INFO_REQUEST is no old firmware,
        and it is asked again."""
        self._next_info_s = -math.inf
        self._port: Any = None
        self._raw_fd: int | None = None
        self._out = bytearray()
        self._next_attempt = -math.inf
        self._backoff = backoff_s
        self._opened_at = -math.inf
        self._was_alive = False
        self._open_warned = ""
        self._next_open_warning_s = -math.inf

    # ------------------------------------------------------------ state

    @property
    def connected(self) -> bool:
        """Whether the port is open."""
        return self._port is not None

    def alive(self, now: float) -> bool:
        """Whether a STATUS arrived within ``status_timeout_s`` of ``now`` (s)."""
        return self.connected and now - self.last_status_at <= self.status_timeout_s

    def fileno(self) -> int | None:
        """The file descriptor to wait on for reading, or None (closed, or a URL without one)."""
        if self._port is None:
            return None
        return self._raw_fd if self._raw_fd is not None else _fd_of(self._port)

    def wants_write(self) -> bool:
        """Whether bytes wait for the port to take them (wait for writability too)."""
        return bool(self._out) and self._port is not None

    def next_deadline(self, now: float) -> float:
        """The latest time (s) the caller should call ``poll`` again without input."""
        if self._port is None:
            return self._next_attempt
        if self._out:
            return now + 0.001
        return min(self.last_status_at + self.status_timeout_s, self._silence_limit())

    def _silence_limit(self) -> float:
        return max(self.last_status_at, self._opened_at) + self.reopen_after_s

    # ------------------------------------------------------------ open / close

    def open(self, now: float) -> bool:
        """Try to open the port now; on success send a PING (nothing else). Returns success.

        The board answers the PING with a STATUS, from which the core re-learns the arm before
        it sends anything: a command from before the reconnect is never sent again here.
        """
        try:
            port = self._factory(self.url, baudrate=self.baud, timeout=0)
            self._raw_fd = _plain_fd(port)
            with contextlib.suppress(OSError, serial.SerialException, AttributeError):
                port.reset_input_buffer()
        except (OSError, serial.SerialException, ValueError) as exc:
            self.counters.open_failures += 1
            self._next_attempt = now + self._backoff
            self._say_open_failed(now, exc)
            self._backoff = min(self._backoff * 2.0, self.backoff_max_s)
            return False
        self._port = port
        self._opened_at = now
        self._open_warned = ""
        self.counters.opens += 1
        self.decoder = _fresh_decoder_keeping_counts(self.decoder)
        self.counters.pings_sent += 1
        self._info_owed, self._info_known, self._next_info_s = True, True, -math.inf
        self._info_seen = False
        self._queue(encode(Ping()))
        self._write(now)
        return self._port is not None

    def _say_open_failed(self, now: float, exc: BaseException) -> None:
        """A failed open at warning level with what to try: the first of a run of failures, a
        new reason, and a reminder every ``OPEN_WARNING_PERIOD_S``; the rest at debug."""
        why = str(exc)
        if why != self._open_warned or now >= self._next_open_warning_s:
            self._open_warned = why
            self._next_open_warning_s = now + OPEN_WARNING_PERIOD_S
            log.warning(
                "board link %s: cannot open (%s); %s; retrying every %.1f s at most",
                self.url,
                why,
                open_failure_hint(exc),
                self.backoff_max_s,
            )
        else:
            log.debug(
                "board link %s: open failed (%s); retry in %.2f s", self.url, why, self._backoff
            )

    def close(self) -> None:
        """Close the port (no reconnect until ``open`` or ``poll``)."""
        port, self._port = self._port, None
        self.counters.unwritten_bytes += len(self._out)
        self._out.clear()
        if port is not None:
            with contextlib.suppress(OSError, serial.SerialException):
                port.close()

    def _lost(self, now: float, why: str) -> None:
        log.warning("board link %s: %s; reconnecting", self.url, why)
        self.close()
        self._next_attempt = now + self._backoff
        self._backoff = min(self._backoff * 2.0, self.backoff_max_s)

    # ------------------------------------------------------------ send / receive

    def send(self, command: Command, now: float) -> bool:
        """Send a command; False when the port is closed (counted in ``not_sent``, dropped).

        A frame that could not be written is never sent later by the link: whether it is still
        wanted is for the caller to decide (the core re-sends what a live request wants).
        """
        frame = encode(command)
        if self._port is None:
            self.counters.not_sent += 1
            return False
        self.counters.commands_sent += 1
        self._queue(frame)
        self._write(now)
        return self._port is not None

    def _queue(self, frame: bytes) -> None:
        self._out += frame

    def _write(self, now: float = 0.0) -> None:
        if not self._out or self._port is None:
            return
        try:
            if self._raw_fd is not None:
                # pyserial's own non-blocking write spins on EAGAIN: write what the port takes
                # now and keep the rest for the next poll (wants_write)
                try:
                    n = os.write(self._raw_fd, self._out)
                except BlockingIOError:
                    n = 0
            else:
                n = self._port.write(bytes(self._out))
        except (OSError, serial.SerialException) as exc:
            self.counters.io_errors += 1
            self._lost(now, f"write failed ({exc})")
            return
        n = len(self._out) if n is None else int(n)
        if n <= 0:
            return
        self.counters.bytes_out += n
        written = bytes(self._out[:n])
        del self._out[:n]  # before the hook: bytes the port took are never written again
        if self.on_bytes_out is not None:
            self.on_bytes_out(written)

    def read_available(self, now: float) -> list[Report]:
        """Read what has arrived (never blocks) and return the complete reports in it."""
        if self._port is None:
            return []
        fd = self._raw_fd
        try:
            if fd is not None:
                # a plain port: one non-blocking read (pyserial's read adds an ioctl and a select)
                try:
                    data: bytes = os.read(fd, _READ_SIZE)
                except BlockingIOError:
                    return []
                if not data:
                    # nothing waiting (pyserial's VMIN=0 termios) - unless the descriptor says it
                    # is readable and a second read is empty too: then the device is gone
                    # (pyserial's own test; the second read takes a byte that came meanwhile)
                    if not select.select([fd], [], [], 0)[0]:
                        return []
                    try:
                        data = os.read(fd, _READ_SIZE)
                    except BlockingIOError:
                        return []
                    if not data:
                        raise OSError("device reports readiness to read but returned no data")
                if len(data) >= _READ_SIZE // 2:  # a tty hands out at most its 4 KB buffer
                    data += self._read_more(fd)
            else:
                data = self._port.read(self._port.in_waiting or 1)
        except (OSError, serial.SerialException) as exc:
            self.counters.io_errors += 1
            self._lost(now, f"read failed ({exc})")
            return []
        if not data:
            return []
        if self.on_bytes_in is not None:
            self.on_bytes_in(data)
        return self.feed(data, now)

    @staticmethod
    def _read_more(fd: int) -> bytes:
        """What else waits on ``fd`` after a big read, up to ``_MAX_READS`` reads in all.

        An error here ends the reading only: the next poll's read meets it again and handles it,
        and what was read before it is not lost.
        """
        more = b""
        for _ in range(_MAX_READS - 1):
            try:
                chunk = os.read(fd, _READ_SIZE)
            except OSError:
                break
            more += chunk
            if len(chunk) < _READ_SIZE // 2:
                break
        return more

    def feed(self, data: bytes, now: float) -> list[Report]:
        """Decode received bytes (from ``read_available`` or any other reader) at ``now`` (s)."""
        self.counters.bytes_in += len(data)
        reports: list[Report] = []
        answered = False
        for item in self.decoder.feed(data):
            if isinstance(item, Rejected):
                continue  # counted by the decoder
            if isinstance(item, StatusReport):
                self._status(item, now)
                answered = True
            elif isinstance(item, RefusalReport):
                self.counters.refusals += 1
                if info_unknown(item):
                    # before any INFO: an old firmware, not asked again; after one: not believed
                    self._info_known = self._info_owed = self._info_seen
            elif isinstance(item, InfoReport):
                self.counters.infos += 1
                self._info_seen = True
                self._info_owed = self._unread_model(item)
            else:  # the decoder takes report ids only
                continue
            reports.append(item)
        if answered and self._info_owed and now >= self._next_info_s and self._port is not None:
            # the board answers: ask what it is (an older firmware refuses, UNKNOWN_ID); owed
            # until the INFO comes, so a lost answer is asked again
            self._next_info_s = now + INFO_AGAIN_AFTER_S
            self.counters.info_requests_sent += 1
            self._queue(encode(InfoRequest()))
            self._write(now)
        return reports

    def _unread_model(self, info: InfoReport) -> bool:
        """Whether the INFO has no model (0) for a servo the last STATUS shows answering: the
        board has not read it yet, so it is asked again."""
        last = self.last_status
        return last is not None and any(
            servo.model == 0 and status.position_ticks != NO_POSITION
            for servo, status in zip(info.servos, last.servos, strict=True)
        )

    def _status(self, report: StatusReport, now: float) -> None:
        self.counters.statuses += 1
        last = self.last_status
        if last is not None:
            if last.boot_count != report.boot_count:
                self.counters.board_resets += 1
            if servos_news(
                last.boot_count, _answering(last), report.boot_count, _answering(report)
            ):
                self._info_owed = self._info_known  # what the board drives is news
        self.last_status = report
        self.last_status_at = now
        self._backoff = self.backoff_s
        self._was_alive = True

    def poll(self, now: float) -> list[Report]:
        """Reconnect when due, flush pending bytes, read, and track liveness; returns reports."""
        if self._port is None and (now < self._next_attempt or not self.open(now)):
            return []
        self._write(now)
        reports = self.read_available(now)
        if self._was_alive and not self.alive(now):
            self._was_alive = False
            self.counters.timeouts += 1
        if self._port is not None and now >= self._silence_limit():
            self._lost(
                now,
                f"no status for {self.reopen_after_s:.2f} s (is the board powered, at"
                f" {self.baud} baud, TX and RX crossed?)",
            )
        return reports

    @property
    def drops(self) -> DecoderCounters:
        """The decoder's counts: garbage bytes, bad checksums, unknown ids, bad lengths."""
        return self.decoder.counters


def _fd_of(port: Any) -> int | None:
    try:
        return int(port.fileno())
    except (AttributeError, OSError, ValueError, serial.SerialException):
        return None  # io.UnsupportedOperation is an OSError


def _plain_fd(port: Any) -> int | None:
    """The descriptor of a plain pyserial port, set non-blocking; None for URL handlers (loop://,
    spy://: they log or emulate in ``write``, so they keep pyserial's blocking write)."""
    if type(port) is not serial.Serial:
        return None
    fd = _fd_of(port)
    if fd is not None:
        os.set_blocking(fd, False)
    return fd


def _fresh_decoder_keeping_counts(old: BacaDecoder) -> BacaDecoder:
    """A decoder with an empty buffer (bytes of a lost connection are stale) and the old counts."""
    new = BacaDecoder(REPORT_IDS)
    new.counters = old.counters
    return new


class BoardLinkThread:
    """A ``BoardLink`` run by a reader thread: reports go to ``reports`` with their arrival time.

    ``send`` is thread-safe. For a process with one I/O loop, use ``BoardLink`` directly.
    """

    def __init__(self, link: BoardLink, clock: Callable[[], float] = time.monotonic) -> None:
        self.link = link
        self.reports: queue.Queue[tuple[float, Report]] = queue.Queue()
        self._clock = clock
        self._lock = threading.Lock()
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="board-link", daemon=True)

    def start(self) -> BoardLinkThread:
        self._thread.start()
        return self

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)
        with self._lock:
            self.link.close()

    def send(self, command: Command) -> bool:
        with self._lock:
            return self.link.send(command, self._clock())

    def alive(self) -> bool:
        with self._lock:
            return self.link.alive(self._clock())

    def _run(self) -> None:
        while not self._stop.is_set():
            with self._lock:
                now = self._clock()
                for report in self.link.poll(now):
                    self.reports.put((now, report))
                fd = self.link.fileno()
                connected = self.link.connected
                wait = max(0.0, min(self.link.next_deadline(now) - now, 0.02))
            if fd is None:
                # closed: sleep until the next reconnect attempt; a URL without a descriptor
                # (loop://) cannot be waited on, so poll it every 2 ms
                self._stop.wait(min(wait, 0.002) if connected else wait)
                continue
            with contextlib.suppress(OSError, ValueError):
                select.select([fd], [], [], wait)
