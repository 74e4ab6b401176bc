/*
 * arch/avr/wncs_crc_avr.h -- the link protocol's CRC steps in AVR assembler (wncs_protocol.h's wncs_frame_crc_of).
 *
 * CRC-16/CCITT-FALSE of a frame's payload and its CRC-extra byte from the state after HDR, as the portable C
 * of wncs_protocol.h: the C compiler spends 20 cycles a step, this 13. One multiply by 32 gives x >> 3 (r1)
 * and x << 5 (r0) at once, and two steps per loop pass swap the roles of the two CRC registers instead of
 * moving them (an odd payload_len swaps them once and enters at the second step). tests/firmware/test_protocol.py runs
 * it in simavr against the bitwise CRC.
 */
#ifndef WNCS_CRC_AVR_H
#define WNCS_CRC_AVR_H

#include <stdint.h>

#if defined(__AVR_HAVE_MUL__)
#define WNCS_ARCH_HAS_FRAME_CRC 1
/* One step on the byte in t: x = h ^ t, x ^= x >> 4; then l ^ (x << 4) ^ (x >> 3) (the new high byte) is
   left in l and (x << 5) ^ x (the new low byte) in h. t must be an upper register (andi). */
#define WNCS_CRC_STEP_ASM_(h, l) \
    "eor %[" h "], %[t]\n\t" "mov %[t], %[" h "]\n\t" "swap %[t]\n\t" "andi %[t], 0x0F\n\t" \
    "eor %[" h "], %[t]\n\t" "mul %[" h "], %[c32]\n\t" "eor %[" l "], r1\n\t" \
    "mov %[t], %[" h "]\n\t" "swap %[t]\n\t" "andi %[t], 0xF0\n\t" "eor %[" l "], %[t]\n\t" \
    "eor %[" h "], r0\n\t"
static inline uint16_t wncs_frame_crc_of(const uint8_t *payload, uint8_t payload_len, uint16_t crc_hdr, uint8_t extra)
{
    const uint8_t *q = payload;
    uint8_t k = payload_len;
    uint8_t hi = (uint8_t)(crc_hdr >> 8), lo = (uint8_t)(crc_hdr & 0xFFu), t;
    const uint8_t c32 = 32u; /* x * 32: r1 = x >> 3, r0 = (x << 5) & 0xFF */
    __asm__(
        "sbrs %[k], 0\n\t"                 /* an even payload_len: from the first half */
        "rjmp 1f\n\t"
        "mov %[t], %[hi]\n\t" "mov %[hi], %[lo]\n\t" "mov %[lo], %[t]\n\t" /* odd: the roles swapped, */
        "rjmp 2f\n\t"                      /* from the second half */
        "1: ld %[t], %a[q]+\n\t"
        WNCS_CRC_STEP_ASM_("hi", "lo")      /* new high byte in lo, low byte in hi */
        "dec %[k]\n\t"                     /* k is odd after it, so never 0: the loop ends after a second half */
        "2: ld %[t], %a[q]+\n\t"
        WNCS_CRC_STEP_ASM_("lo", "hi")      /* back: high byte in hi, low byte in lo */
        "dec %[k]\n\t"
        "brne 1b\n\t"
        "mov %[t], %[extra]\n\t"
        WNCS_CRC_STEP_ASM_("hi", "lo")      /* the CRC: high byte in lo, low byte in hi */
        "clr __zero_reg__"                  /* mul wrote r1 */
        : [hi] "+r"(hi), [lo] "+r"(lo), [t] "=&d"(t), [q] "+e"(q), [k] "+r"(k)
        : [c32] "r"(c32), [extra] "r"(extra)
        : "r0", "memory");
    return (uint16_t)(((uint16_t)lo << 8) | hi);
}
#undef WNCS_CRC_STEP_ASM_
#endif /* __AVR_HAVE_MUL__ */

#endif /* WNCS_CRC_AVR_H */
