/* The magnet record in flash (record.h). */
#include "record.h"

#include "proto.h"

static int slot_valid(const port_t *port, uint16_t base, uint16_t *w0, uint16_t *w1)
{
    *w0 = port->flash_read16(port->ctx, base);
    *w1 = port->flash_read16(port->ctx, (uint16_t)(base + 2));
    uint16_t check = port->flash_read16(port->ctx, (uint16_t)(base + 4));
    uint16_t commit = port->flash_read16(port->ctx, (uint16_t)(base + 6));
    return commit == 0 && check == (uint16_t)(*w0 ^ *w1 ^ RECORD_CHECK);
}

static int slot_erased(const port_t *port, uint16_t base)
{
    for (uint16_t k = 0; k < RECORD_SLOT_BYTES; k += 2) {
        if (port->flash_read16(port->ctx, (uint16_t)(base + k)) != 0xFFFFu) {
            return 0;
        }
    }
    return 1;
}

int record_load(const port_t *port, record_t *rec)
{
    rec->boot_count = 0;
    rec->magnet = PROTO_MAG_UNKNOWN;
    rec->changing = 0;
    int found = 0;
    for (uint16_t s = 0; s < RECORD_SLOTS; s++) {
        uint16_t w0, w1;
        if (slot_valid(port, (uint16_t)(s * RECORD_SLOT_BYTES), &w0, &w1)) {
            rec->boot_count = w0;
            rec->magnet = (uint8_t)(w1 & 0xFF) <= PROTO_MAG_UNKNOWN ? (uint8_t)(w1 & 0xFF)
                                                                     : PROTO_MAG_UNKNOWN;
            rec->changing = (uint8_t)((w1 >> 8) != 0);
            found = 1;
        }
    }
    return found;
}

void record_store(const port_t *port, const record_t *rec)
{
    /* the first erased slot after the last one in use */
    uint16_t next = 0;
    for (uint16_t s = 0; s < RECORD_SLOTS; s++) {
        if (!slot_erased(port, (uint16_t)(s * RECORD_SLOT_BYTES))) {
            next = (uint16_t)(s + 1);
        }
    }
    if (next >= RECORD_SLOTS) {
        port->flash_erase(port->ctx);
        next = 0;
    }
    uint16_t base = (uint16_t)(next * RECORD_SLOT_BYTES);
    uint16_t w0 = rec->boot_count;
    uint16_t w1 = (uint16_t)(rec->magnet | (rec->changing ? 0x100u : 0u));
    port->flash_program16(port->ctx, base, w0);
    port->flash_program16(port->ctx, (uint16_t)(base + 2), w1);
    port->flash_program16(port->ctx, (uint16_t)(base + 4), (uint16_t)(w0 ^ w1 ^ RECORD_CHECK));
    port->flash_program16(port->ctx, (uint16_t)(base + 6), 0);
}
