/* Dynamixel Protocol 1.0 bus master (dxl.h). */
#include "dxl.h"

#include <string.h>

uint8_t dxl_checksum(const uint8_t *from_id, size_t n)
{
    uint8_t sum = 0;
    for (size_t i = 0; i < n; i++) {
        sum = (uint8_t)(sum + from_id[i]);
    }
    return (uint8_t)~sum;
}

size_t dxl_packet(uint8_t id, uint8_t instr, const uint8_t *params, size_t n, uint8_t *out)
{
    out[0] = 0xFF;
    out[1] = 0xFF;
    out[2] = id;
    out[3] = (uint8_t)(n + 2);
    out[4] = instr;
    if (n) {
        memcpy(out + 5, params, n);
    }
    out[5 + n] = dxl_checksum(out + 2, n + 3);
    return n + 6;
}

int dxl_parse_answer(const uint8_t *rx, size_t n, uint8_t id, dxl_answer_t *ans)
{
    size_t i = 0;
    for (;;) {
        while (i + 1 < n && !(rx[i] == 0xFF && rx[i + 1] == 0xFF)) {
            i++;
        }
        if (i + 1 >= n) {
            return 0;
        }
        if (n - i >= 3 && rx[i + 2] == 0xFF) { /* FF FF FF: the header is the last two */
            i++;
            continue;
        }
        if (n - i < 4) {
            return 0;
        }
        uint8_t len = rx[i + 3];
        if (len < 2) {
            i += 2;
            continue;
        }
        size_t end = i + 4u + len;
        if (end > n) {
            return 0;
        }
        if (dxl_checksum(rx + i + 2, len + 1u) == rx[end - 1] && rx[i + 2] == id) {
            ans->error = rx[i + 4];
            ans->n = (uint8_t)(len - 2);
            memcpy(ans->params, rx + i + 5, ans->n);
            return 1;
        }
        i = end;
    }
}

int dxl_request(const port_t *port, uint8_t id, uint8_t instr, const uint8_t *params, size_t n,
                uint8_t answer_params, uint8_t retries, uint32_t timeout_us, dxl_answer_t *ans)
{
    uint8_t tx[DXL_MAX_PACKET];
    uint8_t rx[DXL_MAX_PACKET];
    size_t len = dxl_packet(id, instr, params, n, tx);
    for (uint8_t attempt = 0; attempt <= retries; attempt++) {
        uint16_t got = port->bus_transfer(port->ctx, tx, (uint16_t)len, rx, sizeof rx,
                                          (uint16_t)(6u + answer_params), timeout_us);
        if (dxl_parse_answer(rx, got, id, ans)) {
            return attempt + 1;
        }
    }
    return 0;
}

void dxl_broadcast(const port_t *port, uint8_t instr, const uint8_t *params, size_t n)
{
    uint8_t tx[DXL_MAX_PACKET];
    uint8_t rx[DXL_MAX_PACKET];
    size_t len = dxl_packet(DXL_BROADCAST, instr, params, n, tx);
    (void)port->bus_transfer(port->ctx, tx, (uint16_t)len, rx, sizeof rx, 0, 0);
}
