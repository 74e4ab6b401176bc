/*
 * wncs_node.c -- controller, plant and wired node steps, setpoint sources. See wncs_node.h.
 */
#include "wncs_node.h"

/* ================================================================== units */

/* The unit helpers read the encoder scale, the signal format and the duty split from the generated
   project's compile-time constants (wncs_consts.h) when it has them: shifts by constants. */
#if defined(WNCS_K_RPC)
#  define NODE_RPC ((wncs_coef_t)WNCS_K_RPC)
#  define NODE_RPC_SHIFT ((uint8_t)(WNCS_K_RPC_FRAC - WNCS_K_SIG_FRAC))
#  define NODE_SIG_FRAC WNCS_K_SIG_FRAC
#  define NODE_PWM_FULL WNCS_K_PWM_FULL
#else
#  define NODE_RPC (c->rpc)
#  define NODE_RPC_SHIFT ((uint8_t)(c->rpc_frac - c->sig_frac))
#  define NODE_SIG_FRAC (c->sig_frac)
#  define NODE_PWM_FULL (c->pwm_full)
#endif
#if defined(WNCS_K_DUTY_Q12_M)
#  define NODE_Q12_A WNCS_K_DUTY_Q12_A
#  define NODE_Q12_B WNCS_K_DUTY_Q12_B
#  define NODE_Q12_M WNCS_K_DUTY_Q12_M
#else
#  define NODE_Q12_A (c->duty_q12_a)
#  define NODE_Q12_B (c->duty_q12_b)
#  define NODE_Q12_M (c->duty_q12_m)
#endif

/* rps per count a whole multiple of 2^(rpc_frac - sig_frac) (the thesis motor: 20480 / 2^8 = 80): the
   rounding shift of counts * rpc is exact, so the speed is counts * (rpc >> shift), saturating where
   that product passes WNCS_SIG_MAX (the same integers and the same saturation event as the general
   form; tests/firmware/test_node_c.py checks every count). The generator decides and proves it
   (wncs.firmware.fixeddesign.speed_whole_multiple, WNCS_K_RPC_WHOLE in wncs_consts.h). */
#if defined(WNCS_K_RPC_WHOLE) && WNCS_WORD_BITS == 16
#  define NODE_RPC_WHOLE ((uint16_t)(WNCS_K_RPC_WHOLE))
#endif

wncs_sig_t wncs_speed_from_counts(const wncs_node_config_t *c, uint16_t counts)
{
#if WNCS_WORD_BITS == 16
    uint16_t u = counts > (uint16_t)WNCS_SIG_MAX ? (uint16_t)WNCS_SIG_MAX : counts;
#  if defined(NODE_RPC_WHOLE)
    (void)c;
    if (u > (uint16_t)(WNCS_SIG_MAX / NODE_RPC_WHOLE)) {
        wncs_sat_note();
        return WNCS_SIG_MAX;
    }
    return (wncs_sig_t)(uint16_t)(u * NODE_RPC_WHOLE);
#  else
    wncs_acc_t n = (wncs_acc_t)u;
#  endif
#else
    wncs_acc_t n = (wncs_acc_t)counts;
#endif
#if !defined(NODE_RPC_WHOLE)
    (void)c;
    return wncs_sig_from_acc(wncs_mul(NODE_RPC, (wncs_sig_t)n), NODE_RPC_SHIFT);
#endif
}

uint16_t wncs_duty_q12(const wncs_node_config_t *c, int16_t duty)
{
    if (duty <= 0) {
        return 0u;
    }
    if ((uint16_t)duty >= NODE_PWM_FULL) {
        return c->duty_q12_max;
    }
#if WNCS_WORD_BITS == 16
    if (NODE_Q12_M != 0u) {
        /* = (duty * Q12_MAX + FULL/2) / FULL without a division: Q12_MAX = a FULL + b and (x) / FULL =
           (x * m) >> 16 for x = b duty + FULL/2, checked by the generator for every duty (a 16x16->32
           product and a shift by a constant) */
        return (uint16_t)(NODE_Q12_A * (uint16_t)duty
                          + (uint16_t)(((uint32_t)(uint16_t)(NODE_Q12_B * (uint16_t)duty + NODE_PWM_FULL / 2u)
                                        * (uint16_t)NODE_Q12_M) >> 16));
    }
#endif
    return (uint16_t)(((uint32_t)duty * c->duty_q12_max + c->pwm_full / 2u) / c->pwm_full);
}

int32_t wncs_crps(const wncs_node_config_t *c, wncs_sig_t v)
{
    (void)c;
    return (int32_t)wncs_acc_rshift_round((wncs_acc_t)v * 100, NODE_SIG_FRAC);
}

/* ================================================================== setpoint */

/* Kept out of line: the rare path of a hot function (its registers are not saved on the common path). */
#if defined(__GNUC__)
#  define NODE_NOINLINE __attribute__((noinline))
#else
#  define NODE_NOINLINE
#endif

