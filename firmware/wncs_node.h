/*
 * wncs_node.h -- the logic of the wncs nodes (thesis 3.10, 4.3, 4.8; fig. 3.14, 4.17, 4.24) as
 * portable C99 over small state structs: no Arduino header, no I/O, no clock of its own.
 *
 * A sketch (templates/roles/<role>.cpp.j2) is board glue around these functions: it reads the
 * link bytes and the sample tick, calls the step with the time (millis()) and the encoder count,
 * and writes what the step returns (the frame to send, the PWM duty) and the log values.
 *
 *   controller node (event driven, one step per plant sample: measured or predicted):
 *     wncs_ctrl_init / wncs_ctrl_rx (one link byte) / wncs_ctrl_on_sensor (the per-frame step:
 *     restart rules, RTT estimator, Smith predictor, PI, control frame) / wncs_ctrl_on_time (at the
 *     top of loop() when no link byte waits: a sensor frame overdue is predicted and its sample
 *     answered) / wncs_ctrl_on_loop (the link watchdog, once per loop()).
 *   plant node (clock driven, one step per sample tick; control applied on arrival):
 *     wncs_plant_init / wncs_plant_rx (one link byte: applies a control frame) /
 *     wncs_plant_on_tick (sensor frame, link watchdog).
 *   wired loop (one board, no link): wncs_wired_init / wncs_wired_on_tick.
 *   setpoint (profile, potentiometer, serial "S<rps>\n" parser): wncs_setpoint_*.
 *
 * wncs.sim.smith.ReferenceController is the float mirror of the controller and wired steps (same
 * rules, same order, same names); tests/firmware/test_node_c.py runs both on the same frames.
 *
 * One configuration, generated into include/wncs_design.h as `wncs_node_cfg`, serves every role. It is
 * passed to every call (the same one each time) and not kept in the state structs: the state is
 * only what changes.
 */
#ifndef WNCS_NODE_H
#define WNCS_NODE_H

#include <stdint.h>
#include "wncs_fixed.h"
#include "wncs_pi.h"
#include "wncs_rtt.h"
#include "wncs_smith.h"
#include "wncs_fresh.h"
#include "wncs_guard.h"
#include "wncs_protocol.h"

