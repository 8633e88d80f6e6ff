/* The arm board's firmware (board.h). */
#include "board.h"

#include <string.h>

#include "dxl.h"
#include "version.h"

/* The poll reads Torque Limit .. Moving of each servo (13 bytes: an alarm Shutdown sets Torque
 * Limit 0), and of one servo in turn from Torque Enable on (23 bytes: a restart sets it 0), so a
 * poll of three servos is 9.4 ms of bus at 115200 and each servo is checked every 60 ms */
#define POLL_FIRST DXL_TORQUE_LIMIT
#define CHECK_FIRST DXL_TORQUE_ENABLE
#define SETUP_FIRST DXL_MODEL_NUMBER
#define SETUP_LEN (DXL_STATUS_RETURN_LEVEL - DXL_MODEL_NUMBER + 1) /* 17: model .. SRL */
#define SCAN_IDS 254u /* Dynamixel ids 0..253 (0xFE is the broadcast id) */
#define SCAN_EVERY 4u /* polls between two scan PINGs: 3.5 ms of bus every 80 ms */
#define POLL_TRIES 3u /* a poll read in one pass is read again, twice at most, until whole */

/* (int32_t)(now - t) >= 0: `t` has come, on a wrapping clock */
static int due(uint32_t now, uint32_t t) { return (int32_t)(now - t) >= 0; }

static uint32_t earlier(uint32_t a, uint32_t b) { return (int32_t)(a - b) <= 0 ? a : b; }

static void put16(uint8_t *p, uint16_t v)
{
    p[0] = (uint8_t)v;
    p[1] = (uint8_t)(v >> 8);
}

static uint16_t get16(const uint8_t *p) { return (uint16_t)(p[0] | (p[1] << 8)); }

size_t board_size(void) { return sizeof(board_t); }

size_t board_config_size(void) { return sizeof(board_config_t); }

void board_info(const board_t *b, board_counters_t *counters, uint8_t *magnet)
{
    *counters = b->counters;
    *magnet = b->magnet;
}

/* ---------------------------------------------------------------- output */

/* Queue a frame; 0 when the output buffer is full and it is dropped (flag TX_OVERFLOW). */
static int emit(board_t *b, const uint8_t *frame, size_t n)
{
    if (b->tx_len + n > BOARD_TX_BYTES) {
        b->counters.tx_overflow++;
        b->tx_dropped = 1;
        return 0;
    }
    memcpy(b->tx + b->tx_len, frame, n);
    b->tx_len = (uint16_t)(b->tx_len + n);
    return 1;
}

size_t board_take(board_t *b, uint8_t *out, size_t cap)
{
    size_t n = b->tx_len < cap ? b->tx_len : cap;
    memcpy(out, b->tx, n);
    memmove(b->tx, b->tx + n, b->tx_len - n);
    b->tx_len = (uint16_t)(b->tx_len - n);
    return n;
}

static void refuse(board_t *b, uint16_t seq, uint8_t reason, uint8_t detail)
{
    uint8_t frame[PROTO_REFUSAL_FRAME];
    b->counters.refused++;
    (void)emit(b, frame, proto_encode_refusal(seq, reason, detail, frame));
}

static void send_info(board_t *b)
{
    proto_info_t s;
    uint8_t frame[PROTO_INFO_FRAME];
    memset(&s, 0, sizeof s);
    s.version[0] = FIRMWARE_VERSION_MAJOR;
    s.version[1] = FIRMWARE_VERSION_MINOR;
    s.version[2] = FIRMWARE_VERSION_PATCH;
    s.stray_id = b->stray_id;
    s.build_id = b->cfg.build_id;
    for (int k = 0; k < 3; k++) {
        const board_servo_t *v = &b->servo[k];
        s.servo[k].id = b->cfg.servo_id[k];
        s.servo[k].firmware = v->firmware;
        s.servo[k].model = v->model;
        s.servo[k].torque_limit = v->torque_limit;
        s.servo[k].speed_limit = v->speed_cap;
    }
    (void)emit(b, frame, proto_encode_info(&s, frame));
}

