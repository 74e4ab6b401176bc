/*
 * wncs_fixed.h -- word sizes, saturating fixed-point primitives and the
 * saturation-event counter of the wncs portable C99 runtime.
 *
 * One macro selects the word size of the board (docs/formats.md, firmware/README.md):
 *
 *   WNCS_WORD_BITS == 16  (ATmega328P / Arduino Uno, the default under __AVR__)
 *       wncs_sig_t  int16_t   signals (rps, PWM counts) in Q(15-S).S
 *       wncs_coef_t int16_t   coefficients in Q(15-C).C
 *       wncs_acc_t  int32_t   accumulator; every product is 16x16->32
 *   WNCS_WORD_BITS == 32  (Cortex-M3 / Arduino Due, host-as-Due; default elsewhere)
 *       wncs_sig_t  int32_t, wncs_coef_t int32_t, wncs_acc_t int64_t (32x32->64, SMULL)
 *
 * A value v of Q format with F fractional bits is stored as the integer round(v * 2^F).
 * A product coef(C) * sig(S) has C+S fractional bits; it is brought back to a
 * signal with a rounding right shift by C (wncs_sig_from_acc).
 *
 * Rounding: round half away from zero, computed on the magnitude
 * (so it is symmetric, has no DC bias for symmetric signals and never shifts a
 * negative signed value -- implementation-defined in C99).  |error| <= 2^-F / 2.
 *
 * Overflow: nothing wraps.  Every add/sub/shift/narrowing that could leave its
 * type saturates to the type's limit and increments wncs_sat_events (itself
 * saturating), so tests and the firmware's log can see that it happened.
 *
 * Flash tables: WNCS_PROGMEM marks a const table for program memory (PROGMEM on
 * AVR unless WNCS_NO_PROGMEM is defined, nothing elsewhere); WNCS_READ_COEF(p)
 * reads one wncs_coef_t from such a table.
 */
#ifndef WNCS_FIXED_H
#define WNCS_FIXED_H

#include <stdint.h>
#include "wncs_variants.h" /* WNCS_DUTY_Q12_MAX */
#include "wncs_consts.h"   /* the design's compile-time constants in a generated project (WNCS_K_*), else none */

#ifndef WNCS_WORD_BITS
#  if defined(__AVR__)
#    define WNCS_WORD_BITS 16
#  else
#    define WNCS_WORD_BITS 32
#  endif
#endif

#if WNCS_WORD_BITS == 16
typedef int16_t wncs_sig_t;
typedef int16_t wncs_coef_t;
typedef int32_t wncs_acc_t;
typedef uint32_t wncs_uacc_t;
typedef uint16_t wncs_satcount_t;
#  define WNCS_SIG_MAX INT16_MAX
#  define WNCS_SIG_MIN INT16_MIN
#  define WNCS_ACC_MAX INT32_MAX
#  define WNCS_ACC_MIN INT32_MIN
#  define WNCS_SATCOUNT_MAX UINT16_MAX
#elif WNCS_WORD_BITS == 32
typedef int32_t wncs_sig_t;
typedef int32_t wncs_coef_t;
typedef int64_t wncs_acc_t;
typedef uint64_t wncs_uacc_t;
typedef uint32_t wncs_satcount_t;
#  define WNCS_SIG_MAX INT32_MAX
#  define WNCS_SIG_MIN INT32_MIN
#  define WNCS_ACC_MAX INT64_MAX
#  define WNCS_ACC_MIN INT64_MIN
#  define WNCS_SATCOUNT_MAX UINT32_MAX
#else
#  error "WNCS_WORD_BITS must be 16 (AVR) or 32 (Cortex-M3, host)"
#endif

/** Accumulator width in bits (2 * WNCS_WORD_BITS). */
#define WNCS_ACC_BITS (2 * WNCS_WORD_BITS)

#if defined(__AVR__) && !defined(WNCS_NO_PROGMEM)
#  include <avr/pgmspace.h>
#  define WNCS_PROGMEM PROGMEM
#  if WNCS_WORD_BITS == 16
#    define WNCS_READ_COEF(p) ((wncs_coef_t)pgm_read_word(p))
#  else
#    define WNCS_READ_COEF(p) ((wncs_coef_t)pgm_read_dword(p))
#  endif
#else
#  define WNCS_PROGMEM
#  define WNCS_READ_COEF(p) (*(p))
#endif

