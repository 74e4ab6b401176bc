/*
 * arch/avr/wncs_fixed_avr.h -- the AVR layer of the fixed-point primitives (wncs_fixed.h): assembly for
 * avr-gcc on the ATmega328P (the Uno), giving the very integers and saturation events of the portable C.
 *
 * Included by wncs_fixed.h through wncs_arch.h (WNCS_ARCH_FIXED_H) after the word-size types, the
 * saturation counter and WNCS_INLINE, before the primitives. Each hook below is announced by a
 * WNCS_ARCH_HAS_* macro; a primitive whose hook exists calls it first, and a hook that returns 0 (or is
 * absent) leaves the value to the portable C. Every path is checked against Python integers at its limits
 * on simavr (tests/firmware/test_fixed_avr.py, tests/firmware/test_smith_avr.py), and the whole node against its portable
 * build (-DWNCS_PORTABLE) and the host build (tests/sim/test_simavr.py).
 */
#ifndef WNCS_FIXED_AVR_H
#define WNCS_FIXED_AVR_H

#if WNCS_WORD_BITS == 16
/* Keeps gcc from merging the steps below back into one shift by n: avr-gcc -Os emits a constant
   32-bit shift by 13 as a loop of 13 single-bit steps (~80 cycles, and a shift by 4 or 2 as a loop
   too); the steps by 16 and 8 are register moves, a single-bit step is 4 instructions. */
#  define WNCS_SHIFT_STEP(m) __asm__("" : "+r"(m))
#endif

/*
 * WNCS_OPAQUE -- the saturating primitives end with it: their paths (saturated to a constant, or not) merge
 * into one value the compiler may not look through, so it does not copy everything after each saturation
 * check once per outcome (jump threading; on the Smith predictor's step that tripled the code, ~3 KB of
 * flash). It emits no instruction.
 */
#define WNCS_OPAQUE(v) __asm__("" : "+r"(v))

/*
 * WNCS_LAW_MARK(on) / WNCS_LAW_MARK(off) -- a zero-cost assembler label (wncs_law_on_N, wncs_law_off_N) at
 * the start and the end of each call of the control law (RTT estimator, Smith predictor, PI) in the
 * controller's per-frame step (wncs_node.c): the simavr profiler's marks for the control law's cycles on
 * the board's own ELF (wncs.sim.simavr.mark_control_law, bench/bench_cycles.py). LTO inlines the calls,
 * so they have no symbols of their own. It emits no instruction: bench/bench_cycles.py checks that the
 * board's .text is byte-identical to a build with WNCS_NO_LAW_MARKS defined (no labels).
 */
#if !defined(WNCS_NO_LAW_MARKS)
#  define WNCS_LAW_MARK(which) __asm__ __volatile__("wncs_law_" #which "_%=:" ::)
#endif

/*
 * WNCS_SAT_NOTE() -- a call of wncs_sat_note_keep (arch/avr/wncs_fixed_avr.c, assembly): the count of
 * wncs_sat_note, but it saves every register and SREG it touches, so the call clobbers nothing and the
 * compiler need not keep the values live across a saturation check in call-saved registers (whose saving
 * and restoring in every prologue and epilogue cost more than the cold call does).
 */
#if defined(__AVR_HAVE_JMP_CALL__) && WNCS_WORD_BITS == 16
#  define WNCS_SAT_NOTE_KEEP 1 /* arch/avr/wncs_fixed_avr.c defines wncs_sat_note_keep */
#  define WNCS_SAT_NOTE() __asm__ __volatile__("call wncs_sat_note_keep" ::: "memory")
/* the counter is named in wncs_sat_note_keep's assembly: LTO must keep the name */
#  define WNCS_ARCH_SAT_EVENTS_ATTR __attribute__((used, externally_visible))
#else
#  define WNCS_SAT_NOTE() wncs_sat_note()
#endif

#if WNCS_WORD_BITS == 16