static void send_status(board_t *b)
{
    proto_status_t s;
    uint8_t frame[PROTO_STATUS_FRAME];
    memset(&s, 0, sizeof s);
    s.last_seq = b->last_seq;
    s.boot_count = b->record.boot_count;
    s.flags = b->flags;
    s.magnet = b->magnet;
    uint8_t volts = 0;
    for (int k = 0; k < 3; k++) {
        const board_servo_t *v = &b->shown[k];
        if (!v->answered) {
            s.flags |= PROTO_SERVO_TIMEOUT;
            s.servo[k].position = PROTO_NO_POSITION;
            continue;
        }
        if (v->error) {
            s.flags |= PROTO_SERVO_ERROR;
        }
        if (v->shut_down) {
            s.flags |= PROTO_SERVO_SHUTDOWN;
        }
        if (volts == 0 || v->voltage_dv < volts) {
            volts = v->voltage_dv;
        }
        s.moving |= (uint8_t)(v->moving ? 1u << k : 0u);
        s.servo[k].position = v->position;
        s.servo[k].load = v->load;
        s.servo[k].error = v->error;
        s.servo[k].temperature_c = v->temperature_c;
    }
    if (b->pending_magnet != PROTO_KEEP) {
        s.flags |= PROTO_MAGNET_PENDING;
    }
    if (b->tx_dropped) {
        s.flags |= PROTO_TX_OVERFLOW;
    }
    s.voltage_dv = volts;
    s.rx_errors = (uint8_t)proto_dropped(&b->rx.counters);
    if (emit(b, frame, proto_encode_status(&s, frame))) {
        b->tx_dropped = 0; /* said */
    }
    b->counters.statuses_sent++;
}

/* ---------------------------------------------------------------- servos */

/* Work that is not a poll's own READ: a companion frame handled, a READ sent again, a LIMIT's
 * write, the magnet's record (a servo's set-up runs before a poll's first reading). A STATUS
 * shows a whole poll, one with none of it between its first reading and its last, so its
 * readings follow one another at the bus's pace (a page erase alone stops the core for tens of
 * ms); or one with a servo unread, as it is (the companion moves nothing while a servo is
 * unread, and the rest must still be seen). */
static void aside(board_t *b) { b->aside = 1; }

static int ask(board_t *b, uint8_t k, uint8_t instr, const uint8_t *params, size_t n,
               uint8_t answer_params, uint8_t retries, dxl_answer_t *ans)
{
    int attempt = dxl_request(&b->port, b->cfg.servo_id[k], instr, params, n, answer_params,
                              retries, b->cfg.bus_timeout_us, ans);
    if (attempt > 1) {
        aside(b);
    }
    return attempt != 0;
}

static int request(board_t *b, uint8_t k, uint8_t instr, const uint8_t *params, size_t n,
                   uint8_t answer_params, dxl_answer_t *ans)
{
    return ask(b, k, instr, params, n, answer_params, b->cfg.bus_retries, ans);
}

/* The set-up READ of addresses 0..16. Unanswered, the servo is PINGed (answered at every Status
 * Return Level): a servo that answers it was set to level 0 (by another tool), so it is set to 2
 * (unanswered at 0) and read again; 0 when it stays silent. */
static int setup_read(board_t *b, uint8_t k, dxl_answer_t *ans)
{
    uint8_t p[2] = {SETUP_FIRST, SETUP_LEN};
    if (ask(b, k, DXL_READ, p, 2, SETUP_LEN, 0, ans) && ans->n == SETUP_LEN) {
        return 1;
    }
    dxl_answer_t w;
    if (!ask(b, k, DXL_PING, NULL, 0, 0, 0, &w)) {
        return 0;
    }
    uint8_t level[2] = {DXL_STATUS_RETURN_LEVEL, 2};
    (void)ask(b, k, DXL_WRITE, level, 2, 0, 0, &w);
    return request(b, k, DXL_READ, p, 2, SETUP_LEN, ans) && ans->n == SETUP_LEN;
}

enum { SETUP_SILENT = -1, SETUP_FAILED = 0, SETUP_DONE = 1 };

