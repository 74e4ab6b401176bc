/*
 * wncs_rtt.h -- round-trip-time delay estimator (thesis 4.2-4.3, eq. 4.1/4.2,
 * Table 4.1; docs/formats.md "The RTT estimator").
 *
 *   on_send(id, t)        message id left at t (ms, millis())
 *   on_recv(id, t, hold)  message id came back at t; measurement t - t_send(id) - hold
 *                         (eq. 4.2 telescopes to t_recv - t_send); unknown, stale,
 *                         duplicate or negative (hold too large) measurements are ignored
 *   sample(t)             at a sample instant: the most recent measurement since the
 *                         previous sample (normal / delayed transmission / message
 *                         rejection), else estimate + Ts (vacant sampling); the very
 *                         first sample returns the initial 0 without growing it.
 *                         The estimate is clamped to max_ms (an outage saturates it).
 *
 * Times are uint32_t milliseconds; every difference is taken modulo 2^32, so the
 * estimator is unaffected by the millis() wrap (49.7 days) as long as a message
 * is outstanding for less than 2^31 ms.  Ids are uint8_t sequence numbers; the
 * send times of the last WNCS_RTT_RING ids (wncs_variants.h, generated from
 * wncs/registry.py) are kept in a ring indexed by id mod WNCS_RTT_RING; a slot is
 * freed by its reply, so a second reply is ignored, and an id older than
 * WNCS_RTT_RING sends is stale (its slot holds a newer id).
 */
#ifndef WNCS_RTT_H
#define WNCS_RTT_H

#include <stdint.h>
#include "wncs_fixed.h"
#include "wncs_variants.h"

#if (WNCS_RTT_RING & (WNCS_RTT_RING - 1u)) != 0u || WNCS_RTT_RING < 2u || WNCS_RTT_RING > 32u
#error "WNCS_RTT_RING must be a power of two in 2..32"
#endif

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    uint32_t t_send[WNCS_RTT_RING]; /* send time of the id in each slot          */
    uint8_t tag[WNCS_RTT_RING];     /* outstanding id in the slot: the id with its low bits (= the slot)
                                       replaced by 1; 0: free (none outstanding, or answered) */
    uint16_t ts_ms;                 /* sampling period Ts (vacant-sample growth)  */
    uint16_t max_ms;                /* clamp of the estimate                      */
    uint16_t estimate_ms;           /* t_m                                         */
    uint16_t last_ms;               /* most recent measurement since last sample  */
    uint8_t fresh;                  /* a measurement arrived since last sample     */
    uint8_t started;                /* the first sample has been taken             */
} wncs_rtt_t;

void wncs_rtt_init(wncs_rtt_t *r, uint16_t ts_ms, uint16_t max_ms);
void wncs_rtt_on_send(wncs_rtt_t *r, uint8_t id, uint32_t t_ms);
int wncs_rtt_on_recv(wncs_rtt_t *r, uint8_t id, uint32_t t_ms, uint16_t hold_ms);
uint16_t wncs_rtt_sample(wncs_rtt_t *r, uint32_t t_ms);

#ifdef __cplusplus
}
#endif

#endif /* WNCS_RTT_H */
