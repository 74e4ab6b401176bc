/*
 * wncs_df1.h -- Direct-Form-I difference equation with a wide accumulator.
 *
 * Thesis eq. 4.21-4.26 (section 4.8.3): G(z^-1) = B(z^-1)/A(z^-1) is run as
 *
 *     y[k] = sum_{i=0..n} b_i x[k-i]  -  sum_{i=1..n} a_i y[k-i]      (a_0 = 1)
 *
 * Coefficients are wncs_coef_t with `coef_frac` fractional bits (their own Q
 * format, chosen by wncs.firmware.fixedpoint.quantise_coeffs); x and y share one signal
 * Q format.  All 2n+1 products are summed exactly-or-saturated in wncs_acc_t
 * (order: b_0 x[k], b_1 x[k-1] ... b_n x[k-n], then - a_1 y[k-1] ... - a_n y[k-n])
 * and stored once with a rounding shift by coef_frac (wncs_sig_from_acc).
 * Used for the plant model Ghat(z) (eq. 4.17), the delay model G_d(z)
 * (eq. 4.19/4.20) and the combined (1 - G_d) Ghat block of fig. 4.17.
 * firmware/mpy/wncs_df1.py is the bit-exact Python twin.
 */
#ifndef WNCS_DF1_H
#define WNCS_DF1_H

#include "wncs_fixed.h"

#ifndef WNCS_DF1_MAX_ORDER
#define WNCS_DF1_MAX_ORDER 4
#endif

#ifdef __cplusplus
extern "C" {
#endif

/* a, x, y before b: the Smith predictor's 3-term all-pass reads a, x, y only (its b is implied) and its first-order
   model b_0 last, so both filters' per-sample fields sit within the AVR's displacement reach in wncs_smith_t */
typedef struct {
    wncs_coef_t a[WNCS_DF1_MAX_ORDER];     /* a_1 .. a_n (a_0 = 1 is implied)         */
    wncs_sig_t x[WNCS_DF1_MAX_ORDER];      /* x[k-1] .. x[k-n]                        */
    wncs_sig_t y[WNCS_DF1_MAX_ORDER];      /* y[k-1] .. y[k-n]                        */
    wncs_coef_t b[WNCS_DF1_MAX_ORDER + 1]; /* b_0 .. b_n (z^0 .. z^-n)               */
    uint8_t order;                         /* n, 0 .. WNCS_DF1_MAX_ORDER              */
    uint8_t coef_frac;                     /* fractional bits of b and a              */
} wncs_df1_t;

int wncs_df1_init(wncs_df1_t *f, uint8_t order, const wncs_coef_t *b, const wncs_coef_t *a,
                  uint8_t coef_frac);
void wncs_df1_set_coeffs(wncs_df1_t *f, const wncs_coef_t *b, const wncs_coef_t *a);
void wncs_df1_reset(wncs_df1_t *f);
wncs_sig_t wncs_df1_step(wncs_df1_t *f, wncs_sig_t x);
void wncs_df1_push(wncs_df1_t *f, wncs_sig_t x, wncs_sig_t y);

/*
 * wncs_df1_push_k / wncs_df1_step_k -- wncs_df1_push / wncs_df1_step for an order n and a coefficient
 * format frac given by the caller (f->order and f->coef_frac must equal them). Written out for each
 * i < WNCS_DF1_MAX_ORDER rather than as a loop: with n and frac compile-time constants (wncs_consts.h:
 * the Smith predictor's model order and formats) the inlined copy is straight-line code of the known
 * order with a rounding shift by a constant. The same products, sums and rounding in the
 * same order as the loop (thesis eq. 4.26), so the same integers.
 */
WNCS_INLINE void wncs_df1_push_k(wncs_df1_t *f, wncs_sig_t x, wncs_sig_t y, uint8_t n)
{
#if WNCS_DF1_MAX_ORDER > 4
#error "wncs_df1_push_k / wncs_df1_step_k are written out for orders up to 4"
#endif
    if (n > 3u) { f->x[3] = f->x[2]; f->y[3] = f->y[2]; }
    if (n > 2u) { f->x[2] = f->x[1]; f->y[2] = f->y[1]; }
    if (n > 1u) { f->x[1] = f->x[0]; f->y[1] = f->y[0]; }
    if (n > 0u) { f->x[0] = x; f->y[0] = y; }
}

WNCS_INLINE wncs_sig_t wncs_df1_step_k(wncs_df1_t *f, wncs_sig_t x, uint8_t n, uint8_t frac, uint8_t bn_zero)
{
    /* bn_zero: the caller knows b_n = 0 (the Smith predictor's model, a strictly proper Ghat fed u[k-1]);
       its term b_n x[k-n] = 0 then adds nothing (a saturating add of 0 is the identity) and is left out, and
       x[k-n] is not kept in the history (x[n-1] is then stale: nothing reads it) */
    wncs_sig_t y;
    wncs_acc_t acc = wncs_mul(f->b[0], x);
    if (n > 0u && !(bn_zero && n == 1u)) { acc = wncs_acc_add(acc, wncs_mul(f->b[1], f->x[0])); }
    if (n > 1u && !(bn_zero && n == 2u)) { acc = wncs_acc_add(acc, wncs_mul(f->b[2], f->x[1])); }
    if (n > 2u && !(bn_zero && n == 3u)) { acc = wncs_acc_add(acc, wncs_mul(f->b[3], f->x[2])); }
    if (n > 3u && !(bn_zero && n == 4u)) { acc = wncs_acc_add(acc, wncs_mul(f->b[4], f->x[3])); }
    if (n > 0u) { acc = wncs_acc_sub(acc, wncs_mul(f->a[0], f->y[0])); }
    if (n > 1u) { acc = wncs_acc_sub(acc, wncs_mul(f->a[1], f->y[1])); }
    if (n > 2u) { acc = wncs_acc_sub(acc, wncs_mul(f->a[2], f->y[2])); }
    if (n > 3u) { acc = wncs_acc_sub(acc, wncs_mul(f->a[3], f->y[3])); }
    y = wncs_sig_from_acc(acc, frac);
    if (bn_zero) {
        /* the history without x[k-n]: it would only multiply b_n = 0 (left out above), so x[n-1] is not kept */
        if (n > 3u) { f->y[3] = f->y[2]; f->x[2] = f->x[1]; }
        if (n > 2u) { f->y[2] = f->y[1]; f->x[1] = f->x[0]; }
        if (n > 1u) { f->y[1] = f->y[0]; f->x[0] = x; }
        if (n > 0u) { f->y[0] = y; }
    } else {
        wncs_df1_push_k(f, x, y, n);
    }
    return y;
}

#ifdef __cplusplus
}
#endif

#endif /* WNCS_DF1_H */