#if defined(__AVR_HAVE_MUL__)
/*
 * wncs_mul -- the coefficient x signal product (wncs_fixed.h), with the hardware multiplier: a compile-time 2^k as
 * a shift, any other factor in four multiplies.
 */
#  define WNCS_ARCH_HAS_MUL 1
WNCS_INLINE wncs_acc_t wncs_mul(wncs_coef_t c, wncs_sig_t x)
{
    if (__builtin_constant_p(c) && c >= 256 && (c & (c - 1)) == 0) {
        /* c = 2^k, a compile-time constant (the 3-term all-pass's 2^F x[k-2]): the product is x shifted, exactly.
           For k >= 8 (256 <= c <= 2^14) as x in the high half (x 2^16, a byte move) shifted arithmetically right by 16 - k (exact: the
           low bits are zeros), 2 three-byte steps for F = 14: ~9 cycles where the multiply takes ~20. */
        const uint8_t r = (uint8_t)(16u - (uint8_t)__builtin_ctz((unsigned)c)); /* 2..8 */
        int32_t t;
        if (r == 8u) {
            return (int32_t)x * 256; /* a byte move */
        }
        /* r < 8: the low byte of x 2^16 >> r stays 0, so each step shifts the three high bytes only */
        __asm__("movw %C0, %1" "\n\t" "clr %B0" "\n\t" "clr %A0" "\n\t"
                ".rept %2" "\n\t" "asr %D0" "\n\t" "ror %C0" "\n\t" "ror %B0" "\n\t" ".endr"
                : "=&r"(t) : "r"(x), "n"(r));
        return t;
    }
    /* Signed 16x16->32 in four hardware multiplies (Atmel AVR201 muls16x16_32), inline: avr-gcc calls
       __mulhisi3 (-> __umulhisi3 and sign fix-ups, ~40 cycles with the call and its fixed registers);
       this is ~20. mulsu's result sign (C) extends the cross products into the top byte. The same
       product (tests/sim/test_simavr.py::test_wncs_mul_diff_and_mul_on_the_avr_are_the_exact_products). */
    int32_t r;
    uint8_t z;
    __asm__("clr   %[z]"          "\n\t"
            "muls  %B[a], %B[b]"  "\n\t" /* ah * bh (signed)   */
            "movw  %C[r], r0"     "\n\t"
            "mul   %A[a], %A[b]"  "\n\t" /* al * bl (unsigned) */
            "movw  %A[r], r0"     "\n\t"
            "mulsu %B[a], %A[b]"  "\n\t" /* ah * bl            */
            "sbc   %D[r], %[z]"   "\n\t"
            "add   %B[r], r0"     "\n\t"
            "adc   %C[r], r1"     "\n\t"
            "adc   %D[r], %[z]"   "\n\t"
            "mulsu %B[b], %A[a]"  "\n\t" /* bh * al            */
            "sbc   %D[r], %[z]"   "\n\t"
            "add   %B[r], r0"     "\n\t"
            "adc   %C[r], r1"     "\n\t"
            "adc   %D[r], %[z]"   "\n\t"
            "clr   __zero_reg__"
            : [r] "=&r"(r), [z] "=&r"(z)
            : [a] "a"(c), [b] "a"(x)
            : "r0");
    return r;
}

/*
 * wncs_mul_diff -- c (a - b): one 16x16 product of c and the difference's low 16 bits d_lo (unsigned), then
 * - c 2^16 where the difference is negative (a - b = d_lo - 2^16 then): one multiply where c a - c b takes two.
 */
