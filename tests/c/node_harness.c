/*
 * ctypes harness of the node steps (firmware/wncs_node.c) for tests/firmware/test_node_c.py.
 *
 * Built with the host gcc, per generated project (its include/wncs_design.h gives wncs_node_cfg)
 * and word size (-DWNCS_WORD_BITS=16 for the Uno, 32 for the Due), together with the project's
 * lib/wncs C files. One node of each kind lives in static storage; every value crosses as int64_t so
 * that Python sees no struct layout.
 */
#include <stdint.h>
#include "wncs_design.h"
#include "wncs_node.h"

static wncs_node_config_t cfg;
static wncs_ctrl_t ctrl;
static wncs_smith_t ctrl_smith;
static wncs_smith_t probe; /* a bare predictor with the node's configuration */
static wncs_plant_t plant;
static wncs_wired_t wired;
static wncs_setpoint_t sp;
static uint32_t sp_ms[64];
static wncs_sig_t sp_sig[64];
static wncs_ctrl_out_t ctrl_out;
static wncs_plant_out_t plant_out;

int h_word_bits(void) { return WNCS_WORD_BITS; }
int h_sig_frac(void) { return (int)wncs_node_cfg.sig_frac; }
int h_has_smith(void) { return wncs_node_cfg.smith != 0; }
int h_missed_frames_stop(void) { return (int)wncs_node_cfg.missed_frames_stop; }
int h_ts_ms(void) { return (int)wncs_node_cfg.ts_ms; }

/* ------------------------------------------------------------------ units */
int64_t h_speed(uint16_t counts) { return (int64_t)wncs_speed_from_counts(&wncs_node_cfg, counts); }
int64_t h_duty_q12(int16_t duty) { return (int64_t)wncs_duty_q12(&wncs_node_cfg, duty); }
int64_t h_crps(int64_t v) { return (int64_t)wncs_crps(&wncs_node_cfg, (wncs_sig_t)v); }
uint32_t h_urem32(uint32_t x, uint32_t p) { return wncs_urem32(x, p); }

/* ------------------------------------------------------------------ setpoint */
/* A configuration with the given setpoint source and profile (len <= 64). */
int h_sp_config(int source, const uint32_t *ms, const int64_t *sig, int len, int64_t full)
{
    int i;
    if (len < 1 || len > 64) return -1;
    cfg = wncs_node_cfg;
    for (i = 0; i < len; i++) {
        sp_ms[i] = ms[i];
        sp_sig[i] = (wncs_sig_t)sig[i];
    }
    cfg.setpoint_source = (uint8_t)source;
    cfg.profile_len = (uint8_t)len;
    cfg.profile_ms = sp_ms;
    cfg.profile_sig = sp_sig;
    cfg.pot_full = (wncs_sig_t)full;
    return 0;
}
void h_sp_init(uint32_t t0) { wncs_setpoint_init(&sp, &cfg, t0); }
int64_t h_sp_at(uint32_t now) { return (int64_t)wncs_setpoint_at(&sp, &cfg, now); }
void h_sp_serial(int ch) { wncs_setpoint_serial(&sp, &cfg, ch); }
void h_sp_pot(uint16_t q10) { wncs_setpoint_pot(&sp, &cfg, q10); }

/* ------------------------------------------------------------------ controller */
int h_ctrl_init(uint32_t now)
{
    cfg = wncs_node_cfg;
    if (cfg.smith != 0 && wncs_smith_init(&probe, cfg.smith) != 0) return -2;
    return wncs_ctrl_init(&ctrl, &cfg, &ctrl_smith, now);
}

static void ctrl_report(int64_t *out)
{
    wncs_control_t c;
    out[0] = ctrl_out.duty;
    out[1] = ctrl_out.tau_ms;
    out[2] = ctrl_out.r;
    out[3] = ctrl_out.y;
    out[4] = ctrl_out.y_fb;
    out[5] = ctrl_out.restarted;
    out[6] = ctrl_out.sample;
    out[7] = ctrl_out.frame_len;
    if (wncs_decode_control(ctrl_out.frame, ctrl_out.frame_len, &c)) {
        out[8] = c.seq;
        out[9] = c.duty;
    } else {
        out[8] = out[9] = -1;
    }
}

/* One sensor frame, straight into the step; out[10] as ctrl_report. */
void h_ctrl_sensor(int sample, int counts, int echo, int hold, int status, uint32_t now, int64_t *out)
{
    wncs_sensor_t m;
    m.sample = (uint8_t)sample;
    m.counts = (uint16_t)counts;
    m.echo = (uint8_t)echo;
    m.hold_ms = (uint8_t)hold;
    m.status = (uint8_t)status;
    wncs_ctrl_on_sensor(&ctrl, &cfg, &m, now, &ctrl_out);
    ctrl_report(out);
}

/* Link bytes as the sketch feeds them: each accepted sensor frame runs the step (rows of 10 in out). */
int h_ctrl_rx(const uint8_t *buf, int n, uint32_t now, int64_t *out, int cap)
{
    int i, steps = 0;
    for (i = 0; i < n; i++) {
        if (wncs_ctrl_rx(&ctrl, buf[i])) {
            wncs_ctrl_on_sensor(&ctrl, &cfg, &ctrl.parser.msg.sensor, now, &ctrl_out);
            if (steps < cap) ctrl_report(out + 10 * steps);
            steps++;
        }
    }
    return steps;
}

