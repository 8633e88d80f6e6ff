/* The arm board's firmware (thesis 4.2), portable: boot, the companion protocol, the redundant
 * travel-limit check, the servo bus, the magnet, STATUS, the flash record, the watchdog policy.
 *
 * The port calls board_init and board_boot once per reset, then board_step from its main loop
 * with the time and the bytes received since the last pass, sends what board_take returns, and
 * kicks the watchdog only while board_watchdog_ok says so. Times are microseconds on a free-running
 * 32-bit clock (wrapping every 71 minutes; every comparison is wrap-safe). */
#ifndef BOARD_H
#define BOARD_H

#include <stddef.h>
#include <stdint.h>

#include "port.h"
#include "proto.h"
#include "record.h"

#define BOARD_TX_BYTES 512u
/* The UART's transmit ring (DMA reads from it): a periodic STATUS that would not fit beside
 * what is still queued is skipped, so the companion always gets fresh ones. */
#define BOARD_TX_RING 128u

/* What is compiled into the firmware (firmware/port/config.c; the emulator passes its own). */
typedef struct {
    uint8_t servo_id[3];
    uint8_t bus_retries;      /* re-sends of an unanswered servo instruction */
    uint16_t limit_lo[3];     /* travel limits, ticks */
    uint16_t limit_hi[3];
    uint16_t speed_limit[3];  /* AX-12A speed units (0.111 RPM) */
    uint16_t park[3];         /* parking pose, ticks */
    uint16_t epm_on_us;       /* magnet PWM pulse widths, us */
    uint16_t epm_off_us;
    uint16_t epm_neutral_us;
    uint16_t arrive_ticks;    /* a servo within this many ticks of its goal has arrived */
    uint32_t status_period_us;
    uint32_t poll_period_us;
    uint32_t park_timeout_us;
    uint32_t epm_pulse_us;    /* how long a grab / release pulse is held before neutral */
    uint32_t epm_on_settle_us;  /* from the pulse's start to reporting ON */
    uint32_t epm_off_settle_us; /* from the pulse's start to reporting OFF */
    uint32_t bus_timeout_us;  /* a servo's answer must begin within this */
    uint32_t watchdog_us;     /* the main loop must poll within this, else no watchdog kick */
    uint32_t build_id;        /* reported in INFO: the first 32 bits of the git commit, 0 = unknown */
    /* The board's copy of the EPM's duty-cycle limiter (opengrab_epm_v3 magnet.cpp: a counter,
     * full at 13000, that charging uses and 180 every 200 ms refills; below 0 the EPM ignores
     * every request). A pulse is started only while the copy is at least epm_credit_reserve; the
     * copy is charged a whole cycle's use when the pulse starts (the EPM's counter runs down
     * during the cycle), so it never exceeds the EPM's and the EPM never ignores a pulse. */
    uint32_t epm_refill_us;   /* the refill's period */
    uint16_t epm_refill;      /* units added each period */
    uint16_t epm_credit_full;
    uint16_t epm_on_cost;     /* what one magnetising / demagnetising cycle uses, units */
    uint16_t epm_off_cost;
    uint16_t epm_credit_reserve;
} board_config_t;

typedef struct {
    uint8_t answered, configured, moving, error, temperature_c, voltage_dv;
    uint8_t shut_down;     /* its Torque Limit reads 0: its alarm Shutdown stopped it */
    uint8_t firmware;      /* the servo's Firmware Version, read at set-up (0 = never) */
    uint16_t model;        /* its Model Number, read at set-up (0 = never) */
    uint16_t torque_limit; /* the Torque Limit the board writes (LIMIT; 1023 = full) */
    uint16_t speed_cap;    /* the fastest the board drives it (LIMIT; the speed limit at boot) */
    uint16_t position;
    int16_t load;
} board_servo_t;

typedef struct {
    uint32_t commands_taken, resent, refused, statuses_sent, statuses_skipped, servo_timeouts;
    uint32_t tx_overflow; /* frames dropped because the output buffer was full */
} board_counters_t;

typedef struct {
    board_config_t cfg;
    port_t port;
    proto_decoder_t rx;
    record_t record;
    board_servo_t servo[3];
    board_counters_t counters;
    uint16_t last_seq, flags, goals[3], speeds[3];
    uint8_t magnet, magnet_target, pending_magnet;
    uint8_t pending_on_arrival; /* the pending magnet action waits for the arm to arrive */
    uint8_t booted, brownout, have_goals, changing, pulsing;
    uint8_t tx_dropped; /* a frame was dropped since the last STATUS sent (flag TX_OVERFLOW) */
    uint8_t stray_id, scan_next, scan_wait; /* the bus scan for a servo at an id not driven */
    uint8_t check_next; /* the servo whose poll also reads Torque Enable */
    uint8_t polling, poll_next, poll_missing; /* a periodic poll under way: the servo it reads
                                                 next, whether one did not answer */
    uint8_t aside;       /* work not a poll's READ since the poll's first reading (board.c) */
    uint8_t spoiled;     /* the last periodic poll was not whole: the next is read in one pass */
    uint8_t poll_silent; /* the servos its set-up found silent, a bit each */
    board_servo_t shown[3]; /* the servos as the last whole poll read them: what STATUS shows */
    uint32_t now, magnet_done_at, pulse_end_at, parking_until, next_status, next_poll, polled_at;
    int32_t epm_credit;     /* the copy of the EPM's duty counter, units (runs below 0) */
    uint32_t epm_refilled_at; /* the last refill step of the copy */
    uint16_t tx_len;
    uint8_t tx[BOARD_TX_BYTES];
} board_t;

/* A reset: RAM cleared, the configuration and the port kept; brownout: the reset was not a plain
 * power-on (STATUS flag BROWNOUT_RESET). */
void board_init(board_t *b, const board_config_t *cfg, const port_t *port, int brownout);

/* The boot sequence at `now`: count the boot in flash, magnet PWM neutral, the magnet state from
 * the record, each servo's angle limits, speed limit and torque, then park. */
void board_boot(board_t *b, uint32_t now);

/* One main-loop pass at `now`: the n bytes received since the last pass, then every deadline that
 * is due. tx_backlog: bytes still queued in the UART from earlier passes. */
void board_step(board_t *b, uint32_t now, const uint8_t *rx, size_t n, uint16_t tx_backlog);

/* Move up to cap bytes the firmware has to send into out; returns how many. */
size_t board_take(board_t *b, uint8_t *out, size_t cap);

/* The next time the firmware has work without new input. */
uint32_t board_next_deadline(const board_t *b);

/* The watchdog policy: kick only while this is 1 (booted, and the servo poll ran recently). */
int board_watchdog_ok(const board_t *b, uint32_t now);

/* What a host shows of the board: its counters and the magnet state it believes. */
void board_info(const board_t *b, board_counters_t *counters, uint8_t *magnet);

/* sizeof(board_t) and sizeof(board_config_t), for a host that allocates them. */
size_t board_size(void);
size_t board_config_size(void);

#endif