/* Model and firmware read, status return level 2, angle limits (EEPROM: only when they differ),
 * speed and torque limits, torque on, and the goal when the board has one (a servo set up after
 * the boot's park, or again after it restarted, goes where the others went): SETUP_DONE,
 * SETUP_FAILED (a later step unanswered), or SETUP_SILENT (the servo did not answer the set-up
 * read: the poll does not ask it again). A servo whose Torque Limit reads 0 keeps it: its alarm
 * Shutdown set it (the servos keep their 12 V through a board reset, and the board never sets 0),
 * and writing it would drive that servo again; only cutting the servos' power recovers it. */
static int configure(board_t *b, uint8_t k)
{
    dxl_answer_t ans;
    dxl_answer_t w; /* the writes' answers: `ans` keeps the set-up read */
    board_servo_t *s = &b->servo[k];
    uint8_t p[5];
    if (!setup_read(b, k, &ans)) {
        return SETUP_SILENT;
    }
    s->model = (uint16_t)(ans.params[0] | (ans.params[1] << 8));
    s->firmware = ans.params[DXL_FIRMWARE_VERSION];
    if (ans.params[DXL_STATUS_RETURN_LEVEL - SETUP_FIRST] != 2) {
        p[0] = DXL_STATUS_RETURN_LEVEL; /* without it a WRITE is never answered */
        p[1] = 2;
        (void)request(b, k, DXL_WRITE, p, 2, 0, &w);
    }
    p[0] = DXL_CW_ANGLE_LIMIT;
    put16(p + 1, b->cfg.limit_lo[k]);
    put16(p + 3, b->cfg.limit_hi[k]);
    if (memcmp(ans.params + (DXL_CW_ANGLE_LIMIT - SETUP_FIRST), p + 1, 4) != 0) {
        (void)request(b, k, DXL_WRITE, p, 5, 0, &w);
    }
    p[0] = DXL_TORQUE_LIMIT;
    p[1] = 2;
    if (!request(b, k, DXL_READ, p, 2, 2, &w) || w.n != 2) {
        return SETUP_FAILED;
    }
    s->shut_down = (w.params[0] | w.params[1]) == 0;
    p[0] = DXL_MOVING_SPEED; /* Moving Speed and Torque Limit, RAM at 32..35 */
    put16(p + 1, s->speed_cap);
    put16(p + 3, s->torque_limit);
    int ok = request(b, k, DXL_WRITE, p, s->shut_down ? 3 : 5, 0, &w);
    p[0] = DXL_TORQUE_ENABLE;
    p[1] = 1;
    ok &= request(b, k, DXL_WRITE, p, 2, 0, &w);
    if (b->have_goals) {
        p[0] = DXL_GOAL_POSITION; /* Goal Position and Moving Speed, RAM at 30..33 */
        put16(p + 1, b->goals[k]);
        put16(p + 3, b->speeds[k]);
        ok &= request(b, k, DXL_WRITE, p, 5, 0, &w);
    }
    return ok ? SETUP_DONE : SETUP_FAILED;
}

/* The bus scan while a servo does not answer: every SCAN_EVERY polls, PING the next id the board
 * does not drive (once, no retry: about 3.5 ms of bus; ids from 0 up, a sweep in about 20 s); an
 * answer is a servo set up with a wrong id. */
static void scan(board_t *b)
{
    if (++b->scan_wait < SCAN_EVERY) {
        return;
    }
    b->scan_wait = 0;
    uint8_t id = b->scan_next;
    while (id == b->cfg.servo_id[0] || id == b->cfg.servo_id[1] || id == b->cfg.servo_id[2]) {
        id = (uint8_t)((id + 1u) % SCAN_IDS);
    }
    b->scan_next = (uint8_t)((id + 1u) % SCAN_IDS);
    dxl_answer_t ans;
    if (dxl_request(&b->port, id, DXL_PING, NULL, 0, 0, 0, b->cfg.bus_timeout_us, &ans)) {
        b->stray_id = id;
    } else if (b->stray_id == id) {
        b->stray_id = PROTO_NO_SERVO_ID;
    }
}

/* The set-up of each servo that needs one, before a poll's first reading (so that none comes
 * between two readings): a bit for each that stayed silent (its poll read would time out too:
 * 6 ms saved) */