#  define WNCS_ARCH_HAS_MUL_DIFF 1
WNCS_INLINE wncs_acc_t wncs_mul_diff(wncs_coef_t c, wncs_sig_t a, wncs_sig_t b)
{
    uint16_t d = (uint16_t)((uint16_t)a - (uint16_t)b); /* a - b mod 2^16 */
    int32_t r;
    uint8_t z;
    /* signed c x unsigned d, 16x16->32 (AVR201's scheme): ch*dh and ch*dl signed-by-unsigned (mulsu, the
       latter sign-extended into the top byte through C), cl*dl and cl*dh unsigned (mul) */
    __asm__("clr   %[z]"          "\n\t"
            "mulsu %B[a], %B[b]"  "\n\t" /* ch * dh */
            "movw  %C[r], r0"     "\n\t"
            "mul   %A[a], %A[b]"  "\n\t" /* cl * dl */
            "movw  %A[r], r0"     "\n\t"
            "mulsu %B[a], %A[b]"  "\n\t" /* ch * dl */
            "sbc   %D[r], %[z]"   "\n\t"
            "add   %B[r], r0"     "\n\t"
            "adc   %C[r], r1"     "\n\t"
            "adc   %D[r], %[z]"   "\n\t"
            "mul   %B[b], %A[a]"  "\n\t" /* dh * cl */
            "add   %B[r], r0"     "\n\t"
            "adc   %C[r], r1"     "\n\t"
            "adc   %D[r], %[z]"   "\n\t"
            "clr   __zero_reg__"
            : [r] "=&r"(r), [z] "=&r"(z)
            : [a] "a"(c), [b] "a"(d)
            : "r0");
    if (a < b) {
        r -= (int32_t)c * 65536; /* the difference is d - 2^16 */
    }
    return r;
}

#endif /* __AVR_HAVE_MUL__ */

#if defined(WNCS_SAT_NOTE_KEEP)
/* On AVR with WNCS_SAT_NOTE_KEEP (every AVR with `call`: the Uno) the sum or difference in four byte operations and
   the signed-overflow flag V of the last one, set exactly when the 32-bit operation overflows (what
   __builtin_add_overflow tests with two 32-bit compares), in one assembly block with the saturation: a branch on
   V past the saturation (2 cycles when nothing overflows, where setting and testing a flag register took 6), and
   the saturation itself: the call of wncs_sat_note_keep (it clobbers nothing, SREG included) and the limit by the
   wrapped result's sign N (on a signed overflow of a + b or a - b the wrapped sign is the opposite of the true
   one: N = 1 -> the maximum, N = 0 -> the minimum; what `(b > 0)` / `(b < 0)` select). `lsl` puts N into C,
   `sbc x, x` makes a byte of N's, the top byte is that shifted right with its bit 7 set for N = 0 (T flag).
   The counter's memory is an operand ("+m"), so the compiler orders the count like the C increment. */
#  define WNCS_ACC_SAT_ASM(op1, op, s, b)                                                           \
    __asm__ __volatile__(op1 " %A0, %A2" "\n\t" op " %B0, %B2" "\n\t" op " %C0, %C2" "\n\t"        \
            op " %D0, %D2" "\n\t"                                                                  \
            "brvc 1f" "\n\t"                                                                       \
            "call wncs_sat_note_keep" "\n\t"                                                       \
            "lsl %D0" "\n\t" "sbc %A0, %A0" "\n\t" "mov %B0, %A0" "\n\t" "mov %C0, %A0" "\n\t"      \
            "mov %D0, %A0" "\n\t" "lsr %D0" "\n\t" "set" "\n\t" "sbrs %A0, 7" "\n\t" "bld %D0, 7" "\n" \
            "1:"                                                                                   \
            : "+r"(s), "+m"(wncs_sat_events) : "r"(b))

#endif

/*
 * wncs_acc_add / wncs_acc_sub -- the saturating accumulator sum and difference: the assembly block above for
 * run-time operands, the builtin (which folds) for a compile-time one.
 */
