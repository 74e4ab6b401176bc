/*
 * wncs_fresh.h -- the plant's freshness gate: act only on answers to recent samples.
 *
 * Every control frame names the plant sample it answers (field "answer": the
 * sample number of the sensor frame the controller was handling). The plant
 * counts the samples it has sent in 32 bits and applies a control frame only if
 *
 *   - it answers a sample the plant has sent, at most max_age samples ago
 *     (the answer byte is mapped to the latest sent sample with that low byte), and
 *   - that sample is newer than the sample answered by the last frame applied
 *     (duplicates, replays and reordered frames are refused), and
 *   - after a failsafe stop, the sample was sent after the stop
 *     (a restart needs a fresh answer, not one that waited out the outage).
 *
 * The gate needs nothing from the frame parser: whatever happened to its
 * sequence window (re-initialised, a rebooted controller restarting its seq),
 * a frame that answers an old sample never reaches the PWM. The counters are
 * uint32_t: they wrap after 2^32 samples (2.7 years at Ts = 20 ms).
 */
#ifndef WNCS_FRESH_H
#define WNCS_FRESH_H

#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    uint32_t sent;    /* sensor frames sent since reset; the last one carried (uint8_t)(sent - 1) */
    uint32_t floor;   /* oldest (32-bit) sample an answer may still answer                        */
    uint8_t max_age;  /* samples                                                                    */
    uint8_t last_verdict;
} wncs_fresh_t;

/* Verdicts of wncs_fresh_accept (last_verdict). */
#define WNCS_FRESH_OK 0u        /* applied */
#define WNCS_FRESH_UNSENT 1u    /* answers a sample not sent yet (or nothing sent since reset) */
#define WNCS_FRESH_TOO_OLD 2u   /* older than max_age samples */
#define WNCS_FRESH_REPEATED 3u  /* not newer than the last answer applied, or sent before a stop */

void wncs_fresh_init(wncs_fresh_t *f, uint8_t max_age);
/* The sample number (low byte) the next sensor frame carries; call wncs_fresh_sent() after sending it. */
uint8_t wncs_fresh_next_sample(const wncs_fresh_t *f);
void wncs_fresh_sent(wncs_fresh_t *f);
/* The verdict on a control frame answering sample byte `answer` (WNCS_FRESH_*), and in *k the 32-bit index of
 * that sample (set unless UNSENT or TOO_OLD); nothing changes. */
uint8_t wncs_fresh_find(const wncs_fresh_t *f, uint8_t answer, uint32_t *k);
/* 1 if a control frame answering sample byte `answer` may be applied now (then later answers must be newer). */
uint8_t wncs_fresh_accept(wncs_fresh_t *f, uint8_t answer);
/* Failsafe stop: only answers to samples sent from now on restart the motor. */
void wncs_fresh_stop(wncs_fresh_t *f);

#ifdef __cplusplus
}
#endif

#endif /* WNCS_FRESH_H */