static uint8_t set_up(board_t *b)
{
    uint8_t silent = 0;
    for (uint8_t k = 0; k < 3; k++) {
        board_servo_t *s = &b->servo[k];
        if (!s->configured) {
            const int setup = configure(b, k);
            s->configured = (uint8_t)(setup == SETUP_DONE);
            silent |= (uint8_t)(setup == SETUP_SILENT ? 1u << k : 0u);
        }
    }
    return silent;
}

/* One servo's READ in the poll (none when its set-up found it silent); returns 1 when it did
 * not answer */
static int poll_servo(board_t *b, uint8_t k, uint8_t silent)
{
    board_servo_t *s = &b->servo[k];
    dxl_answer_t ans;
    const uint8_t first = k == b->check_next ? CHECK_FIRST : POLL_FIRST;
    const uint8_t len = (uint8_t)(DXL_MOVING - first + 1);
    uint8_t p[2] = {first, len};
    if ((silent >> k) & 1u || !request(b, k, DXL_READ, p, 2, len, &ans) || ans.n != len) {
        if (s->answered) {
            b->counters.servo_timeouts++;
        }
        s->answered = 0;
        s->configured = 0;
        s->position = PROTO_NO_POSITION;
        s->moving = 0;
        s->error = 0;
        return 1;
    }
#define AT(addr) (ans.params + ((addr) - first)) /* an item of the answer */
    uint16_t raw_load = get16(AT(DXL_PRESENT_LOAD));
    uint16_t torque_limit = get16(AT(DXL_TORQUE_LIMIT));
    s->answered = 1;
    s->position = get16(AT(DXL_PRESENT_POSITION));
    s->load = (int16_t)((raw_load & 0x400u) ? -(int16_t)(raw_load & 0x3FFu)
                                            : (int16_t)(raw_load & 0x3FFu));
    s->voltage_dv = *AT(DXL_PRESENT_VOLTAGE);
    s->temperature_c = *AT(DXL_PRESENT_TEMPERATURE);
    s->moving = (uint8_t)(*AT(DXL_MOVING) != 0);
    s->error = ans.error;
    s->shut_down = torque_limit == 0; /* left so: reported (SERVO_SHUTDOWN), never rewritten */
    if (!s->shut_down &&
        (torque_limit != s->torque_limit || (first == CHECK_FIRST && *AT(CHECK_FIRST) != 1))) {
        /* a restart (a dip of its 12 V: RAM back to its defaults, Torque Enable 0) or another
         * master changed it: set it up again at the next poll, goal included */
        s->configured = 0;
    }
#undef AT
    return 0;
}

/* The poll's end: the next servo to check, and the bus scan while one is missing */
static void poll_end(board_t *b, int missing)
{
    b->check_next = (uint8_t)((b->check_next + 1u) % 3u);
    if (missing) {
        scan(b);
    } else {
        b->stray_id = PROTO_NO_SERVO_ID;
    }
}

/* What STATUS shows from now: the servos as the poll just read them, the first `whole` of them
 * read one after another; a servo read after work aside shows unread (SERVO_TIMEOUT) */
static void show(board_t *b, uint8_t whole)
{
    for (uint8_t k = 0; k < 3; k++) {
        b->shown[k] = b->servo[k];
        if (k >= whole) {
            b->shown[k].answered = 0;
        }
    }
}

/* The whole poll in one pass (the boot's; the one after a SYNC_WRITE, so the STATUS that answers
 * a command already shows the motion, read after the write; a periodic one after one that was
 * not whole), again when a READ was sent again between its readings; a periodic poll under way
 * ends with it */
static void poll(board_t *b)
{
    int missing = 0;
    uint8_t whole = 0;
    b->polled_at = b->now;
    b->spoiled = 0;
    for (uint8_t attempt = 0; attempt < POLL_TRIES && whole < 3u && !missing; attempt++) {
        const uint8_t silent = set_up(b);
        missing = 0;
        for (uint8_t k = 0; k < 3; k++) {
            missing |= poll_servo(b, k, silent);
            if (k == 0) {
                b->aside = 0; /* from the first reading on */
            }
            if (!b->aside) {
                whole = (uint8_t)(k + 1u);
            }
        }
    }
    show(b, missing ? 3u : whole);
    poll_end(b, missing);
    b->polling = 0;
}

