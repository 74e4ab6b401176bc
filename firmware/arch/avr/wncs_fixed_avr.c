/*
 * arch/avr/wncs_fixed_avr.c -- the out-of-line part of the AVR layer (arch/avr/wncs_fixed_avr.h):
 * wncs_sat_note_keep, the saturation count of WNCS_SAT_NOTE() in assembly, and the run-time shift chains.
 * Compiles to nothing where the AVR layer is not selected (the host, the Cortex-M3, WNCS_PORTABLE).
 */
#include "../../wncs_fixed.h"

#if defined(WNCS_ARCH_AVR)
#if defined(WNCS_SAT_NOTE_KEEP)
/* wncs_sat_note_keep -- wncs_sat_note() (the 16-bit counter up by one unless at its maximum) saving every
   register and SREG it uses: WNCS_SAT_NOTE's call clobbers nothing (wncs_fixed.h). */
__asm__(".section .text.wncs_sat_note_keep,\"ax\",@progbits\n"
        ".global wncs_sat_note_keep\n"
        ".type wncs_sat_note_keep, @function\n"
        "wncs_sat_note_keep:\n"
        "  push r24\n"
        "  in   r24, 0x3f\n" /* SREG */
        "  push r24\n"
        "  push r25\n"
        "  lds  r24, wncs_sat_events\n"
        "  lds  r25, wncs_sat_events+1\n"
        "  adiw r24, 1\n"
        "  breq 1f\n"        /* at WNCS_SATCOUNT_MAX: it stays there */
        "  sts  wncs_sat_events+1, r25\n"
        "  sts  wncs_sat_events, r24\n"
        "1:\n"
        "  pop  r25\n"
        "  pop  r24\n"
        "  out  0x3f, r24\n"
        "  pop  r24\n"
        "  ret\n"
        ".size wncs_sat_note_keep, .-wncs_sat_note_keep\n"
        ".text\n");
#endif

#if WNCS_WORD_BITS == 16
/* m >> n, m << n for a run-time n: the chains of shifts by constants (wncs_fixed_avr.h). */
wncs_uacc_t wncs_uacc_shr_rt(wncs_uacc_t m, uint8_t n)
{
    if (n & 16u) { m >>= 16; WNCS_SHIFT_STEP(m); }
    if (n & 8u) { m >>= 8; WNCS_SHIFT_STEP(m); }
    if (n & 4u) { m >>= 4; WNCS_SHIFT_STEP(m); }
    if (n & 2u) { m >>= 2; WNCS_SHIFT_STEP(m); }
    if (n & 1u) { m >>= 1; }
    return m;
}

wncs_uacc_t wncs_uacc_shl_rt(wncs_uacc_t m, uint8_t n)
{
    if (n & 16u) { m <<= 16; WNCS_SHIFT_STEP(m); }
    if (n & 8u) { m <<= 8; WNCS_SHIFT_STEP(m); }
    if (n & 4u) { m <<= 4; WNCS_SHIFT_STEP(m); }
    if (n & 2u) { m <<= 2; WNCS_SHIFT_STEP(m); }
    if (n & 1u) { m <<= 1; }
    return m;
}
#endif
#else
typedef int wncs_fixed_avr_unused_t; /* ISO C wants a declaration in every translation unit */
#endif /* WNCS_ARCH_AVR */
