/*
 * wncs_guard.h -- the motor interlock of the nodes that drive the motor (plant, wired): a fault of the
 * motor's own sensor stops the motor and latches, until the node is reset.
 *
 * Once per sample, with the duty in use and the encoder counts of the sample:
 *   stall      no edge for guard_still_ms of samples with the duty at least guard_duty_q12 at both of
 *              their ticks (a sample at a lower duty pauses the count, an edge restarts it): a cut
 *              encoder wire, an encoder stuck high or low, a blocked rotor (the controller sees no
 *              speed and winds the duty up);
 *   overspeed  more than guard_over_counts counts in each of guard_over_samples samples in a row: far
 *              above the motor's top speed, noise on the encoder line.
 * The limits are derived by the generator from the identified model and the encoder
 * (wncs.design.guard); the ABI's ranges exclude 0, so a generated node cannot run without them.
 * guard_still_ms = 0 (a hand-written configuration of the runtime tests) leaves the interlock idle.
 */
#ifndef WNCS_GUARD_H
#define WNCS_GUARD_H

#include <stdint.h>
#include "wncs_variants.h"

#ifdef __cplusplus
extern "C" {
#endif

typedef struct {
    uint16_t duty_q12;       /* at or above it (Q12 of full PWM) the motor must turn              */
    uint16_t still_ms;       /* that duty this long without an edge: FAULT_STALL (0: idle)          */
    uint16_t over_counts;    /* counts of a sample above this: an overspeed sample                 */
    uint8_t over_samples;    /* overspeed samples in a row: FAULT_OVERSPEED                        */
} wncs_guard_config_t;

typedef struct {
    uint16_t still_ms;       /* ms driven without an edge so far (saturating)                      */
    uint16_t last_duty_q12;  /* the duty in use at the last tick                                   */
    uint8_t over;            /* overspeed samples in a row (saturating)                            */
    uint8_t fault;           /* WNCS_FAULT_*, latched (0: none)                                    */
} wncs_guard_t;

void wncs_guard_init(wncs_guard_t *g);
/* One sample of ts_ms: the duty in use now and the encoder counts of the sample. Returns the latched
 * fault (WNCS_FAULT_NONE while there is none); once latched it stays until wncs_guard_init. */
uint8_t wncs_guard_tick(wncs_guard_t *g, const wncs_guard_config_t *c, uint16_t ts_ms, uint16_t duty_q12,
                        uint16_t counts);
/* Latch a fault from outside the interlock (WNCS_FAULT_INIT: a board init failed). */
void wncs_guard_latch(wncs_guard_t *g, uint8_t fault);
/* The sensor frame's status bit of a fault (WNCS_STATUS_FAULT_*; 0 for none), and back: the fault of a
 * status byte (WNCS_FAULT_NONE if no fault bit is set). */
uint8_t wncs_fault_status(uint8_t fault);
uint8_t wncs_status_fault(uint8_t status);

#ifdef __cplusplus
}
#endif

#endif /* WNCS_GUARD_H */