/* The periodic poll, one servo a main-loop pass: the loop takes the companion's bytes between
 * two reads, so a command waits for one servo's read (3.6 ms of bus at most), not for the whole
 * poll (9.4 ms) */
static void poll_step(board_t *b)
{
    if (!b->polling) {
        b->polling = 1;
        b->poll_next = 0;
        b->poll_missing = 0;
        b->polled_at = b->now;
        b->next_poll = b->now + b->cfg.poll_period_us;
        b->poll_silent = set_up(b);
    }
    do { /* a servo found silent has no read to wait for: the next in the same pass */
        b->poll_missing |= (uint8_t)poll_servo(b, b->poll_next, b->poll_silent);
        if (b->poll_next == 0u) {
            b->aside = 0; /* from the first reading on */
        }
    } while (++b->poll_next < 3u && (b->poll_silent >> b->poll_next) & 1u);
    if (b->poll_next == 3u) {
        b->polling = 0;
        /* not whole: STATUS shows the last whole poll still, and the next is read in one pass
         * (no frame comes between its readings: a stream of frames cannot keep STATUS old) */
        b->spoiled = b->aside && !b->poll_missing;
        if (!b->spoiled) {
            show(b, 3);
        }
        poll_end(b, b->poll_missing);
    }
}

/* One SYNC_WRITE of Goal Position + Moving Speed, then a poll so the STATUS that answers the
 * command already shows the motion. */
static void drive(board_t *b, const uint16_t goals[3], const uint16_t speeds[3])
{
    uint8_t p[2 + 3 * 5];
    p[0] = DXL_GOAL_POSITION;
    p[1] = 4;
    for (int k = 0; k < 3; k++) {
        uint8_t *row = p + 2 + 5 * k;
        row[0] = b->cfg.servo_id[k];
        put16(row + 1, goals[k]);
        put16(row + 3, speeds[k]);
        b->goals[k] = goals[k];
        b->speeds[k] = speeds[k];
    }
    b->have_goals = 1;
    dxl_broadcast(&b->port, DXL_SYNC_WRITE, p, sizeof p);
    poll(b);
    b->next_poll = b->now + b->cfg.poll_period_us;
}

static void park(board_t *b)
{
    uint16_t speeds[3] = {b->servo[0].speed_cap, b->servo[1].speed_cap, b->servo[2].speed_cap};
    drive(b, b->cfg.park, speeds);
}

/* ---------------------------------------------------------------- magnet */

static uint8_t target_of(uint8_t action) { return action == PROTO_GRAB ? PROTO_MAG_ON : PROTO_MAG_OFF; }

static void store_record(board_t *b)
{
    aside(b);
    record_store(&b->port, &b->record);
}

/* The copy of the EPM's duty counter brought up to `now`: the refill steps since the last. */
static void refill(board_t *b)
{
    while (b->epm_credit < (int32_t)b->cfg.epm_credit_full &&
           due(b->now, b->epm_refilled_at + b->cfg.epm_refill_us)) {
        b->epm_refilled_at += b->cfg.epm_refill_us;
        b->epm_credit += b->cfg.epm_refill;
    }
    if (b->epm_credit >= (int32_t)b->cfg.epm_credit_full) {
        b->epm_credit = b->cfg.epm_credit_full;
        b->epm_refilled_at = b->now; /* full: the next step counts from now */
    }
}

/* When the copy has refilled to the reserve (now when it has). */
static uint32_t credit_at(const board_t *b)
{
    int32_t short_by = (int32_t)b->cfg.epm_credit_reserve - b->epm_credit;
    if (short_by <= 0) {
        return b->now;
    }
    uint32_t steps = ((uint32_t)short_by + b->cfg.epm_refill - 1u) / b->cfg.epm_refill;
    return b->epm_refilled_at + steps * b->cfg.epm_refill_us;
}

/* Start a grab or release pulse now (the caller checked the credit). A magnet the board believes
 * at the target already is pulsed again: the EPM's own limiter or its button may have left it
 * elsewhere, and only a pulse re-asserts it. */
