/*
 * wncs_smith.c -- digital Smith predictor (thesis eq. 4.13, fig. 4.17/4.24). See wncs_smith.h.
 */
#include "wncs_smith.h"

/*
 * The numbers the per-frame functions read: the compile-time constants of a generated project
 * (wncs_consts.h, WNCS_K_SMITH) or the state set at init. With constants the model is straight-line code
 * of its order with constant shifts, and the exact delay's split of tau into whole samples and a
 * weight needs no division (a reciprocal and a weight table, both proven exact by the generator,
 * wncs.firmware.fixeddesign.exact_split / exact_weights); the arithmetic is the same.
 */
#if defined(WNCS_K_SMITH)
#  define SM_KIND WNCS_K_SMITH_KIND
#  define SM_SIG_FRAC WNCS_K_SIG_FRAC
#  define SM_PLANT_ORDER WNCS_K_PLANT_ORDER
#  define SM_PLANT_FRAC WNCS_K_PLANT_FRAC
#  define SM_TS_MS WNCS_K_TS_MS
#  if defined(WNCS_K_TABLE_FRAC)
#    define SM_DELAY_FRAC WNCS_K_TABLE_FRAC
#    define SM_TABLE_LEN WNCS_K_TABLE_LEN
#  else
#    define SM_DELAY_FRAC 0u
#    define SM_TABLE_LEN (s->table_len)
static const wncs_coef_t smith_weights[WNCS_K_TS_MS] WNCS_PROGMEM = WNCS_K_SMITH_WEIGHTS;
#  endif
#else
#  define SM_KIND (s->kind)
#  define SM_SIG_FRAC (s->sig_frac)
#  define SM_PLANT_ORDER (s->plant.order)
#  define SM_PLANT_FRAC (s->plant.coef_frac)
#  define SM_TS_MS (s->ts_ms)
#  define SM_DELAY_FRAC (s->delay.coef_frac)
#  define SM_TABLE_LEN (s->table_len)
#endif

/* Load table entry `e` ({c1, c2}) into the all-pass: b = {c2, c1, 1}, a = {c1, c2}. */
#if defined(WNCS_K_SMITH) && defined(WNCS_K_TABLE_FRAC)
#  define smith_load_entry wncs_smith_load_entry /* called by the inline wncs_smith_set_tau (wncs_smith.h) */
#else
static
#endif
void smith_load_entry(wncs_smith_t *s, uint16_t e)
{
    const wncs_coef_t *p = s->table + 2u * e;
    wncs_coef_t c1 = WNCS_READ_COEF(p);
    wncs_coef_t c2 = WNCS_READ_COEF(p + 1);
    s->delay.a[0] = c1;
    s->delay.a[1] = c2;
#if !defined(WNCS_K_DELAY_3TERM)
    s->delay.b[0] = c2;
    s->delay.b[1] = c1;
    s->delay.b[2] = (wncs_coef_t)wncs_uacc_shl(1u, SM_DELAY_FRAC); /* 1.0, checked at init */
#endif
    /* (the 3-term form of wncs_smith_feedback reads a only: b = {c2, c1, 1} is implied, not stored) */
}

/*
 * wncs_smith_init -- build Ghat (eq. 4.17 generalised; b_0 must be 0) and the
 * delay realisation, zero all state, apply cfg->tau_ms.  Returns 0, or -1 if
 * the configuration is invalid (unknown kind, b_0 != 0, order too high,
 * ts_ms = 0, missing/empty table, table step 0, or 1.0 not representable in
 * table_frac).
 */
