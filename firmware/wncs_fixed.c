/*
 * wncs_fixed.c -- the saturation-event counter of wncs_fixed.h.
 */
#include "wncs_fixed.h"

volatile wncs_satcount_t wncs_sat_events = 0u;

#if defined(__AVR__) && WNCS_WORD_BITS == 16
/* m >> n, m << n for a run-time n: the chains of shifts by constants (wncs_fixed.h). */
wncs_uacc_t wncs_uacc_shr_rt(wncs_uacc_t m, uint8_t n)
{
    if (n & 16u) { m >>= 16; WNCS_SHIFT_STEP(m); }
    if (n & 8u) { m >>= 8; WNCS_SHIFT_STEP(m); }
    if (n & 4u) { m >>= 4; WNCS_SHIFT_STEP(m); }
    if (n & 2u) { m >>= 2; WNCS_SHIFT_STEP(m); }
    if (n & 1u) { m >>= 1; }
    return m;
}

wncs_uacc_t wncs_uacc_shl_rt(wncs_uacc_t m, uint8_t n)
{
    if (n & 16u) { m <<= 16; WNCS_SHIFT_STEP(m); }
    if (n & 8u) { m <<= 8; WNCS_SHIFT_STEP(m); }
    if (n & 4u) { m <<= 4; WNCS_SHIFT_STEP(m); }
    if (n & 2u) { m <<= 2; WNCS_SHIFT_STEP(m); }
    if (n & 1u) { m <<= 1; }
    return m;
}
#endif

void wncs_sat_note(void)
{
    if (wncs_sat_events < WNCS_SATCOUNT_MAX) {
        wncs_sat_events = (wncs_satcount_t)(wncs_sat_events + 1u);
    }
}

/*
 * wncs_sat_events_get -- number of saturations since the last reset
 * (every saturating primitive of wncs_fixed.h counts one).
 */
wncs_satcount_t wncs_sat_events_get(void)
{
    return wncs_sat_events;
}

/*
 * wncs_sat_events_reset -- clear the counter.
 */
void wncs_sat_events_reset(void)
{
    wncs_sat_events = 0u;
}
