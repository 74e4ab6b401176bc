/*
 * wncs_pi.c -- PI position algorithm with anti-windup (thesis eq. 2.70,
 * section 2.7 step 8; docs/formats.md).  See wncs_pi.h.
 */
#include "wncs_pi.h"

/*
 * The numbers the step reads: the compile-time constants of a generated project (wncs_consts.h,
 * WNCS_K_PI_*) or the configuration copied at init. With constants every alignment below is a shift by a
 * constant and the limits in i_frac are constants; the arithmetic is the same.
 */
#if defined(WNCS_K_PI)
#  define PI_K(field, k) (k)
#  define PI_LIM(field, k) ((wncs_acc_t)(k) * ((wncs_acc_t)1 << WNCS_K_PI_I_FRAC))
#else
#  define PI_K(field, k) (c->field)
#  define PI_LIM(field, k) (pi->field)
#endif
#define PI_KP PI_K(kp, WNCS_K_PI_KP)
#define PI_KI_TS PI_K(ki_ts, WNCS_K_PI_KI_TS)
#define PI_KB PI_K(kb, WNCS_K_PI_KB)
#define PI_KP_FRAC PI_K(kp_frac, WNCS_K_PI_KP_FRAC)
#define PI_KI_FRAC PI_K(ki_frac, WNCS_K_PI_KI_FRAC)
#define PI_KB_FRAC PI_K(kb_frac, WNCS_K_PI_KB_FRAC)
#define PI_SIG_FRAC PI_K(sig_frac, WNCS_K_PI_SIG_FRAC)
#define PI_I_FRAC PI_K(i_frac, WNCS_K_PI_I_FRAC)
#define PI_MODE PI_K(mode, WNCS_K_PI_MODE)
#define PI_U_MIN PI_K(u_min, WNCS_K_PI_U_MIN)
#define PI_U_MAX PI_K(u_max, WNCS_K_PI_U_MAX)
#define PI_UMIN_I PI_LIM(umin_i, WNCS_K_PI_U_MIN)
#define PI_UMAX_I PI_LIM(umax_i, WNCS_K_PI_U_MAX)
#define PI_THR_I PI_LIM(thr_i, WNCS_K_PI_THRESHOLD)

/*
 * wncs_pi_init -- copy the configuration, convert the limits to i_frac and clear I.
 * Returns -1 (and leaves *pi unusable) if the mode is unknown, u_min > u_max,
 * i_frac < sig_frac, a fraction is too wide for the accumulator, a limit
 * does not fit in i_frac, or (a generated project) cfg differs from the constants WNCS_K_PI_*.
 */
int wncs_pi_init(wncs_pi_t *pi, const wncs_pi_config_t *cfg)
{
    const uint8_t lim = (uint8_t)(WNCS_ACC_BITS - 2);
    wncs_acc_t room;
    pi->c = *cfg;
    if (cfg->mode > WNCS_AW_BACKCALC || cfg->u_min > cfg->u_max || cfg->i_frac < cfg->sig_frac
        || cfg->i_frac > lim || (uint8_t)(cfg->kp_frac + cfg->sig_frac) > lim
        || (uint8_t)(cfg->ki_frac + cfg->sig_frac) > lim
        || (uint8_t)(cfg->kb_frac + cfg->sig_frac) > lim) {
        return -1;
    }
    room = WNCS_ACC_MAX >> cfg->i_frac; /* largest whole count representable */
    if ((wncs_acc_t)cfg->u_max > room || (wncs_acc_t)cfg->u_min < -room
        || (wncs_acc_t)cfg->threshold > room || (wncs_acc_t)cfg->threshold < -room) {
        return -1;
    }
#if defined(WNCS_K_PI)
    if (cfg->kp != WNCS_K_PI_KP || cfg->ki_ts != WNCS_K_PI_KI_TS || cfg->kb != WNCS_K_PI_KB
        || cfg->kp_frac != WNCS_K_PI_KP_FRAC || cfg->ki_frac != WNCS_K_PI_KI_FRAC || cfg->kb_frac != WNCS_K_PI_KB_FRAC
        || cfg->sig_frac != WNCS_K_PI_SIG_FRAC || cfg->i_frac != WNCS_K_PI_I_FRAC || cfg->mode != WNCS_K_PI_MODE
        || cfg->u_min != WNCS_K_PI_U_MIN || cfg->u_max != WNCS_K_PI_U_MAX || cfg->threshold != WNCS_K_PI_THRESHOLD) {
        return -1;
    }
#endif
    pi->umin_i = wncs_acc_shl_sat((wncs_acc_t)cfg->u_min, cfg->i_frac);
    pi->umax_i = wncs_acc_shl_sat((wncs_acc_t)cfg->u_max, cfg->i_frac);
    pi->thr_i = wncs_acc_shl_sat((wncs_acc_t)cfg->threshold, cfg->i_frac);
    pi->integ = 0;
    return 0;
}