#define WNCS_ARCH_HAS_ACC_ADD_SUB 1
WNCS_INLINE wncs_acc_t wncs_acc_add(wncs_acc_t a, wncs_acc_t b)
{
    wncs_acc_t s;
    if (!__builtin_constant_p(a) && !__builtin_constant_p(b)) { /* (a compile-time operand: the builtin folds) */
        s = a;
        WNCS_ACC_SAT_ASM("add", "adc", s, b);
        WNCS_OPAQUE(s);
        return s;
    }
#if defined(__GNUC__) && (__GNUC__ >= 5)
    /* the same result: the sum overflows exactly when the checks below fire (then b's sign says which way) */
    if (__builtin_add_overflow(a, b, &s)) { WNCS_SAT_NOTE(); s = (b > 0) ? WNCS_ACC_MAX : WNCS_ACC_MIN; }
#else
    if (b > 0 && a > WNCS_ACC_MAX - b) { WNCS_SAT_NOTE(); s = WNCS_ACC_MAX; }
    else if (b < 0 && a < WNCS_ACC_MIN - b) { WNCS_SAT_NOTE(); s = WNCS_ACC_MIN; }
    else { s = a + b; }
#endif
    WNCS_OPAQUE(s);
    return s;
}

WNCS_INLINE wncs_acc_t wncs_acc_sub(wncs_acc_t a, wncs_acc_t b)
{
    wncs_acc_t s;
    if (!__builtin_constant_p(a) && !__builtin_constant_p(b)) { /* (a compile-time operand: the builtin folds) */
        s = a;
        WNCS_ACC_SAT_ASM("sub", "sbc", s, b);
        WNCS_OPAQUE(s);
        return s;
    }
#if defined(__GNUC__) && (__GNUC__ >= 5)
    if (__builtin_sub_overflow(a, b, &s)) { WNCS_SAT_NOTE(); s = (b < 0) ? WNCS_ACC_MAX : WNCS_ACC_MIN; }
#else
    if (b < 0 && a > WNCS_ACC_MAX + b) { WNCS_SAT_NOTE(); s = WNCS_ACC_MAX; }
    else if (b > 0 && a < WNCS_ACC_MIN + b) { WNCS_SAT_NOTE(); s = WNCS_ACC_MIN; }
    else { s = a - b; }
#endif
    WNCS_OPAQUE(s);
    return s;
}

/*
 * wncs_sig_sat -- narrow an accumulator value to a signal, saturating.
 */
#define WNCS_ARCH_HAS_SIG_SAT 1
WNCS_INLINE wncs_sig_t wncs_sig_sat(wncs_acc_t v)
{
    wncs_sig_t s;
    /* v fits in 16 bits iff its high half is the sign extension of its low half's bit 15, i.e. iff
       high + bit15(low) = 0 mod 2^16 (0 + 0, or 0xFFFF + 1): one 16-bit add and test where the two
       32-bit compares take ~14 cycles; the same result */
#  if defined(WNCS_SAT_NOTE_KEEP)
    if (!__builtin_constant_p(v)) {
        /* the same test in one assembly block: the high bytes against the sign extension of bit 15 (3 + 4 cycles),
           a branch past the saturation (the sign from bit 31, as in wncs_sig_from_acc's block) */
        uint32_t t = (uint32_t)v;
        __asm__ __volatile__(
            "mov __tmp_reg__, %B0" "\n\t" "lsl __tmp_reg__" "\n\t" "sbc __tmp_reg__, __tmp_reg__" "\n\t"
            "cp %C0, __tmp_reg__" "\n\t" "cpc %D0, __tmp_reg__" "\n\t"
            "breq 1f" "\n\t"
            "call wncs_sat_note_keep" "\n\t"
            "lsl %D0" "\n\t" "sbc %B0, %B0" "\n\t" "mov %A0, %B0" "\n\t" "com %A0" "\n\t" "bst %B0, 7" "\n\t"
            "mov %B0, %A0" "\n\t" "bld %B0, 7" "\n"
            "1:"
            : "+r"(t), "+m"(wncs_sat_events));
        s = (wncs_sig_t)(uint16_t)t;
        WNCS_OPAQUE(s);
        return s;
    }
#  endif
    uint16_t lo = (uint16_t)(uint32_t)v;
    uint16_t hi = (uint16_t)((uint32_t)v >> 16);
    if ((uint16_t)(hi + (uint16_t)(lo >> 15)) != 0u) { WNCS_SAT_NOTE(); s = (v < 0) ? WNCS_SIG_MIN : WNCS_SIG_MAX; }
    else { s = (wncs_sig_t)v; }
    WNCS_OPAQUE(s);
    return s;
    if (v > WNCS_SIG_MAX) { WNCS_SAT_NOTE(); s = WNCS_SIG_MAX; }
    else if (v < WNCS_SIG_MIN) { WNCS_SAT_NOTE(); s = WNCS_SIG_MIN; }
    else { s = (wncs_sig_t)v; }
    WNCS_OPAQUE(s);
    return s;
}

