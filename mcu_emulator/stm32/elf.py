"""What the emulator reads of ``firmware.elf``: the flash image, the symbols, and the count of
Thumb instructions in a run of code."""

from __future__ import annotations

import struct
from dataclasses import dataclass
from pathlib import Path

from mcu_emulator.stm32.memory_map import FLASH_BASE, FLASH_SIZE


@dataclass
@dataclass
class Elf:
    """What the emulator needs of the ELF: the flash image and the symbols."""

    image: bytes
    symbols: dict[str, int]

    @classmethod
    def read(cls, path: Path) -> Elf:
        data = path.read_bytes()
        if data[:4] != b"\x7fELF" or data[4] != 1 or data[5] != 1:
            raise ValueError(f"{path}: not a 32-bit little-endian ELF")
        (e_phoff, e_shoff) = struct.unpack_from("<II", data, 28)
        (e_phentsize, e_phnum, e_shentsize, e_shnum) = struct.unpack_from("<HHHH", data, 42)
        image = bytearray(b"\xff" * FLASH_SIZE)
        for i in range(e_phnum):
            p_type, p_offset, _vaddr, p_paddr, p_filesz = struct.unpack_from(
                "<IIIII", data, e_phoff + i * e_phentsize
            )
            if p_type != 1 or p_filesz == 0:  # PT_LOAD with bytes in flash
                continue
            if not FLASH_BASE <= p_paddr < FLASH_BASE + FLASH_SIZE:
                raise ValueError(f"{path}: a segment outside flash at {p_paddr:#x}")
            at = p_paddr - FLASH_BASE
            image[at : at + p_filesz] = data[p_offset : p_offset + p_filesz]
        sections = [
            struct.unpack_from("<IIIIIIIIII", data, e_shoff + i * e_shentsize)
            for i in range(e_shnum)
        ]
        symbols: dict[str, int] = {}
        for sh in sections:
            if sh[1] != 2:  # SHT_SYMTAB
                continue
            strtab = sections[sh[6]]
            names = data[strtab[4] : strtab[4] + strtab[5]]
            for k in range(sh[5] // 16):
                st_name, st_value, _size, st_info = struct.unpack_from(
                    "<IIIB", data, sh[4] + 16 * k
                )
                name = names[st_name : names.index(b"\0", st_name)].decode()
                if name:  # a Thumb function's value has bit 0 set: its address has not
                    symbols[name] = st_value & ~1 if st_info & 0xF == 2 else st_value
        return cls(bytes(image), symbols)


def thumb_instructions(code: bytes) -> int:
    """Instructions in a run of Thumb code (a 32-bit one starts with 0b11101/11110/11111)."""
    n = i = 0
    while i + 1 < len(code):
        top = code[i + 1] >> 3
        i += 4 if top in (0b11101, 0b11110, 0b11111) else 2
        n += 1
    return n