uint32_t wncs_urem32(uint32_t x, uint32_t period)
{
    uint32_t m = period;
    uint8_t k = 0u;
    if (x < period) {
        return x;
    }
    while (m <= (x >> 1)) { /* largest period * 2^k <= x (no overflow: 2 m <= x) */
        m <<= 1;
        k++;
    }
    for (;;) {
        if (x >= m) {
            x -= m;
        }
        if (k == 0u) {
            return x;
        }
        m >>= 1;
        k--;
    }
}

void wncs_setpoint_init(wncs_setpoint_t *s, const wncs_node_config_t *c, uint32_t t0_ms)
{
    uint32_t last = c->profile_ms[c->profile_len - 1u];
    uint32_t prev = c->profile_len > 1u ? c->profile_ms[c->profile_len - 2u] : 0u;
    /* the last step lasts as long as the one before it (or its own start time), then it repeats */
    s->period_ms = last + (last - prev) + 1u;
    s->t0_ms = t0_ms;
    s->base_ms = 0u;
    s->win_len = 0u; /* empty: the first call finds the step */
    s->pot_sp = 0;
    s->serial_acc = -1;
    s->serial_sp = 0;
}

void wncs_setpoint_pot(wncs_setpoint_t *s, const wncs_node_config_t *c, uint16_t q10)
{
    /* 0..1023 -> 0..pot_full, rounded (one division per reading, outside wncs_setpoint_at) */
    s->pot_sp = (wncs_sig_t)(((wncs_acc_t)q10 * c->pot_full + 511) / 1023);
}

void wncs_setpoint_serial(wncs_setpoint_t *s, const wncs_node_config_t *c, int ch)
{
    if (ch == 'S') {
        s->serial_acc = 0;
    } else if (ch >= '0' && ch <= '9' && s->serial_acc >= 0 && s->serial_acc < 100000) {
        s->serial_acc = s->serial_acc * 10 + (ch - '0');
    } else if ((ch == '\n' || ch == '\r') && s->serial_acc >= 0) {
        /* min(acc 2^sig_frac, pot_full), compared before the shift: up to 999999 whole rps would not
           fit the accumulator shifted (16-bit words: 2^20 << 14) */
        s->serial_sp = (s->serial_acc > (int32_t)(c->pot_full >> c->sig_frac))
                           ? c->pot_full : (wncs_sig_t)((wncs_acc_t)s->serial_acc << c->sig_frac);
        s->serial_acc = -1;
    } else {
        s->serial_acc = -1;
    }
}

/*
 * The programmed profile, repeated: t = (now - t0) mod period (32-bit unsigned, as millis()), from
 * profile_ms[i] on the setpoint is profile_sig[i]. Division-free and, on most calls, one compare: the
 * step found last time is kept as a window of millis(), [win_ms, win_ms + win_len), over which the
 * setpoint is win_sp; a time inside it returns win_sp at once (a step lasts many frames). Outside it the
 * step is found again: the offset of the current repetition from t0 (base, a multiple of the period) is
 * kept, so between calls less than a period apart t is d - base less at most one period: one compare,
 * at most one subtraction; a longer gap (an outage), or d below base (the millis() wrap), takes
 * wncs_urem32's shift-and-subtract. Either way t equals d % period exactly, for any sequence of times;
 * the window is the part of that step's repetition that d = now - t0 reaches without wrapping, so every
 * time inside it has the same d % period step (tests/firmware/test_node_c.py: against the % formula).
 */
static NODE_NOINLINE wncs_sig_t setpoint_find(wncs_setpoint_t *s, const wncs_node_config_t *c, uint32_t now_ms)
{
    uint32_t d, t, lo, hi;
    uint8_t next;
    wncs_sig_t sp;
    if (c->setpoint_source == WNCS_SETPOINT_POT) {
        return s->pot_sp;
    }
    if (c->setpoint_source == WNCS_SETPOINT_SERIAL) {
        return s->serial_sp;
    }
    d = now_ms - s->t0_ms;
    t = d - s->base_ms;
    if (d < s->base_ms || t >= s->period_ms) {
        if (d >= s->base_ms && t - s->period_ms < s->period_ms) {
            t -= s->period_ms; /* the next repetition has begun */
        } else {
            t = wncs_urem32(d, s->period_ms);
        }
        s->base_ms = d - t;
    }
    next = 0u; /* the first step starting after t (a few steps: a refresh of the window only) */
    while (next < c->profile_len && t >= c->profile_ms[next]) {
        next++;
    }
    /* the step holding t: [lo, hi) of the repetition (profile_ms increases; the last step ends with the
       period; before the first step the setpoint is 0) */
    hi = next < c->profile_len ? c->profile_ms[next] : s->period_ms;
    lo = 0u;
    sp = 0;
    if (next != 0u) {
        lo = c->profile_ms[next - 1u];
        sp = c->profile_sig[next - 1u];
    }
    hi -= lo;                /* the step's length (> t - lo >= 0) */
    lo += s->base_ms;        /* its start, as d = now - t0 */
    if ((uint32_t)(lo + hi) < lo) {
        hi = 0u - lo; /* d wraps to 0 before the step ends (carry), and the profile restarts there */
    }
    s->win_ms = s->t0_ms + lo;
    s->win_len = hi;
    s->win_sp = sp;
    return sp;
}

