/* The board protocol of docs/board-protocol.md: MRS BaCa framing and its messages.
 *
 * Sans-I/O: the decoder takes bytes one at a time and hands every complete candidate frame to a
 * sink, already classified (a command, or why it was dropped); the encoders write whole frames.
 * Multi-byte fields are little-endian. No allocation, no floating point. */
#ifndef PROTO_H
#define PROTO_H

#include <stddef.h>
#include <stdint.h>

#define PROTO_START 0x62u /* 'b' */
#define PROTO_MAX_SIZE 64u
#define PROTO_MAX_FRAME (PROTO_MAX_SIZE + 3u)
#define PROTO_NO_SEQ 0xFFFFu
#define PROTO_MAX_SEQ 0xFFFEu
#define PROTO_NO_POSITION 0xFFFFu
#define PROTO_MAX_TICK 1023u
#define PROTO_STATUS_FRAME 32u
#define PROTO_REFUSAL_FRAME 8u
#define PROTO_INFO_FRAME 36u
#define PROTO_FULL_TORQUE 1023u
#define PROTO_MIN_TORQUE 205u /* 20 %: below it a servo may not hold the arm */
#define PROTO_NO_SERVO_ID 0xFFu

enum proto_id {
    PROTO_ARM_COMMAND = 0xA0,
    PROTO_PARK = 0xA1,
    PROTO_MAGNET = 0xA2,
    PROTO_PING = 0xA3,
    PROTO_INFO_REQUEST = 0xA4,
    PROTO_LIMIT = 0xA5,
    PROTO_STATUS = 0xB0,
    PROTO_REFUSAL = 0xB1,
    PROTO_INFO = 0xB2,
};

enum proto_magnet_op { PROTO_KEEP = 0, PROTO_GRAB = 1, PROTO_RELEASE = 2 };

enum proto_magnet_report {
    PROTO_MAG_OFF = 0,
    PROTO_MAG_MAGNETISING = 1,
    PROTO_MAG_ON = 2,
    PROTO_MAG_DEMAGNETISING = 3,
    PROTO_MAG_UNKNOWN = 4,
};

/* REFUSAL reasons; the first four are also the decoder's drop reasons. */
enum proto_reason {
    PROTO_OK = 0,
    PROTO_BAD_CHECKSUM = 1,
    PROTO_UNKNOWN_ID = 2,
    PROTO_BAD_LENGTH = 3,
    PROTO_OUTSIDE_LIMITS = 4,
    PROTO_BUSY = 5,
    PROTO_BAD_VALUE = 6,
};

enum proto_flag {
    PROTO_LIMIT_REFUSED = 0x0001,
    PROTO_SERVO_TIMEOUT = 0x0002,
    PROTO_PARKING = 0x0004,
    PROTO_SERVO_ERROR = 0x0008,
    PROTO_BROWNOUT_RESET = 0x0010,
    PROTO_MAGNET_PENDING = 0x0020,
    PROTO_SERVO_SHUTDOWN = 0x0040,
    PROTO_TX_OVERFLOW = 0x0080,
};

/* One candidate frame as the decoder classified it. reason PROTO_OK: a command in range (its
 * fields below); else it was dropped for that reason, with the frame's id byte and the seq when it
 * could be read (else PROTO_NO_SEQ). */
typedef struct {
    uint8_t reason;
    uint8_t id;
    uint16_t seq;
    uint16_t goal[3];   /* ARM_COMMAND: ticks */
    uint16_t speed[3];  /* ARM_COMMAND, LIMIT: AX-12A speed units, 0 = the board's limit */
    uint8_t magnet;     /* ARM_COMMAND, MAGNET: enum proto_magnet_op */
    uint16_t torque[3]; /* LIMIT: Torque Limit 0..1023, 0 = full torque */
} proto_command_t;

typedef void (*proto_sink_fn)(void *ctx, const proto_command_t *cmd);

typedef struct {
    uint32_t frames, garbage_bytes, bad_checksum, unknown_id, bad_length, bad_value;
} proto_counters_t;

typedef struct {
    uint8_t buf[PROTO_MAX_FRAME];
    uint8_t len;
    proto_counters_t counters;
} proto_decoder_t;

typedef struct {
    uint16_t position; /* ticks, PROTO_NO_POSITION when the servo did not answer */
    int16_t load;      /* per mille, + = counter-clockwise */
    uint8_t error;     /* Dynamixel error bits */
    uint8_t temperature_c;
} proto_servo_t;

typedef struct {
    uint16_t last_seq, boot_count, flags;
    uint8_t magnet, moving, voltage_dv, rx_errors;
    proto_servo_t servo[3];
} proto_status_t;

typedef struct {
    uint8_t id;            /* the Dynamixel id the board drives */
    uint8_t firmware;      /* the servo's Firmware Version, 0 = not read */
    uint16_t model;        /* the servo's Model Number (12 = AX-12A), 0 = not read */
    uint16_t torque_limit; /* as last written, 0..1023 */
    uint16_t speed_limit;  /* the board's cap now, AX-12A speed units */
} proto_servo_info_t;

typedef struct {
    uint8_t version[3]; /* major, minor, patch */
    uint8_t stray_id;   /* an id outside the board's own that answered a PING, or PROTO_NO_SERVO_ID */
    uint32_t build_id;
    proto_servo_info_t servo[3];
} proto_info_t;

/* The low 8 bits of the sum of n bytes. */
uint8_t proto_checksum(const uint8_t *data, size_t n);

/* Candidate frames dropped (the STATUS rx_errors count before it wraps). */
uint32_t proto_dropped(const proto_counters_t *c);

/* Reset a decoder (no bytes held, counters zero). */
void proto_decoder_init(proto_decoder_t *d);

/* One received byte; calls sink for every candidate frame it completes, in order. */
void proto_feed(proto_decoder_t *d, uint8_t byte, proto_sink_fn sink, void *ctx);

/* Classify one frame with a good checksum: id, payload of n bytes -> cmd (reason PROTO_OK or why
 * it is dropped). */
void proto_classify(uint8_t id, const uint8_t *payload, size_t n, proto_command_t *cmd);

/* Frame n payload bytes with id into out (n + 4 bytes); returns the frame length. */
size_t proto_frame(uint8_t id, const uint8_t *payload, size_t n, uint8_t *out);

/* A STATUS frame (PROTO_STATUS_FRAME bytes) into out; returns its length. */
size_t proto_encode_status(const proto_status_t *s, uint8_t *out);

/* An INFO frame (PROTO_INFO_FRAME bytes) into out; returns its length. */
size_t proto_encode_info(const proto_info_t *s, uint8_t *out);

/* A REFUSAL frame (PROTO_REFUSAL_FRAME bytes) into out; returns its length. */
size_t proto_encode_refusal(uint16_t seq, uint8_t reason, uint8_t detail, uint8_t *out);

#endif
