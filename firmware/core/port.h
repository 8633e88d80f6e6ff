/* What the core needs from the hardware, and nothing more: the port (firmware/port/ on the
 * STM32F042, mcu_emulator/native.py on a host) fills one of these and passes it to board_init.
 * The core never touches a register; the port never parses a frame. */
#ifndef PORT_H
#define PORT_H

#include <stdint.h>

typedef struct {
    void *ctx;
    /* Half-duplex servo bus: send n bytes, then listen until `expect` bytes came or `timeout_us`
     * passed since the last byte went out; copies at most `cap` bytes into rx, returns how many. */
    uint16_t (*bus_transfer)(void *ctx, const uint8_t *tx, uint16_t n, uint8_t *rx, uint16_t cap,
                             uint16_t expect, uint32_t timeout_us);
    /* The magnet's 50 Hz PWM pulse width, us (0 = no pulse). */
    void (*pwm_set_us)(void *ctx, uint16_t us);
    /* The magnet record's flash page: read a half-word, program an erased half-word, erase it. */
    uint16_t (*flash_read16)(void *ctx, uint16_t offset);
    void (*flash_program16)(void *ctx, uint16_t offset, uint16_t value);
    void (*flash_erase)(void *ctx);
} port_t;

#endif