wncs_sig_t wncs_setpoint_at(wncs_setpoint_t *s, const wncs_node_config_t *c, uint32_t now_ms)
{
    if (c->setpoint_source == WNCS_SETPOINT_PROFILE && (uint32_t)(now_ms - s->win_ms) < s->win_len) {
        return s->win_sp; /* the step of the last call */
    }
    return setpoint_find(s, c, now_ms); /* out of line: the other sources, and once per step of the profile */
}

/* ================================================================== controller node */

/* 1 if the configuration agrees with the generated project's compile-time constants (or there are none). */
static int node_consts_ok(const wncs_node_config_t *c)
{
#if defined(WNCS_K_RPC)
    if (c->rpc != WNCS_K_RPC || c->rpc_frac != WNCS_K_RPC_FRAC || c->sig_frac != WNCS_K_SIG_FRAC
        || c->pwm_full != WNCS_K_PWM_FULL) {
        return 0;
    }
#endif
#if defined(WNCS_K_DUTY_Q12_M)
    if (c->duty_q12_a != WNCS_K_DUTY_Q12_A || c->duty_q12_b != WNCS_K_DUTY_Q12_B || c->duty_q12_m != WNCS_K_DUTY_Q12_M) {
        return 0;
    }
#endif
    (void)c;
    return 1;
}

int wncs_ctrl_init(wncs_ctrl_t *n, const wncs_node_config_t *c, wncs_smith_t *smith, uint32_t now_ms)
{
    int rc = node_consts_ok(c) ? 0 : -1;
    wncs_parser_init(&n->parser); /* (authenticated link: no frame is accepted before wncs_ctrl_set_key) */
    if (c->pi == 0 || wncs_pi_init(&n->pi, c->pi) != 0) {
        rc = -1;
    }
    wncs_rtt_init(&n->rtt, c->ts_ms, c->rtt_max_ms);
    n->smith = c->smith != 0 ? smith : 0;
    if (c->smith != 0 && (smith == 0 || wncs_smith_init(smith, c->smith) != 0)) {
        rc = -1;
    }
    wncs_setpoint_init(&n->setpoint, c, now_ms);
    n->last_rx_ms = 0u;
    n->expect_ms = 0u;
    n->duty = 0;
    n->seq = 0u;
    n->last_sample = 0u;
    n->have_sample = 0u;
    n->link_up = 0u;
    n->plant_stopped = 0u;
    n->plant_fault = 0u;
    n->plant_boot = 0u;
    return rc;
}

#if WNCS_LINK_TAG_LEN
static uint32_t node_le32(const uint8_t *p)
{
    return (uint32_t)p[0] | ((uint32_t)p[1] << 8) | ((uint32_t)p[2] << 16) | ((uint32_t)p[3] << 24);
}

/* The controller's check of a frame with a good CRC (the parser's auth hook): a sensor frame's tag, then
   its index against the window of its session: 1..127 samples past the last one accepted while the link
   is up, any later sample after an outage (the plant went on counting). A session other than the one
   followed is the plant's new boot if its frame says BOOT or the link is down; while the link is up with
   frames of the session followed it is a recording of an earlier boot, refused (it could only feed the
   loop old data). */
static uint8_t ctrl_auth(void *ctx, uint8_t id, const uint8_t *frame)
{
    wncs_ctrl_t *n = (wncs_ctrl_t *)ctx;
    uint32_t session, index, d;
    if (id != WNCS_MSG_SENSOR) {
        return WNCS_AUTH_OK; /* not for the controller: parsed, then ignored */
    }
    if (!wncs_tag_ok_sensor(frame, n->key)) {
        return WNCS_AUTH_FORGED;
    }
    session = node_le32(&frame[WNCS_SENSOR_OFF_SESSION]);
    index = node_le32(&frame[WNCS_SENSOR_OFF_INDEX]);
    if (n->have_session && session == n->session) {
        d = index - n->rx_index;
        if (d == 0u) {
            return WNCS_AUTH_DUPLICATE;
        }
        if (d > (n->link_up ? 127u : 0x7FFFFFFFu)) {
            return WNCS_AUTH_STALE; /* behind the last one accepted (a replay), or too far ahead for a live link */
        }
    } else if (n->have_session && n->link_up && (frame[WNCS_SENSOR_OFF_STATUS] & WNCS_STATUS_BOOT) == 0u) {
        return WNCS_AUTH_STALE;
    }
    n->session = session;
    n->have_session = 1u;
    n->rx_index = index;
    return WNCS_AUTH_OK;
}

