/*
 * wncs_board.h -- the host board layer of the wncs emulator. It replaces the generated
 * include/wncs_board.h (templates/boards/<board>.h.j2) when a generated project is compiled with
 * -I firmware/host first, and provides the same names:
 *   WNCS_BOARD_NAME, WNCS_*_PIN, WNCS_PWM_MAX, WNCS_LINK, WNCS_LOG, WNCS_LOG_BAUD, WNCS_AT_PORT,
 *   wncs_board_init, wncs_tick_take, wncs_pwm_write_q12, wncs_pot_read_q10.
 * The tick is raised by the emulator (wncs_host_tick: one sample with its encoder count), the
 * PWM is recorded with the board's own Q12 -> counts conversion (WNCS_HOST_PWM_MAX, taken from
 * the generated board header at build time), the potentiometer reads an emulator-set value.
 * Ports: WNCS_LOG = Serial (0), WNCS_LINK = Serial1 (1), WNCS_AT_PORT = Serial2 (2).
 */
#ifndef WNCS_BOARD_H
#define WNCS_BOARD_H
#include <Arduino.h>
#include "wncs_host.h"

#ifndef WNCS_HOST_PWM_MAX
#error "compile the host board layer with -DWNCS_HOST_PWM_MAX=<board PWM full scale> (wncs.emulator does)"
#endif
#ifndef WNCS_HOST_BOARD_NAME
#define WNCS_HOST_BOARD_NAME "host"
#endif

#define WNCS_BOARD_NAME WNCS_HOST_BOARD_NAME
#define WNCS_PWM_PIN 9
#define WNCS_DIR_A_PIN 7
#define WNCS_DIR_B_PIN 8
#define WNCS_ENCODER_PIN 2
#define WNCS_POT_PIN A0
#define WNCS_LED_PIN 13
#define WNCS_PWM_MAX WNCS_HOST_PWM_MAX
#define WNCS_LINK Serial1
#define WNCS_LOG Serial
#ifndef WNCS_HOST_LOG_BAUD
#define WNCS_HOST_LOG_BAUD 115200
#endif
#define WNCS_LOG_BAUD WNCS_HOST_LOG_BAUD
#define WNCS_LOG_BYTES_PER_LOOP 255u /* the host's log port never blocks: a whole line per pass */
#define WNCS_LOG_QUIET() 1             /* ... and is the emulator's record: never held back */
#define WNCS_AT_PORT Serial2

/* The host has no hardware watchdog: arming and kicking it do nothing. */
static inline void wncs_watchdog_arm(void) {}
static inline void wncs_watchdog_kick(void) {}

static inline void wncs_board_init(uint8_t with_encoder, uint8_t with_tick)
{
    wncs_host_board_init(with_encoder, with_tick);
}

/* The emulator hands whole counts per sample, after its model of the boards' glitch filter
   (wncs.sim.sensorfault): no edge is rejected here. */
static inline uint16_t wncs_encoder_glitches(void) { return 0u; }

/* True once per sample raised by the emulator; *counts gets that sample's encoder edges. */
static inline uint8_t wncs_tick_take(uint16_t *counts)
{
    return wncs_host_tick_take(counts);
}

/* Duty as a Q12 fraction of full scale (0..4095) -> recorded, and converted like the board. */
static inline void wncs_pwm_write_q12(uint16_t duty_q12)
{
    wncs_host_pwm_write_q12(duty_q12);
}

static inline uint16_t wncs_pot_read_q10(void)
{
    return (uint16_t)analogRead(WNCS_POT_PIN);
}
/* This boot's session (authenticated link): the emulator's (wncs_host_set_session), as a board's drawn value. */
static inline uint32_t wncs_board_session(void)
{
    return wncs_host_session();
}
#endif