#if defined(WNCS_SAT_NOTE_KEEP)
/* On AVR with WNCS_SAT_NOTE_KEEP: the 16-bit operation, a branch on V past the saturation, the limit by the wrapped
   sign N as in WNCS_ACC_SAT_ASM (4 cycles when nothing overflows; gcc 5's code for the builtin took ~14). */
#  define WNCS_SIG_SAT_ASM(op1, op, s, b)                                                           \
    __asm__ __volatile__(op1 " %A0, %A2" "\n\t" op " %B0, %B2" "\n\t"                              \
            "brvc 1f" "\n\t"                                                                       \
            "call wncs_sat_note_keep" "\n\t"                                                       \
            "lsl %B0" "\n\t" "sbc %A0, %A0" "\n\t" "mov %B0, %A0" "\n\t" "lsr %B0" "\n\t"           \
            "set" "\n\t" "sbrs %A0, 7" "\n\t" "bld %B0, 7" "\n"                                      \
            "1:"                                                                                   \
            : "+r"(s), "+m"(wncs_sat_events) : "r"(b))

#endif

/*
 * wncs_sig_add / wncs_sig_sub -- the saturating signal sum and difference.
 */
#define WNCS_ARCH_HAS_SIG_ADD_SUB 1
WNCS_INLINE wncs_sig_t wncs_sig_add(wncs_sig_t a, wncs_sig_t b)
{
    if (!__builtin_constant_p(a) && !__builtin_constant_p(b)) {
        wncs_sig_t s = a;
        WNCS_SIG_SAT_ASM("add", "adc", s, b);
        WNCS_OPAQUE(s);
        return s;
    }
#if defined(__GNUC__) && (__GNUC__ >= 5)
    wncs_sig_t s;
    if (__builtin_add_overflow(a, b, &s)) { WNCS_SAT_NOTE(); s = (b > 0) ? WNCS_SIG_MAX : WNCS_SIG_MIN; }
    WNCS_OPAQUE(s);
    return s;
#else
    return wncs_sig_sat((wncs_acc_t)a + (wncs_acc_t)b);
#endif
}

WNCS_INLINE wncs_sig_t wncs_sig_sub(wncs_sig_t a, wncs_sig_t b)
{
    if (!__builtin_constant_p(a) && !__builtin_constant_p(b)) {
        wncs_sig_t s = a;
        WNCS_SIG_SAT_ASM("sub", "sbc", s, b);
        WNCS_OPAQUE(s);
        return s;
    }
#if defined(__GNUC__) && (__GNUC__ >= 5)
    wncs_sig_t s;
    if (__builtin_sub_overflow(a, b, &s)) { WNCS_SAT_NOTE(); s = (b < 0) ? WNCS_SIG_MAX : WNCS_SIG_MIN; }
    WNCS_OPAQUE(s);
    return s;
#else
    return wncs_sig_sat((wncs_acc_t)a - (wncs_acc_t)b);
#endif
}

/*
 * wncs_uacc_shr / wncs_uacc_shl -- m >> n, m << n as a chain of shifts by the constants 16, 8, 4, 2, 1 selected
 * by the bits of n: AVR has no barrel shifter, and a shift by a run-time count compiles to a loop of ~7 cycles
 * per bit (a >> 20 on 32 bits costs ~140 cycles), while the constant shifts are register moves and a few
 * single-bit steps (< 40 cycles for any n), with no data-dependent loop. A compile-time n leaves only the steps
 * of its set bits; a run-time n (the init functions) calls the one out-of-line copy of each chain
 * (arch/avr/wncs_fixed_avr.c).
 */
