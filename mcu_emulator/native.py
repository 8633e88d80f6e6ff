"""The firmware core (``firmware/core``, the C that is flashed) compiled for this machine and run
by the emulator's peripherals.

At first use the core is compiled with the machine's C compiler (``$CC``, else ``cc``) into a
shared library kept in ``$XDG_CACHE_HOME/payload-ctrl`` under a hash of its sources, and loaded
with ctypes. ``NativeFirmware`` is the emulator's port of it: the servo bus, the magnet PWM and the
flash page are Python objects behind the core's ``port_t`` callbacks, and the clock is the
emulator's (seconds, handed to the core as microseconds). Its interface is the Python model's
(``mcu_emulator.firmware.model.Firmware``), which stays as the oracle of a differential test.
"""

from __future__ import annotations

import ctypes
import functools
import hashlib
import math
import os
import subprocess
import tempfile
from collections.abc import Callable
from pathlib import Path

from mcu_emulator.bus import BusPort
from mcu_emulator.firmware import TX_RING_BYTES, FirmwareConfig, FirmwareCounters, micros
from mcu_emulator.flash import Flash
from payload_ctrl.board.protocol import MagnetReport


def _core_dir() -> Path:
    """The core's sources: ``$PAYLOAD_CTRL_FIRMWARE/core``, the checkout's ``firmware/core``, or
    the copy an installed package keeps in ``mcu_emulator/firmware_core``."""
    if "PAYLOAD_CTRL_FIRMWARE" in os.environ:
        return Path(os.environ["PAYLOAD_CTRL_FIRMWARE"]) / "core"
    checkout = Path(__file__).resolve().parents[1] / "firmware" / "core"
    if checkout.is_dir():
        return checkout
    return Path(__file__).resolve().parent / "firmware_core"


CORE_DIR = _core_dir()
SOURCES = ("proto.c", "dxl.c", "record.c", "board.c", "config.c")
CFLAGS = ("-std=c11", "-O2", "-fPIC", "-shared", "-Wall", "-Wextra", "-Werror")
_OUT_CAP = 4096
_US = 1_000_000

_BUS_FN = ctypes.CFUNCTYPE(
    ctypes.c_uint16,
    ctypes.c_void_p,
    ctypes.POINTER(ctypes.c_uint8),
    ctypes.c_uint16,
    ctypes.POINTER(ctypes.c_uint8),
    ctypes.c_uint16,
    ctypes.c_uint16,
    ctypes.c_uint32,
)
_PWM_FN = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_uint16)
_READ_FN = ctypes.CFUNCTYPE(ctypes.c_uint16, ctypes.c_void_p, ctypes.c_uint16)
_PROGRAM_FN = ctypes.CFUNCTYPE(None, ctypes.c_void_p, ctypes.c_uint16, ctypes.c_uint16)
_ERASE_FN = ctypes.CFUNCTYPE(None, ctypes.c_void_p)


class Port(ctypes.Structure):
    """``port_t`` of firmware/core/port.h."""

    _fields_ = [
        ("ctx", ctypes.c_void_p),
        ("bus_transfer", _BUS_FN),
        ("pwm_set_us", _PWM_FN),
        ("flash_read16", _READ_FN),
        ("flash_program16", _PROGRAM_FN),
        ("flash_erase", _ERASE_FN),
    ]


class Config(ctypes.Structure):
    """``board_config_t`` of firmware/core/board.h."""

    _fields_ = [
        ("servo_id", ctypes.c_uint8 * 3),
        ("bus_retries", ctypes.c_uint8),
        ("limit_lo", ctypes.c_uint16 * 3),
        ("limit_hi", ctypes.c_uint16 * 3),
        ("speed_limit", ctypes.c_uint16 * 3),
        ("park", ctypes.c_uint16 * 3),
        ("epm_on_us", ctypes.c_uint16),
        ("epm_off_us", ctypes.c_uint16),
        ("epm_neutral_us", ctypes.c_uint16),
        ("arrive_ticks", ctypes.c_uint16),
        ("status_period_us", ctypes.c_uint32),
        ("poll_period_us", ctypes.c_uint32),
        ("park_timeout_us", ctypes.c_uint32),
        ("epm_pulse_us", ctypes.c_uint32),
        ("epm_on_settle_us", ctypes.c_uint32),
        ("epm_off_settle_us", ctypes.c_uint32),
        ("bus_timeout_us", ctypes.c_uint32),
        ("watchdog_us", ctypes.c_uint32),
        ("build_id", ctypes.c_uint32),
        ("epm_refill_us", ctypes.c_uint32),
        ("epm_refill", ctypes.c_uint16),
        ("epm_credit_full", ctypes.c_uint16),
        ("epm_on_cost", ctypes.c_uint16),
        ("epm_off_cost", ctypes.c_uint16),
        ("epm_credit_reserve", ctypes.c_uint16),
    ]

    @classmethod
    def of(cls, c: FirmwareConfig) -> Config:
        """The core's configuration struct for a FirmwareConfig (times in whole microseconds)."""

        us = micros

        def three(
            kind: type[ctypes.c_uint8] | type[ctypes.c_uint16], v: tuple[int, ...]
        ) -> ctypes.Array[ctypes.c_uint8] | ctypes.Array[ctypes.c_uint16]:
            return (kind * 3)(*v)

        lo = tuple(a for a, _ in c.limits_ticks)
        hi = tuple(b for _, b in c.limits_ticks)
        return cls(
            three(ctypes.c_uint8, c.servo_ids),
            c.bus_retries,
            three(ctypes.c_uint16, lo),
            three(ctypes.c_uint16, hi),
            three(ctypes.c_uint16, c.speed_limit_units),
            three(ctypes.c_uint16, c.park_ticks),
            round(c.epm_on_us),
            round(c.epm_off_us),
            round(c.epm_neutral_us),
            c.arrive_ticks,
            us(c.status_period_s),
            us(c.poll_period_s),
            us(c.park_timeout_s),
            us(c.epm_pulse_s),
            us(c.epm_on_settle_s),
            us(c.epm_off_settle_s),
            us(c.bus_timeout_s),
            us(c.watchdog_s),
            c.build_id,
            us(c.epm_refill_s),
            c.epm_refill,
            c.epm_credit_full,
            c.epm_on_cost,
            c.epm_off_cost,
            c.epm_credit_reserve,
        )


