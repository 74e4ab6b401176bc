/* SPDX-License-Identifier: MIT */
/* wncs_steptime -- a node's own step time: the longest loop() since reset and the loops that overran.
 *
 * loop() notes its duration (micros() at its end minus at its start, modulo 2^32) once per call. The
 * longest is kept (saturating at 65535 us) and every loop longer than the design's overrun limit
 * (WNCS_OVERRUN_US: the fraction sampling.overrun of Ts) is counted (saturating at 65535), so a step
 * that takes too long is reported in the log's step_max_us and overruns columns, never absorbed.
 * The MicroPython twin is wncs_node.StepTime.
 */
#ifndef WNCS_STEPTIME_H
#define WNCS_STEPTIME_H

#include <stdint.h>

typedef struct {
    uint16_t max_us;   /* the longest loop() since reset, us (65535: that long or longer) */
    uint16_t overruns; /* loops longer than the overrun limit (saturates at 65535)          */
} wncs_steptime_t;

static inline void wncs_steptime_init(wncs_steptime_t *t)
{
    t->max_us = 0u;
    t->overruns = 0u;
}

/* One loop() of us microseconds, against the overrun limit overrun_us. */
static inline void wncs_steptime_note(wncs_steptime_t *t, uint32_t us, uint32_t overrun_us)
{
    if (us > t->max_us) {
        t->max_us = us > 65535u ? 65535u : (uint16_t)us;
    }
    if (us > overrun_us && t->overruns < 65535u) {
        t->overruns++;
    }
}

#endif
