/*
 * wncs_guard.c -- the motor interlock. See wncs_guard.h.
 */
#include "wncs_guard.h"
#include "wncs_protocol.h"

void wncs_guard_init(wncs_guard_t *g)
{
    g->still_ms = 0u;
    g->last_duty_q12 = 0u;
    g->over = 0u;
    g->fault = WNCS_FAULT_NONE;
}

void wncs_guard_latch(wncs_guard_t *g, uint8_t fault)
{
    if (g->fault == WNCS_FAULT_NONE) {
        g->fault = fault;
    }
}

uint8_t wncs_guard_tick(wncs_guard_t *g, const wncs_guard_config_t *c, uint16_t ts_ms, uint16_t duty_q12,
                        uint16_t counts)
{
    uint8_t driven = (uint8_t)(duty_q12 >= c->duty_q12 && g->last_duty_q12 >= c->duty_q12);
    g->last_duty_q12 = duty_q12;
    if (g->fault != WNCS_FAULT_NONE || c->still_ms == 0u) {
        return g->fault;
    }
    if (counts != 0u) {
        g->still_ms = 0u; /* an edge: the motor turns */
    } else if (driven) { /* (a duty the motor may stand still at pauses the count, it does not restart it) */
        g->still_ms = (uint16_t)(g->still_ms > 0xFFFFu - ts_ms ? 0xFFFFu : g->still_ms + ts_ms);
        if (g->still_ms >= c->still_ms) {
            g->fault = WNCS_FAULT_STALL;
        }
    }
    if (counts > c->over_counts) {
        if (g->over < 255u) {
            g->over++;
        }
        if (g->over >= c->over_samples) {
            g->fault = WNCS_FAULT_OVERSPEED;
        }
    } else {
        g->over = 0u;
    }
    return g->fault;
}

uint8_t wncs_fault_status(uint8_t fault)
{
    switch (fault) {
    case WNCS_FAULT_STALL:
        return (uint8_t)WNCS_STATUS_FAULT_STALL;
    case WNCS_FAULT_OVERSPEED:
        return (uint8_t)WNCS_STATUS_FAULT_OVERSPEED;
    case WNCS_FAULT_INIT:
        return (uint8_t)WNCS_STATUS_FAULT_INIT;
    default:
        return 0u;
    }
}

uint8_t wncs_status_fault(uint8_t status)
{
    if (status & WNCS_STATUS_FAULT_STALL) {
        return (uint8_t)WNCS_FAULT_STALL;
    }
    if (status & WNCS_STATUS_FAULT_OVERSPEED) {
        return (uint8_t)WNCS_FAULT_OVERSPEED;
    }
    return (uint8_t)((status & WNCS_STATUS_FAULT_INIT) ? WNCS_FAULT_INIT : WNCS_FAULT_NONE);
}