class Counters(ctypes.Structure):
    """``board_counters_t`` of firmware/core/board.h."""

    _fields_ = [
        (name, ctypes.c_uint32)
        for name in (
            "commands_taken",
            "resent",
            "refused",
            "statuses_sent",
            "statuses_skipped",
            "servo_timeouts",
            "tx_overflow",
        )
    ]

    def counted(self) -> FirmwareCounters:
        """The same counts under the model's names."""
        return FirmwareCounters(**{f[0]: getattr(self, f[0]) for f in self._fields_})


def _cache_dir() -> Path:
    base = os.environ.get("XDG_CACHE_HOME") or str(Path.home() / ".cache")
    return Path(base) / "payload-ctrl"


def library_path() -> Path:
    """Where the host build of the core's current sources lives."""
    h = hashlib.sha256(" ".join(CFLAGS).encode())
    for name in sorted(p.name for p in CORE_DIR.iterdir() if p.suffix in (".c", ".h")):
        h.update(name.encode() + b"\0" + (CORE_DIR / name).read_bytes())
    return _cache_dir() / f"libboardcore-{h.hexdigest()[:16]}.so"


def build(out: Path) -> Path:
    """Compile the core into the shared library ``out`` (atomically: a temporary name, then a
    rename, so processes starting together never load half a file); returns ``out``."""
    out.parent.mkdir(parents=True, exist_ok=True)
    cc = os.environ.get("CC", "cc")
    fd, tmp = tempfile.mkstemp(dir=out.parent, suffix=".so.tmp")
    os.close(fd)
    try:
        cmd = [cc, *CFLAGS, *(str(CORE_DIR / s) for s in SOURCES), "-o", tmp]
        try:
            done = subprocess.run(cmd, capture_output=True, text=True, check=False)
        except FileNotFoundError:
            raise RuntimeError(
                f"no C compiler {cc!r} to build the firmware core for this machine"
                " (install gcc, or set CC)"
            ) from None
        if done.returncode != 0:
            raise RuntimeError(f"building the firmware core failed: {' '.join(cmd)}\n{done.stderr}")
        os.replace(tmp, out)
    finally:
        if os.path.exists(tmp):
            os.unlink(tmp)
    return out


@functools.cache
def load() -> ctypes.CDLL:
    """The core's host build, compiled at first use."""
    path = library_path()
    if not path.exists():
        build(path)
    lib = ctypes.CDLL(str(path))
    lib.board_size.restype = ctypes.c_size_t
    lib.board_config_size.restype = ctypes.c_size_t
    lib.board_init.argtypes = [
        ctypes.c_void_p,
        ctypes.POINTER(Config),
        ctypes.POINTER(Port),
        ctypes.c_int,
    ]
    lib.board_boot.argtypes = [ctypes.c_void_p, ctypes.c_uint32]
    lib.board_step.argtypes = [
        ctypes.c_void_p,
        ctypes.c_uint32,
        ctypes.c_char_p,
        ctypes.c_size_t,
        ctypes.c_uint16,
    ]
    lib.board_take.argtypes = [ctypes.c_void_p, ctypes.c_char_p, ctypes.c_size_t]
    lib.board_take.restype = ctypes.c_size_t
    lib.board_next_deadline.argtypes = [ctypes.c_void_p]
    lib.board_next_deadline.restype = ctypes.c_uint32
    lib.board_watchdog_ok.argtypes = [ctypes.c_void_p, ctypes.c_uint32]
    lib.board_info.argtypes = [
        ctypes.c_void_p,
        ctypes.POINTER(Counters),
        ctypes.POINTER(ctypes.c_uint8),
    ]
    if lib.board_config_size() != ctypes.sizeof(Config):
        raise RuntimeError("board_config_t and mcu_emulator.native.Config disagree")
    return lib


