/*
 * wncs_consts.h -- the design's numbers as compile-time constants, or none.
 *
 * This copy is the runtime's default: it defines nothing, so every module reads its shift counts,
 * gains, limits and model order from its configuration struct at run time (the runtime tests and
 * any hand-written use of the runtime). A generated project's lib/wncs/wncs_consts.h replaces it
 * (templates/runtime/wncs_consts.h.j2, rendered by wncs.firmware.render_c from the very integers of
 * include/wncs_design.h): then WNCS_K_* are defined and the modules use them instead, so the compiler
 * emits byte moves and constant shifts (AVR has no barrel shifter: a 32-bit shift by a run-time count
 * is a loop of ~7 cycles per bit) and straight-line filters of the known order. The init functions
 * refuse (return -1) a configuration that disagrees with the constants, so the two cannot drift.
 * The arithmetic is the same either way (bit-exact: tests/firmware/test_numeric_golden.py).
 */
#ifndef WNCS_CONSTS_H
#define WNCS_CONSTS_H
#endif /* WNCS_CONSTS_H */
