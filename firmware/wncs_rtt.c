/*
 * wncs_rtt.c -- RTT delay estimator (thesis 4.3, eq. 4.2, Table 4.1). See wncs_rtt.h.
 */
#include "wncs_rtt.h"

/* The tag of an outstanding id in its slot: the id with its low bits (the slot's index, implied by the slot)
   replaced by 1; a free slot holds 0, which no outstanding id's tag equals. One compare tests "outstanding and
   this id" (a valid bit and a stored id took a flash-table bit lookup and two tests). */
static inline uint8_t rtt_tag(uint8_t id)
{
    return (uint8_t)((id & (uint8_t)~(WNCS_RTT_RING - 1u)) | 1u);
}

/* The send stamp of slot s: its byte offset s * 4 <= 124 computed in 8 bits (the array index widens s to 16 bits
   before scaling it: two 16-bit shifts on AVR); the same element. */
static inline uint32_t *rtt_stamp(wncs_rtt_t *r, uint8_t s)
{
    return (uint32_t *)(void *)((uint8_t *)r->t_send + (uint8_t)(s * (uint8_t)sizeof(uint32_t)));
}

/*
 * wncs_rtt_init -- estimate 0 (thesis Table 4.1, t_m = 0 at 0 ms), no outstanding
 * ids, vacant samples grow the estimate by ts_ms, clamp at max_ms.
 */
void wncs_rtt_init(wncs_rtt_t *r, uint16_t ts_ms, uint16_t max_ms)
{
    uint8_t i;
    for (i = 0; i < WNCS_RTT_RING; ++i) {
        r->t_send[i] = 0u;
        r->tag[i] = 0u; /* free */
    }
    r->ts_ms = ts_ms;
    r->max_ms = max_ms;
    r->estimate_ms = 0u;
    r->last_ms = 0u;
    r->fresh = 0u;
    r->started = 0u;
}

/*
 * wncs_rtt_on_send -- record t_1 (the send stamp of eq. 4.2) of message id; the
 * id's slot (id mod WNCS_RTT_RING) is overwritten, which makes the id sent WNCS_RTT_RING messages
 * earlier stale.
 */
void wncs_rtt_on_send(wncs_rtt_t *r, uint8_t id, uint32_t t_ms)
{
    uint8_t s = (uint8_t)(id & (WNCS_RTT_RING - 1u));
    *rtt_stamp(r, s) = t_ms;
    r->tag[s] = rtt_tag(id);
}

/*
 * wncs_rtt_on_recv -- message id came back at t_2 = t_ms:
 *   t_m = t_2 - t_1(id) - hold          (eq. 4.2 telescoped; modulo 2^32)
 * Returns 1 if the measurement was accepted (it becomes the candidate for the
 * next sample: "message rejection" keeps only the most recent), 0 if the id is
 * unknown / stale / already answered or hold exceeds the round trip.
 * A measurement above max_ms is clamped to max_ms.
 */
int wncs_rtt_on_recv(wncs_rtt_t *r, uint8_t id, uint32_t t_ms, uint16_t hold_ms)
{
    uint8_t s = (uint8_t)(id & (WNCS_RTT_RING - 1u));
    uint32_t dt;
    if (r->tag[s] != rtt_tag(id)) {
        return 0;                           /* unknown, stale or answered */
    }
    dt = t_ms - *rtt_stamp(r, s);           /* wrap-safe: unsigned modulo 2^32 */
#if defined(WNCS_ARCH_HAS_SUB_BORROW)
    /* dt - hold_ms and its borrow (dt < hold_ms) from one subtraction: the same test and value as below */
    if (dt >= 0x80000000u) {
        return 0;                           /* reply "before" the send: bogus   */
    }
    if (wncs_arch_sub_borrow(&dt, hold_ms)) {
        return 0;                           /* hold exceeds the round trip: bogus */
    }
    r->tag[s] = 0u;                         /* answered: a second reply is ignored */
#else
    if (dt >= 0x80000000u || dt < (uint32_t)hold_ms) {
        return 0;                           /* reply "before" the send: bogus   */
    }
    r->tag[s] = 0u;                         /* answered: a second reply is ignored */
    dt -= hold_ms;
#endif
    /* min(dt, max_ms) with the high half tested alone (dt >= 2^16 exceeds any uint16_t max_ms): the same value
       as the 32-bit compare, in 16-bit operations on AVR */
    r->last_ms = ((uint16_t)(dt >> 16) != 0u || (uint16_t)dt > r->max_ms) ? r->max_ms : (uint16_t)dt;
    r->fresh = 1u;
    return 1;
}

/*
 * wncs_rtt_sample -- the estimate t_m at a sample instant (thesis 4.2 rules):
 *   a measurement since the previous sample: t_m = the most recent one
 *   none (vacant sampling):                  t_m = min(t_m + Ts, max_ms)
 *   first sample:                            t_m unchanged (0)
 * t_ms is accepted for symmetry with the Python API; the rules do not use it.
 */
uint16_t wncs_rtt_sample(wncs_rtt_t *r, uint32_t t_ms)
{
    uint32_t grown;
    uint16_t est = r->estimate_ms; /* (the new estimate kept in a local: returned without a reload) */
    (void)t_ms;
    if (r->fresh) {
        est = r->last_ms;
        r->fresh = 0u;
    } else if (r->started) {
        grown = (uint32_t)est + r->ts_ms;
        est = (grown > r->max_ms) ? r->max_ms : (uint16_t)grown;
    }
    r->estimate_ms = est;
    r->started = 1u;
    return est;
}