static void ctrl_parser_init(wncs_ctrl_t *n)
{
    wncs_parser_init(&n->parser);
    wncs_parser_set_auth(&n->parser, ctrl_auth, n);
}

void wncs_ctrl_set_key(wncs_ctrl_t *n, const wncs_auth_key_t *key)
{
    n->key = key;
    n->session = 0u;
    n->rx_index = 0u;
    n->ans_index = 0u;
    n->have_session = 0u;
    ctrl_parser_init(n);
}
#  define CTRL_PARSER_INIT(n) ctrl_parser_init(n)
#else
#  define CTRL_PARSER_INIT(n) wncs_parser_init(&(n)->parser)
#endif

uint8_t wncs_ctrl_rx(wncs_ctrl_t *n, uint8_t b)
{
    return (uint8_t)(wncs_parser_feed(&n->parser, b) == WNCS_MSG_SENSOR);
}

/* PI and predictor from rest. Also while the plant reports STOPPED: it applies duty 0 whatever the
   controller sends until an answer gets through, so the PI must not wind up and the model is held at
   rest (not driven by duties that are not applied); it starts from rest, as the motor, when the plant
   applies control again. */
static NODE_NOINLINE void ctrl_rest(wncs_ctrl_t *n)
{
    wncs_pi_reset(&n->pi);
    if (n->smith != 0) {
        wncs_smith_reset(n->smith);
    }
}

/* The control frame answering `sample` (sent at once) with n->duty: the PI's new duty (a measured
   sample) or the duty in use again (out->held: a predicted sample or a burst's frame; see
   wncs_ctrl_on_time). The setpoint and the PI run in the callers, before it: inline on the sensor path,
   so this shared tail (out of line: two callers) keeps few values live across its calls and its
   prologue saves few registers (with the PI's 32-bit arithmetic inside it would save 17). */
static void ctrl_step(wncs_ctrl_t *n, const wncs_node_config_t *c, uint8_t sample, uint32_t index, uint32_t now_ms,
                      wncs_ctrl_out_t *out)
{
    wncs_control_t cf;
    n->last_sample = sample;
    n->have_sample = 1u;
    out->duty = n->duty;
    out->sample = sample;
    n->seq = (uint8_t)(n->seq + 1u);
    /* the RTT stamp and the model's input first (independent state), then the frame from n's fields:
       few values stay live across calls (the prologue saves fewer registers) */
    WNCS_LAW_MARK(on);
    wncs_rtt_on_send(&n->rtt, n->seq, now_ms);
    WNCS_LAW_MARK(off);
    if (n->smith != 0) {
        WNCS_LAW_MARK(on);
        wncs_smith_sent(n->smith, n->duty);
        WNCS_LAW_MARK(off);
    }
    cf.seq = n->seq;
    cf.answer = n->last_sample; /* protocol v2: the plant applies only answers to its recent samples */
    cf.duty = wncs_duty_q12(c, n->duty);
#if WNCS_LINK_TAG_LEN
    n->ans_index = index;
    out->frame_len = wncs_encode_control(&cf, n->key, n->session, index, out->frame); /* good for that sample only */
#else
    (void)index;
    out->frame_len = wncs_encode_control(&cf, out->frame);
#endif
}

