"""The emulated board in real time on a pseudo-terminal (or a device), with a fault API for tests.

``EmulatedBoard`` opens a pty (like socat) and runs a ``BoardModel`` against the wall clock in a
background thread: bytes from the pty go onto the board's RX wire, the board's paced TX bytes go
back. ``link`` keeps a symlink to the current pty slave, so the device can vanish and come back
under one path. Every method is thread-safe.
"""

from __future__ import annotations

import contextlib
import errno
import os
import select
import termios
import threading
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass
from types import TracebackType

from mcu_emulator.board import BoardModel
from mcu_emulator.bus import BusPort
from mcu_emulator.faults import LineFaults
from mcu_emulator.firmware import FirmwareConfig
from mcu_emulator.pacing import Pacer
from payload_ctrl.board.framing import encode
from payload_ctrl.board.protocol import InfoRequest

_INFO_REQUEST = encode(InfoRequest())
"""The INFO_REQUEST frame's bytes (it has no payload: always the same four)."""

_MAX_IDLE_S = 0.01
_LATE_S = 0.05
"""How far the executed binary's chip may fall behind the wall clock (5 idle waits) before it
skips to it (``BoardModel.advance``)."""
_SPEEDS = {
    getattr(termios, f"B{n}"): float(n)
    for n in (
        9600,
        19200,
        38400,
        57600,
        115200,
        230400,
        460800,
        500000,
        576000,
        921600,
        1000000,
        1152000,
        1500000,
        2000000,
    )
    if hasattr(termios, f"B{n}")
}
"""termios speed constants: what a tool set its end of the servo-bus pty to."""
_MAX_UNREAD = 8192
"""Bytes kept for a reader that does not read; beyond it they are lost (counted), as on a UART."""


@dataclass(slots=True)
class RunnerCounters:
    """Bytes the runner could not deliver."""

    unread_dropped: int = 0
    """Board bytes lost because nobody read the pty (or it had vanished)."""
    vanishes: int = 0
    baud_mismatch_bytes: int = 0
    """Bytes lost both ways because the companion's end ran at another baud (> 3 % off)."""
    info_requests_lost: int = 0
    """INFO_REQUEST frames lost on the line on purpose (``lose_info_requests``)."""


class _Port:
    """One end the runner owns: a pty master (slave held open, raw) or an opened device."""

    def __init__(self, device: str | None, baud: float) -> None:
        self._slave_fd: int | None = None
        if device is None:
            self.fd, slave = os.openpty()
            tty.setraw(slave)
            self._slave_fd = slave
            self.path = os.ttyname(slave)
        else:
            self.fd = os.open(device, os.O_RDWR | os.O_NOCTTY)
            self.path = device
            if os.isatty(self.fd):
                tty.setraw(self.fd)
                speed = getattr(termios, f"B{int(baud)}", None)
                if speed is not None:
                    attrs = termios.tcgetattr(self.fd)
                    attrs[4] = attrs[5] = speed
                    termios.tcsetattr(self.fd, termios.TCSANOW, attrs)
        os.set_blocking(self.fd, False)

    def close(self) -> None:
        for fd in (self.fd, self._slave_fd):
            if fd is not None:
                with contextlib.suppress(OSError):
                    os.close(fd)

    def read(self) -> bytes:
        try:
            return os.read(self.fd, 4096)
        except BlockingIOError:
            return b""
        except OSError as exc:
            if exc.errno == errno.EIO:  # slave side closed and reopened: nothing to read
                return b""
            raise

    def baud(self, default: float) -> float:
        """The baud the other end set (a pty shares its termios), or ``default``."""
        try:
            return _SPEEDS.get(termios.tcgetattr(self.fd)[5], default)
        except termios.error:
            return default

    def write(self, data: bytes) -> int:
        try:
            return os.write(self.fd, data)
        except (BlockingIOError, InterruptedError):
            return 0