class NativeFirmware:
    """The compiled core on the emulator's peripherals; a reset is a new instance over the same
    flash, bus and PWM (``BoardModel.brownout``)."""

    def __init__(
        self,
        config: FirmwareConfig,
        bus: BusPort,
        set_pwm_us: Callable[[float, float], None],
        flash: Flash,
        brownout: bool = False,
    ) -> None:
        self.config = config
        self.bus = bus
        self.flash = flash
        self._set_pwm = set_pwm_us
        self._lib = load()
        self._mem = ctypes.create_string_buffer(self._lib.board_size())
        self._out = ctypes.create_string_buffer(_OUT_CAP)
        self._rx = bytearray()
        self._now = 0.0
        self._epoch: float | None = None
        self._us = 0
        self._booted = False
        self._error: BaseException | None = None
        # the callbacks must live as long as the core holds them
        self._port = Port(
            None,
            _BUS_FN(self._bus_transfer),
            _PWM_FN(self._pwm),
            _READ_FN(lambda _ctx, offset: flash.read16(offset)),
            _PROGRAM_FN(lambda _ctx, offset, value: flash.program16(offset, value)),
            _ERASE_FN(lambda _ctx: flash.erase()),
        )
        self._config = Config.of(config)
        self._lib.board_init(
            self._mem, ctypes.byref(self._config), ctypes.byref(self._port), int(brownout)
        )

    # ------------------------------------------------------------ the port's callbacks

    def _bus_transfer(
        self,
        _ctx: int,
        tx: ctypes._Pointer[ctypes.c_uint8],
        n: int,
        rx: ctypes._Pointer[ctypes.c_uint8],
        cap: int,
        expect: int,
        timeout_us: int,
    ) -> int:
        try:
            data = ctypes.string_at(tx, n)
            answer = self.bus.transfer(data, self._now, expect, timeout_us / _US)[:cap]
        except BaseException as exc:  # re-raised once the core returns
            self._error = exc
            return 0
        ctypes.memmove(rx, answer, len(answer))
        return len(answer)

    def _pwm(self, _ctx: int, us: int) -> None:
        try:
            self._set_pwm(float(us), self._now)
        except BaseException as exc:
            self._error = exc

    def _check(self) -> None:
        if self._error is not None:
            exc, self._error = self._error, None
            raise exc

    # ------------------------------------------------------------ time

    def _clock(self, now: float) -> int:
        """``now`` (s) as the core's wrapping microsecond clock."""
        if self._epoch is None:
            self._epoch = math.floor(now)
        self._now = now
        self._us = micros(now - self._epoch)
        return self._us & 0xFFFFFFFF

    # ------------------------------------------------------------ the firmware interface

    def boot(self, now: float) -> None:
        """Power-on or reset at ``now`` (s)."""
        self._lib.board_boot(self._mem, self._clock(now))
        self._booted = True
        self._check()

    def receive(self, data: bytes) -> None:
        """Bytes arrived on the companion UART."""
        self._rx += data

    def step(self, now: float, tx_backlog: int = 0) -> bytes:
        """One main-loop pass at ``now`` (s); returns the bytes to send to the companion."""
        data, self._rx = bytes(self._rx), bytearray()
        self._lib.board_step(self._mem, self._clock(now), data, len(data), min(tx_backlog, 0xFFFF))
        self._booted = True
        self._check()
        # the port moves into its transmit ring what fits beside the bytes still in it
        room = max(0, TX_RING_BYTES - tx_backlog)
        n: int = self._lib.board_take(self._mem, self._out, room)
        return self._out.raw[:n]

    def next_deadline(self) -> float:
        """The next time (s) the core has work without new input."""
        if not self._booted or self._epoch is None:
            return -math.inf
        due: int = self._lib.board_next_deadline(self._mem)
        ahead = (due - self._us) & 0xFFFFFFFF
        if ahead >= 1 << 31:
            ahead -= 1 << 32
        return self._epoch + (self._us + ahead) / _US

    def watchdog_ok(self, now: float | None = None) -> bool:
        """The core's watchdog policy at ``now`` (s; default: the last pass): kick or not."""
        us = self._us if now is None or self._epoch is None else micros(now - self._epoch)
        return bool(self._lib.board_watchdog_ok(self._mem, us & 0xFFFFFFFF))

    @property
    def counters(self) -> FirmwareCounters:
        """The core's counters (the same names as the model's)."""
        return self._info()[0].counted()

    @property
    def magnet(self) -> MagnetReport:
        """The magnet as the core believes it."""
        return MagnetReport(self._info()[1])

    def _info(self) -> tuple[Counters, int]:
        counters = Counters()
        magnet = ctypes.c_uint8()
        self._lib.board_info(self._mem, ctypes.byref(counters), ctypes.byref(magnet))
        return counters, magnet.value
