// SPDX-License-Identifier: MIT
// Vector table of the wncs 32-bit VM bare-metal on qemu's mps2-an385 (Makefile CROSS=cortex-m0plus):
// reset runs newlib's rdimon _start (semihosting: stdio, files, the command line, exit).
#include <unistd.h>

extern void _start(void);
extern char __stack_top[];

void Reset_Handler(void) {
    _start();
    for (;;) {
    }
}

// a fault ends the run with status 3 (semihosting SYS_EXIT) instead of hanging qemu
static void Fault_Handler(void) {
    _exit(3);
}

__attribute__((section(".isr_vector"), used)) void (*const wncs_vectors[16])(void) = {
    (void (*)(void))__stack_top, Reset_Handler, Fault_Handler, Fault_Handler, Fault_Handler, Fault_Handler,
    Fault_Handler, 0, 0, 0, 0, Fault_Handler, Fault_Handler, 0, Fault_Handler, Fault_Handler,
};
