/*
 * wncs_arch.h -- the architecture layer of the runtime: which folder of arch/ a build uses.
 *
 * The runtime is portable C99 (wncs_fixed.h, the modules); an architecture may add what is its own in a
 * folder arch/<name>/, included through the macros below:
 *
 *   WNCS_ARCH_MEM_H    const tables in program memory (WNCS_PROGMEM, WNCS_READ_COEF, WNCS_READ_CHAR,
 *                      WNCS_READ_U32): where the data lives, so always used on the chip
 *   WNCS_ARCH_FIXED_H  faster code for the fixed-point primitives and the modules' hot spots (wncs_arch_*
 *                      hooks announced by WNCS_ARCH_HAS_* macros), giving the very integers and saturation
 *                      events of the portable C
 *   WNCS_ARCH_SMITH_H  the Smith predictor's hot spots (wncs_smith.h)
 *   WNCS_ARCH_CRC_H    the link protocol's CRC steps (wncs_protocol.h)
 *   WNCS_ARCH_AUTH_H   Chaskey's permutation, the link's MAC (wncs_auth.h)
 *
 * One macro, WNCS_PORTABLE, selects the portable C for everything but the memory placement: the host and
 * the Cortex-M3 build it always, and the AVR build with -DWNCS_PORTABLE is held to the same outputs as the
 * AVR layer on simavr (tests/sim/test_simavr.py). A new chip is a new folder and a branch here.
 */
#ifndef WNCS_ARCH_H
#define WNCS_ARCH_H

#if defined(__AVR__)
#  define WNCS_ARCH_MEM_H "arch/avr/wncs_mem_avr.h"
#  if defined(__GNUC__) && !defined(WNCS_PORTABLE)
#    define WNCS_ARCH_AVR 1
#    define WNCS_ARCH_FIXED_H "arch/avr/wncs_fixed_avr.h"
#    define WNCS_ARCH_SMITH_H "arch/avr/wncs_smith_avr.h"
#    define WNCS_ARCH_CRC_H "arch/avr/wncs_crc_avr.h"
#    define WNCS_ARCH_AUTH_H "arch/avr/wncs_auth_avr.h"
#  endif
#endif

#endif /* WNCS_ARCH_H */
