"""The board's flash page that holds the magnet record, as NOR flash behaves (STM32F0: RM0091
section 3, "Embedded flash memory").

Erased bytes read 0xFF; a half-word can be programmed only while it is erased (else the
controller sets PGERR and writes nothing, counted in ``program_errors``); an erase sets the whole
page back to 0xFF. The record's layout is the firmware's (``firmware/core/record.h``): 8-byte
slots ``boot_count, magnet | changing << 8, check, commit``; the valid slot of highest index is the
record. Both the compiled firmware core and the Python model of it read and write this page.
"""

from __future__ import annotations

from dataclasses import dataclass, field

from payload_ctrl.board.protocol import MagnetReport

PAGE_BYTES = 1024
SLOT_BYTES = 8
SLOTS = PAGE_BYTES // SLOT_BYTES
CHECK = 0xA5A5
ERASED = 0xFFFF


@dataclass(frozen=True, slots=True)
class Record:
    """What the page remembers: resets since flashing, the last magnet state driven, and whether
    a change was under way."""

    boot_count: int = 0
    magnet: MagnetReport = MagnetReport.UNKNOWN
    changing: bool = False


@dataclass(slots=True)
class Flash:
    """One 1 KB flash page (the F042's page size)."""

    page: bytearray = field(default_factory=lambda: bytearray(b"\xff" * PAGE_BYTES))
    program_errors: int = 0
    erases: int = 0

    @classmethod
    def with_record(cls, boot_count: int, magnet: MagnetReport, changing: bool) -> Flash:
        """A page holding one record (a board as an earlier run left it)."""
        flash = cls()
        flash.store(Record(boot_count & 0xFFFF, magnet, changing))
        return flash

    # ------------------------------------------------------------ the flash interface

    def read16(self, offset: int) -> int:
        """The half-word at ``offset`` (little-endian)."""
        return self.page[offset] | self.page[offset + 1] << 8

    def program16(self, offset: int, value: int) -> None:
        """Program an erased half-word; a programmed one is left as it is (PGERR)."""
        if not 0 <= offset <= PAGE_BYTES - 2 or offset % 2 or self.read16(offset) != ERASED:
            self.program_errors += 1
            return
        self.page[offset : offset + 2] = (value & 0xFFFF).to_bytes(2, "little")

    def erase(self) -> None:
        self.page[:] = b"\xff" * PAGE_BYTES
        self.erases += 1

    # ------------------------------------------------------------ the record

    def load(self) -> Record:
        """The stored record, or the default (0, UNKNOWN, no change) on a page with none."""
        found = Record()
        for s in range(SLOTS):
            w0, w1, check, commit = (self.read16(s * SLOT_BYTES + k) for k in range(0, 8, 2))
            if commit == 0 and check == w0 ^ w1 ^ CHECK:
                state = w1 & 0xFF
                magnet = (
                    MagnetReport(state) if state <= MagnetReport.UNKNOWN else MagnetReport.UNKNOWN
                )
                found = Record(w0, magnet, bool(w1 >> 8))
        return found

    def store(self, record: Record) -> None:
        """Program the record into the next free slot (erase a full page first)."""
        used = [s for s in range(SLOTS) if self._slot(s) != b"\xff" * SLOT_BYTES]
        slot = used[-1] + 1 if used else 0
        if slot >= SLOTS:
            self.erase()
            slot = 0
        base = slot * SLOT_BYTES
        w0 = record.boot_count & 0xFFFF
        w1 = int(record.magnet) | (0x100 if record.changing else 0)
        for k, word in enumerate((w0, w1, w0 ^ w1 ^ CHECK, 0)):
            self.program16(base + 2 * k, word)

    def _slot(self, s: int) -> bytes:
        return bytes(self.page[s * SLOT_BYTES : (s + 1) * SLOT_BYTES])

    # the record's fields, for the state file and tests
    @property
    def boot_count(self) -> int:
        return self.load().boot_count

    @property
    def magnet(self) -> MagnetReport:
        return self.load().magnet

    @property
    def magnet_changing(self) -> bool:
        return self.load().changing
