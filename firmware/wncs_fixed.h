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

/*
 * The architecture layer (wncs_arch.h): an architecture may keep const tables in program memory
 * (WNCS_ARCH_MEM_H: WNCS_PROGMEM marks a table, WNCS_READ_COEF / WNCS_READ_CHAR / WNCS_READ_U32 read from
 * one) and replace primitives with faster code of the same integers (WNCS_ARCH_FIXED_H, included below the
 * declarations it needs). Elsewhere, and with WNCS_PORTABLE for the primitives, the portable C below.
 */
#include "wncs_arch.h"
#if defined(WNCS_ARCH_MEM_H)
#  include WNCS_ARCH_MEM_H
#endif
#if !defined(WNCS_PROGMEM)
#  define WNCS_PROGMEM
#  define WNCS_READ_COEF(p) (*(p))
#  define WNCS_READ_CHAR(p) (*(p))
#  define WNCS_READ_U32(p) (*(p))
#endif

/*
 * WNCS_INLINE -- the primitives below are always inlined (GCC, Clang): with a constant shift count or
 * format (wncs_consts.h) the inlined copy folds to byte moves and constant shifts, which an out-of-line
 * copy taking the count at run time cannot (-Os would otherwise keep one shared copy).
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

/*
 * wncs_sat_note -- record one saturation event (the counter itself saturates, it never wraps back to 0).
 * Out of line (wncs_fixed.c): it runs only when a value saturates, and each inline copy of the volatile
 * counter's update would cost ~30 bytes at every saturation check (the Uno's flash).
 */
#if defined(__GNUC__)
__attribute__((cold))
#endif
void wncs_sat_note(void);

#if defined(WNCS_ARCH_FIXED_H)
#  include WNCS_ARCH_FIXED_H
#endif

/*
 * What the architecture layer did not define. WNCS_SHIFT_STEP(m) keeps a compiler from merging single-bit
 * shift steps back into one (a loop on AVR); WNCS_OPAQUE(v) ends a saturating primitive so the compiler does
 * not duplicate the code after it per outcome; WNCS_LAW_MARK(on|off) labels the control law's calls for the
 * profiler (wncs_node.c); WNCS_SAT_NOTE() is what the primitives call on a saturation. None emits an
 * instruction in the portable C but the last.
 */
#if !defined(WNCS_SHIFT_STEP)
#  define WNCS_SHIFT_STEP(m) ((void)0)
#endif
#if !defined(WNCS_OPAQUE)
#  define WNCS_OPAQUE(v) ((void)0)
#endif
#if !defined(WNCS_LAW_MARK)
#  define WNCS_LAW_MARK(which) ((void)0)
#endif
#if !defined(WNCS_SAT_NOTE)
#  define WNCS_SAT_NOTE() wncs_sat_note()
#endif

/*
 * wncs_mul -- coefficient x signal product, exact in the accumulator type
 * (16x16->32 on AVR, 32x32->64 on Cortex-M3).  |c*x| <= 2^(2W-2) never
 * overflows the 2W-bit accumulator.  The terms b_i x[k-i], a_i y[k-i] of the
 * difference equations (thesis eq. 4.26) and kp e, ki_ts e of eq. 2.70.
 */
#if !defined(WNCS_ARCH_HAS_MUL)
WNCS_INLINE wncs_acc_t wncs_mul(wncs_coef_t c, wncs_sig_t x)
{
    return (wncs_acc_t)c * (wncs_acc_t)x;
}
#endif

/*
 * wncs_mul_diff -- c (a - b) for signals a, b, exact in the accumulator type: the difference has one bit
 * more than a signal (17 bits on AVR), |c (a - b)| <= 2^(W-1) (2^W - 1) < 2^(2W-1) never overflows. The
 * 3-term all-pass of the Smith predictor's delay (wncs_smith.c).
 */
#if !defined(WNCS_ARCH_HAS_MUL_DIFF)
WNCS_INLINE wncs_acc_t wncs_mul_diff(wncs_coef_t c, wncs_sig_t a, wncs_sig_t b)
{
    return (wncs_acc_t)c * ((wncs_acc_t)a - (wncs_acc_t)b);
}
#endif

/*
 * wncs_acc_add -- saturating a + b in the accumulator type.
 */

