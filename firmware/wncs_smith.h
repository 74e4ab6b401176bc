/*
 * wncs_smith.h -- classical and adaptive digital Smith predictor
 * (thesis fig. 4.11/4.17/4.24, eq. 4.13, 4.17-4.20; docs/formats.md):
 *
 *   yhat[k]   = Ghat(z) applied to the duty actually sent (after saturation, rounding)
 *   yhat_d[k] = G_d(z) applied to yhat
 *   y_fb[k]   = y_meas[k] + yhat[k] - yhat_d[k]          (the (1 - G_d) Ghat block)
 *   u[k]      = PI(r[k] - y_fb[k])
 *
 * classical: tau fixed (set once with wncs_smith_set_tau); adaptive: call
 * wncs_smith_set_tau(s, wncs_rtt_sample(...)) every sample.
 *
 * Delay realisations (`kind`):
 *   WNCS_SMITH_EXACT  ring buffer of past yhat; delay d = tau/Ts samples, n = floor(d),
 *                     f = d - n: yhat_d = (1-f) yhat[k-n] + f yhat[k-n-1]
 *                     (f in Q(WNCS_WORD_BITS-2); a generated project splits tau with a proven
 *                     reciprocal and a weight table, wncs_consts.h; else one division when tau changes);
 *                     tau is clamped to (WNCS_SMITH_RING-1)*Ts - 1 ms.
 *   WNCS_SMITH_PADE / WNCS_SMITH_DFR
 *                     2nd-order Tustin all-pass G_d = (c2 + c1 z^-1 + z^-2)/(1 + c1 z^-1 + c2 z^-2)
 *                     (numerator = reversed denominator, eq. 4.19/4.20), (c1, c2) read
 *                     from a generated flash table indexed by tau in ms (step 1 ms), clamped
 *                     to the last entry; a tau change switches coefficients only (the
 *                     filter state is kept).  Entry 0 (tau = 0) must be the identity;
 *                     it is realised as a bypass (the Tustin form has a cancelled double
 *                     pole at z = -1 there), whose history stays consistent.
 *
 * Ghat must be strictly proper (b_0 = 0, as every ZOH model): yhat[k] depends on
 * duties up to k-1 only, so y_fb[k] is available before u[k] is computed.
 *
 * Per sample:  y_fb = wncs_smith_feedback(&s, y_meas);   duty = wncs_pi_step(&pi, r, y_fb);
 *              send duty;  wncs_smith_sent(&s, duty);
 */
#ifndef WNCS_SMITH_H
#define WNCS_SMITH_H

#include "wncs_fixed.h"
#include "wncs_df1.h"
#include "wncs_variants.h" /* WNCS_SMITH_RING, WNCS_SMITH_EXACT / _PADE / _DFR */
#if defined(WNCS_ARCH_SMITH_H)
#  include WNCS_ARCH_SMITH_H
#endif

#if (WNCS_SMITH_RING & (WNCS_SMITH_RING - 1u)) != 0u || WNCS_SMITH_RING < 4u || WNCS_SMITH_RING > 256u
#error "WNCS_SMITH_RING must be a power of two in 4..256"
#endif

/* Fractional bits of the exact-delay interpolation weight. */
#define WNCS_SMITH_INTERP_FRAC (WNCS_WORD_BITS - 2)

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    uint8_t kind;                /* WNCS_SMITH_EXACT / _PADE / _DFR                        */
    uint8_t sig_frac;            /* signal format of y_meas, yhat, y_fb                    */
    uint8_t plant_order;         /* n of Ghat                                              */
    uint8_t plant_frac;          /* fractional bits of plant_b, plant_a                    */
    const wncs_coef_t *plant_b;  /* b_0 (= 0) .. b_n, RAM                                  */
    const wncs_coef_t *plant_a;  /* a_1 .. a_n, RAM                                        */
    uint16_t ts_ms;              /* sampling period                                        */
    const wncs_coef_t *table;    /* pade/dfr: {c1, c2} per entry, WNCS_PROGMEM on AVR      */
    uint16_t table_len;          /* number of entries (taus 0, step, 2 step, ...)          */
    uint16_t table_step_ms;      /* tau step between entries: must be 1 ms (indexed by tau) */
    uint8_t table_frac;          /* fractional bits of c1, c2                              */
    uint16_t tau_ms;             /* initial (classical: the fixed) delay                   */
} wncs_smith_config_t;

