"""The firmware's cross build (the size it must fit) and its compiled-in configuration."""

from __future__ import annotations

import ctypes
import re
import shutil
import subprocess
from pathlib import Path

import pytest

from mcu_emulator.firmware import FirmwareConfig
from mcu_emulator.native import Config, load
from mcu_emulator.stm32 import Elf

FIRMWARE = Path(__file__).resolve().parents[2] / "firmware"
CROSS = shutil.which("arm-none-eabi-gcc")


def test_the_compiled_in_configuration_is_the_emulators_thesis_arm():
    built = Config.in_dll(load(), "board_thesis_config")
    wanted = Config.of(FirmwareConfig.for_arm())
    for name, *_ in Config._fields_:
        got, want = getattr(built, name), getattr(wanted, name)
        if isinstance(got, ctypes.Array):
            got, want = list(got), list(want)
        assert got == want, name


@pytest.mark.skipif(CROSS is None, reason="no arm-none-eabi-gcc: `make firmware` installs it")
@pytest.mark.parametrize("baud", [115200, 1_000_000])
def test_the_cross_build_fits_the_stm32f042(tmp_path: Path, baud: int):
    done = subprocess.run(
        ["make", "-s", "-C", str(FIRMWARE), f"BUILD={tmp_path}", f"BAUD={baud}"],
        capture_output=True,
        text=True,
        check=True,
    )
    flash = int(re.search(r"flash: (\d+) of 32768", done.stdout).group(1))  # type: ignore[union-attr]
    ram = int(re.search(r"RAM: +(\d+) of 6144", done.stdout).group(1))  # type: ignore[union-attr]
    assert flash <= 31 * 1024  # the last page is the magnet record's
    assert ram <= 6 * 1024
    for suffix in ("elf", "bin", "hex"):
        assert (tmp_path / f"firmware.{suffix}").stat().st_size > 0
    vectors = (tmp_path / "firmware.bin").read_bytes()[:8]
    assert int.from_bytes(vectors[:4], "little") == 0x20000000 + 6 * 1024  # initial stack
    assert int.from_bytes(vectors[4:], "little") & 1  # a Thumb reset handler


@pytest.mark.skipif(CROSS is None, reason="no arm-none-eabi-gcc: `make firmware` installs it")
def test_the_readme_figures_are_the_builds_and_the_stack_is_at_the_top_of_ram(tmp_path: Path):
    done = subprocess.run(
        ["make", "-s", "-C", str(FIRMWARE), f"BUILD={tmp_path}"],
        capture_output=True,
        text=True,
        check=True,
    )
    flash = int(re.search(r"flash: (\d+) of 32768", done.stdout).group(1))  # type: ignore[union-attr]
    ram = int(re.search(r"RAM: +(\d+) of 6144", done.stdout).group(1))  # type: ignore[union-attr]
    readme = (FIRMWARE / "README.md").read_text()
    said = re.search(r"chip's 32 KB / 6 KB: ([\d,]+) B of flash, ([\d,]+) B of RAM", readme)
    assert said, "firmware/README.md no longer states the build's flash and RAM"
    said_flash, said_ram = (int(x.replace(",", "")) for x in said.groups())
    assert said_flash == pytest.approx(flash, rel=0.03) and said_ram == pytest.approx(ram, rel=0.03)
    symbols = Elf.read(tmp_path / "firmware.elf").symbols
    assert symbols["_estack"] == 0x20000000 + 6 * 1024  # where the reset's SP starts
    assert symbols["_estack"] - symbols["_sstack"] == 1024
    assert symbols["_ebss"] <= symbols["_sstack"]


def test_the_watchdog_comment_gives_the_window_the_registers_make():
    main = (FIRMWARE / "port" / "main.c").read_text()
    pr = int(re.search(r"IWDG_PR = (\d+);", main).group(1))  # type: ignore[union-attr]
    rlr = int(re.search(r"IWDG_RLR = (\d+);", main).group(1))  # type: ignore[union-attr]
    said = re.search(r"\((\d\.\d+) \.\. (\d\.\d+) s over the LSI's 30 \.\. 50 kHz\)", main)
    assert said, "the IWDG comment no longer gives its window"
    counts = rlr * (4 << pr)
    assert float(said.group(1)) == pytest.approx(counts / 50e3, abs=0.005)
    assert float(said.group(2)) == pytest.approx(counts / 30e3, abs=0.005)
