/*
 * arch/avr/wncs_smith_avr.h -- the AVR layer of the Smith predictor's hot spots (wncs_smith.h): the feedback
 * sum y + yhat - yhat_d on the overflow flag, and the 3-term all-pass's 2^F x[k-2] term by bytes. The same
 * integers and saturation events as the portable C (tests/firmware/test_smith_avr.py). Included by wncs_smith.h
 * through wncs_arch.h (WNCS_ARCH_SMITH_H), after the fixed-point primitives it falls back on.
 */
#ifndef WNCS_SMITH_AVR_H
#define WNCS_SMITH_AVR_H

#if WNCS_WORD_BITS == 16

/*
 * wncs_arch_smith_y_fb -- y_meas + yh - yd saturated to a signal (wncs_smith_y_fb) in 16 bits: d = yh - yd, then
 * y_meas + d, each with the signed-overflow flag V of its last byte operation. Where neither overflows the sum is
 * exact and in range; where only the second does, y_meas + d left the signal range towards d's sign, and that
 * limit is the exact sum's saturation; where the first does (a model error beyond the signal range) it returns 0
 * and the sum is taken in the accumulator. ~10 cycles where the accumulator form takes ~30.
 */
#define WNCS_ARCH_HAS_SMITH_Y_FB 1
WNCS_INLINE wncs_sig_t wncs_arch_smith_y_fb(wncs_sig_t y_meas, wncs_sig_t yh, wncs_sig_t yd)
{
    wncs_sig_t d = yh, r = y_meas;
    uint8_t ov = 0u;
    __asm__("sub %A0, %A2" "\n\t" "sbc %B0, %B2" "\n\t" "brvc .+2" "\n\t" "ldi %1, 1" : "+r"(d), "+d"(ov) : "r"(yd));
    if (ov == 0u) {
        __asm__("add %A0, %A2" "\n\t" "adc %B0, %B2" "\n\t" "brvc .+2" "\n\t" "ldi %1, 1" : "+r"(r), "+d"(ov) : "r"(d));
        if (ov != 0u) {
            WNCS_SAT_NOTE();
            r = d > 0 ? WNCS_SIG_MAX : WNCS_SIG_MIN;
        }
        return r;
    }
    return wncs_sig_sat((wncs_acc_t)y_meas + (wncs_acc_t)yh - (wncs_acc_t)yd);
}

/*
 * wncs_arch_smith_add_x_2f -- acc + x 2^frac, a plain sum (wncs_smith_add_x_2f), for a compile-time 8 <= frac
 * <= 15 by bytes: x 2^frac has x's bits from bit frac on, i.e. a low byte 0, a second byte x's low byte
 * << (frac - 8) and a high half x >> (16 - frac) (arithmetic); they are added to acc's three upper bytes with the
 * carry (3 cycles and a few single-bit steps, where the hardware product with 2^frac and its 32-bit add take ~25).
 */
#define WNCS_ARCH_HAS_SMITH_ADD_X_2F 1
WNCS_INLINE wncs_acc_t wncs_arch_smith_add_x_2f(wncs_acc_t acc, wncs_sig_t x, uint8_t frac)
{
    if (__builtin_constant_p(frac) && frac >= 8u && frac <= 15u) {
        int16_t hi = (int16_t)(x >> (16u - frac));
        uint8_t lo = (uint8_t)x, i;
        for (i = 8u; i < frac; ++i) {
            lo = (uint8_t)(lo << 1); /* single-bit steps: gcc -Os makes a loop of the shift by (frac - 8) here */
            WNCS_SHIFT_STEP(lo);
        }
        __asm__("add %B0, %1" "\n\t" "adc %C0, %A2" "\n\t" "adc %D0, %B2" : "+r"(acc) : "r"(lo), "r"(hi));
        return acc;
    }
    return (wncs_acc_t)((wncs_uacc_t)acc + (wncs_uacc_t)wncs_mul((wncs_coef_t)((wncs_uacc_t)1u << frac), x));
}

#endif /* WNCS_WORD_BITS == 16 */

#endif /* WNCS_SMITH_AVR_H */
