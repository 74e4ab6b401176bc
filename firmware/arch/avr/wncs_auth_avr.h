/*
 * arch/avr/wncs_auth_avr.h -- the AVR layer of wncs_auth.h: Chaskey's permutation in assembler
 * (arch/avr/wncs_auth_avr.c).
 *
 * avr-gcc keeps the four 32-bit words in memory and rotates them one bit at a time in loops; this keeps
 * the 16 state bytes in registers, does the rotations by 8 and 16 by naming the bytes in another order
 * (no instruction) and the remaining 1- and 3-bit rotations through the carry. Included by wncs_auth.h
 * through wncs_arch.h (WNCS_ARCH_AUTH_H); tests/firmware/test_linkauth.py runs it in simavr against the
 * portable C and the published vectors and bounds its cycles, bench/bench_cycles.py measures the link's
 * cost on the controller.
 */
#ifndef WNCS_AUTH_AVR_H
#define WNCS_AUTH_AVR_H

#define WNCS_ARCH_HAS_CHASKEY_PERMUTE 1

#endif /* WNCS_AUTH_AVR_H */
