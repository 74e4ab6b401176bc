/*
 * wncs_fixed.c -- the saturation-event counter of wncs_fixed.h.
 */
#include "wncs_fixed.h"

#if defined(WNCS_ARCH_SAT_EVENTS_ATTR)
WNCS_ARCH_SAT_EVENTS_ATTR /* the architecture layer names the counter in assembly */
#endif
volatile wncs_satcount_t wncs_sat_events = 0u;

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
