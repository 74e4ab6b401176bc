/*
 * wncs_df1.c -- Direct-Form-I difference equation (thesis eq. 4.26), see wncs_df1.h.
 */
#include "wncs_df1.h"

/*
 * wncs_df1_init -- set order n, coefficients b_0..b_n, a_1..a_n (RAM arrays,
 * copied) with coef_frac fractional bits, and clear the history (zero initial
 * conditions, as the float reference).  Returns 0, or -1 if n exceeds
 * WNCS_DF1_MAX_ORDER or coef_frac leaves no accumulator room.
 */
int wncs_df1_init(wncs_df1_t *f, uint8_t order, const wncs_coef_t *b, const wncs_coef_t *a,
                  uint8_t coef_frac)
{
    uint8_t i;
    if (order > WNCS_DF1_MAX_ORDER || coef_frac >= (uint8_t)(WNCS_ACC_BITS - 1)) {
        return -1;
    }
    f->order = order;
    f->coef_frac = coef_frac;
    for (i = 0; i <= WNCS_DF1_MAX_ORDER; ++i) {
        f->b[i] = 0;
    }
    for (i = 0; i < WNCS_DF1_MAX_ORDER; ++i) {
        f->a[i] = 0;
    }
    wncs_df1_set_coeffs(f, b, a);
    wncs_df1_reset(f);
    return 0;
}

/*
 * wncs_df1_set_coeffs -- replace b_0..b_n and a_1..a_n (same order and Q format)
 * keeping x[k-i], y[k-i]: the coefficient switch of the adaptive Smith predictor
 * (thesis 4.8.2) when tau changes.  `a` may be NULL when n = 0.
 */
void wncs_df1_set_coeffs(wncs_df1_t *f, const wncs_coef_t *b, const wncs_coef_t *a)
{
    uint8_t i;
    for (i = 0; i <= f->order; ++i) {
        f->b[i] = b[i];
    }
    for (i = 0; i < f->order; ++i) {
        f->a[i] = a[i];
    }
}

/*
 * wncs_df1_reset -- zero the history x[k-i] = y[k-i] = 0 (coefficients kept).
 */
void wncs_df1_reset(wncs_df1_t *f)
{
    uint8_t i;
    for (i = 0; i < WNCS_DF1_MAX_ORDER; ++i) {
        f->x[i] = 0;
        f->y[i] = 0;
    }
}

/*
 * wncs_df1_push -- shift (x, y) into the history without evaluating the
 * equation (a block that is momentarily bypassed, e.g. G_d = 1 at tau = 0,
 * keeps a history consistent with its output).
 */
void wncs_df1_push(wncs_df1_t *f, wncs_sig_t x, wncs_sig_t y)
{
    wncs_df1_push_k(f, x, y, f->order);
}

/*
 * wncs_df1_step -- one sample of thesis eq. 4.26 generalised to order n:
 *   acc  = b_0 x[k] + sum_{i=1..n} b_i x[k-i] - sum_{i=1..n} a_i y[k-i]
 *          (each product exact, each sum saturating, in this order)
 *   y[k] = sat(round_half_away(acc / 2^coef_frac))
 * Returns y[k] and shifts x[k], y[k] into the history.
 */
wncs_sig_t wncs_df1_step(wncs_df1_t *f, wncs_sig_t x)
{
    return wncs_df1_step_k(f, x, f->order, f->coef_frac, 0u); /* the written-out form (wncs_df1.h) */
}