#define WNCS_ARCH_HAS_UACC_SHIFT 1
wncs_uacc_t wncs_uacc_shr_rt(wncs_uacc_t m, uint8_t n);
wncs_uacc_t wncs_uacc_shl_rt(wncs_uacc_t m, uint8_t n);

WNCS_INLINE wncs_uacc_t wncs_uacc_shr(wncs_uacc_t m, uint8_t n)
{
    if (!__builtin_constant_p(n)) {
        return wncs_uacc_shr_rt(m, n);
    }
    if (__builtin_constant_p(m)) {
        return m >> n; /* folded by the compiler */
    }
    if (n & 16u) { m >>= 16; WNCS_SHIFT_STEP(m); }
    if (n & 8u) { m >>= 8; WNCS_SHIFT_STEP(m); }
    if (n & 4u) { m >>= 1; WNCS_SHIFT_STEP(m); m >>= 1; WNCS_SHIFT_STEP(m); m >>= 1; WNCS_SHIFT_STEP(m); m >>= 1; WNCS_SHIFT_STEP(m); }
    if (n & 2u) { m >>= 1; WNCS_SHIFT_STEP(m); m >>= 1; WNCS_SHIFT_STEP(m); }
    if (n & 1u) { m >>= 1; }
    return m;
}

WNCS_INLINE wncs_uacc_t wncs_uacc_shl(wncs_uacc_t m, uint8_t n)
{
    if (!__builtin_constant_p(n)) {
        return wncs_uacc_shl_rt(m, n);
    }
    if (__builtin_constant_p(m)) {
        return m << n;
    }
    if (n & 16u) { m <<= 16; WNCS_SHIFT_STEP(m); }
    if (n & 8u) { m <<= 8; WNCS_SHIFT_STEP(m); }
    if (n & 4u) { m <<= 1; WNCS_SHIFT_STEP(m); m <<= 1; WNCS_SHIFT_STEP(m); m <<= 1; WNCS_SHIFT_STEP(m); m <<= 1; WNCS_SHIFT_STEP(m); }
    if (n & 2u) { m <<= 1; WNCS_SHIFT_STEP(m); m <<= 1; WNCS_SHIFT_STEP(m); }
    if (n & 1u) { m <<= 1; }
    return m;
}

/*
 * wncs_acc_rshift_round -- v / 2^n rounded half away from zero: for a compile-time n of 1..7 without the
 * negations, of 17..23 on 16-bit halves, otherwise the portable formula on the shift chains.
 */