int wncs_smith_init(wncs_smith_t *s, const wncs_smith_config_t *cfg)
{
    static const wncs_coef_t zero[3] = {0, 0, 0};
    wncs_coef_t b[WNCS_DF1_MAX_ORDER + 1];
    uint8_t i;
    if (cfg->kind > WNCS_SMITH_DFR || cfg->ts_ms == 0u || cfg->plant_order == 0u
        || cfg->plant_order > WNCS_DF1_MAX_ORDER || cfg->plant_b[0] != 0) {
        return -1;
    }
    for (i = 0; i < cfg->plant_order; ++i) {
        b[i] = cfg->plant_b[i + 1u];
    }
    b[cfg->plant_order] = 0;
    if (wncs_df1_init(&s->plant, cfg->plant_order, b, cfg->plant_a, cfg->plant_frac) != 0) {
        return -1;
    }
    s->kind = cfg->kind;
    s->sig_frac = cfg->sig_frac;
    s->ts_ms = cfg->ts_ms;
    s->table = cfg->table;
    s->table_len = cfg->table_len;
    s->table_step_ms = cfg->table_step_ms;
    if (cfg->kind != WNCS_SMITH_EXACT) {
        if (cfg->table == 0 || cfg->table_len == 0u || cfg->table_step_ms != 1u
            || cfg->table_frac >= (uint8_t)(WNCS_WORD_BITS - 1)) {
            return -1;
        }
    }
    if (wncs_df1_init(&s->delay, 2u, zero, zero, cfg->kind == WNCS_SMITH_EXACT ? 0u : cfg->table_frac) != 0) {
        return -1;
    }
#if defined(WNCS_K_SMITH)
    if (cfg->kind != WNCS_K_SMITH_KIND || cfg->sig_frac != WNCS_K_SIG_FRAC || cfg->plant_order != WNCS_K_PLANT_ORDER
        || cfg->plant_frac != WNCS_K_PLANT_FRAC || cfg->ts_ms != WNCS_K_TS_MS
#  if defined(WNCS_K_TABLE_FRAC)
        || cfg->table_frac != WNCS_K_TABLE_FRAC || cfg->table_len != WNCS_K_TABLE_LEN
#  endif
    ) {
        return -1;
    }
#endif
    s->entry = 0xFFFFu;
    wncs_smith_reset(s);
    s->tau_ms = 0xFFFFu;
    wncs_smith_set_tau(s, cfg->tau_ms);
    return 0;
}

/*
 * wncs_smith_reset -- zero Ghat and G_d histories, the ring and the last duty
 * (delay setting kept).
 */
void wncs_smith_reset(wncs_smith_t *s)
{
    uint16_t i;
    wncs_df1_reset(&s->plant);
    wncs_df1_reset(&s->delay);
    for (i = 0; i < WNCS_SMITH_RING; ++i) {
        s->ring[i] = 0;
    }
    s->head = 0u;
    s->u_prev = 0;
    s->yhat = 0;
    s->yhat_d = 0;
}

/*
 * wncs_smith_retau -- wncs_smith_set_tau's work when tau_ms differs from the one in use (the "unchanged"
 * test is inline, wncs_smith.h: no call on a frame whose delay has not changed). The delay tau_m (ms) of
 * eq. 4.13/4.19/4.20:
 *   exact:    tau clamped to (RING-1)*Ts - 1; n = tau / Ts, f = round((tau mod Ts) 2^F / Ts)
 *   pade/dfr: entry = min(tau, len - 1) (the table is indexed by tau in ms: no division on the
 *             controller's per-frame path); coefficients switched, state kept.
 */
void wncs_smith_retau(wncs_smith_t *s, uint16_t tau_ms)
{
    uint32_t e;
    uint32_t tmax;
    s->tau_ms = tau_ms;
    if (SM_KIND == WNCS_SMITH_EXACT) {
        uint16_t rem;
        tmax = (uint32_t)(WNCS_SMITH_RING - 1u) * SM_TS_MS - 1u;
        if (tau_ms > tmax) {
            tau_ms = (uint16_t)tmax;
        }
#if defined(WNCS_K_SMITH_RECIP_M)
        /* n = tau div Ts as (tau M) >> S, a 16x16->32 product: exact for every tau <= tmax (fixeddesign.exact_split) */
        s->n_int = (uint8_t)(((uint32_t)tau_ms * (uint16_t)WNCS_K_SMITH_RECIP_M) >> WNCS_K_SMITH_RECIP_S);
        rem = (uint16_t)(tau_ms - (uint16_t)s->n_int * SM_TS_MS);
        s->w_frac = WNCS_READ_COEF(&smith_weights[rem]); /* = the division below, for every rem */
#else
        s->n_int = (uint8_t)(tau_ms / SM_TS_MS);
        rem = (uint16_t)(tau_ms % SM_TS_MS);
#  if WNCS_WORD_BITS == 16
        s->w_frac = (wncs_coef_t)((((uint32_t)rem << WNCS_SMITH_INTERP_FRAC) + SM_TS_MS / 2u) / SM_TS_MS);
#  else
        s->w_frac = (wncs_coef_t)((((uint64_t)rem << WNCS_SMITH_INTERP_FRAC) + SM_TS_MS / 2u) / SM_TS_MS);
#  endif
#endif
        return;
    }
    e = tau_ms; /* step 1 ms (checked at init): round(tau / step) = tau */
    if (e >= SM_TABLE_LEN) {
        e = (uint32_t)SM_TABLE_LEN - 1u;
    }
    if (e != s->entry) {
        s->entry = (uint16_t)e;
        if (e != 0u) {
            smith_load_entry(s, (uint16_t)e);
        }
    }
}