/* The fields wncs_smith_feedback reads and writes on every sample come first, so that on AVR all of them (up to
   the all-pass's y[k-2], byte 63) are within reach of one pointer's displacement (ldd/std, 0..63); the ring
   last. */
typedef struct {
    wncs_sig_t u_prev;           /* duty sent at k-1, signal format                        */
    uint16_t entry;              /* table entry in use                                     */
    wncs_sig_t yhat, yhat_d;     /* last computed (sample k)                               */
    wncs_df1_t plant;            /* Ghat without its leading zero, fed u[k-1]              */
    wncs_df1_t delay;            /* pade/dfr all-pass                                      */
    uint16_t tau_ms;             /* tau in use (after clamping / table rounding)           */
    wncs_coef_t w_frac;          /* exact: interpolation weight f                          */
    uint8_t n_int;               /* exact: whole samples n                                 */
    uint8_t head;                /* ring index of yhat[k]                                  */
    uint8_t kind, sig_frac;
    const wncs_coef_t *table;
    uint16_t table_len, table_step_ms, ts_ms;
    wncs_sig_t ring[WNCS_SMITH_RING];
} wncs_smith_t;

int wncs_smith_init(wncs_smith_t *s, const wncs_smith_config_t *cfg);
void wncs_smith_reset(wncs_smith_t *s);
void wncs_smith_retau(wncs_smith_t *s, uint16_t tau_ms);

/*
 * wncs_smith_set_tau -- the delay tau_m (ms) of eq. 4.13/4.19/4.20 (see wncs_smith_retau, which does the
 * work). Does nothing if tau is unchanged (the exact kind's division runs only on a change); the test is
 * inline, so the adaptive controller's frames whose RTT estimate has not changed make no call.
 */
#if defined(WNCS_K_SMITH) && defined(WNCS_K_TABLE_FRAC)
void wncs_smith_load_entry(wncs_smith_t *s, uint16_t e);
#endif
WNCS_INLINE void wncs_smith_set_tau(wncs_smith_t *s, uint16_t tau_ms)
{
    if (tau_ms != s->tau_ms) {
#if defined(WNCS_K_SMITH) && defined(WNCS_K_TABLE_FRAC)
        /* a generated project's pade/dfr table (wncs_consts.h): wncs_smith_retau's work inline, in 16 bits (the
           entry is tau, clamped to the table), the coefficients loaded out of line when the entry changes */
        uint16_t e = tau_ms;
        s->tau_ms = tau_ms;
        if (e >= (uint16_t)(WNCS_K_TABLE_LEN - 1u)) {
            e = (uint16_t)(WNCS_K_TABLE_LEN - 1u);
            if (e == s->entry) {
                return; /* beyond the table, as before */
            }
        } /* (below the last entry e = tau differs from the entry in use, min(previous tau, len - 1): no test) */
        s->entry = e;
        if (e != 0u) {
            wncs_smith_load_entry(s, e);
        }
#else
        wncs_smith_retau(s, tau_ms);
#endif
    }
}
wncs_sig_t wncs_smith_feedback(wncs_smith_t *s, wncs_sig_t y_meas);

/*
 * wncs_smith_y_fb -- y_fb = sat(y_meas + yh - yd), fig. 4.17 (wncs_smith_feedback's result): the exact sum
 * saturated to a signal, one saturation event when it is clamped.
 * The AVR layer does it in 16 bits on the overflow flag (wncs_arch_smith_y_fb): the same integer and the
 * same event as the accumulator form (tests/firmware/test_smith_avr.py).
 */
