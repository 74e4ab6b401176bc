/*
 * wncs_pi.h -- the discrete PI position algorithm (thesis eq. 2.70, section 2.7)
 * with output limits and four anti-windup modes, exactly as docs/formats.md:
 *
 *   e      = r - y_fb
 *   I_new  = I + ki_ts * e
 *   u_raw  = kp * e + I_new
 *   none:     I = I_new;                                  u = clamp(u_raw)
 *   thesis:   I = I_new; u_raw > u_max: u = u_max, I = integral_threshold  (step 8)
 *                        u_raw < u_min: u = u_min, I = u_min               (mirror)
 *                        else u = u_raw
 *   clamp:    (u_raw > u_max && e > 0) || (u_raw < u_min && e < 0):
 *                 I unchanged, u = clamp(kp*e + I);  else I = I_new, u = clamp(u_raw)
 *   backcalc: I = I_new + kb * (clamp(u_raw) - u_raw);   u = clamp(u_raw)
 *   duty   = round_half_away_from_zero(u), in [u_min, u_max]
 *
 * Fixed point: r, y_fb in the signal format (sig_frac), e = sat(r - y_fb) is a
 * signal; kp, ki_ts, kb are coefficients with their own fractional bits; the
 * integral contribution I and u are kept in the accumulator with i_frac
 * fractional bits (chosen by wncs.firmware.fixedpoint.pi_config so that I has room for
 * several times the output range).  Products are aligned to i_frac with a
 * rounding shift.  In backcalc mode the tracking error clamp(u_raw) - u_raw is
 * first narrowed to a signal (saturating, counted) so that kb * it remains a
 * W x W product.  firmware/mpy/wncs_pi.py is the bit-exact Python twin.
 */
#ifndef WNCS_PI_H
#define WNCS_PI_H

#include "wncs_fixed.h"
#include "wncs_variants.h" /* WNCS_AW_NONE / _THESIS / _CLAMP / _BACKCALC */

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    wncs_coef_t kp;        /* PWM counts per rps, kp_frac fractional bits            */
    wncs_coef_t ki_ts;     /* ki * Ts, PWM counts per rps per sample, ki_frac bits   */
    wncs_coef_t kb;        /* back-calculation gain per sample, kb_frac bits         */
    uint8_t kp_frac, ki_frac, kb_frac;
    uint8_t sig_frac;      /* fractional bits of r, y_fb, e                          */
    uint8_t i_frac;        /* fractional bits of I and u (>= sig_frac)               */
    uint8_t mode;          /* WNCS_AW_*                                              */
    int16_t u_min, u_max;  /* actuator limits, PWM counts                           */
    int16_t threshold;     /* integral_threshold (mode thesis), PWM counts           */
} wncs_pi_config_t;

typedef struct {
    wncs_pi_config_t c;
    wncs_acc_t umin_i, umax_i, thr_i; /* limits in i_frac                           */
    wncs_acc_t integ;                 /* I, i_frac fractional bits                  */
} wncs_pi_t;

int wncs_pi_init(wncs_pi_t *pi, const wncs_pi_config_t *cfg);
void wncs_pi_reset(wncs_pi_t *pi);
int16_t wncs_pi_step(wncs_pi_t *pi, wncs_sig_t r, wncs_sig_t y_fb);

#ifdef __cplusplus
}
#endif

#endif /* WNCS_PI_H */