#ifdef __cplusplus
extern "C" {
#endif

/* Setpoint sources (WNCS_SETPOINT_*), the catch-up bound (WNCS_LOST_FRAMES_MAX) and the saturated
   hold (WNCS_HOLD_SATURATED_MS) come from the generated wncs_variants.h (wncs.registry). */

/* Frames flagged BOOT by the plant after a reset. */
#define WNCS_BOOT_FRAMES 8u

typedef struct {
    uint16_t ts_ms;                  /* sampling period Ts                                      */
    uint8_t missed_frames_stop;      /* failsafe: sample periods without a frame (< 255),        */
                                     /* link.failsafe_s rounded up to samples                    */
    uint16_t rtt_max_ms;             /* RTT estimate clamp                                      */
    uint8_t sig_frac;                /* fractional bits of every signal                         */
    wncs_coef_t rpc;                 /* rps per encoder count, rpc_frac fractional bits          */
    uint8_t rpc_frac;                /* (>= sig_frac)                                          */
    uint16_t pwm_full;               /* board PWM full scale (counts)                           */
    uint16_t duty_q12_max;           /* link duty full scale (Q12 of full PWM: 4095)            */
    uint16_t duty_q12_a, duty_q12_b; /* 16-bit boards: duty -> Q12 without a division when        */
    uint16_t duty_q12_m;             /* m != 0: a duty + ((b duty + pwm_full/2) m) >> 16 (checked  */
                                     /* by the generator for every duty, fixeddesign.duty_q12_split) */
    uint8_t setpoint_source;         /* WNCS_SETPOINT_*                                        */
    uint8_t profile_len;             /* >= 1                                                   */
    const uint32_t *profile_ms;      /* from profile_ms[i] on the setpoint is profile_sig[i]     */
    const wncs_sig_t *profile_sig;
    wncs_sig_t pot_full;             /* setpoint of the full potentiometer / largest serial one */
    const wncs_pi_config_t *pi;      /* controller and wired; 0 for the other roles              */
    const wncs_smith_config_t *smith; /* Smith predictor; 0: plain PI                           */
    uint8_t adaptive;                /* 1: the predictor's delay is the RTT estimate             */
    uint8_t answer_max_age;          /* plant: a control frame answers one of its last this many */
                                     /* samples or is refused (wncs_fresh.h; 1..255)             */
    uint16_t overdue_ms;             /* controller: a sensor frame not arrived this long after its */
                                     /* expected arrival is predicted (1..ts_ms-1; link.overdue_s) */
    wncs_guard_config_t guard;       /* plant, wired: the motor interlock's limits (wncs_guard.h)  */
} wncs_node_config_t;

/* ------------------------------------------------------------------ units */

/* counts -> rps in the signal format: round(counts * rpc / 2^(rpc_frac - sig_frac)), saturating. */
wncs_sig_t wncs_speed_from_counts(const wncs_node_config_t *c, uint16_t counts);
/* board PWM counts -> link duty (Q12 of full scale), rounded. */
uint16_t wncs_duty_q12(const wncs_node_config_t *c, int16_t duty);
/* rps x 100 (for the log) from a signal. */
int32_t wncs_crps(const wncs_node_config_t *c, wncs_sig_t v);

/* ------------------------------------------------------------------ setpoint */

typedef struct {
    uint32_t period_ms;              /* the profile repeats with this period                     */
    uint32_t t0_ms;                  /* millis() at the start                                    */
    uint32_t base_ms;                /* offset of the current repetition from t0 (k * period)    */
    uint32_t win_ms, win_len;        /* millis() window [win_ms, win_ms + win_len) of the step    */
                                     /* found last (win_len 0: none)                             */
    wncs_sig_t win_sp;               /* its setpoint                                             */
    wncs_sig_t pot_sp;               /* setpoint of the last potentiometer reading               */
    int32_t serial_acc;              /* digits of "S<rps>" so far; -1: not inside a command      */
    wncs_sig_t serial_sp;            /* last setpoint received                                   */
} wncs_setpoint_t;

void wncs_setpoint_init(wncs_setpoint_t *s, const wncs_node_config_t *c, uint32_t t0_ms);
/* A potentiometer reading (0..1023) for the next wncs_setpoint_at (source pot). */
void wncs_setpoint_pot(wncs_setpoint_t *s, const wncs_node_config_t *c, uint16_t q10);
/* One character of the serial setpoint command "S<whole rps>\n" (source serial); anything else,
 * and a number of more than 6 digits, abandons the command. */
void wncs_setpoint_serial(wncs_setpoint_t *s, const wncs_node_config_t *c, int ch);
/* The setpoint at millis() = now_ms. */
wncs_sig_t wncs_setpoint_at(wncs_setpoint_t *s, const wncs_node_config_t *c, uint32_t now_ms);
/* x mod period without a division (shift and subtract, at most 32 steps; period > 0). */
uint32_t wncs_urem32(uint32_t x, uint32_t period);

/* ------------------------------------------------------------------ controller node */

typedef struct {
    wncs_parser_t parser;
    wncs_pi_t pi;
    wncs_rtt_t rtt;
    wncs_smith_t *smith;             /* 0 without a predictor                                    */
    wncs_setpoint_t setpoint;
    uint32_t last_rx_ms;             /* millis() of the last accepted sensor frame               */
    uint16_t expect_ms;              /* expected arrival of sample last_sample + 1's frame (the low */
                                     /* 16 bits of millis(): it is always within a few Ts of now) */
    int16_t duty;                    /* the duty in use: of the last control frame sent          */
    uint8_t seq;                     /* seq of the last control frame sent                       */
    uint8_t last_sample;             /* the last sample handled (measured or predicted)          */
    uint8_t have_sample;             /* last_sample is valid (0 after a restart)                 */
    uint8_t link_up;                 /* frames arrive (0 at start and after an outage)           */
    uint8_t plant_stopped;           /* the last frame had status STOPPED                        */
    uint8_t plant_fault;             /* the fault code of the last frame (WNCS_FAULT_*)           */
    uint8_t plant_boot;              /* the last frame had status BOOT (a plant just reset)       */
#if WNCS_LINK_TAG_LEN
    const wncs_auth_key_t *key;      /* the pair's key (wncs_ctrl_set_key)                       */
    uint32_t session;                /* the plant's session of the last authenticated frame      */
    uint32_t rx_index;               /* its sample index (the window: 1..127 past it)             */
    uint32_t ans_index;              /* index of last_sample (a control frame's tag binds it)     */
    uint8_t have_session;            /* session is valid                                         */
#endif
} wncs_ctrl_t;

typedef struct {
    uint8_t frame[WNCS_CONTROL_FRAME_LEN]; /* the control frame to send                          */
    uint8_t frame_len;               /* 0: nothing to send (a late or early frame: no step)       */
    uint8_t sample;                  /* the sample counter answered                              */
    uint8_t restarted;               /* 1: PI (and predictor) restarted from rest at this frame   */
    uint8_t predicted;               /* 1: y is the prediction of a sample whose frame is overdue */
    uint8_t held;                    /* 1: the answer repeats the duty in use (no PI step: a predicted */
                                     /* sample, a burst's frame); not logged                     */
    wncs_sig_t r, y, y_fb;           /* setpoint, measured speed, PI feedback (signal format)    */
    int16_t duty;                    /* PI output, board PWM counts                              */
    uint16_t tau_ms;                 /* RTT estimate                                             */
    uint8_t fault;                   /* the plant's latched motor fault (WNCS_FAULT_*, 0: none)    */
} wncs_ctrl_out_t;

/* Returns 0, or -1 if the PI or the predictor configuration is invalid (or smith storage is
 * missing for a predictor configuration). smith: storage for the predictor, 0 without one. */
int wncs_ctrl_init(wncs_ctrl_t *n, const wncs_node_config_t *c, wncs_smith_t *smith, uint32_t now_ms);
#if WNCS_LINK_TAG_LEN
/* The pair's key, after wncs_ctrl_init (authenticated link): every sensor frame's tag is checked and a
 * frame is accepted only 1..127 samples past the last authenticated one of the plant's session; another
 * session (a plant that rebooted) is taken when its frame is flagged BOOT or the link is down. */
void wncs_ctrl_set_key(wncs_ctrl_t *n, const wncs_auth_key_t *key);
#endif
/* One received link byte: 1 if it completed an accepted sensor frame (in n->parser.msg.sensor). */
uint8_t wncs_ctrl_rx(wncs_ctrl_t *n, uint8_t b);
/* The per-frame step (thesis 4.3, 4.8, fig. 4.17/4.24) for an accepted sensor frame. out->frame_len is 0
 * (nothing to send, nothing to log) for a frame of a sample already handled (predicted: its measurement
 * corrects the model's error and the RTT estimate only); out->held is 1 for a frame arriving less than
 * Ts/4 after the previous one (a released burst: the model steps with the measurement, the PI does not
 * run, the answer repeats the duty in use; not logged). */
void wncs_ctrl_on_sensor(wncs_ctrl_t *n, const wncs_node_config_t *c, const wncs_sensor_t *m, uint32_t now_ms,
                         wncs_ctrl_out_t *out);
/* At the top of every loop() in which no link byte waits: if the next sample's frame is overdue (now
 * past its expected arrival + max(overdue_ms, RTT/16), the link up), step the model over the sample
 * (out->y = yhat_d, its prediction) and fill out with a control frame answering it with the duty in use:
 * returns 1 (send it), else 0. One sample per call; the next one is expected Ts later. */
uint8_t wncs_ctrl_on_time(wncs_ctrl_t *n, const wncs_node_config_t *c, uint32_t now_ms, wncs_ctrl_out_t *out);
/* The link watchdog at the end of every loop(): after missed_frames_stop sample periods without
 * a frame the link is down (the next frame restarts the loop from rest) and the parser restarts
 * (a rebooted plant restarts its sample counter). Returns link_up. */
uint8_t wncs_ctrl_on_loop(wncs_ctrl_t *n, const wncs_node_config_t *c, uint32_t now_ms);

/* ------------------------------------------------------------------ plant node */

typedef struct {
    wncs_parser_t parser;
    wncs_fresh_t fresh;              /* which samples a control frame may answer (wncs_fresh.h)  */
    uint32_t refused;                /* control frames refused by the freshness gate             */
    uint32_t applied_ms;             /* millis() when the duty in use was applied                */
    uint32_t bad_seen;               /* parser error count at the last sensor frame              */
    uint16_t duty_q12;               /* duty in use (Q12 of full PWM)                            */
    uint8_t echo;                    /* seq of the control frame in use                          */
    uint8_t missed;                  /* samples since the last control frame (saturating)        */
    uint8_t stopped;                 /* the watchdog stopped the motor (after control was applied)*/
    uint8_t controlled;              /* a control frame has been applied since reset              */
    uint8_t booting;                 /* sensor frames still to flag BOOT                          */
    uint8_t clamped;                 /* the duty in use was clamped to duty_q12_max               */
    wncs_guard_t guard;              /* the motor interlock: a latched fault holds the PWM at 0    */
#if WNCS_LINK_TAG_LEN
    const wncs_auth_key_t *key;      /* the pair's key (wncs_plant_set_key)                      */
    uint32_t session;                /* this boot's session, in every sensor frame               */
#endif
} wncs_plant_t;

typedef struct {
    uint8_t frame[WNCS_SENSOR_FRAME_LEN]; /* the sensor frame to send                            */
    uint8_t frame_len;
    uint8_t pwm_write;               /* 1: write duty_q12 to the PWM (the watchdog stopped it)   */
    uint16_t duty_q12;
    wncs_sensor_t msg;               /* what the frame carries                                  */
} wncs_plant_out_t;

/* Returns 0, or -1 if the configuration is not the one the build's constants were generated for: then
 * WNCS_FAULT_INIT is latched (wncs_plant_fault: duty 0, STOPPED, the fault in every sensor frame). */
int wncs_plant_init(wncs_plant_t *p, const wncs_node_config_t *c);
#if WNCS_LINK_TAG_LEN
/* The pair's key and this boot's session (a number no earlier boot drew: the board's), after
 * wncs_plant_init (authenticated link): a control frame applies only if its tag is that of the
 * session and index of the sample it answers. */
void wncs_plant_set_key(wncs_plant_t *p, const wncs_auth_key_t *key, uint32_t session);
#endif
/* One received link byte: 1 if it completed and applied a control frame (write p->duty_q12).
 * A control frame the parser accepts is applied only if it answers one of the last answer_max_age
 * samples, newer than the last answer applied and sent after a failsafe stop (wncs_fresh.h; else
 * p->refused counts it). While stopped the parser's control window is forgotten before every byte
 * (wncs_parser_forget): the answer gate alone decides, so a rebooted controller (seq restarted)
 * is not locked out and a replayed burst of old frames never restarts the motor. */
uint8_t wncs_plant_rx(wncs_plant_t *p, const wncs_node_config_t *c, uint8_t b, uint32_t now_ms);
/* Apply an accepted control frame: the duty (clamped to duty_q12_max) from now on. */
void wncs_plant_on_control(wncs_plant_t *p, const wncs_node_config_t *c, const wncs_control_t *m, uint32_t now_ms);
/* The sample tick: failsafe (after missed_frames_stop samples without control: duty 0, STOPPED,
 * wncs_fresh_stop), the motor interlock (wncs_guard.h: a stall or overspeed latches a fault, duty 0,
 * STOPPED and FAULT, and no control frame applies until wncs_plant_init), then the sensor frame of the
 * sample with its encoder counts (counted as sent: the caller sends out->frame before it feeds the next
 * link byte). */
void wncs_plant_on_tick(wncs_plant_t *p, const wncs_node_config_t *c, uint16_t counts, uint32_t now_ms,
                        wncs_plant_out_t *out);
/* Latch a fault found outside the interlock (WNCS_FAULT_INIT: a board init failed): duty 0 from now on. */
void wncs_plant_fault(wncs_plant_t *p, uint8_t fault);
/* 1 while under control (a duty applied, not stopped): the LED. */
uint8_t wncs_plant_under_control(const wncs_plant_t *p);
/* The duty in use in board PWM counts (for the log; divides). */
uint32_t wncs_plant_pwm_counts(const wncs_plant_t *p, const wncs_node_config_t *c);

/* ------------------------------------------------------------------ wired loop */

typedef struct {
    wncs_pi_t pi;
    wncs_setpoint_t setpoint;
    wncs_guard_t guard;              /* the motor interlock: a latched fault holds the PWM at 0    */
    uint16_t duty_q12;               /* the duty in use (written at the last tick)               */
    uint8_t sample;                  /* sample counter of the next tick                          */
} wncs_wired_t;

typedef struct {
    uint8_t sample;
    wncs_sig_t r, y;                 /* setpoint, measured speed (signal format)                 */
    int16_t duty;                    /* board PWM counts                                        */
    uint16_t duty_q12;               /* the duty to write (Q12 of full PWM)                      */
    uint8_t fault;                   /* the latched motor fault (WNCS_FAULT_*): duty 0, PI at rest */
} wncs_wired_out_t;

/* Returns 0, or -1 if the PI configuration is invalid or not the build's: then WNCS_FAULT_INIT is
 * latched (duty 0 from the first tick, the fault in the log). */
int wncs_wired_init(wncs_wired_t *w, const wncs_node_config_t *c, uint32_t now_ms);
/* One tick: the interlock on the duty in use and the counts (a latched fault: duty 0 and the PI at rest
 * until wncs_wired_init), else setpoint, PI and the new duty. */
void wncs_wired_on_tick(wncs_wired_t *w, const wncs_node_config_t *c, uint16_t counts, uint32_t now_ms,
                        wncs_wired_out_t *out);

#ifdef __cplusplus
}
#endif

#endif /* WNCS_NODE_H */
