/* The firmware core's main-loop pass, for counting its host instructions (bench_firmware.py runs
 * it under callgrind with --toggle-collect=board_step).
 *
 * The port is a stub: every servo answers at once (a canned status packet, its checksum right),
 * the PWM and the flash page are plain memory. Scenarios:
 *   poll   - the periodic work: a poll of three servos (one a pass: three passes) and a STATUS
 *   worst  - all at once: an ARM_COMMAND (limits check, SYNC_WRITE, poll, STATUS) whose magnet
 *            action applies on arrival (a record written to a nearly full flash page), while the
 *            periodic poll and STATUS are due too */
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "board.h"
#include "config.h"
#include "dxl.h"

static uint8_t page[RECORD_PAGE_BYTES];
static const uint16_t ticks[3] = {512, 819, 205};

/* A servo's control table as the board leaves it set up: every READ is answered from it */
static uint8_t table[3][50];

static void put(uint8_t *t, int addr, uint16_t v)
{
    t[addr] = (uint8_t)v;
    t[addr + 1] = (uint8_t)(v >> 8);
}

static void set_up_tables(void)
{
    const board_config_t *c = &board_thesis_config;
    for (int k = 0; k < 3; k++) {
        uint8_t *t = table[k];
        put(t, DXL_MODEL_NUMBER, 12);
        put(t, DXL_CW_ANGLE_LIMIT, c->limit_lo[k]);
        put(t, DXL_CW_ANGLE_LIMIT + 2, c->limit_hi[k]);
        t[DXL_STATUS_RETURN_LEVEL] = 2;
        t[DXL_TORQUE_ENABLE] = 1;
        put(t, DXL_TORQUE_LIMIT, 1023);
        put(t, DXL_PRESENT_POSITION, ticks[k]);
        t[DXL_PRESENT_VOLTAGE] = 120; /* 12.0 V */
        t[DXL_PRESENT_TEMPERATURE] = 32;
    }
}

static uint16_t stub_bus(void *ctx, const uint8_t *tx, uint16_t n, uint8_t *rx, uint16_t cap,
                         uint16_t expect, uint32_t timeout_us)
{
    (void)ctx, (void)n, (void)cap, (void)timeout_us;
    if (expect == 0) {
        return 0;
    }
    uint8_t id = tx[2];
    size_t len = (size_t)(expect - 6);
    const uint8_t *params = tx[4] == DXL_READ ? table[id - 1] + tx[5] : table[id - 1];
    uint8_t out[DXL_MAX_PACKET];
    size_t m = dxl_packet(id, 0, params, tx[4] == DXL_READ ? len : 0, out); /* error byte 0 */
    memcpy(rx, out, m);
    return (uint16_t)m;
}

static void stub_pwm(void *ctx, uint16_t us) { (void)ctx, (void)us; }
static uint16_t stub_read(void *ctx, uint16_t o) { (void)ctx; return (uint16_t)(page[o] | page[o + 1] << 8); }
static void stub_program(void *ctx, uint16_t o, uint16_t v)
{
    (void)ctx;
    page[o] = (uint8_t)v;
    page[o + 1] = (uint8_t)(v >> 8);
}
static void stub_erase(void *ctx) { (void)ctx; memset(page, 0xFF, sizeof page); }

static size_t arm_command(uint8_t *frame, uint16_t seq)
{
    uint8_t p[15];
    p[0] = (uint8_t)seq;
    p[1] = (uint8_t)(seq >> 8);
    for (int k = 0; k < 3; k++) {
        p[2 + 2 * k] = (uint8_t)ticks[k];
        p[3 + 2 * k] = (uint8_t)(ticks[k] >> 8);
        p[8 + 2 * k] = 0;
        p[9 + 2 * k] = 0;
    }
    p[14] = (uint8_t)(seq % 2 ? PROTO_GRAB : PROTO_RELEASE);
    return proto_frame(PROTO_ARM_COMMAND, p, sizeof p, frame);
}

int main(int argc, char **argv)
{
    int worst = argc > 1 && strcmp(argv[1], "worst") == 0;
    int n = argc > 2 ? atoi(argv[2]) : 100;
    static const port_t port = {0, stub_bus, stub_pwm, stub_read, stub_program, stub_erase};
    static board_t b;
    static uint8_t out[BOARD_TX_BYTES];
    memset(page, 0xFF, sizeof page);
    set_up_tables();
    board_init(&b, &board_thesis_config, &port, 0);
    uint32_t now = 0;
    board_step(&b, now, NULL, 0, 0); /* boot */
    for (int i = 0; i < RECORD_SLOTS - 4; i++) {
        record_store(&port, &b.record); /* a nearly full page: the longest scan */
    }
    for (int i = 0; i < n; i++) {
        now += 9000000; /* past every deadline: the boot park and any magnet change are over */
        uint8_t frame[32];
        size_t len = worst ? arm_command(frame, (uint16_t)(i + 1)) : 0;
        board_step(&b, now, frame, len, 0);
        while (b.polling) { /* the poll's other servos, a pass each */
            board_step(&b, now, NULL, 0, 0);
        }
        (void)board_take(&b, out, sizeof out);
    }
    printf("%u statuses\n", (unsigned)b.counters.statuses_sent);
    return 0;
}