static void pulse(board_t *b, uint8_t target)
{
    int on = target == PROTO_MAG_ON;
    b->port.pwm_set_us(b->port.ctx, on ? b->cfg.epm_on_us : b->cfg.epm_off_us);
    b->epm_credit -= on ? b->cfg.epm_on_cost : b->cfg.epm_off_cost;
    b->pulsing = 1;
    b->pulse_end_at = b->now + b->cfg.epm_pulse_us;
    b->changing = 1;
    b->magnet_target = target;
    b->magnet = on ? PROTO_MAG_MAGNETISING : PROTO_MAG_DEMAGNETISING;
    b->magnet_done_at = b->now + (on ? b->cfg.epm_on_settle_us : b->cfg.epm_off_settle_us);
    b->record.changing = 1;
    store_record(b);
}

static void pulse_ended(board_t *b)
{
    b->pulsing = 0;
    b->port.pwm_set_us(b->port.ctx, b->cfg.epm_neutral_us);
}

static void magnet_settled(board_t *b)
{
    if (b->pulsing) {
        pulse_ended(b);
    }
    b->magnet = b->magnet_target;
    b->magnet_target = PROTO_MAG_UNKNOWN;
    b->changing = 0;
    b->record.magnet = b->magnet;
    b->record.changing = 0;
    store_record(b);
}

/* 0 (and refused BUSY) when action would reverse a change under way. */
static int magnet_ok(board_t *b, uint8_t action, uint16_t seq)
{
    if (action == PROTO_KEEP || !b->changing || target_of(action) == b->magnet_target) {
        return 1;
    }
    refuse(b, seq, PROTO_BUSY, 0);
    return 0;
}

/* Every servo answered, stopped, and stands within arrive_ticks of the last goal, as the last
 * whole poll shows it (what the companion sees when the magnet acts on arrival). */
static int arrived(const board_t *b)
{
    if (!b->have_goals) {
        return 0;
    }
    for (int k = 0; k < 3; k++) {
        const board_servo_t *s = &b->shown[k];
        int32_t off = (int32_t)s->position - (int32_t)b->goals[k];
        if (!s->answered || s->moving || off > b->cfg.arrive_ticks || -off > b->cfg.arrive_ticks) {
            return 0;
        }
    }
    return 1;
}

/* Whether the pending magnet action can start once the EPM's credit allows: not waiting for
 * the arm, and no change the other way under way (it waits for that to end). */
static int magnet_ready(const board_t *b)
{
    uint8_t action = b->pending_magnet;
    if (action == PROTO_KEEP || (b->pending_on_arrival && !arrived(b))) {
        return 0;
    }
    return !(b->changing && target_of(action) != b->magnet_target);
}

/* The pending magnet action (MAGNET at once, an ARM_COMMAND's on arrival): nothing while a change
 * to the same target runs (it is on the way), else a pulse once the EPM's credit allows it. */
static void magnet_try(board_t *b)
{
    if (!magnet_ready(b)) {
        return;
    }
    uint8_t target = target_of(b->pending_magnet);
    if (b->changing) {
        b->pending_magnet = PROTO_KEEP; /* the same target: on the way */
        return;
    }
    refill(b);
    if (b->epm_credit < (int32_t)b->cfg.epm_credit_reserve) {
        return; /* the EPM would ignore it: it waits (MAGNET_PENDING) */
    }
    b->pending_magnet = PROTO_KEEP;
    pulse(b, target);
}

static void set_pending_magnet(board_t *b, uint8_t action, int on_arrival)
{
    b->pending_magnet = action;
    b->pending_on_arrival = (uint8_t)on_arrival;
    magnet_try(b);
}

/* ---------------------------------------------------------------- commands */

static void taken(board_t *b, uint16_t seq)
{
    b->last_seq = seq;
    b->flags &= (uint16_t)~PROTO_LIMIT_REFUSED;
    b->counters.commands_taken++;
    send_status(b);
}