/*
 * WNCS_INLINE -- the primitives below are always inlined (GCC, Clang): with a constant shift count or
 * format (wncs_consts.h) the inlined copy folds to byte moves and constant shifts, which an out-of-line
 * copy taking the count at run time cannot (issue 10; -Os would otherwise keep one shared copy).
 */
#if defined(__GNUC__)
#  define WNCS_INLINE static inline __attribute__((always_inline))
#else
#  define WNCS_INLINE static inline
#endif

/*
 * WNCS_STATIC_ASSERT(cond, msg) -- a compile-time check (C11 _Static_assert, C++11 static_assert; gcc accepts
 * the C11 keyword in C99 mode too): the generated wncs_design.h checks every value against its design-ABI range.
 * WNCS_MAYBE_UNUSED -- on the design's const arrays: a node that reads only some of them compiles without an
 * unused-variable warning (an unreferenced array is not kept either way).
 */
#if defined(__cplusplus)
#  define WNCS_STATIC_ASSERT(cond, msg) static_assert(cond, msg)
#else
#  define WNCS_STATIC_ASSERT(cond, msg) _Static_assert(cond, msg)
#endif
#if defined(__GNUC__)
#  define WNCS_MAYBE_UNUSED __attribute__((unused))
#else
#  define WNCS_MAYBE_UNUSED
#endif