int h_ctrl_loop(uint32_t now) { return wncs_ctrl_on_loop(&ctrl, &cfg, now); }

/* The overdue check (wncs_ctrl_on_time): 1 and out[10] as ctrl_report if it predicted a sample, else 0. */
int h_ctrl_time(uint32_t now, int64_t *out)
{
    if (!wncs_ctrl_on_time(&ctrl, &cfg, now, &ctrl_out)) return 0;
    ctrl_report(out);
    return 1;
}

/* Prediction state: expect_ms (low 16 bits of millis()), the duty in use, yhat_d, yhat, overdue_ms. */
void h_ctrl_pred_state(int64_t *out)
{
    out[0] = (int64_t)ctrl.expect_ms;
    out[1] = ctrl.duty;
    out[2] = ctrl.smith != 0 ? (int64_t)ctrl.smith->yhat_d : 0;
    out[3] = ctrl.smith != 0 ? (int64_t)ctrl.smith->yhat : 0;
    out[4] = cfg.overdue_ms;
}

int h_ctrl_frame(uint8_t *buf)
{
    uint8_t i;
    for (i = 0; i < ctrl_out.frame_len; i++) buf[i] = ctrl_out.frame[i];
    return ctrl_out.frame_len;
}

void h_ctrl_state(int64_t *out)
{
    out[0] = ctrl.link_up;
    out[1] = ctrl.plant_stopped;
    out[2] = ctrl.have_sample;
    out[3] = ctrl.last_sample;
    out[4] = ctrl.seq;
    out[5] = (int64_t)ctrl.pi.integ;
    out[6] = ctrl.smith != 0 ? (int64_t)ctrl.smith->yhat : 0;
    out[7] = ctrl.smith != 0 ? (int64_t)ctrl.smith->u_prev : 0;
    out[8] = (int64_t)ctrl.parser.counters.frames;
    out[9] = (int64_t)ctrl.parser.counters.stale;
}

/* The bare predictor: feedback(y) / sent(duty) / set_tau, to replay what the node should do. */
int64_t h_probe_feedback(int64_t y) { return (int64_t)wncs_smith_feedback(&probe, (wncs_sig_t)y); }
void h_probe_sent(int duty) { wncs_smith_sent(&probe, (int16_t)duty); }
void h_probe_set_tau(int tau) { wncs_smith_set_tau(&probe, (uint16_t)tau); }
void h_probe_reset(void) { wncs_smith_reset(&probe); }

/* ------------------------------------------------------------------ plant */
void h_plant_init(void)
{
    cfg = wncs_node_cfg;
    wncs_plant_init(&plant, &cfg);
}

/* Link bytes; returns the number of control frames applied. */
int h_plant_rx(const uint8_t *buf, int n, uint32_t now)
{
    int i, applied = 0;
    for (i = 0; i < n; i++) applied += wncs_plant_rx(&plant, &cfg, buf[i], now);
    return applied;
}

/* One tick; out = sample, counts, echo, hold_ms, status, pwm_write, duty_q12, frame_len, frame decodes. */
void h_plant_tick(int counts, uint32_t now, int64_t *out)
{
    wncs_sensor_t m;
    wncs_plant_on_tick(&plant, &cfg, (uint16_t)counts, now, &plant_out);
    out[0] = plant_out.msg.sample;
    out[1] = plant_out.msg.counts;
    out[2] = plant_out.msg.echo;
    out[3] = plant_out.msg.hold_ms;
    out[4] = plant_out.msg.status;
    out[5] = plant_out.pwm_write;
    out[6] = plant_out.duty_q12;
    out[7] = plant_out.frame_len;
    out[8] = wncs_decode_sensor(plant_out.frame, plant_out.frame_len, &m) && m.sample == plant_out.msg.sample
             && m.status == plant_out.msg.status;
}

int h_plant_frame(uint8_t *buf)
{
    uint8_t i;
    for (i = 0; i < plant_out.frame_len; i++) buf[i] = plant_out.frame[i];
    return plant_out.frame_len;
}

void h_plant_state(int64_t *out)
{
    out[0] = plant.duty_q12;
    out[1] = plant.missed;
    out[2] = plant.stopped;
    out[3] = plant.controlled;
    out[4] = plant.booting;
    out[5] = plant.clamped;
    out[6] = wncs_plant_under_control(&plant);
    out[7] = (int64_t)wncs_plant_pwm_counts(&plant, &cfg);
}

/* ------------------------------------------------------------------ wired */
int h_wired_init(uint32_t now)
{
    cfg = wncs_node_cfg;
    return wncs_wired_init(&wired, &cfg, now);
}

void h_wired_tick(int counts, uint32_t now, int64_t *out)
{
    wncs_wired_out_t o;
    wncs_wired_on_tick(&wired, &cfg, (uint16_t)counts, now, &o);
    out[0] = o.sample;
    out[1] = o.r;
    out[2] = o.y;
    out[3] = o.duty;
    out[4] = o.duty_q12;
}