void wncs_ctrl_on_sensor(wncs_ctrl_t *n, const wncs_node_config_t *c, const wncs_sensor_t *m, uint32_t now_ms,
                         wncs_ctrl_out_t *out)
{
    uint8_t stopped = (uint8_t)((m->status & WNCS_STATUS_STOPPED) != 0u);
    uint8_t ahead = (uint8_t)(m->sample - n->last_sample); /* samples after the last one handled */
    wncs_smith_t *sm = n->smith;
    wncs_sig_t y = wncs_speed_from_counts(c, m->counts), y_fb = y, r;
    uint16_t tau;
    uint8_t held;
    out->restarted = 0u;
    out->predicted = 0u;
    n->plant_fault = wncs_status_fault(m->status);
    out->fault = n->plant_fault;
    if ((m->status & WNCS_STATUS_BOOT) != 0u && !n->plant_boot) {
        n->link_up = 0u; /* the plant was reset: its samples count from 0 again; the loop restarts from rest */
    }
    n->plant_boot = (uint8_t)((m->status & WNCS_STATUS_BOOT) != 0u);
    out->y = y; /* (held, y_fb, tau_ms, r, duty, sample and frame_len: once each, on either path below) */
    /* RTT estimator (thesis 4.2-4.3, eq. 4.2): a new echo is a measurement (every frame, a late one too),
       none a vacant sample; a saturated hold is no measurement */
    WNCS_LAW_MARK(on);
    if (m->hold_ms < WNCS_HOLD_SATURATED_MS) {
        (void)wncs_rtt_on_recv(&n->rtt, m->echo, now_ms, m->hold_ms);
    }
    WNCS_LAW_MARK(off);
    if ((uint8_t)(ahead - 1u) >= 0x7Fu && n->link_up && n->have_sample) {
        /* not one of the next 127 samples (ahead 0 or >= 0x80: one compare on the usual path) */
        if (ahead != 0u && ahead <= 0xF0u) {
            /* 16 or more samples behind the last one handled: more than were ever predicted (a plant that
               restarted within the failsafe time). Measure again from here. */
            n->last_sample = (uint8_t)(m->sample - 1u);
            ahead = 1u;
        } else {
            /* the frame of a sample already handled: it was overdue and predicted. The loop does not step
               again (the model has stepped over the sample with the duty the plant was given for it, the
               answer is out); its echo is still an RTT measurement, and the frames come later than the
               deadlines assumed (the uplink delay grew): the next one is due (behind + 1) Ts after this
               one, so the predictions do not run ahead of the samples. */
            uint8_t k = (uint8_t)(0u - ahead + 1u); /* behind + 1: 1..16 */
            uint16_t ts = c->ts_ms;
            uint16_t due = (uint16_t)now_ms; /* + k Ts without a multiply */
            n->last_rx_ms = now_ms;
            out->held = 0u;
            out->frame_len = 0u; /* nothing to send */
            out->sample = m->sample;
            out->y_fb = y;
            out->tau_ms = n->rtt.estimate_ms;
            out->r = 0;
            out->duty = n->duty;
            do {
                due = (uint16_t)(due + ts); /* k <= 16 additions: a rare path, kept small */
            } while (--k != 0u);
            n->expect_ms = due;
            return;
        }
    }
    /* restart rules */
    if (!n->link_up || (stopped && !n->plant_stopped)) {
        ctrl_rest(n); /* link back, or the plant has just stopped the motor: start from rest */
        n->have_sample = 0u;
        out->restarted = 1u;
    } else if (stopped) {
        ctrl_rest(n); /* the motor stays stopped (e.g. only the downlink is down): held at rest */
    }
    /* a frame less than Ts/4 after the previous one: one of a burst released after a hold (jitter never
       brings two frames of consecutive samples that close). "Message rejection" (thesis 4.2): its
       measurement is taken (the model steps), the PI waits for the newest sample, the answer repeats
       the duty in use (the plant applies the newest answer its freshness gate accepts). */
    held = 0u;
#if WNCS_WORD_BITS == 16
    if (n->have_sample && ahead == 1u
        && (uint16_t)((uint16_t)now_ms - (uint16_t)n->last_rx_ms) < (uint16_t)(c->ts_ms >> 2)) {
        /* the low 16 bits first (a frame Ts after the last one fails there), then the whole gap */
        held = (uint8_t)((uint32_t)(now_ms - n->last_rx_ms) < (uint32_t)(c->ts_ms >> 2));
    }
#else
    held = (uint8_t)(n->have_sample && ahead == 1u && (uint32_t)(now_ms - n->last_rx_ms) < (uint32_t)(c->ts_ms >> 2));
#endif
    out->held = held;
    n->plant_stopped = stopped;
    n->link_up = 1u;
    n->last_rx_ms = now_ms;
    WNCS_LAW_MARK(on); /* (after the burst test and the node's stores, which are no part of the law: from the RTT
                          sample to the end of the predictor's block) */
    tau = held ? n->rtt.estimate_ms : wncs_rtt_sample(&n->rtt, now_ms);
    /* Smith predictor: y_fb = y + yhat - yhat_d */
    if (sm != 0) {
        if (ahead > 1u && n->have_sample) {
            /* samples neither received nor predicted (loop() was not called in time): the plant held the
               last duty, so the model steps on with it */
            uint8_t lost = (uint8_t)(ahead - 1u);
            if (lost > WNCS_LOST_FRAMES_MAX) {
                lost = WNCS_LOST_FRAMES_MAX; /* the parser rejects stale frames; bound the catch-up anyway */
            }
            while (lost-- > 0u) {
                (void)wncs_smith_feedback(sm, 0);
            }
        }
        if (c->adaptive) {
            /* from the first frame on: before the first echo, vacant sampling makes the estimate the
               time since the first control frame, a lower bound of the round trip that grows towards it */
            wncs_smith_set_tau(sm, tau);
        }
        y_fb = wncs_smith_feedback(sm, y);
    }
    WNCS_LAW_MARK(off);
    out->tau_ms = tau;
    out->y_fb = y_fb;
    r = wncs_setpoint_at(&n->setpoint, c, now_ms);
    out->r = r;
    if (!held) {
        n->expect_ms = (uint16_t)(now_ms + c->ts_ms); /* (a burst keeps the deadline of its first frame) */
        WNCS_LAW_MARK(on);
        n->duty = wncs_pi_step(&n->pi, r, y_fb); /* PI position algorithm (eq. 2.70) */
        WNCS_LAW_MARK(off);
    }
#if WNCS_LINK_TAG_LEN
    ctrl_step(n, c, m->sample, m->index, now_ms, out);
#else
    ctrl_step(n, c, m->sample, 0u, now_ms, out);
#endif
}

