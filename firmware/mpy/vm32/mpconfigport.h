// SPDX-License-Identifier: MIT
// Configuration of the wncs 32-bit MicroPython VM: the core features a board port has, with
// the integer model of the RP2040 and ESP32 ports (32-bit words, 31-bit small ints, mpz long
// ints) and the native and viper emitters, so generated nodes run as they run on the boards.
#include <stdint.h>
#ifndef WNCS_VM32_BARE
#define WNCS_VM32_BARE 0
#endif
#include <sys/types.h>
#include <alloca.h>

#define MICROPY_CONFIG_ROM_LEVEL                (MICROPY_CONFIG_ROM_LEVEL_EXTRA_FEATURES)

// the rp2 port's optimisations (its EXTRA_FEATURES level brings the attribute fast path and the map
// lookup cache)
#define MICROPY_OPT_COMPUTED_GOTO               (1)
#define MICROPY_QSTR_BYTES_IN_HASH              (1)

// the boards' integer and float model
#define MICROPY_OBJ_REPR                        (MICROPY_OBJ_REPR_A)
#define MICROPY_LONGINT_IMPL                    (MICROPY_LONGINT_IMPL_MPZ)
#define MICROPY_FLOAT_IMPL                      (MICROPY_FLOAT_IMPL_FLOAT)

// compiler and emitters: @micropython.native and @micropython.viper as on the boards
#define MICROPY_ENABLE_COMPILER                 (1)
#if WNCS_VM32_BARE
// the RP2040's emitter: Thumb for ARMv6-M (Cortex-M0+), as the rp2 port has it
#define MICROPY_EMIT_THUMB                      (1)
#define MICROPY_EMIT_THUMB_ARMV7M               (0)
#define MICROPY_EMIT_INLINE_THUMB               (0)
#define WNCS_VM32_BARE_HEAP                     (192 * 1024)
// a Thumb function is entered with bit 0 of its address set (as the rp2 port defines it)
#define MICROPY_MAKE_POINTER_CALLABLE(p)        ((void *)((mp_uint_t)(p) | 1))
#else
#define MICROPY_EMIT_X86                        (1)
#endif
#define MICROPY_PERSISTENT_CODE_LOAD            (1)
#define MICROPY_COMP_CONST                      (1)

// memory: the GC heap the allocation checks measure
#define MICROPY_ENABLE_GC                       (1)
#define MICROPY_GCREGS_SETJMP                   (1)
#define MICROPY_PY_GC                           (1)
#define MICROPY_PY_MICROPYTHON_MEM_INFO         (1)
#define MICROPY_PY_MICROPYTHON_HEAP_LOCKED      (1)
#define MICROPY_ALLOC_PATH_MAX                  (256)
#define MICROPY_STACK_CHECK                     (1)

// what the generated nodes and the emulator's driver use
#define MICROPY_ENABLE_EXTERNAL_IMPORT          (1)
#define MICROPY_READER_POSIX                    (1)
#define MICROPY_PY_SYS                          (1)
#define MICROPY_PY_SYS_ARGV                     (1)
#define MICROPY_PY_SYS_PATH                     (1)
#define MICROPY_PY_SYS_EXIT                     (1)
#define MICROPY_PY_SYS_MAXSIZE                  (1)
#define MICROPY_PY_SYS_PLATFORM                 "wncs-vm32"
// sys.stdout.buffer and its stream write(buf, off, n), and its POLLOUT (the board layer's log_write)
#define MICROPY_PY_SYS_STDFILES                 (1)
#define MICROPY_PY_SYS_STDIO_BUFFER             (1)
#define MICROPY_PY_ARRAY                        (1)
#define MICROPY_PY_STRUCT                       (1)
#define MICROPY_PY_COLLECTIONS                  (1)
#define MICROPY_PY_BUILTINS_BYTEARRAY           (1)
#define MICROPY_PY_BUILTINS_MEMORYVIEW          (1)
#define MICROPY_PY_BUILTINS_STR_OP_MODULO       (1)
#define MICROPY_PY_BUILTINS_HELP                (0)
#define MICROPY_PY_BUILTINS_INPUT               (0)
#define MICROPY_PY_IO                           (0)
#define MICROPY_PY_UCTYPES                      (0)
#define MICROPY_HELPER_REPL                     (0)
#define MICROPY_ENABLE_SOURCE_LINE              (1)
#define MICROPY_ERROR_REPORTING                 (MICROPY_ERROR_REPORTING_NORMAL)
#define MICROPY_KBD_EXCEPTION                   (1)
// soft timer callbacks (mp_sched_schedule) and hard ones (the scheduler locked), as on the boards
#define MICROPY_ENABLE_SCHEDULER                (1)

#define MICROPY_HW_BOARD_NAME                   "wncs-vm32"
#if WNCS_VM32_BARE
#define MICROPY_HW_MCU_NAME                     "cortex-m0plus"
#else
#define MICROPY_HW_MCU_NAME                     "i386"
#endif

#define MP_SSIZE_MAX                            (0x7fffffff)
typedef int mp_int_t;
typedef unsigned int mp_uint_t;
typedef long mp_off_t;

#define MP_STATE_PORT MP_STATE_VM