static void arm_command(board_t *b, const proto_command_t *c)
{
    if (b->flags & PROTO_PARKING) {
        refuse(b, c->seq, PROTO_BUSY, 0);
        return;
    }
    for (uint8_t k = 0; k < 3; k++) {
        if (c->goal[k] < b->cfg.limit_lo[k] || c->goal[k] > b->cfg.limit_hi[k]) {
            b->flags |= PROTO_LIMIT_REFUSED;
            refuse(b, c->seq, PROTO_OUTSIDE_LIMITS, (uint8_t)(k + 1));
            return;
        }
    }
    uint16_t speeds[3];
    for (int k = 0; k < 3; k++) {
        uint16_t lim = b->servo[k].speed_cap;
        speeds[k] = (c->speed[k] == 0 || c->speed[k] > lim) ? lim : c->speed[k];
    }
    drive(b, c->goal, speeds);
    /* KEEP replaces an earlier ARM_COMMAND's action (that move is superseded), never a MAGNET
     * frame's waiting for the EPM's budget: that one was asked for on its own */
    if (c->magnet != PROTO_KEEP || b->pending_on_arrival) {
        set_pending_magnet(b, c->magnet, 1);
    }
    taken(b, c->seq);
}

/* Torque and speed caps: nothing moves (the goals stay; a motion under way keeps its speed).
 * Refused BUSY during the boot park, and while a servo reports errors (writing Torque Limit
 * would end a servo's error shutdown and drive it again). */
static void limit_command(board_t *b, const proto_command_t *c)
{
    if (b->flags & PROTO_PARKING) {
        refuse(b, c->seq, PROTO_BUSY, 0);
        return;
    }
    for (uint8_t k = 0; k < 3; k++) {
        if (b->servo[k].error || b->servo[k].shut_down) {
            refuse(b, c->seq, PROTO_BUSY, (uint8_t)(k + 1));
            return;
        }
    }
    uint8_t p[2 + 3 * 3];
    p[0] = DXL_TORQUE_LIMIT;
    p[1] = 2;
    for (int k = 0; k < 3; k++) {
        board_servo_t *s = &b->servo[k];
        uint16_t lim = b->cfg.speed_limit[k];
        s->torque_limit = c->torque[k] == 0 ? (uint16_t)PROTO_FULL_TORQUE : c->torque[k];
        s->speed_cap = (c->speed[k] == 0 || c->speed[k] > lim) ? lim : c->speed[k];
        uint8_t *row = p + 2 + 3 * k;
        row[0] = b->cfg.servo_id[k];
        put16(row + 1, s->torque_limit);
    }
    aside(b);
    dxl_broadcast(&b->port, DXL_SYNC_WRITE, p, sizeof p);
    taken(b, c->seq);
}

static void handle(void *ctx, const proto_command_t *c)
{
    board_t *b = ctx;
    aside(b); /* its time in the loop comes between two of a poll's readings */
    if (c->reason == PROTO_BAD_CHECKSUM) {
        /* bytes that do not even name a command are line noise: counted, not answered */
        if (c->id >= PROTO_ARM_COMMAND && c->id <= PROTO_LIMIT) {
            refuse(b, PROTO_NO_SEQ, PROTO_BAD_CHECKSUM, 0);
        }
        return;
    }
    if (c->reason != PROTO_OK) {
        refuse(b, c->seq, c->reason, c->id);
        return;
    }
    if (c->id == PROTO_PING) {
        send_status(b);
        return;
    }
    if (c->id == PROTO_INFO_REQUEST) {
        send_info(b);
        return;
    }
    if (c->seq == b->last_seq) {
        /* a re-send of the command already taken: answer, change nothing */
        b->counters.resent++;
        send_status(b);
        return;
    }
    switch (c->id) {
    case PROTO_ARM_COMMAND:
        arm_command(b, c);
        break;
    case PROTO_LIMIT:
        limit_command(b, c);
        break;
    case PROTO_PARK:
        park(b);
        b->pending_magnet = PROTO_KEEP;
        taken(b, c->seq);
        break;
    default: /* PROTO_MAGNET */
        if (magnet_ok(b, c->magnet, c->seq)) {
            set_pending_magnet(b, c->magnet, 0);
            taken(b, c->seq);
        }
        break;
    }
}

