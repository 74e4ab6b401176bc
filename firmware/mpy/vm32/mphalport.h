// SPDX-License-Identifier: MIT
// The HAL of the wncs 32-bit VM: stdio on the process's file descriptors, nothing else.
static inline void mp_hal_set_interrupt_char(int c) {
    (void)c;
}

// no pins: the generic virtual-pin API (extmod/virtpin.h, not in the sdist) is not wanted
#define mp_hal_pin_obj_t int