#if !defined(WNCS_ARCH_HAS_ACC_ADD_SUB)
WNCS_INLINE wncs_acc_t wncs_acc_add(wncs_acc_t a, wncs_acc_t b)
{
    wncs_acc_t s;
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
#endif

/*
 * wncs_acc_sub -- saturating a - b in the accumulator type.
 */
#if !defined(WNCS_ARCH_HAS_ACC_ADD_SUB)
WNCS_INLINE wncs_acc_t wncs_acc_sub(wncs_acc_t a, wncs_acc_t b)
{
    wncs_acc_t s;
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
#endif

/*
 * wncs_sig_sat -- narrow an accumulator value to a signal, saturating.
 */
#if !defined(WNCS_ARCH_HAS_SIG_SAT)
WNCS_INLINE wncs_sig_t wncs_sig_sat(wncs_acc_t v)
{
    wncs_sig_t s;
    if (v > WNCS_SIG_MAX) { WNCS_SAT_NOTE(); s = WNCS_SIG_MAX; }
    else if (v < WNCS_SIG_MIN) { WNCS_SAT_NOTE(); s = WNCS_SIG_MIN; }
    else { s = (wncs_sig_t)v; }
    WNCS_OPAQUE(s);
    return s;
}
#endif

/* Saturating signal add / sub: the exact sum narrowed (wncs_sig_sat). With GCC in the signal type itself and
   its overflow flag (a 16-bit subtract and one branch on AVR, where widening to 32 bits and two compares took
   ~25 cycles): the same result, since the exact sum leaves the signal range exactly when the signal operation
   overflows, towards b's sign (add) or against it (sub). */

#if !defined(WNCS_ARCH_HAS_SIG_ADD_SUB)
WNCS_INLINE wncs_sig_t wncs_sig_add(wncs_sig_t a, wncs_sig_t b)
{
#if defined(__GNUC__) && (__GNUC__ >= 5)
    wncs_sig_t s;
    if (__builtin_add_overflow(a, b, &s)) { WNCS_SAT_NOTE(); s = (b > 0) ? WNCS_SIG_MAX : WNCS_SIG_MIN; }
    WNCS_OPAQUE(s);
    return s;
#else
    return wncs_sig_sat((wncs_acc_t)a + (wncs_acc_t)b);
#endif
}
#endif

#if !defined(WNCS_ARCH_HAS_SIG_ADD_SUB)
WNCS_INLINE wncs_sig_t wncs_sig_sub(wncs_sig_t a, wncs_sig_t b)
{
#if defined(__GNUC__) && (__GNUC__ >= 5)
    wncs_sig_t s;
    if (__builtin_sub_overflow(a, b, &s)) { WNCS_SAT_NOTE(); s = (b < 0) ? WNCS_SIG_MAX : WNCS_SIG_MIN; }
    WNCS_OPAQUE(s);
    return s;
#else
    return wncs_sig_sat((wncs_acc_t)a - (wncs_acc_t)b);
#endif
}
#endif

/*
 * wncs_uacc_shr / wncs_uacc_shl -- m >> n, m << n (0 <= n < WNCS_ACC_BITS): the plain shift (a barrel
 * shifter on the Cortex-M3 and the host), or the architecture's (AVR: chains of constant shifts).
 */
#if !defined(WNCS_ARCH_HAS_UACC_SHIFT)
WNCS_INLINE wncs_uacc_t wncs_uacc_shr(wncs_uacc_t m, uint8_t n)
{
    return m >> n; /* a barrel shifter (Cortex-M3, the host): the plain shift is the fast one */
}
#endif

#if !defined(WNCS_ARCH_HAS_UACC_SHIFT)
WNCS_INLINE wncs_uacc_t wncs_uacc_shl(wncs_uacc_t m, uint8_t n)
{
    return m << n;
}
#endif

/*
 * wncs_acc_rshift_round -- v / 2^n rounded half away from zero, 0 <= n < WNCS_ACC_BITS.
 *   q = floor(|v| / 2^n) + bit_{n-1}(|v|),  result = sign(v) * q.
 * |v| is taken in the unsigned type (well defined for WNCS_ACC_MIN); q <= 2^(2W-2)
 * for n >= 1, so the result never overflows.  Error <= 1/2 of the new LSB.
 * Computed as q = (|v| + 2^(n-1)) >> n: floor((m + 2^(n-1)) / 2^n) = floor(m / 2^n) + [m mod 2^n >= 2^(n-1)]
 * = floor(m / 2^n) + bit_{n-1}(m), the same q in one shift (m <= 2^(2W-1), so m + 2^(n-1) < 2^(2W) does
 * not wrap for n < 2W).
 */
#if !defined(WNCS_ARCH_HAS_RSHIFT_ROUND)
WNCS_INLINE wncs_acc_t wncs_acc_rshift_round(wncs_acc_t v, uint8_t n)
{
    wncs_uacc_t m, q;
    if (n == 0u) {
        return v;
    }
    m = (v >= 0) ? (wncs_uacc_t)v : (wncs_uacc_t)0u - (wncs_uacc_t)v;
    q = wncs_uacc_shr(m + wncs_uacc_shl(1u, (uint8_t)(n - 1u)), n);
    return (v >= 0) ? (wncs_acc_t)q : -(wncs_acc_t)q;
}
#endif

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
#if !defined(WNCS_ARCH_HAS_SIG_FROM_ACC)
WNCS_INLINE wncs_sig_t wncs_sig_from_acc(wncs_acc_t v, uint8_t n)
{
    return wncs_sig_sat(wncs_acc_rshift_round(v, n));
}
#endif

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