#define WNCS_ARCH_HAS_RSHIFT_ROUND  /* this layer has its own (wncs_fixed.h tests only that it is defined) */
WNCS_INLINE wncs_acc_t wncs_acc_rshift_round(wncs_acc_t v, uint8_t n)
{
    wncs_uacc_t m, q;
    if (n == 0u) {
        return v;
    }
    if (__builtin_constant_p(n) && n >= 1u && n <= 7u) {
        /* the same q without the two negations: v >= 0 as below; v < 0 as floor((v + 2^(n-1) - 1) / 2^n)
           = -floor((|v| + 2^(n-1)) / 2^n), an arithmetic shift (gcc shifts a negative value arithmetically;
           single-bit steps, as wncs_uacc_shr's) of v + 2^(n-1) - 1, which cannot overflow for v < 0 */
        if (v >= 0) {
            return (wncs_acc_t)wncs_uacc_shr((wncs_uacc_t)v + ((wncs_uacc_t)1u << (n - 1u)), n);
        } else {
            wncs_acc_t t = v + (wncs_acc_t)(((wncs_uacc_t)1u << (n - 1u)) - 1u);
            if (n & 4u) { t >>= 1; WNCS_SHIFT_STEP(t); t >>= 1; WNCS_SHIFT_STEP(t); t >>= 1; WNCS_SHIFT_STEP(t); t >>= 1; WNCS_SHIFT_STEP(t); }
            if (n & 2u) { t >>= 1; WNCS_SHIFT_STEP(t); t >>= 1; WNCS_SHIFT_STEP(t); }
            if (n & 1u) { t >>= 1; }
            return t;
        }
    }
    m = (v >= 0) ? (wncs_uacc_t)v : (wncs_uacc_t)0u - (wncs_uacc_t)v;
    if (__builtin_constant_p(n) && n >= 17u && n <= 23u) {
        /* the same q: (m + 2^(n-1)) >> 16 is the high half, then n - 16 single-bit steps on 16 bits (2
           instructions each instead of 4; the PI's duty, >> 20) */
        uint16_t h = (uint16_t)((m + ((wncs_uacc_t)1u << (n - 1u))) >> 16);
        WNCS_SHIFT_STEP(h);
        if ((n - 16u) & 4u) {
            /* h >> 4 by nibble swaps, 6 instructions where 4 single-bit steps take 8 (gcc -Os makes h >>= 4 a loop) */
            __asm__("swap %B0" "\n\t" "swap %A0" "\n\t" "andi %A0, 0x0F" "\n\t" "eor %A0, %B0" "\n\t"
                    "andi %B0, 0x0F" "\n\t" "eor %A0, %B0" : "+d"(h));
        }
        if ((n - 16u) & 2u) { h >>= 1; WNCS_SHIFT_STEP(h); h >>= 1; WNCS_SHIFT_STEP(h); }
        if ((n - 16u) & 1u) { h >>= 1; }
        return (v >= 0) ? (wncs_acc_t)h : -(wncs_acc_t)h;
    }
    q = wncs_uacc_shr(m + wncs_uacc_shl(1u, (uint8_t)(n - 1u)), n);
    return (v >= 0) ? (wncs_acc_t)q : -(wncs_acc_t)q;
}

/*
 * wncs_sig_from_acc -- sat(round_half_away(v / 2^n)): for a compile-time n of 14, 15 one assembly block, of 8..15
 * on 16-bit halves, otherwise the rounding shift and the narrowing.
 */