/*
 * wncs_pi_reset -- I = 0 (thesis step 2, integral_sum = 0).
 */
void wncs_pi_reset(wncs_pi_t *pi)
{
    pi->integ = 0;
}

/* clamp(u) to [u_min, u_max] in i_frac. */
static inline wncs_acc_t pi_clamp(const wncs_pi_t *pi, wncs_acc_t u)
{
    (void)pi;
    if (u > PI_UMAX_I) {
        return PI_UMAX_I;
    }
    if (u < PI_UMIN_I) {
        return PI_UMIN_I;
    }
    return u;
}

/*
 * wncs_pi_step -- one sample of the position algorithm (eq. 2.70 with I in
 * output units, docs/formats.md), returns the duty in PWM counts:
 *   e     = sat(r - y_fb)                                  (sig_frac)
 *   I_new = sat(I + align(ki_ts * e, ki_frac + sig_frac -> i_frac))
 *   p     = align(kp * e, kp_frac + sig_frac -> i_frac)
 *   u_raw = sat(p + I_new)
 *   anti-windup per mode (see wncs_pi.h)
 *   duty  = round_half_away(u / 2^i_frac), clamped to [u_min, u_max]
 */
int16_t wncs_pi_step(wncs_pi_t *pi, wncs_sig_t r, wncs_sig_t y_fb)
{
    const wncs_pi_config_t *c = &pi->c;
    (void)c; /* unused with the constants */
    wncs_sig_t e = wncs_sig_sub(r, y_fb);
    wncs_acc_t i_new = wncs_acc_add(
        pi->integ, wncs_mul_align(PI_KI_TS, e, (uint8_t)(PI_KI_FRAC + PI_SIG_FRAC), PI_I_FRAC));
    wncs_acc_t p = wncs_mul_align(PI_KP, e, (uint8_t)(PI_KP_FRAC + PI_SIG_FRAC), PI_I_FRAC);
    wncs_acc_t u_raw = wncs_acc_add(p, i_new);
    wncs_acc_t u;
    wncs_acc_t d;
    wncs_acc_t duty;

    switch (PI_MODE) {
    case WNCS_AW_THESIS:
        pi->integ = i_new;
        if (u_raw > PI_UMAX_I) {
            u = PI_UMAX_I;
            pi->integ = PI_THR_I;
        } else if (u_raw < PI_UMIN_I) {
            u = PI_UMIN_I;
            pi->integ = PI_UMIN_I;
        } else {
            u = u_raw;
        }
        break;
    case WNCS_AW_CLAMP:
        if ((u_raw > PI_UMAX_I && e > 0) || (u_raw < PI_UMIN_I && e < 0)) {
            u = pi_clamp(pi, wncs_acc_add(p, pi->integ));
        } else {
            pi->integ = i_new;
            u = pi_clamp(pi, u_raw);
        }
        break;
    case WNCS_AW_BACKCALC:
        u = pi_clamp(pi, u_raw);
        d = wncs_sig_from_acc(wncs_acc_sub(u, u_raw), (uint8_t)(PI_I_FRAC - PI_SIG_FRAC));
        pi->integ = wncs_acc_add(
            i_new, wncs_mul_align(PI_KB, (wncs_sig_t)d, (uint8_t)(PI_KB_FRAC + PI_SIG_FRAC), PI_I_FRAC));
        break;
    default: /* WNCS_AW_NONE */
        pi->integ = i_new;
        u = pi_clamp(pi, u_raw);
        break;
    }
    /* No clamp of the duty: every mode leaves u in [u_min 2^i_frac, u_max 2^i_frac] (the limits exactly, init
       checks that they fit), and rounding is monotone with round(u_lim 2^i_frac / 2^i_frac) = u_lim, so the
       duty is in [u_min, u_max] already (the clamp it replaces never changed a value: ~10 cycles on AVR). */
    duty = wncs_acc_rshift_round(u, PI_I_FRAC);
    return (int16_t)duty;
}
