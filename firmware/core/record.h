/* The magnet record in one flash page: the boot counter, the last state the firmware drove the
 * magnet to, and whether a change was under way (docs/board-protocol.md, "The magnet through
 * resets"). Wear-levelled: each store programs the next free 8-byte slot; a full page is erased
 * and the record starts again at slot 0.
 *
 * Slot: four half-words, programmed in order: boot_count, magnet | changing << 8,
 * check = word0 ^ word1 ^ 0xA5A5, commit = 0x0000 (last, so a slot cut short by a reset has no
 * commit and is skipped). The valid slot of highest index is the record. */
#ifndef RECORD_H
#define RECORD_H

#include <stdint.h>

#include "port.h"

#define RECORD_PAGE_BYTES 1024u
#define RECORD_SLOT_BYTES 8u
#define RECORD_SLOTS (RECORD_PAGE_BYTES / RECORD_SLOT_BYTES)
#define RECORD_CHECK 0xA5A5u

typedef struct {
    uint16_t boot_count;
    uint8_t magnet;   /* enum proto_magnet_report */
    uint8_t changing; /* 1: a change was under way */
} record_t;

/* The stored record, or (0, UNKNOWN, 0) on a page that holds none; returns 1 when one was found. */
int record_load(const port_t *port, record_t *rec);

/* Store rec in the next free slot (erasing a full page first). */
void record_store(const port_t *port, const record_t *rec);

#endif
