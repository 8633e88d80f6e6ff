/* The configuration compiled into the board: the thesis arm (thesis 4.2; the limits, speeds and
 * parking pose of payload_ctrl.kinematics.arm.default_arm(), as docs/board-protocol.md lists
 * them). tests/firmware checks it against the emulator's FirmwareConfig.for_arm(). */
#ifndef CONFIG_H
#define CONFIG_H

#include "board.h"

extern const board_config_t board_thesis_config;

#endif