#ifdef __cplusplus
extern "C" {
#endif

/** Number of saturation events since reset (saturates at WNCS_SATCOUNT_MAX). */
extern volatile wncs_satcount_t wncs_sat_events;

/* Read / clear the saturation-event counter (also usable through ctypes). */
wncs_satcount_t wncs_sat_events_get(void);
void wncs_sat_events_reset(void);

#if defined(__AVR__) && WNCS_WORD_BITS == 16 && defined(__GNUC__)
/* Keeps gcc from merging the steps below back into one shift by n: avr-gcc -Os emits a constant
   32-bit shift by 13 as a loop of 13 single-bit steps (~80 cycles, and a shift by 4 or 2 as a loop
   too); the steps by 16 and 8 are register moves, a single-bit step is 4 instructions. */
#  define WNCS_SHIFT_STEP(m) __asm__("" : "+r"(m))
#else
#  define WNCS_SHIFT_STEP(m) ((void)0)
#endif

/*
 * WNCS_OPAQUE -- the saturating primitives below end with it on AVR: their paths (saturated to a constant,
 * or not) merge into one value the compiler may not look through, so it does not copy everything after
 * each saturation check once per outcome (jump threading; on the Smith predictor's step that tripled the
 * code, ~3 KB of flash). It emits no instruction.
 */
#if defined(__AVR__) && defined(__GNUC__)
#  define WNCS_OPAQUE(v) __asm__("" : "+r"(v))
#else
#  define WNCS_OPAQUE(v) ((void)0)
#endif

/*
 * WNCS_LAW_MARK(on) / WNCS_LAW_MARK(off) -- a zero-cost assembler label (wncs_law_on_N, wncs_law_off_N) at
 * the start and the end of each call of the control law (RTT estimator, Smith predictor, PI) in the
 * controller's per-frame step (wncs_node.c): the simavr profiler's marks for the control law's cycles on
 * the board's own ELF (wncs.sim.simavr.mark_control_law, bench/bench_cycles.py). LTO inlines the calls,
 * so they have no symbols of their own. It emits no instruction: bench/bench_cycles.py checks that the
 * board's .text is byte-identical to a build with WNCS_NO_LAW_MARKS defined (no labels).
 */
#if defined(__AVR__) && defined(__GNUC__) && !defined(WNCS_NO_LAW_MARKS)
#  define WNCS_LAW_MARK(which) __asm__ __volatile__("wncs_law_" #which "_%=:" ::)
#else
#  define WNCS_LAW_MARK(which) ((void)0)
#endif

/*
 * wncs_sat_note -- record one saturation event (the counter itself saturates, it never wraps back to 0).
 * Out of line (wncs_fixed.c): it runs only when a value saturates, and each inline copy of the volatile
 * counter's update would cost ~30 bytes at every saturation check (issue 10: the Uno's flash).
 */
#if defined(__GNUC__)
__attribute__((cold))
#endif
void wncs_sat_note(void);

/*
 * WNCS_SAT_NOTE() -- what the saturating primitives below call. On AVR a call of wncs_sat_note_keep
 * (wncs_fixed.c, assembly): the same count, but it saves every register and SREG it touches, so the call
 * clobbers nothing and the compiler need not keep the values live across a saturation check in call-saved
 * registers (whose saving and restoring in every prologue and epilogue cost more than the cold call does:
 * issue 10). Elsewhere wncs_sat_note().
 */
#if defined(__AVR__) && defined(__GNUC__) && defined(__AVR_HAVE_JMP_CALL__) && WNCS_WORD_BITS == 16
#  define WNCS_SAT_NOTE_KEEP 1 /* wncs_fixed.c defines wncs_sat_note_keep */
#  define WNCS_SAT_NOTE() __asm__ __volatile__("call wncs_sat_note_keep" ::: "memory")
#else
#  define WNCS_SAT_NOTE() wncs_sat_note()
#endif

/*
 * wncs_mul -- coefficient x signal product, exact in the accumulator type
 * (16x16->32 on AVR, 32x32->64 on Cortex-M3).  |c*x| <= 2^(2W-2) never
 * overflows the 2W-bit accumulator.  The terms b_i x[k-i], a_i y[k-i] of the
 * difference equations (thesis eq. 4.26) and kp e, ki_ts e of eq. 2.70.
 */
WNCS_INLINE wncs_acc_t wncs_mul(wncs_coef_t c, wncs_sig_t x)
{
#if defined(__AVR__) && defined(__AVR_HAVE_MUL__) && defined(__GNUC__) && WNCS_WORD_BITS == 16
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
       product (tests/test_simavr.py::test_wncs_mul_diff_and_mul_on_the_avr_are_the_exact_products). */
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
#else
    return (wncs_acc_t)c * (wncs_acc_t)x;
#endif
}

/*
 * wncs_mul_diff -- c (a - b) for signals a, b, exact in the accumulator type: the difference has one bit
 * more than a signal (17 bits on AVR), |c (a - b)| <= 2^(W-1) (2^W - 1) < 2^(2W-1) never overflows. The
 * 3-term all-pass of the Smith predictor's delay (wncs_smith.c, issue 10). On AVR one 16x16 product of
 * c and the difference's low 16 bits d_lo (unsigned), then - c 2^16 where the difference is negative
 * (a - b = d_lo - 2^16 then): one multiply where c a - c b takes two.
 */
WNCS_INLINE wncs_acc_t wncs_mul_diff(wncs_coef_t c, wncs_sig_t a, wncs_sig_t b)
{
#if defined(__AVR__) && defined(__AVR_HAVE_MUL__) && defined(__GNUC__) && WNCS_WORD_BITS == 16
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
#else
    return (wncs_acc_t)c * ((wncs_acc_t)a - (wncs_acc_t)b);
#endif
}

/*
 * wncs_acc_add -- saturating a + b in the accumulator type.
 */
/* On AVR with WNCS_SAT_NOTE_KEEP (every AVR with `call`: the Uno) the sum or difference in four byte operations and
   the signed-overflow flag V of the last one, set exactly when the 32-bit operation overflows (what
   __builtin_add_overflow tests with two 32-bit compares), in one assembly block with the saturation: a branch on
   V past the saturation (2 cycles when nothing overflows, where setting and testing a flag register took 6), and
   the saturation itself: the call of wncs_sat_note_keep (it clobbers nothing, SREG included) and the limit by the
   wrapped result's sign N (on a signed overflow of a + b or a - b the wrapped sign is the opposite of the true
   one: N = 1 -> the maximum, N = 0 -> the minimum; what `(b > 0)` / `(b < 0)` select). `lsl` puts N into C,
   `sbc x, x` makes a byte of N's, the top byte is that shifted right with its bit 7 set for N = 0 (T flag).
   The counter's memory is an operand ("+m"), so the compiler orders the count like the C increment. */
#if defined(__AVR__) && WNCS_WORD_BITS == 16 && defined(__GNUC__) && defined(WNCS_SAT_NOTE_KEEP)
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

WNCS_INLINE wncs_acc_t wncs_acc_add(wncs_acc_t a, wncs_acc_t b)
{
    wncs_acc_t s;
#if defined(WNCS_ACC_SAT_ASM)
    if (!__builtin_constant_p(a) && !__builtin_constant_p(b)) { /* (a compile-time operand: the builtin folds) */
        s = a;
        WNCS_ACC_SAT_ASM("add", "adc", s, b);
        WNCS_OPAQUE(s);
        return s;
    }
#endif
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

/*
 * wncs_acc_sub -- saturating a - b in the accumulator type.
 */
WNCS_INLINE wncs_acc_t wncs_acc_sub(wncs_acc_t a, wncs_acc_t b)
{
    wncs_acc_t s;
#if defined(WNCS_ACC_SAT_ASM)
    if (!__builtin_constant_p(a) && !__builtin_constant_p(b)) { /* (a compile-time operand: the builtin folds) */
        s = a;
        WNCS_ACC_SAT_ASM("sub", "sbc", s, b);
        WNCS_OPAQUE(s);
        return s;
    }
#endif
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
WNCS_INLINE wncs_sig_t wncs_sig_sat(wncs_acc_t v)
{
    wncs_sig_t s;
#if defined(__AVR__) && WNCS_WORD_BITS == 16 && defined(__GNUC__)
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
#endif
    if (v > WNCS_SIG_MAX) { WNCS_SAT_NOTE(); s = WNCS_SIG_MAX; }
    else if (v < WNCS_SIG_MIN) { WNCS_SAT_NOTE(); s = WNCS_SIG_MIN; }
    else { s = (wncs_sig_t)v; }
    WNCS_OPAQUE(s);
    return s;
}

/* Saturating signal add / sub: the exact sum narrowed (wncs_sig_sat). With GCC in the signal type itself and
   its overflow flag (a 16-bit subtract and one branch on AVR, where widening to 32 bits and two compares took
   ~25 cycles): the same result, since the exact sum leaves the signal range exactly when the signal operation
   overflows, towards b's sign (add) or against it (sub). */
/* On AVR with WNCS_SAT_NOTE_KEEP: the 16-bit operation, a branch on V past the saturation, the limit by the wrapped
   sign N as in WNCS_ACC_SAT_ASM (4 cycles when nothing overflows; gcc 5's code for the builtin took ~14). */
#if defined(__AVR__) && WNCS_WORD_BITS == 16 && defined(__GNUC__) && defined(WNCS_SAT_NOTE_KEEP)
#  define WNCS_SIG_SAT_ASM(op1, op, s, b)                                                           \
    __asm__ __volatile__(op1 " %A0, %A2" "\n\t" op " %B0, %B2" "\n\t"                              \
            "brvc 1f" "\n\t"                                                                       \
            "call wncs_sat_note_keep" "\n\t"                                                       \
            "lsl %B0" "\n\t" "sbc %A0, %A0" "\n\t" "mov %B0, %A0" "\n\t" "lsr %B0" "\n\t"           \
            "set" "\n\t" "sbrs %A0, 7" "\n\t" "bld %B0, 7" "\n"                                      \
            "1:"                                                                                   \
            : "+r"(s), "+m"(wncs_sat_events) : "r"(b))
#endif

WNCS_INLINE wncs_sig_t wncs_sig_add(wncs_sig_t a, wncs_sig_t b)
{
#if defined(WNCS_SIG_SAT_ASM)
    if (!__builtin_constant_p(a) && !__builtin_constant_p(b)) {
        wncs_sig_t s = a;
        WNCS_SIG_SAT_ASM("add", "adc", s, b);
        WNCS_OPAQUE(s);
        return s;
    }
#endif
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
#if defined(WNCS_SIG_SAT_ASM)
    if (!__builtin_constant_p(a) && !__builtin_constant_p(b)) {
        wncs_sig_t s = a;
        WNCS_SIG_SAT_ASM("sub", "sbc", s, b);
        WNCS_OPAQUE(s);
        return s;
    }
#endif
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
 * wncs_uacc_shr / wncs_uacc_shl -- m >> n, m << n for a run-time n (0 <= n < WNCS_ACC_BITS).  On AVR
 * (32-bit accumulator) as a chain of shifts by the constants 16, 8, 4, 2, 1 selected by the bits of n.  The result is
 * the plain shift; the point is the code: AVR has no barrel shifter and a shift by a run-time
 * count compiles to a loop of ~7 cycles per bit (a >> 20 on 32 bits costs ~140 cycles), while the
 * constant shifts are register moves and a few single-bit steps (< 40 cycles for any n), with no
 * data-dependent loop (issue 10).
 */
#if defined(__AVR__) && WNCS_WORD_BITS == 16
/* The chains by the bits of n; wncs_uacc_shr/shl inline them for a compile-time n (then only the steps of
   its set bits remain) and call these (wncs_fixed.c, one copy each) for a run-time n (the init functions). */
wncs_uacc_t wncs_uacc_shr_rt(wncs_uacc_t m, uint8_t n); /* wncs_fixed.c */
wncs_uacc_t wncs_uacc_shl_rt(wncs_uacc_t m, uint8_t n);
#endif

WNCS_INLINE wncs_uacc_t wncs_uacc_shr(wncs_uacc_t m, uint8_t n)
{
#if !defined(__AVR__) || WNCS_WORD_BITS != 16
    return m >> n; /* a barrel shifter (Cortex-M3, the host): the plain shift is the fast one */
#else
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
#endif
}

WNCS_INLINE wncs_uacc_t wncs_uacc_shl(wncs_uacc_t m, uint8_t n)
{
#if !defined(__AVR__) || WNCS_WORD_BITS != 16
    return m << n;
#else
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
#endif
}

/*
 * wncs_acc_rshift_round -- v / 2^n rounded half away from zero, 0 <= n < WNCS_ACC_BITS.
 *   q = floor(|v| / 2^n) + bit_{n-1}(|v|),  result = sign(v) * q.
 * |v| is taken in the unsigned type (well defined for WNCS_ACC_MIN); q <= 2^(2W-2)
 * for n >= 1, so the result never overflows.  Error <= 1/2 of the new LSB.
 * Computed as q = (|v| + 2^(n-1)) >> n: floor((m + 2^(n-1)) / 2^n) = floor(m / 2^n) + [m mod 2^n >= 2^(n-1)]
 * = floor(m / 2^n) + bit_{n-1}(m), the same q in one shift (m <= 2^(2W-1), so m + 2^(n-1) < 2^(2W) does
 * not wrap for n < 2W).
 */
WNCS_INLINE wncs_acc_t wncs_acc_rshift_round(wncs_acc_t v, uint8_t n)
{
    wncs_uacc_t m, q;
    if (n == 0u) {
        return v;
    }
#if defined(__AVR__) && WNCS_WORD_BITS == 16 && defined(__GNUC__)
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
#endif
    m = (v >= 0) ? (wncs_uacc_t)v : (wncs_uacc_t)0u - (wncs_uacc_t)v;
#if defined(__AVR__) && WNCS_WORD_BITS == 16 && defined(__GNUC__)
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
#endif
    q = wncs_uacc_shr(m + wncs_uacc_shl(1u, (uint8_t)(n - 1u)), n);
    return (v >= 0) ? (wncs_acc_t)q : -(wncs_acc_t)q;
}

/*
 * wncs_acc_shl_sat -- v * 2^n, saturating, 0 <= n < WNCS_ACC_BITS - 1.
 * Limits are checked before the shift; the shift itself is done on the
 * unsigned representation (a left shift of a negative int is undefined in C99).
 */
WNCS_INLINE wncs_acc_t wncs_acc_shl_sat(wncs_acc_t v, uint8_t n)
{
    wncs_acc_t lim = (wncs_acc_t)wncs_uacc_shr((wncs_uacc_t)WNCS_ACC_MAX, n); /* 2^(2W-1-n) - 1 */
    if (v > lim) { WNCS_SAT_NOTE(); return WNCS_ACC_MAX; }
    if (v < -lim - 1) { WNCS_SAT_NOTE(); return WNCS_ACC_MIN; }
    return (wncs_acc_t)wncs_uacc_shl((wncs_uacc_t)v, n);
}

/*
 * wncs_acc_align -- move v from `from` to `to` fractional bits (rounding right
 * shift or saturating left shift).
 */
WNCS_INLINE wncs_acc_t wncs_acc_align(wncs_acc_t v, uint8_t from, uint8_t to)
{
    return (from >= to) ? wncs_acc_rshift_round(v, (uint8_t)(from - to))
                        : wncs_acc_shl_sat(v, (uint8_t)(to - from));
}

/*
 * wncs_mul_align -- wncs_acc_align(wncs_mul(c, x), from, to): the product c x (from fractional bits) brought to
 * `to` fractional bits. For a left shift by k = to - from: |c x| <= |c| 2^(W-1), so with |c| < 2^(W-k) the
 * shifted product stays below 2^(2W-1) and cannot saturate. For a compile-time c (wncs_consts.h) that
 * satisfies it the saturation tests are left out (the PI's kp e, eq. 2.70: ~16 cycles on AVR, where the
 * compiler cannot see the product's range through wncs_mul's assembly); the same integer either way.
 */
WNCS_INLINE wncs_acc_t wncs_mul_align(wncs_coef_t c, wncs_sig_t x, uint8_t from, uint8_t to)
{
#if defined(__GNUC__)
    if (__builtin_constant_p(c) && __builtin_constant_p(from) && __builtin_constant_p(to) && to > from
        && (uint8_t)(to - from) < (uint8_t)WNCS_WORD_BITS
        && (c < 0 ? -(wncs_acc_t)c : (wncs_acc_t)c) < ((wncs_acc_t)1 << (WNCS_WORD_BITS - (to - from)))) {
        return (wncs_acc_t)wncs_uacc_shl((wncs_uacc_t)wncs_mul(c, x), (uint8_t)(to - from));
    }
#endif
    return wncs_acc_align(wncs_mul(c, x), from, to);
}

/*
 * wncs_sig_from_acc -- saturating store of an accumulator with n extra fractional
 * bits into a signal: sat(round_half_away(v / 2^n)).
 */
WNCS_INLINE wncs_sig_t wncs_sig_from_acc(wncs_acc_t v, uint8_t n)
{
#if defined(__AVR__) && WNCS_WORD_BITS == 16 && defined(__GNUC__) && defined(WNCS_SAT_NOTE_KEEP)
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
#if defined(__AVR__) && WNCS_WORD_BITS == 16 && defined(__GNUC__)
    if (__builtin_constant_p(n) && n >= 8u && n <= 15u) {
        /* The same q = (|v| + 2^(n-1)) >> n as wncs_acc_rshift_round and the same saturation as
           wncs_sig_sat, with the shift done on 16-bit halves: q >= 2^16 (out of range either way) iff
           the high half h of m is >= 2^n; otherwise q = (h << (16-n)) | (l >> n), byte moves and a few
           8-bit steps instead of a 32-bit shift (issue 10). */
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
#endif
    return wncs_sig_sat(wncs_acc_rshift_round(v, n));
}

/*
 * wncs_q12_to_counts -- link duty (Q12 fraction of full scale, clamped to
 * 0..WNCS_DUTY_Q12_MAX) -> PWM counts of a board with full scale pwm_max,
 * rounded half up: (q * pwm_max + WNCS_DUTY_Q12_MAX/2) / WNCS_DUTY_Q12_MAX.
 * The one conversion of every board layer and the host emulator.
 */
WNCS_INLINE uint16_t wncs_q12_to_counts(uint16_t duty_q12, uint16_t pwm_max)
{
    if (duty_q12 > WNCS_DUTY_Q12_MAX) duty_q12 = WNCS_DUTY_Q12_MAX;
    return (uint16_t)(((uint32_t)duty_q12 * pwm_max + WNCS_DUTY_Q12_MAX / 2u) / WNCS_DUTY_Q12_MAX);
}

#ifdef __cplusplus
}
#endif

#endif /* WNCS_FIXED_H */