class EmulatedBoard:
    """A board on a pty, in a background thread.

    Parameters
    ----------
    device:
        Attach to this device instead of opening a pty.
    link:
        Keep a symlink at this path to the pty slave (survives ``vanish``/``reappear``).
    baud:
        The companion UART's baud; bytes are paced to it.
    status_hz:
        Periodic STATUS rate.
    servo_bus:
        ``"pty"`` or a device path: expose the servo bus there for Protocol 1.0 tools.
    model:
        A ready model (its config then wins over ``status_hz``).
    clock:
        Monotonic clock (s).
    """

    def __init__(
        self,
        *,
        device: str | None = None,
        link: str | None = None,
        baud: float = 115200.0,
        status_hz: float = 20.0,
        servo_bus: str | None = None,
        model: BoardModel | None = None,
        clock: Callable[[], float] = time.monotonic,
    ) -> None:
        self.model = model or BoardModel(
            config=FirmwareConfig.for_arm(status_hz=status_hz), baud_bps=baud
        )
        self.counters = RunnerCounters()
        self.lock = threading.RLock()
        self._clock = clock
        self._device = device
        self._link = link
        self._baud = baud
        self._port: _Port | None = _Port(device, baud)
        self._update_link()
        self._servo_port: _Port | None = None
        self._servo_master: BusPort | None = None
        self._servo_tx = Pacer(self.model.servo_baud_bps)
        if servo_bus is not None:
            self._servo_port = _Port(None if servo_bus == "pty" else servo_bus, baud)
            self._servo_master = self.model.servo_port()
        self._unsent = bytearray()
        self.lose_info_requests = False
        """A fault: every INFO_REQUEST frame the companion sends is lost on the line."""
        self._wake_r, self._wake_w = os.pipe()
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None

    # ------------------------------------------------------------ lifecycle

    @property
    def path(self) -> str:
        """Where the companion connects: the link, else the pty slave or the device."""
        if self._link is not None:
            return self._link
        return self._port.path if self._port else ""

    @property
    def servo_bus_path(self) -> str | None:
        """The servo bus's pty slave (or device), when exposed."""
        return self._servo_port.path if self._servo_port else None

    def start(self) -> EmulatedBoard:
        """Run in a daemon thread; returns self."""
        if self._thread is None:
            self._thread = threading.Thread(target=self.run, name="mcu-emulator", daemon=True)
            self._thread.start()
        return self

    def stop(self) -> None:
        """Stop the thread and close everything."""
        self._stop.set()
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"x")
        if self._thread is not None:
            self._thread.join(timeout=2.0)
        with self.lock:
            for port in (self._port, self._servo_port):
                if port is not None:
                    port.close()
            self._port = self._servo_port = None
            if self._link is not None:
                with contextlib.suppress(OSError):
                    os.unlink(self._link)
        for fd in (self._wake_r, self._wake_w):
            with contextlib.suppress(OSError):
                os.close(fd)

    def __enter__(self) -> EmulatedBoard:
        return self.start()

    def __exit__(
        self,
        exc_type: type[BaseException] | None,
        exc: BaseException | None,
        tb: TracebackType | None,
    ) -> None:
        self.stop()

    def run(self) -> None:
        """The loop: wait for bytes or the next deadline, step the model, write what is due."""
        try:
            while not self._stop.is_set():
                self._once()
        except BaseException as exc:  # kept for the caller; the thread must not die silently
            self.error = exc
            raise

    def _once(self) -> None:
        with self.lock:
            fds = [self._wake_r]
            for port in (self._port, self._servo_port):
                if port is not None:
                    fds.append(port.fd)
            deadline = min(self.model.next_deadline(), self._servo_tx.next_due())
            wait = max(0.0, min(deadline - self._clock(), _MAX_IDLE_S))
            if self._unsent:
                wait = min(wait, 0.001)
        ready, _, _ = select.select(fds, [], [], wait)
        with self.lock:
            now = self._clock()
            if self._wake_r in ready:
                os.read(self._wake_r, 64)
            port, servo_port = self._port, self._servo_port
            if port is not None and port.fd in ready:
                data = port.read()
                if data and not self._baud_agrees(port):
                    self.counters.baud_mismatch_bytes += len(data)  # framing errors, not bytes
                elif data:
                    if self.lose_info_requests and _INFO_REQUEST in data:
                        self.counters.info_requests_lost += data.count(_INFO_REQUEST)
                        data = data.replace(_INFO_REQUEST, b"")
                    self._unsent += self.model.advance(now, late_s=_LATE_S)
                    self.model.receive(data, now)
            if servo_port is not None and self._servo_master and servo_port.fd in ready:
                data = servo_port.read()
                if data:  # dated when read: the tool may have written them after `now`
                    self._servo_exchange(servo_port, self._servo_master, data, self._clock())
            if servo_port is not None:
                answer = self._servo_tx.pop_due(now)
                if answer:
                    servo_port.write(answer)
            self._unsent += self.model.advance(now, late_s=_LATE_S)
            self._flush()

    def _servo_exchange(self, port: _Port, master: BusPort, data: bytes, now: float) -> None:
        """A tool's bytes on the servo bus at the baud it set; the answers go back when the
        servos send them. A pty takes the tool's bytes at once, so on the wire they start when
        they are read here, ``now``: the answer comes no earlier than the instruction's wire
        time, the return delay and its own wire time after the tool's last byte."""
        baud = port.baud(self.model.servo_baud_bps)
        if baud != master.baud_bps:
            master.baud_bps = baud
            self._servo_tx = Pacer(baud)
        answer = master.exchange(data, now)  # its live bytes: the board may still garble them
        self._servo_tx.push(answer.live, answer.start)

    def _flush(self) -> None:
        if not self._unsent:
            return
        if self._port is None:
            self.counters.unread_dropped += len(self._unsent)
            self._unsent.clear()
            return
        if not self._baud_agrees(self._port):
            self.counters.baud_mismatch_bytes += len(self._unsent)
            self._unsent.clear()
            return
        n = self._port.write(bytes(self._unsent))
        del self._unsent[:n]
        if len(self._unsent) > _MAX_UNREAD:
            extra = len(self._unsent) - _MAX_UNREAD
            self.counters.unread_dropped += extra
            del self._unsent[:extra]

    def _baud_agrees(self, port: _Port) -> bool:
        """Whether the companion's end runs at the board's baud (within 3 %, as a UART needs)."""
        baud = port.baud(self._baud)
        return abs(baud - self._baud) <= 0.03 * self._baud

    def _update_link(self) -> None:
        if self._link is None:
            return
        with contextlib.suppress(FileNotFoundError):
            os.unlink(self._link)
        if self._port is not None:
            os.symlink(self._port.path, self._link)

    # ------------------------------------------------------------ faults

    def set_line_faults(
        self, *, drop_rate: float = 0.0, corrupt_rate: float = 0.0, seed: int = 0, rx: bool = False
    ) -> None:
        """Drop/corrupt bytes the board sends (``rx=True``: bytes it receives)."""
        faults = LineFaults(drop_rate, corrupt_rate, seed)
        with self.lock:
            if rx:
                self.model.rx_faults = faults
            else:
                self.model.tx_faults = faults

    def inject(self, frame: bytes) -> None:
        """Put ``frame`` on the companion line as if the board had sent it (a forged or
        confused frame), after the bytes already queued."""
        with self.lock:
            self._unsent += frame
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"x")

    def set_latency(self, seconds: float) -> None:
        """Delay every byte the board sends by ``seconds``."""
        with self.lock:
            self.model.latency_s = seconds

    def set_servo_fault(
        self,
        index: int,
        *,
        silent: bool | None = None,
        stalled: bool | None = None,
        overload: bool | None = None,
    ) -> None:
        """Servo ``index`` (0..2) stops answering, is blocked, or is overloaded (None: as is)."""
        with self.lock:
            servo = self.model.servos[index]
            if silent is not None:
                servo.silent = silent
            if stalled is not None:
                servo.stalled = stalled
            if overload is not None:
                servo.overload = overload

    def set_servo_model(self, index: int, model_number: int) -> None:
        """Servo ``index`` (0..2) is another servo now, one whose Model Number (control table
        address 0) is ``model_number``: a servo swapped while it was unplugged (``silent``)."""
        with self.lock:
            self.model.servos[index].set_model_number(model_number)

    def brownout(self) -> None:
        """Reset the STM32 now (supply dip)."""
        with self.lock:
            self.model.brownout(self._clock())

    def hold_in_reset(self, held: bool) -> None:
        """Hold the STM32 in reset (it leaves the servo bus to a tool) or let it boot again."""
        with self.lock:
            self.model.hold_in_reset(held, self._clock())

    def vanish(self) -> None:
        """The device disappears (a USB adapter unplugged): the pty closes, the link goes."""
        with self.lock:
            if self._port is not None:
                self._port.close()
                self._port = None
                self.counters.vanishes += 1
            if self._link is not None:
                with contextlib.suppress(FileNotFoundError):
                    os.unlink(self._link)

    def reappear(self) -> None:
        """The device comes back (a new pty; the link points at it)."""
        with self.lock:
            if self._port is None:
                self._port = _Port(self._device, self._baud)
                self._update_link()
        with contextlib.suppress(OSError):
            os.write(self._wake_w, b"x")

    # ------------------------------------------------------------ inspection

    def servo_ticks(self) -> tuple[float, float, float]:
        """Where the horns are now (ticks, not rounded)."""
        with self.lock:
            s = self.model.servos
            return (s[0].position, s[1].position, s[2].position)

    def magnet_holding(self) -> bool:
        """Whether the magnet itself holds a load now."""
        with self.lock:
            self.model.epm.step(self._clock())
            return self.model.epm.holding