/*
 * A sensor frame overdue: sample last_sample + 1 was sent Ts after the last one, so its frame was
 * expected Ts after the last arrival (expect_ms, the low 16 bits of millis()); a margin later it is
 * taken as lost (a later frame of it is a late frame, see wncs_ctrl_on_sensor). The margin is RTT/16
 * (the RTT estimate), at least overdue_ms (link.overdue_s, default Ts/2) and below Ts: on a relayed
 * link the uplink delay's jitter grows with the delay (thesis fig. 4.7), and frames predicted for
 * jitter alone cost a PI step each (measured, relay, 20 % loss, seeds 0..9: IAE ratio 1.15-1.31 with
 * it, 1.13-1.33 with Ts/2 alone; the p2p link's 80 ms give 5 ms, so Ts/2 there).
 * The model steps over the sample (out->y = yhat_d, its prediction of the measurement; out->y_fb = yhat)
 * and the answer repeats the duty in use: the plant applies the same duty whether this frame arrives or
 * not, so the model (stepped with that duty) stays consistent with what the plant applies through
 * downlink loss too, and the PI integrates measured errors only. Running the PI on the prediction
 * (y_fb = yhat + the last model error) measured worse in the emulator (IAE ratio, adaptive Smith DFR,
 * 20 s, seeds 0..3: relay 20 % loss 1.28-1.38 against 1.19-1.29, p2p 50 % loss 1.21-1.48 against
 * 1.12-1.43): the held duty does not act on the prediction's error (the DFR delay's transient mismatch).
 * Either way the answer keeps the plant's failsafe from stopping the motor while only the uplink
 * loses frames. With the plant STOPPED the model stays at rest. The RTT estimator is not sampled: the
 * sensor frame is what was lost, not a reply (vacant sampling would grow the estimate by Ts per lost
 * sensor frame).
 */
uint8_t wncs_ctrl_on_time(wncs_ctrl_t *n, const wncs_node_config_t *c, uint32_t now_ms, wncs_ctrl_out_t *out)
{
    uint16_t margin = (uint16_t)(n->rtt.estimate_ms >> 4); /* RTT / 16, within [overdue_ms, Ts - 1] */
    if (margin < c->overdue_ms) {
        margin = c->overdue_ms;
    }
    if (margin >= c->ts_ms) {
        margin = (uint16_t)(c->ts_ms - 1u);
    }
    if (!n->link_up || !n->have_sample || (int16_t)(uint16_t)((uint16_t)now_ms - n->expect_ms) < (int16_t)margin) {
        return 0u;
    }
    n->expect_ms = (uint16_t)(n->expect_ms + c->ts_ms); /* the next sample's frame: Ts later on the same grid */
    out->restarted = 0u;
    out->predicted = 1u;
    out->held = 1u;
    out->fault = n->plant_fault;
    out->tau_ms = n->rtt.estimate_ms;
    out->y = 0;
    out->y_fb = 0;
    if (n->plant_stopped) {
        ctrl_rest(n);
    }
    WNCS_LAW_MARK(on);
    if (n->smith != 0) {
        if (c->adaptive) {
            wncs_smith_set_tau(n->smith, out->tau_ms);
        }
        (void)wncs_smith_feedback(n->smith, 0);
        out->y = n->smith->yhat_d;
        out->y_fb = n->smith->yhat;
    }
    WNCS_LAW_MARK(off);
    out->r = setpoint_find(&n->setpoint, c, now_ms); /* the same value as wncs_setpoint_at (the window not
                                                         checked: one copy of the check, on the frame path) */
#if WNCS_LINK_TAG_LEN
    ctrl_step(n, c, (uint8_t)(n->last_sample + 1u), n->ans_index + 1u, now_ms, out);
#else
    ctrl_step(n, c, (uint8_t)(n->last_sample + 1u), 0u, now_ms, out);
#endif
    return 1u;
}

uint8_t wncs_ctrl_on_loop(wncs_ctrl_t *n, const wncs_node_config_t *c, uint32_t now_ms)
{
    if (n->link_up && (uint32_t)(now_ms - n->last_rx_ms) > (uint32_t)c->missed_frames_stop * c->ts_ms) {
        n->link_up = 0u;              /* outage: restart the loop when frames come back */
        CTRL_PARSER_INIT(n);          /* a rebooted plant restarts its sample counter: do not reject it as stale */
    }
    return n->link_up;
}

