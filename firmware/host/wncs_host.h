/*
 * wncs_host.h -- the board-side functions of the host layer (implemented in wncs_host.cpp),
 * used by firmware/host/wncs_board.h. The Python-facing hooks are declared in wncs_host.cpp.
 */
#ifndef WNCS_HOST_H
#define WNCS_HOST_H
#include <stdint.h>
#ifdef __cplusplus
extern "C" {
#endif
void wncs_host_board_init(uint8_t with_encoder, uint8_t with_tick);
uint8_t wncs_host_tick_take(uint16_t *counts);
void wncs_host_pwm_write_q12(uint16_t duty_q12);
uint32_t wncs_host_session(void);
#ifdef __cplusplus
}
#endif
#endif