WNCS_INLINE wncs_sig_t wncs_smith_y_fb(wncs_sig_t y_meas, wncs_sig_t yh, wncs_sig_t yd)
{
#if defined(WNCS_ARCH_HAS_SMITH_Y_FB)
    return wncs_arch_smith_y_fb(y_meas, yh, yd);
#else
    return wncs_sig_sat((wncs_acc_t)y_meas + (wncs_acc_t)yh - (wncs_acc_t)yd);
#endif
}

/*
 * wncs_smith_add_x_2f -- acc + x 2^frac, a plain sum (wraps modulo 2^(2W); the 3-term all-pass of
 * wncs_smith_feedback adds its x[k-2] term, coefficient 1.0, with it, under the generator's bound
 * WNCS_K_DELAY_3TERM that no partial sum reaches 2^31): the product with 2^frac (frac <= W - 2 makes 2^frac a
 * coefficient), or the AVR layer's byte additions (wncs_arch_smith_add_x_2f). The same integer either way
 * (tests/firmware/test_smith_avr.py).
 */
WNCS_INLINE wncs_acc_t wncs_smith_add_x_2f(wncs_acc_t acc, wncs_sig_t x, uint8_t frac)
{
#if defined(WNCS_ARCH_HAS_SMITH_ADD_X_2F)
    return wncs_arch_smith_add_x_2f(acc, x, frac);
#else
    return (wncs_acc_t)((wncs_uacc_t)acc + (wncs_uacc_t)wncs_mul((wncs_coef_t)((wncs_uacc_t)1u << frac), x));
#endif
}

/*
 * wncs_smith_duty_sig -- a duty (PWM counts) in the signal format with frac fractional bits, saturating:
 * sat(duty 2^frac), one saturation event when clamped (wncs_smith_sent; the model's input u[k-1]).
 * For frac <= W - 2 by compares of duty itself and the shift in the signal type: |duty| <= 2^15 keeps
 * duty 2^frac within the accumulator (wncs_acc_shl_sat never saturates there), so wncs_sig_sat's bounds are
 * duty > SIG_MAX >> frac and duty < -(SIG_MAX >> frac) - 1; the same integer and event as
 * wncs_sig_sat(wncs_acc_shl_sat(duty, frac)), without its 32-bit shift on AVR.
 */
WNCS_INLINE wncs_sig_t wncs_smith_duty_sig(int16_t duty, uint8_t frac)
{
    if (frac < (uint8_t)(WNCS_WORD_BITS - 1)) {
#if WNCS_WORD_BITS == 16
        /* -lim - 1 <= duty <= lim (lim = SIG_MAX >> frac) as one unsigned compare of duty + lim + 1 */
        if ((uint16_t)((uint16_t)duty + (uint16_t)(WNCS_SIG_MAX >> frac) + 1u) > (uint16_t)(2u * (uint16_t)(WNCS_SIG_MAX >> frac) + 1u)) {
#else
        if ((wncs_acc_t)duty > (wncs_acc_t)(WNCS_SIG_MAX >> frac) || (wncs_acc_t)duty < -(wncs_acc_t)(WNCS_SIG_MAX >> frac) - 1) {
#endif
            WNCS_SAT_NOTE();
            return duty > 0 ? WNCS_SIG_MAX : WNCS_SIG_MIN;
        }
#if WNCS_WORD_BITS == 16
        {
            /* single-bit steps (WNCS_SHIFT_STEP keeps gcc -Os from folding them into a loop, 5 cycles a bit) */
            uint16_t u = (uint16_t)duty;
            uint8_t i;
            for (i = 0u; i < frac; ++i) {
                u = (uint16_t)(u << 1);
                WNCS_SHIFT_STEP(u);
            }
            return (wncs_sig_t)u;
        }
#else
        return (wncs_sig_t)(uint32_t)((uint32_t)(int32_t)duty << frac);
#endif
    }
    return wncs_sig_sat(wncs_acc_shl_sat((wncs_acc_t)duty, frac));
}
void wncs_smith_sent(wncs_smith_t *s, int16_t duty);

#ifdef __cplusplus
}
#endif

#endif /* WNCS_SMITH_H */