#define WNCS_ARCH_HAS_SIG_FROM_ACC 1
WNCS_INLINE wncs_sig_t wncs_sig_from_acc(wncs_acc_t v, uint8_t n)
{
#if defined(WNCS_SAT_NOTE_KEEP)
    if (__builtin_constant_p(n) && n >= 14u && n <= 15u) {
        /* The same integer and the same event, without the magnitude: q = floor(t / 2^n) with t = v + 2^(n-1)
           - [v < 0] (for v < 0 that is -floor((|v| + 2^(n-1)) / 2^n), the identity of wncs_acc_rshift_round's
           small shifts), as the high half of t << (16 - n). The add of 2^(n-1) overflows only for v >= 0 (V:
           the maximum); t - [v < 0] cannot; each single-bit step's V says that t << k left int32, i.e. that
           q leaves int16 (the sign is then the bit shifted out, C). Saturation as in WNCS_ACC_SAT_ASM, on the
           high half: C = 0 -> 0x7FFF, C = 1 -> 0x8000 (after the add's overflow C is a borrow, not a sign:
           cleared, the maximum). 2^(n-1) is added as its negative subtracted (subi/sbci: t in r16..r31), which
           needs no register for the constant: with one ("r"), gcc spilled registers around the 3-term
           all-pass's block (DFR law +42 cycles measured). ~17 cycles where the magnitude form took ~30. The
           block takes any n of 9..15 (16 - n steps); n = 14, 15 use it (the all-pass's and the plant model's
           stores), the byte form below the others. */
        uint32_t t = (uint32_t)v;
        wncs_sig_t out;
        __asm__ __volatile__(
            "mov __tmp_reg__, %D0" "\n\t"
            "subi %B0, %2" "\n\t" "sbci %C0, 0xFF" "\n\t" "sbci %D0, 0xFF" "\n\t"
            "brvs 4f" "\n\t"
            "lsl __tmp_reg__" "\n\t"
            "sbc %A0, __zero_reg__" "\n\t" "sbc %B0, __zero_reg__" "\n\t" "sbc %C0, __zero_reg__" "\n\t"
            "sbc %D0, __zero_reg__" "\n\t"
            ".rept %3 - 1" "\n\t"
            "lsl %B0" "\n\t" "rol %C0" "\n\t" "rol %D0" "\n\t" "brvs 2f" "\n\t"
            ".endr" "\n\t"
            "lsl %B0" "\n\t" "rol %C0" "\n\t" "rol %D0" "\n\t" "brvc 3f" "\n"
            "2:" "\n\t"
            "call wncs_sat_note_keep" "\n\t"
            "sbc %D0, %D0" "\n\t" "mov %C0, %D0" "\n\t" "com %C0" "\n\t" "bst %D0, 7" "\n\t"
            "mov %D0, %C0" "\n\t" "bld %D0, 7" "\n\t"
            "rjmp 3f" "\n"
            "4:" "\n\t"
            "clc" "\n\t"               /* the rounding add overflowed (v >= 0): the maximum */
            "rjmp 2b" "\n"
            "3:"
            : "+d"(t), "+m"(wncs_sat_events)
            : "n"((uint8_t)(0u - (1u << (n - 9u)))), "n"(16u - n));
        out = (wncs_sig_t)(uint16_t)(t >> 16);
        WNCS_OPAQUE(out);
        return out;
    }
#endif
    if (__builtin_constant_p(n) && n >= 8u && n <= 15u) {
        /* The same q = (|v| + 2^(n-1)) >> n as wncs_acc_rshift_round and the same saturation as
           wncs_sig_sat, with the shift done on 16-bit halves: q >= 2^16 (out of range either way) iff
           the high half h of m is >= 2^n; otherwise q = (h << (16-n)) | (l >> n), byte moves and a few
           8-bit steps instead of a 32-bit shift. */
        wncs_uacc_t m = (v >= 0) ? (wncs_uacc_t)v : (wncs_uacc_t)0u - (wncs_uacc_t)v;
        uint16_t h, l, q;
        wncs_sig_t out;
        m += (wncs_uacc_t)1u << (n - 1u);
        h = (uint16_t)(m >> 16);
        l = (uint16_t)m;
        if ((uint16_t)(h >> n) != 0u) {
            q = 0xFFFFu; /* >= 2^16: saturates below */
        } else {
            q = (uint16_t)((uint16_t)(h << (16u - n)) | (uint16_t)(l >> n));
        }
        if (v >= 0) {
            if (q > (uint16_t)WNCS_SIG_MAX) { WNCS_SAT_NOTE(); out = WNCS_SIG_MAX; }
            else { out = (wncs_sig_t)q; }
        } else {
            if (q > (uint16_t)WNCS_SIG_MAX + 1u) { WNCS_SAT_NOTE(); out = WNCS_SIG_MIN; }
            else { out = (wncs_sig_t)(0 - (int32_t)q); }
        }
        WNCS_OPAQUE(out);
        return out;
    }
    return wncs_sig_sat(wncs_acc_rshift_round(v, n));
}

#endif /* WNCS_WORD_BITS == 16 */

/*
 * wncs_arch_sub_borrow -- *dt -= hold, and whether it borrowed (*dt < hold), from one 32-bit subtraction
 * (wncs_rtt_on_recv's test and value, ~6 cycles less than the compare and the subtraction).
 */
#define WNCS_ARCH_HAS_SUB_BORROW 1
WNCS_INLINE uint8_t wncs_arch_sub_borrow(uint32_t *dt, uint16_t hold)
{
    uint32_t d = *dt;
    uint8_t borrow;
    __asm__("sub %A0, %A2" "\n\t" "sbc %B0, %B2" "\n\t" "sbc %C0, __zero_reg__" "\n\t"
            "sbc %D0, __zero_reg__" "\n\t" "sbc %1, %1"
            : "+r"(d), "=r"(borrow) : "r"(hold));
    *dt = d;
    return borrow;
}

#endif /* WNCS_FIXED_AVR_H */