/* ================================================================== plant node */

#if WNCS_LINK_TAG_LEN
/* The plant's check of a frame with a good CRC (the parser's auth hook): a control frame's tag must be that
   of the sample it answers, this boot's session and that sample's 32-bit index (the freshness gate maps
   the answer byte to it; a sample not sent or too old cannot be answered at all). Whether it is newer
   than the last answer applied is the gate's, when the frame is applied. */
static uint8_t plant_auth(void *ctx, uint8_t id, const uint8_t *frame)
{
    wncs_plant_t *p = (wncs_plant_t *)ctx;
    uint32_t k = 0u;
    uint8_t v;
    if (id != WNCS_MSG_CONTROL) {
        return WNCS_AUTH_OK; /* not for the plant: parsed, then ignored */
    }
    v = wncs_fresh_find(&p->fresh, frame[WNCS_CONTROL_OFF_ANSWER], &k);
    if (v == WNCS_FRESH_UNSENT || v == WNCS_FRESH_TOO_OLD) {
        return WNCS_AUTH_STALE;
    }
    return wncs_tag_ok_control(frame, p->key, p->session, k) ? (uint8_t)WNCS_AUTH_OK : (uint8_t)WNCS_AUTH_FORGED;
}

static void plant_parser_init(wncs_plant_t *p)
{
    wncs_parser_init(&p->parser);
    wncs_parser_set_auth(&p->parser, plant_auth, p);
}

void wncs_plant_set_key(wncs_plant_t *p, const wncs_auth_key_t *key, uint32_t session)
{
    p->key = key;
    p->session = session;
    plant_parser_init(p);
}
#  define PLANT_PARSER_INIT(p) plant_parser_init(p)
#else
#  define PLANT_PARSER_INIT(p) wncs_parser_init(&(p)->parser)
#endif

int wncs_plant_init(wncs_plant_t *p, const wncs_node_config_t *c)
{
    wncs_parser_init(&p->parser); /* (authenticated link: no frame is accepted before wncs_plant_set_key) */
    wncs_fresh_init(&p->fresh, c->answer_max_age);
    p->refused = 0u;
    p->applied_ms = 0u;
    p->bad_seen = 0u;
    p->duty_q12 = 0u;
    p->echo = 0u;
    p->missed = 255u;
    p->stopped = 0u;
    p->controlled = 0u;
    p->booting = WNCS_BOOT_FRAMES;
    p->clamped = 0u;
    wncs_guard_init(&p->guard);
    if (!node_consts_ok(c)) {
        wncs_plant_fault(p, WNCS_FAULT_INIT); /* a build whose constants are not its configuration's */
        return -1;
    }
    return 0;
}

void wncs_plant_fault(wncs_plant_t *p, uint8_t fault)
{
    wncs_guard_latch(&p->guard, fault);
    p->duty_q12 = 0u;
    p->stopped = 1u;
}

void wncs_plant_on_control(wncs_plant_t *p, const wncs_node_config_t *c, const wncs_control_t *m, uint32_t now_ms)
{
    p->duty_q12 = m->duty;
    p->clamped = 0u;
    if (p->duty_q12 > c->duty_q12_max) {
        p->duty_q12 = c->duty_q12_max;
        p->clamped = 1u;
    }
    p->echo = m->seq;
    p->applied_ms = now_ms;
    p->missed = 0u;
    p->stopped = 0u;
    p->controlled = 1u;
}

uint8_t wncs_plant_rx(wncs_plant_t *p, const wncs_node_config_t *c, uint8_t b, uint32_t now_ms)
{
    if (p->guard.fault != WNCS_FAULT_NONE) {
        (void)wncs_parser_feed(&p->parser, b); /* counted, never applied: a latched fault waits for a reset */
        return 0u;
    }
    if (p->stopped) {
        /* stopped, the answer gate alone decides: a controller that rebooted (seq restarted) while old
           frames were replayed must not be locked out by the sequence window */
        wncs_parser_forget(&p->parser, WNCS_MSG_CONTROL);
    }
    if (wncs_parser_feed(&p->parser, b) != WNCS_MSG_CONTROL) {
        return 0u;
    }
    if (!wncs_fresh_accept(&p->fresh, p->parser.msg.control.answer)) {
        p->refused++; /* answers an old sample (held back, duplicated, replayed): never actuate on it */
        return 0u;
    }
    wncs_plant_on_control(p, c, &p->parser.msg.control, now_ms);
    return 1u;
}

