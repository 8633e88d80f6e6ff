/* The thesis arm's board configuration (config.h). */
#include "config.h"

#include "version.h"

const board_config_t board_thesis_config = {
    .servo_id = {1, 2, 3},
    .bus_retries = 1,
    .limit_lo = {0, 512, 171},
    .limit_hi = {1023, 853, 853},
    .speed_limit = {90, 135, 135}, /* 10, 15, 15 RPM at 0.111 RPM a unit */
    .park = {512, 819, 205},       /* joints 0, 90, -90 degrees */
    .epm_on_us = 2125,
    .epm_off_us = 870,
    .epm_neutral_us = 1500,
    .arrive_ticks = 8, /* 2.3 degrees: the compliance band of a servo loaded by gravity */
    .status_period_us = 50000, /* 20 Hz */
    .poll_period_us = 20000,   /* 50 Hz */
    .park_timeout_us = 8000000,
    .epm_pulse_us = 500000,
    .epm_on_settle_us = 1000000,  /* datasheet: ON about 0.75 s */
    .epm_off_settle_us = 1500000, /* datasheet: OFF about 1.2 s */
    .bus_timeout_us = 3000,
    .watchdog_us = 250000,
    .build_id = FIRMWARE_BUILD_ID,
    /* the EPM's limiter (opengrab_epm_v3 magnet.cpp): 13000 full, 180 back every 200 ms; a cycle
     * uses one unit a charger poll, 7500 for the 0.75 s on and 12000 for the 1.2 s off at the
     * 10 kHz poll mcu_emulator/epm.py takes */
    .epm_refill_us = 200000,
    .epm_refill = 180,
    .epm_credit_full = 13000,
    .epm_on_cost = 7500,
    .epm_off_cost = 12000,
    .epm_credit_reserve = 360, /* two refill steps: the EPM's refill runs on its own phase */
};