/* ---------------------------------------------------------------- main loop */

void board_init(board_t *b, const board_config_t *cfg, const port_t *port, int brownout)
{
    memset(b, 0, sizeof *b);
    b->cfg = *cfg;
    b->port = *port;
    b->brownout = (uint8_t)(brownout != 0);
    b->last_seq = PROTO_NO_SEQ;
    b->magnet = PROTO_MAG_UNKNOWN;
    b->magnet_target = PROTO_MAG_UNKNOWN;
    b->stray_id = PROTO_NO_SERVO_ID;
    b->epm_credit = cfg->epm_credit_full; /* the EPM's counter is full from its power-on */
    for (int k = 0; k < 3; k++) {
        b->servo[k].position = PROTO_NO_POSITION;
        b->servo[k].torque_limit = PROTO_FULL_TORQUE;
        b->servo[k].speed_cap = cfg->speed_limit[k];
    }
    proto_decoder_init(&b->rx);
}

void board_boot(board_t *b, uint32_t now)
{
    b->now = now;
    (void)record_load(&b->port, &b->record);
    b->record.boot_count++;
    store_record(b);
    b->port.pwm_set_us(b->port.ctx, b->cfg.epm_neutral_us);
    b->magnet = b->record.changing ? PROTO_MAG_UNKNOWN : b->record.magnet;
    if (b->brownout) {
        b->flags |= PROTO_BROWNOUT_RESET;
    }
    b->booted = 1;
    b->epm_refilled_at = now;
    poll(b);
    park(b);
    b->flags |= PROTO_PARKING;
    b->parking_until = now + b->cfg.park_timeout_us;
    b->next_status = now;
}

/* The boot park ends when every servo stands at its park goal, or on its timeout (a servo that
 * stays silent or blocked): a servo set up late is parked too before PARKING clears. */
static int parking_done(const board_t *b) { return due(b->now, b->parking_until) || arrived(b); }

void board_step(board_t *b, uint32_t now, const uint8_t *rx, size_t n, uint16_t tx_backlog)
{
    if (!b->booted) {
        board_boot(b, now);
    }
    b->now = now;
    for (size_t i = 0; i < n; i++) {
        proto_feed(&b->rx, rx[i], handle, b);
    }
    if (b->pulsing && due(now, b->pulse_end_at)) {
        pulse_ended(b);
    }
    if (b->changing && due(now, b->magnet_done_at)) {
        magnet_settled(b);
    }
    if (!b->polling && b->spoiled && due(now, b->next_poll)) {
        poll(b);
        b->next_poll = now + b->cfg.poll_period_us;
    } else if (b->polling || due(now, b->next_poll)) {
        poll_step(b);
    }
    magnet_try(b);
    if ((b->flags & PROTO_PARKING) && parking_done(b)) {
        b->flags &= (uint16_t)~PROTO_PARKING;
    }
    if (!b->polling && due(now, b->next_status)) { /* after the poll: the freshest */
        /* keep the rate's phase; a loop late by a whole period starts a new one (no burst) */
        uint32_t next = b->next_status + b->cfg.status_period_us;
        b->next_status = due(now, next) ? now + b->cfg.status_period_us : next;
        if (tx_backlog + b->tx_len + PROTO_STATUS_FRAME <= BOARD_TX_RING) {
            send_status(b);
        } else {
            b->counters.statuses_skipped++;
        }
    }
}

uint32_t board_next_deadline(const board_t *b)
{
    if (b->polling) {
        return b->now; /* the poll's next servo, at once */
    }
    uint32_t t = earlier(b->next_status, b->next_poll);
    if (b->pulsing) {
        t = earlier(t, b->pulse_end_at);
    }
    if (b->changing) {
        t = earlier(t, b->magnet_done_at);
    }
    if (magnet_ready(b) && !b->changing) {
        t = earlier(t, credit_at(b)); /* a magnet action waiting for the EPM's credit */
    }
    return t;
}

int board_watchdog_ok(const board_t *b, uint32_t now)
{
    return b->booted && (uint32_t)(now - b->polled_at) <= b->cfg.watchdog_us;
}