/*
 * wncs_smith_feedback -- at sample k: advance Ghat with the duty sent at k-1,
 * delay it, and return y_fb[k] = sat(y_meas[k] + yhat[k] - yhat_d[k]) (fig. 4.17).
 */
wncs_sig_t wncs_smith_feedback(wncs_smith_t *s, wncs_sig_t y_meas)
{
    wncs_sig_t yh = wncs_df1_step_k(&s->plant, s->u_prev, SM_PLANT_ORDER, SM_PLANT_FRAC, 1u); /* b_n = 0 (init) */
    wncs_sig_t yd;
    if (SM_KIND == WNCS_SMITH_EXACT) {
        /* the ring of past yhat feeds the exact delay only (pade/dfr keep their history in the all-pass) */
        s->head = (uint8_t)((s->head + 1u) & (WNCS_SMITH_RING - 1u));
        s->ring[s->head] = yh;
        const wncs_coef_t one = (wncs_coef_t)((wncs_uacc_t)1u << WNCS_SMITH_INTERP_FRAC);
        wncs_sig_t y0 = s->ring[(uint8_t)(s->head - s->n_int) & (WNCS_SMITH_RING - 1u)];
        wncs_sig_t y1 = s->ring[(uint8_t)(s->head - s->n_int - 1u) & (WNCS_SMITH_RING - 1u)];
        /* (1-f) y0 + f y1: both weights in [0, 1], so the sum stays within |y| max */
        yd = wncs_sig_from_acc(wncs_mul((wncs_coef_t)(one - s->w_frac), y0) + wncs_mul(s->w_frac, y1),
                               WNCS_SMITH_INTERP_FRAC);
    } else if (s->entry == 0u) {
        yd = yh;
        wncs_df1_push_k(&s->delay, yh, yd, 2u);
    } else {
#if defined(WNCS_K_DELAY_3TERM)
        /* the all-pass b = {c2, c1, 1}, a = {c1, c2} in 3 terms with plain sums: the generator proved that no
           partial sum of this form or of wncs_df1_step_k's saturating 5 can reach 2^31 (WNCS_K_DELAY_3TERM,
           wncs.firmware.fixedpoint.allpass_three_term_bound), so both give the same integer */
        wncs_df1_t *f = &s->delay;
        wncs_sig_t x0 = f->x[0], x1 = f->x[1];
        wncs_acc_t acc = wncs_mul_diff(f->a[1], yh, f->y[1]);
        acc += wncs_mul_diff(f->a[0], x0, f->y[0]);
        acc = wncs_smith_add_x_2f(acc, x1, SM_DELAY_FRAC);
        yd = wncs_sig_from_acc(acc, SM_DELAY_FRAC);
        wncs_df1_push_k(f, yh, yd, 2u);
#else
        yd = wncs_df1_step_k(&s->delay, yh, 2u, SM_DELAY_FRAC, 0u);
#endif
    }
    s->yhat = yh;
    s->yhat_d = yd;
    return wncs_smith_y_fb(y_meas, yh, yd);
}

/*
 * wncs_smith_sent -- record the duty actually sent at sample k (PWM counts,
 * after saturation and rounding), converted to the signal format; it drives
 * Ghat at sample k+1.
 */
void wncs_smith_sent(wncs_smith_t *s, int16_t duty)
{
    s->u_prev = wncs_smith_duty_sig(duty, SM_SIG_FRAC);
}