void wncs_plant_on_tick(wncs_plant_t *p, const wncs_node_config_t *c, uint16_t counts, uint32_t now_ms,
                        wncs_plant_out_t *out)
{
    uint32_t held = now_ms - p->applied_ms;
    uint32_t bad = p->parser.counters.bad_crc + p->parser.counters.resync + p->parser.counters.duplicate
                   + p->parser.counters.stale + p->refused;
#if WNCS_LINK_TAG_LEN
    bad += p->parser.counters.forged; /* a frame with a wrong tag: someone without the key, flagged */
#endif
    wncs_sensor_t *m = &out->msg;
    out->pwm_write = 0u;
    if (p->missed < 255u) {
        p->missed++;
    }
    if (p->missed > c->missed_frames_stop && p->controlled && !p->stopped) {
        p->duty_q12 = 0u; /* link watchdog: never run the motor on stale control */
        out->pwm_write = 1u;
        p->stopped = 1u;
        wncs_fresh_stop(&p->fresh);   /* a restart needs an answer to a sample sent from now on */
        PLANT_PARSER_INIT(p);         /* a rebooted controller restarts its seq: do not reject it as stale */
        p->refused = 0u;
        bad = 0u;                     /* the counters restart with the parser: no spurious LINK_ERRORS */
        p->bad_seen = 0u;
    }
    if (wncs_guard_tick(&p->guard, &c->guard, c->ts_ms, p->duty_q12, counts) != WNCS_FAULT_NONE
        && (p->duty_q12 != 0u || !p->stopped)) {
        p->duty_q12 = 0u;             /* motor interlock: a sensor fault stops the motor, latched */
        out->pwm_write = 1u;
        if (!p->stopped) {
            p->stopped = 1u;
            wncs_fresh_stop(&p->fresh);
        }
    }
    out->duty_q12 = p->duty_q12;
    m->sample = wncs_fresh_next_sample(&p->fresh);
    m->counts = counts;
    m->echo = p->echo;
    m->hold_ms = (uint8_t)(held > WNCS_HOLD_SATURATED_MS ? WNCS_HOLD_SATURATED_MS : held);
    m->status = (uint8_t)((p->stopped ? WNCS_STATUS_STOPPED : 0u) | (counts == 0xFFFFu ? WNCS_STATUS_ENC_OVERFLOW : 0u)
                          | (p->clamped ? WNCS_STATUS_DUTY_CLAMPED : 0u) | (bad != p->bad_seen ? WNCS_STATUS_LINK_ERRORS : 0u)
                          | (p->booting ? WNCS_STATUS_BOOT : 0u) | wncs_fault_status(p->guard.fault));
    p->bad_seen = bad;
    if (p->booting) {
        p->booting--;
    }
#if WNCS_LINK_TAG_LEN
    m->session = p->session;
    m->index = p->fresh.sent; /* this sample's 32-bit index (its low byte is m->sample) */
    out->frame_len = wncs_encode_sensor(m, p->key, out->frame);
#else
    out->frame_len = wncs_encode_sensor(m, out->frame);
#endif
    wncs_fresh_sent(&p->fresh);
}

uint8_t wncs_plant_under_control(const wncs_plant_t *p)
{
    return (uint8_t)(p->controlled && !p->stopped);
}

uint32_t wncs_plant_pwm_counts(const wncs_plant_t *p, const wncs_node_config_t *c)
{
    return (uint32_t)p->duty_q12 * c->pwm_full / c->duty_q12_max;
}

/* ================================================================== wired loop */

int wncs_wired_init(wncs_wired_t *w, const wncs_node_config_t *c, uint32_t now_ms)
{
    w->sample = 0u;
    w->duty_q12 = 0u;
    wncs_guard_init(&w->guard);
    wncs_setpoint_init(&w->setpoint, c, now_ms);
    if (c->pi == 0 || wncs_pi_init(&w->pi, c->pi) != 0 || !node_consts_ok(c)) {
        wncs_guard_latch(&w->guard, WNCS_FAULT_INIT); /* duty 0 from the first tick, the log says init */
        return -1;
    }
    return 0;
}

void wncs_wired_on_tick(wncs_wired_t *w, const wncs_node_config_t *c, uint16_t counts, uint32_t now_ms,
                        wncs_wired_out_t *out)
{
    out->sample = w->sample;
    w->sample = (uint8_t)(w->sample + 1u);
    out->y = wncs_speed_from_counts(c, counts);
    out->r = wncs_setpoint_at(&w->setpoint, c, now_ms);
    out->fault = wncs_guard_tick(&w->guard, &c->guard, c->ts_ms, w->duty_q12, counts);
    if (out->fault != WNCS_FAULT_NONE) {
        wncs_pi_reset(&w->pi);        /* motor interlock: duty 0, latched, no wind-up behind it */
        out->duty = 0;
        out->duty_q12 = 0u;
    } else {
        out->duty = wncs_pi_step(&w->pi, out->r, out->y);
        out->duty_q12 = wncs_duty_q12(c, out->duty);
    }
    w->duty_q12 = out->duty_q12;
}
