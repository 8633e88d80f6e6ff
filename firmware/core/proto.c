/* The board protocol: BaCa framing, command classification, report encoding (proto.h). */
#include "proto.h"

#include <string.h>

static uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] | (uint16_t)(p[1] << 8)); }

static void put16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

uint8_t proto_checksum(const uint8_t *data, size_t n)
{
    uint8_t sum = 0;
    for (size_t i = 0; i < n; i++) {
        sum = (uint8_t)(sum + data[i]);
    }
    return sum;
}

uint32_t proto_dropped(const proto_counters_t *c)
{
    return c->bad_checksum + c->unknown_id + c->bad_length + c->bad_value;
}

void proto_decoder_init(proto_decoder_t *d) { memset(d, 0, sizeof *d); }

static size_t payload_size(uint8_t id)
{
    switch (id) {
    case PROTO_ARM_COMMAND: return 15;
    case PROTO_PARK: return 2;
    case PROTO_MAGNET: return 3;
    case PROTO_PING: return 0;
    case PROTO_INFO_REQUEST: return 0;
    case PROTO_LIMIT: return 14;
    default: return SIZE_MAX;
    }
}

void proto_classify(uint8_t id, const uint8_t *payload, size_t n, proto_command_t *cmd)
{
    memset(cmd, 0, sizeof *cmd);
    cmd->id = id;
    int has_seq =
        (id == PROTO_ARM_COMMAND || id == PROTO_PARK || id == PROTO_MAGNET || id == PROTO_LIMIT) &&
        n >= 2;
    cmd->seq = has_seq ? get16(payload) : PROTO_NO_SEQ;
    size_t want = payload_size(id);
    if (want == SIZE_MAX) {
        cmd->reason = PROTO_UNKNOWN_ID;
        return;
    }
    if (n != want) {
        cmd->reason = PROTO_BAD_LENGTH;
        return;
    }
    int bad = has_seq && cmd->seq > PROTO_MAX_SEQ;
    if (id == PROTO_ARM_COMMAND) {
        for (int k = 0; k < 3; k++) {
            cmd->goal[k] = get16(payload + 2 + 2 * k);
            cmd->speed[k] = get16(payload + 8 + 2 * k);
            bad |= cmd->goal[k] > PROTO_MAX_TICK || cmd->speed[k] > PROTO_MAX_TICK;
        }
        cmd->magnet = payload[14];
    } else if (id == PROTO_MAGNET) {
        cmd->magnet = payload[2];
    } else if (id == PROTO_LIMIT) {
        for (int k = 0; k < 3; k++) {
            cmd->torque[k] = get16(payload + 2 + 2 * k);
            cmd->speed[k] = get16(payload + 8 + 2 * k);
            bad |= cmd->torque[k] > PROTO_FULL_TORQUE || cmd->speed[k] > PROTO_MAX_TICK;
            bad |= cmd->torque[k] != 0 && cmd->torque[k] < PROTO_MIN_TORQUE;
        }
    }
    bad |= cmd->magnet > PROTO_RELEASE;
    cmd->reason = bad ? PROTO_BAD_VALUE : PROTO_OK;
}

static void count(proto_counters_t *c, uint8_t reason)
{
    switch (reason) {
    case PROTO_OK: c->frames++; break;
    case PROTO_UNKNOWN_ID: c->unknown_id++; break;
    case PROTO_BAD_LENGTH: c->bad_length++; break;
    default: c->bad_value++; break;
    }
}

void proto_feed(proto_decoder_t *d, uint8_t byte, proto_sink_fn sink, void *ctx)
{
    proto_counters_t *c = &d->counters;
    uint8_t *buf = d->buf;
    size_t n = d->len;
    buf[n++] = byte;
    size_t i = 0;
    while (i < n) {
        size_t j = i;
        while (j < n && buf[j] != PROTO_START) {
            j++;
        }
        c->garbage_bytes += (uint32_t)(j - i);
        i = j;
        if (n - i < 2) {
            break;
        }
        uint8_t size = buf[i + 1];
        if (size == 0 || size > PROTO_MAX_SIZE) {
            c->garbage_bytes++;
            i++;
            continue;
        }
        size_t end = i + size + 3u;
        if (end > n) {
            break;
        }
        proto_command_t cmd;
        if (proto_checksum(buf + i, end - 1 - i) != buf[end - 1]) {
            c->bad_checksum++;
            memset(&cmd, 0, sizeof cmd);
            cmd.reason = PROTO_BAD_CHECKSUM;
            cmd.id = buf[i + 2];
            cmd.seq = PROTO_NO_SEQ;
            sink(ctx, &cmd);
            i++;
            continue;
        }
        proto_classify(buf[i + 2], buf + i + 3, size - 1u, &cmd);
        count(c, cmd.reason);
        sink(ctx, &cmd);
        i = end;
    }
    memmove(buf, buf + i, n - i);
    d->len = (uint8_t)(n - i);
}

size_t proto_frame(uint8_t id, const uint8_t *payload, size_t n, uint8_t *out)
{
    out[0] = PROTO_START;
    out[1] = (uint8_t)(n + 1);
    out[2] = id;
    memcpy(out + 3, payload, n);
    out[n + 3] = proto_checksum(out, n + 3);
    return n + 4;
}

size_t proto_encode_status(const proto_status_t *s, uint8_t *out)
{
    uint8_t p[28];
    put16(p, s->last_seq);
    put16(p + 2, s->boot_count);
    put16(p + 4, s->flags);
    p[6] = s->magnet;
    p[7] = s->moving;
    p[8] = s->voltage_dv;
    p[9] = s->rx_errors;
    for (int k = 0; k < 3; k++) {
        uint8_t *q = p + 10 + 6 * k;
        put16(q, s->servo[k].position);
        put16(q + 2, (uint16_t)s->servo[k].load);
        q[4] = s->servo[k].error;
        q[5] = s->servo[k].temperature_c;
    }
    return proto_frame(PROTO_STATUS, p, sizeof p, out);
}

size_t proto_encode_info(const proto_info_t *s, uint8_t *out)
{
    uint8_t p[32];
    p[0] = s->version[0];
    p[1] = s->version[1];
    p[2] = s->version[2];
    p[3] = s->stray_id;
    put16(p + 4, (uint16_t)s->build_id);
    put16(p + 6, (uint16_t)(s->build_id >> 16));
    for (int k = 0; k < 3; k++) {
        uint8_t *q = p + 8 + 8 * k;
        q[0] = s->servo[k].id;
        q[1] = s->servo[k].firmware;
        put16(q + 2, s->servo[k].model);
        put16(q + 4, s->servo[k].torque_limit);
        put16(q + 6, s->servo[k].speed_limit);
    }
    return proto_frame(PROTO_INFO, p, sizeof p, out);
}

size_t proto_encode_refusal(uint16_t seq, uint8_t reason, uint8_t detail, uint8_t *out)
{
    uint8_t p[4];
    put16(p, seq);
    p[2] = reason;
    p[3] = detail;
    return proto_frame(PROTO_REFUSAL, p, sizeof p, out);
}
