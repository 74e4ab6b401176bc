/*
 * arch/avr/wncs_auth_avr.c -- wncs_chaskey_permute in AVR assembler (see arch/avr/wncs_auth_avr.h).
 * Compiles to nothing where the AVR layer is not selected (the host, the Cortex-M3, WNCS_PORTABLE).
 *
 * The state v0..v3 lives in r18-r21, r22-r25, r26 r27 r12 r13 and r14-r17 (least significant byte
 * first); Z holds the pointer, r0 counts the passes of four rounds. A round (wncs_auth.c, the paper's
 * fig. 2) written on the words' bytes in their current order:
 *
 *   v0 += v1;  v1 = rotl(v1, 5);  v1 ^= v0;  v0 = rotl(v0, 16);
 *   v2 += v3;  v3 = rotl(v3, 8);  v3 ^= v2;
 *   v0 += v3;  v3 = rotl(v3, 13); v3 ^= v0;
 *   v2 += v1;  v1 = rotl(v1, 7);  v1 ^= v2;  v2 = rotl(v2, 16);
 *
 * A rotation by 8 or 16 moves no byte: the bytes (x0 x1 x2 x3) of the rotated word are (x3 x0 x1 x2) or
 * (x2 x3 x0 x1), and the next instructions name them so. rotl 5 is that by 8 and three single-bit
 * rotations right, rotl 13 by 16 and three right, rotl 7 by 8 and one right (6 cycles each: the bit
 * leaving the bottom is kept in T and put back at the top). One round leaves v0, v1 and v2 renamed by 16
 * and v3 by 24, so after four rounds every byte is back in its register: the loop body is four rounds.
 */
#include "../../wncs_auth.h"

#if defined(WNCS_ARCH_AVR) && defined(WNCS_ARCH_HAS_CHASKEY_PERMUTE)

#define A_STR_(x) #x
#define A_STR(x) A_STR_(x)
#define A_ADD(x0, x1, x2, x3, y0, y1, y2, y3) \
    "add " #x0 "," #y0 "\n\tadc " #x1 "," #y1 "\n\tadc " #x2 "," #y2 "\n\tadc " #x3 "," #y3 "\n\t"
#define A_EOR(x0, x1, x2, x3, y0, y1, y2, y3) \
    "eor " #x0 "," #y0 "\n\teor " #x1 "," #y1 "\n\teor " #x2 "," #y2 "\n\teor " #x3 "," #y3 "\n\t"
/* one bit right: bit 0 of the low byte to T, the word shifted right, T into bit 7 of the high byte */
#define A_ROTR1(p0, p1, p2, p3) \
    "bst " #p0 ",0\n\tlsr " #p3 "\n\tror " #p2 "\n\tror " #p1 "\n\tror " #p0 "\n\tbld " #p3 ",7\n\t"
#define A_ROTR3(p0, p1, p2, p3) A_ROTR1(p0, p1, p2, p3) A_ROTR1(p0, p1, p2, p3) A_ROTR1(p0, p1, p2, p3)
/* one round on v0 = (a0..a3), v1 = (b0..b3), v2 = (c0..c3), v3 = (d0..d3); it leaves
   v0 = (a2 a3 a0 a1), v1 = (b2 b3 b0 b1), v2 = (c2 c3 c0 c1), v3 = (d1 d2 d3 d0) */
