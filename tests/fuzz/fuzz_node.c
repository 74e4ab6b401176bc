/*
 * libFuzzer target: the node steps of firmware/wncs_node.c under garbage link bytes. Built with a
 * generated project's include/wncs_design.h (wncs_node_cfg) and its lib/wncs runtime, at the
 * project's word size (-DWNCS_WORD_BITS).
 *
 * Input: byte 0 sets the schedule (a sample tick after every (byte0 % 16) + 1 link bytes, and
 * byte0 / 16 extra ms per tick of clock jitter); every further byte is one link byte, fed to a
 * controller node (wncs_ctrl_on_time, then wncs_ctrl_rx and wncs_ctrl_on_sensor on every accepted sensor
 * frame, at a time that advances through the tick) and to a plant node (wncs_plant_rx). At each tick
 * the plant sends a sensor frame (wncs_plant_on_tick) and the controller runs its link watchdog
 * (wncs_ctrl_on_loop).
 * Checked with abort() (besides ASan/UBSan):
 *   controller: every step that answers sends one well-formed control frame that decodes, names the
 *     sensor frame's sample (answer) and has seq + 1; its duty is the PI output within
 *     [u_min, u_max], as Q12 within 0..duty_q12_max; a step that does not answer (a late or early
 *     frame) leaves seq alone; a prediction answers the sample after the last one handled with the
 *     duty in use, seq + 1;
 *   plant: the duty in use is always within 0..duty_q12_max; it changes only when wncs_plant_rx
 *     reports an applied control frame or the failsafe stops the motor (then it is 0 and the
 *     frame says STOPPED); an applied frame answers a sample sent at most answer_max_age samples
 *     ago (the model counts the samples in 64 bits); a failsafe stop happens after exactly
 *     missed_frames_stop + 1 silent ticks; every sensor frame decodes. The counts of each tick are link
 *     bytes too (0 .. 65535): the motor interlock (wncs_guard.h) may latch a fault, and then the duty is
 *     0, the frame says STOPPED and the fault, and no control frame applies again.
 */
#include <stdint.h>
#include <stdlib.h>
#include "wncs_design.h"
#include "wncs_node.h"

#define CHECK(c) do { if (!(c)) { abort(); } } while (0)

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static wncs_ctrl_t ctrl;
    static wncs_smith_t smith;
    static wncs_plant_t plant;
    const wncs_node_config_t *c = &wncs_node_cfg;
    uint32_t now = 1000u;
    uint64_t sent = 0u;  /* sensor frames the plant has sent */
    uint32_t silent = 0u; /* ticks since the last applied control frame (model of the failsafe) */
    uint8_t every, jitter, since_tick = 0u, controlled = 0u, stopped = 0u;
    size_t i;
    if (size < 1u) {
        return 0;
    }
    every = (uint8_t)(data[0] % 16u + 1u);
    jitter = (uint8_t)(data[0] / 16u);
    CHECK(wncs_ctrl_init(&ctrl, c, &smith, now) == 0);
    wncs_plant_init(&plant, c);
    for (i = 1u; i < size; i++) {
        uint8_t b = data[i];
        uint16_t before = plant.duty_q12;
        /* controller: the time advances through the tick (the overdue deadline falls inside it) */
        uint32_t t_ctrl = now + (uint32_t)since_tick * c->ts_ms / every;
        {
            wncs_ctrl_out_t out;
            wncs_control_t cf;
            uint8_t seq = ctrl.seq, next = (uint8_t)(ctrl.last_sample + 1u);
            int16_t in_use = ctrl.duty;
            if (wncs_ctrl_on_time(&ctrl, c, t_ctrl, &out)) {
                CHECK(out.predicted == 1u && out.frame_len == WNCS_CONTROL_FRAME_LEN);
                CHECK(wncs_decode_control(out.frame, out.frame_len, &cf));
                CHECK(cf.answer == next && out.sample == next && ctrl.last_sample == next);
                CHECK(cf.seq == (uint8_t)(seq + 1u) && ctrl.seq == cf.seq);
                CHECK(out.duty == in_use && cf.duty == wncs_duty_q12(c, out.duty) && cf.duty <= c->duty_q12_max);
            } else {
                CHECK(ctrl.seq == seq);
            }
        }
        if (wncs_ctrl_rx(&ctrl, b)) {
            wncs_ctrl_out_t out;
            wncs_control_t cf;
            wncs_sensor_t m = ctrl.parser.msg.sensor;
            uint8_t seq = ctrl.seq;
            wncs_ctrl_on_sensor(&ctrl, c, &m, t_ctrl, &out);
            if (out.frame_len == 0u) {
                CHECK(ctrl.seq == seq && out.predicted == 0u); /* late or early: nothing sent */
            } else {
                CHECK(out.frame_len == WNCS_CONTROL_FRAME_LEN);
                CHECK(wncs_decode_control(out.frame, out.frame_len, &cf));
                CHECK(cf.answer == m.sample && out.sample == m.sample);
                CHECK(cf.seq == (uint8_t)(seq + 1u) && ctrl.seq == cf.seq);
                CHECK(c->pi == 0 || (out.duty >= c->pi->u_min && out.duty <= c->pi->u_max));
                CHECK(cf.duty == wncs_duty_q12(c, out.duty) && cf.duty <= c->duty_q12_max);
            }
        }
        /* plant */
        if (wncs_plant_rx(&plant, c, b, now)) {
            uint8_t answer = plant.parser.msg.control.answer;
            uint64_t last, age;
            CHECK(sent > 0u);
            last = sent - 1u;
            age = (uint8_t)((uint8_t)last - answer);
            CHECK(age <= last && age <= c->answer_max_age);
            CHECK(plant.duty_q12 <= c->duty_q12_max);
            CHECK(plant.guard.fault == WNCS_FAULT_NONE); /* a latched fault: never applied */
            controlled = 1u;
            stopped = 0u;
            silent = 0u;
        } else {
            CHECK(plant.duty_q12 == before); /* nothing else moves the motor between ticks */
        }
        if (++since_tick >= every) {
            wncs_plant_out_t out;
            wncs_sensor_t m;
            since_tick = 0u;
            now += c->ts_ms + jitter;
            silent++;
            uint8_t was_fault = (uint8_t)(plant.guard.fault != WNCS_FAULT_NONE);
            uint16_t held = plant.duty_q12;
            wncs_plant_on_tick(&plant, c, (uint16_t)(b * 257u), now, &out);
            CHECK(wncs_decode_sensor(out.frame, out.frame_len, &m));
            CHECK(m.sample == (uint8_t)sent);
            CHECK(wncs_status_fault(m.status) == plant.guard.fault);
            sent++;
            if (plant.guard.fault != WNCS_FAULT_NONE) {
                CHECK(plant.duty_q12 == 0u && out.duty_q12 == 0u);
                CHECK(out.pwm_write == (uint8_t)(!was_fault && (held != 0u || !stopped)) || (controlled && !stopped
                      && silent > c->missed_frames_stop && out.pwm_write == 1u));
                stopped = 1u;
            } else if (controlled && !stopped && silent > c->missed_frames_stop) {
                CHECK(out.pwm_write == 1u && out.duty_q12 == 0u && plant.duty_q12 == 0u);
                stopped = 1u;
            } else {
                CHECK(out.pwm_write == 0u);
            }
            CHECK((m.status & WNCS_STATUS_STOPPED) != 0u ? stopped : !stopped);
            CHECK(out.duty_q12 == plant.duty_q12 && plant.duty_q12 <= c->duty_q12_max);
            (void)wncs_ctrl_on_loop(&ctrl, c, now);
        }
    }
    return 0;
}
