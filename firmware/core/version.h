/* The firmware's version, reported in INFO (docs/board-protocol.md). Raise the minor number for
 * a new frame or field, the major one for a change an older companion would misread. The build id
 * is the first 32 bits of the git commit (firmware/Makefile passes it; 0 = unknown). */
#ifndef VERSION_H
#define VERSION_H

#define FIRMWARE_VERSION_MAJOR 1u
#define FIRMWARE_VERSION_MINOR 3u
#define FIRMWARE_VERSION_PATCH 0u

#ifndef FIRMWARE_BUILD_ID
#define FIRMWARE_BUILD_ID 0u
#endif

#endif