#define A_ROUND(a0, a1, a2, a3, b0, b1, b2, b3, c0, c1, c2, c3, d0, d1, d2, d3) \
    A_ADD(a0, a1, a2, a3, b0, b1, b2, b3)     /* v0 += v1                                  */ \
    A_ROTR3(b3, b0, b1, b2)                   /* v1 = rotl(v1, 5): by 8 = (b3 b0 b1 b2)    */ \
    A_EOR(b3, b0, b1, b2, a0, a1, a2, a3)     /* v1 ^= v0; v0 = rotl(v0, 16) = (a2 a3 a0 a1) */ \
    A_ADD(c0, c1, c2, c3, d0, d1, d2, d3)     /* v2 += v3; v3 = rotl(v3, 8) = (d3 d0 d1 d2) */ \
    A_EOR(d3, d0, d1, d2, c0, c1, c2, c3)     /* v3 ^= v2                                  */ \
    A_ADD(a2, a3, a0, a1, d3, d0, d1, d2)     /* v0 += v3                                  */ \
    A_ROTR3(d1, d2, d3, d0)                   /* v3 = rotl(v3, 13): by 16 = (d1 d2 d3 d0)  */ \
    A_EOR(d1, d2, d3, d0, a2, a3, a0, a1)     /* v3 ^= v0                                  */ \
    A_ADD(c0, c1, c2, c3, b3, b0, b1, b2)     /* v2 += v1                                  */ \
    A_ROTR1(b2, b3, b0, b1)                   /* v1 = rotl(v1, 7): by 8 = (b2 b3 b0 b1)    */ \
    A_EOR(b2, b3, b0, b1, c0, c1, c2, c3)     /* v1 ^= v2; v2 = rotl(v2, 16) = (c2 c3 c0 c1) */

__asm__(".section .text.wncs_chaskey_permute,\"ax\",@progbits\n"
        ".global wncs_chaskey_permute\n"
        ".type wncs_chaskey_permute, @function\n"
        "wncs_chaskey_permute:\n\t"
        "push r12\n\tpush r13\n\tpush r14\n\tpush r15\n\tpush r16\n\tpush r17\n\t"
        "movw r30, r24\n\t"
        "ldi r16, " A_STR(WNCS_CHASKEY_ROUNDS) " / 4\n\t"
        "mov r0, r16\n\t"
        "ld r18, Z\n\tldd r19, Z+1\n\tldd r20, Z+2\n\tldd r21, Z+3\n\t"
        "ldd r22, Z+4\n\tldd r23, Z+5\n\tldd r24, Z+6\n\tldd r25, Z+7\n\t"
        "ldd r26, Z+8\n\tldd r27, Z+9\n\tldd r12, Z+10\n\tldd r13, Z+11\n\t"
        "ldd r14, Z+12\n\tldd r15, Z+13\n\tldd r16, Z+14\n\tldd r17, Z+15\n"
        "1:\n\t"
        A_ROUND(r18, r19, r20, r21, r22, r23, r24, r25, r26, r27, r12, r13, r14, r15, r16, r17)
        A_ROUND(r20, r21, r18, r19, r24, r25, r22, r23, r12, r13, r26, r27, r15, r16, r17, r14)
        A_ROUND(r18, r19, r20, r21, r22, r23, r24, r25, r26, r27, r12, r13, r16, r17, r14, r15)
        A_ROUND(r20, r21, r18, r19, r24, r25, r22, r23, r12, r13, r26, r27, r17, r14, r15, r16)
        "dec r0\n\t"
        "breq 2f\n\t"
        "rjmp 1b\n"
        "2:\n\t"
        "st Z, r18\n\tstd Z+1, r19\n\tstd Z+2, r20\n\tstd Z+3, r21\n\t"
        "std Z+4, r22\n\tstd Z+5, r23\n\tstd Z+6, r24\n\tstd Z+7, r25\n\t"
        "std Z+8, r26\n\tstd Z+9, r27\n\tstd Z+10, r12\n\tstd Z+11, r13\n\t"
        "std Z+12, r14\n\tstd Z+13, r15\n\tstd Z+14, r16\n\tstd Z+15, r17\n\t"
        "pop r17\n\tpop r16\n\tpop r15\n\tpop r14\n\tpop r13\n\tpop r12\n\t"
        "ret\n"
        ".size wncs_chaskey_permute, .-wncs_chaskey_permute\n"
        ".text\n");

#endif
