/*
 * Numeric golden driver: runs the generated controller step (wncs_design.h + the runtime) on a
 * fixed input sequence read from stdin, one sample per line:
 *     r y tau_ms          (r, y: signals in the design's signal format; tau_ms: RTT estimate)
 * and prints per sample:
 *     fb duty yhat yhat_d  (fb: PI feedback, duty: board PWM counts, yhat/yhat_d: Smith model outputs)
 * Built by tests/firmware/test_numeric_golden.py with the host gcc for the word size of the board.
 */
#include <stdio.h>
#include "wncs_design.h"
#include "wncs_pi.h"
#if WNCS_HAS_SMITH
#include "wncs_smith.h"
#endif

int main(void)
{
    wncs_pi_t pi;
    long r, y, tau;
#if WNCS_HAS_SMITH
    wncs_smith_t sm;
    if (wncs_smith_init(&sm, &wncs_smith_cfg) != 0) return 2;
#endif
    if (wncs_pi_init(&pi, &wncs_pi_cfg) != 0) return 2;
    while (scanf("%ld %ld %ld", &r, &y, &tau) == 3) {
        wncs_sig_t fb = (wncs_sig_t)y;
        long yh = 0, yd = 0;
        int16_t duty;
#if WNCS_HAS_SMITH
        if (WNCS_ADAPTIVE) wncs_smith_set_tau(&sm, (uint16_t)tau);
        fb = wncs_smith_feedback(&sm, (wncs_sig_t)y);
        yh = (long)sm.yhat;
        yd = (long)sm.yhat_d;
#else
        (void)tau;
#endif
        duty = wncs_pi_step(&pi, (wncs_sig_t)r, fb);
#if WNCS_HAS_SMITH
        wncs_smith_sent(&sm, duty);
#endif
        printf("%ld %d %ld %ld\n", (long)fb, (int)duty, yh, yd);
    }
    printf("sat %lu\n", (unsigned long)wncs_sat_events_get());
    return 0;
}
