/* Dynamixel Protocol 1.0 (ROBOTIS e-Manual) bus master: packets, answers, retries. */
#ifndef DXL_H
#define DXL_H

#include <stddef.h>
#include <stdint.h>

#include "port.h"

#define DXL_BROADCAST 0xFEu
#define DXL_PING 0x01u
#define DXL_READ 0x02u
#define DXL_WRITE 0x03u
#define DXL_SYNC_WRITE 0x83u
#define DXL_MAX_PACKET 64u

/* AX-12A control table addresses used by the board. */
enum dxl_addr {
    DXL_MODEL_NUMBER = 0,
    DXL_FIRMWARE_VERSION = 2,
    DXL_CW_ANGLE_LIMIT = 6,
    DXL_STATUS_RETURN_LEVEL = 16,
    DXL_TORQUE_ENABLE = 24,
    DXL_GOAL_POSITION = 30,
    DXL_MOVING_SPEED = 32,
    DXL_TORQUE_LIMIT = 34,
    DXL_PRESENT_POSITION = 36,
    DXL_PRESENT_LOAD = 40,
    DXL_PRESENT_VOLTAGE = 42,
    DXL_PRESENT_TEMPERATURE = 43,
    DXL_MOVING = 46,
};

typedef struct {
    uint8_t error;      /* the status packet's error bits */
    uint8_t n;          /* parameter bytes */
    uint8_t params[DXL_MAX_PACKET];
} dxl_answer_t;

/* ~(id + len + instr + params) & 0xFF. */
uint8_t dxl_checksum(const uint8_t *from_id, size_t n);

/* An instruction packet into out; returns its length (6 + n). */
size_t dxl_packet(uint8_t id, uint8_t instr, const uint8_t *params, size_t n, uint8_t *out);

/* The first status packet from `id` with a good checksum in rx[0..n); 1 and *ans when found. */
int dxl_parse_answer(const uint8_t *rx, size_t n, uint8_t id, dxl_answer_t *ans);

/* One instruction to one servo, re-sent up to `retries` times while no good answer comes: the
 * attempt that was answered (1 = the first) and *ans, or 0 (answer_params: the parameter bytes
 * expected back). */
int dxl_request(const port_t *port, uint8_t id, uint8_t instr, const uint8_t *params, size_t n,
                uint8_t answer_params, uint8_t retries, uint32_t timeout_us, dxl_answer_t *ans);

/* One broadcast instruction (no answer). */
void dxl_broadcast(const port_t *port, uint8_t instr, const uint8_t *params, size_t n);

#endif
