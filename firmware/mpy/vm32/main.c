// SPDX-License-Identifier: MIT
// The wncs 32-bit MicroPython VM: run one script file.
//
//   micropython32 [-X heapsize=N] SCRIPT [ARG ...]
//
// sys.path[0] is the script's folder (as the unix port makes it), sys.argv is SCRIPT ARG ...;
// modules are imported from .py files found with stat(). The GC heap is mapped executable,
// since the native and viper emitters place machine code in it. Module wncs_vm32 gives the
// emulator's driver and the bench the I/O that would otherwise need extmod: readline() on stdin,
// write(fd, str), readfile(path), a clock, ticks_cpu(), and a periodic timer, timer(period_us, cb,
// hard), whose callback runs as a hard or a soft IRQ's does on the boards. sys.stdout.buffer is
// MicroPython's (shared/runtime/sys_stdio_mphal.c), its POLLOUT the process's stdout's.
// Module wncs_shim (usermod/wncs_shim/: the time and machine shims' C built-ins) is built in as well.
//
// Built with WNCS_VM32_BARE (Makefile CROSS=cortex-m0plus) the same port runs bare-metal on qemu's
// mps2-an385 board with newlib's semihosting (rdimon): files and stdio go to the host through
// qemu, the heap is a static array, and ticks_cpu() reads the CMSDK timer, so that under
// `qemu-system-arm -icount shift=0` (one instruction a virtual ns) it counts instructions.
#include <errno.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <fcntl.h>
#include <sys/stat.h>
#include <time.h>
#include <unistd.h>
#if !WNCS_VM32_BARE
#include <poll.h>
#include <signal.h>
#include <sys/mman.h>
#include <sys/time.h>
#endif

#include "py/builtin.h"
#include "py/compile.h"
#include "py/cstack.h"
#include "py/gc.h"
#include "py/lexer.h"
#include "py/mperrno.h"
#include "py/mphal.h"
#include "py/runtime.h"
#include "py/stream.h"
#include "shared/runtime/gchelper.h"

#define DEFAULT_HEAP (256 * 1024)

// ---------------------------------------------------------------- the HAL
mp_uint_t mp_hal_stdout_tx_strn(const char *str, size_t len) {
    size_t done = 0;
    while (done < len) {
        ssize_t n = write(STDOUT_FILENO, str + done, len - done);
        if (n < 0 && errno == EINTR) {
            continue;
        }
        if (n <= 0) {
            break;
        }
        done += (size_t)n;
    }
    return done;
}

// print() on the boards' REPL is cooked (\n -> \r\n); here it is raw, as on the unix port
void mp_hal_stdout_tx_strn_cooked(const char *str, size_t len) {
    mp_hal_stdout_tx_strn(str, len);
}

// sys.stdout's POLLOUT: whether the process's stdout takes a byte now (a pipe the reader stopped reading
// fills and is not writable: the board layer's log_write then drops lines rather than wait); bare metal,
// semihosting writes always go through
uintptr_t mp_hal_stdio_poll(uintptr_t poll_flags) {
    uintptr_t ret = 0;
    #if WNCS_VM32_BARE
    ret = poll_flags & MP_STREAM_POLL_WR;
    #else
    if (poll_flags & MP_STREAM_POLL_WR) {
        struct pollfd p = {STDOUT_FILENO, POLLOUT, 0};
        if (poll(&p, 1, 0) == 1 && (p.revents & POLLOUT)) {
            ret |= MP_STREAM_POLL_WR;
        }
    }
    #endif
    return ret;
}

int mp_hal_stdin_rx_chr(void) {
    unsigned char c;
    return read(STDIN_FILENO, &c, 1) == 1 ? c : -1;
}

#if WNCS_VM32_BARE
// semihosting has no stat(): a path that opens is a module file (the nodes use no packages)
mp_import_stat_t mp_import_stat(const char *path) {
    int fd = open(path, O_RDONLY);
    if (fd < 0) {
        return MP_IMPORT_STAT_NO_EXIST;
    }
    close(fd);
    return MP_IMPORT_STAT_FILE;
}

// the CMSDK APB timer 0 of the MPS2 (25 MHz PCLK): a 32-bit down counter from 0xFFFFFFFF
#define CMSDK_TIMER0_CTRL (*(volatile uint32_t *)0x40000000u)
#define CMSDK_TIMER0_VALUE (*(volatile uint32_t *)0x40000004u)
#define CMSDK_TIMER0_RELOAD (*(volatile uint32_t *)0x40000008u)
#define CMSDK_NS_PER_TICK 40u

static void clock_start(void) {
    CMSDK_TIMER0_RELOAD = 0xFFFFFFFFu;
    CMSDK_TIMER0_VALUE = 0xFFFFFFFFu;
    CMSDK_TIMER0_CTRL = 1u;
}

// virtual ns since start (instructions under -icount shift=0), modulo 2^30
static mp_uint_t clock_ns(void) {
    return ((0xFFFFFFFFu - CMSDK_TIMER0_VALUE) * CMSDK_NS_PER_TICK) & 0x3FFFFFFFu;
}
#else
mp_import_stat_t mp_import_stat(const char *path) {
    struct stat st;
    if (stat(path, &st) == 0) {
        if (S_ISDIR(st.st_mode)) {
            return MP_IMPORT_STAT_DIR;
        }
        if (S_ISREG(st.st_mode)) {
            return MP_IMPORT_STAT_FILE;
        }
    }
    return MP_IMPORT_STAT_NO_EXIST;
}

static void clock_start(void) {
}

// ns of CLOCK_MONOTONIC modulo 2^30
static mp_uint_t clock_ns(void) {
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (mp_uint_t)((uint64_t)ts.tv_sec * 1000000000u + (uint64_t)ts.tv_nsec) & 0x3FFFFFFFu;
}
#endif

void gc_collect(void) {
    gc_collect_start();
    gc_helper_collect_regs_and_stack();
    gc_collect_end();
}

void nlr_jump_fail(void *val) {
    (void)val;
    fprintf(stderr, "micropython32: uncaught NLR\n");
    exit(1);
}

void NORETURN __fatal_error(const char *msg) {
    fprintf(stderr, "micropython32: %s\n", msg);
    exit(1);
}

#ifndef NDEBUG
void MP_WEAK __assert_func(const char *file, int line, const char *func, const char *expr) {
    fprintf(stderr, "micropython32: assertion '%s' failed at %s:%d (%s)\n", expr, file, line, func);
    exit(1);
}
#endif

// ---------------------------------------------------------------- module wncs_vm32
// readline(): one line of stdin with its '\n', '' at the end of input.
static mp_obj_t vm32_readline(void) {
    vstr_t line;
    vstr_init(&line, 64);
    for (;;) {
        int c = mp_hal_stdin_rx_chr();
        if (c < 0) {
            break;
        }
        vstr_add_byte(&line, (byte)c);
        if (c == '\n') {
            break;
        }
    }
    return mp_obj_new_str_from_vstr(&line);
}
static MP_DEFINE_CONST_FUN_OBJ_0(vm32_readline_obj, vm32_readline);

// write(fd, s): all of str/bytes s to file descriptor fd.
static mp_obj_t vm32_write(mp_obj_t fd_in, mp_obj_t data_in) {
    int fd = mp_obj_get_int(fd_in);
    mp_buffer_info_t buf;
    if (mp_obj_is_str(data_in)) {
        size_t len;
        buf.buf = (void *)mp_obj_str_get_data(data_in, &len);
        buf.len = len;
    } else {
        mp_get_buffer_raise(data_in, &buf, MP_BUFFER_READ);
    }
    size_t done = 0;
    while (done < buf.len) {
        ssize_t n = write(fd, (const char *)buf.buf + done, buf.len - done);
        if (n < 0 && errno == EINTR) {
            continue;
        }
        if (n <= 0) {
            mp_raise_OSError(errno ? errno : MP_EIO);
        }
        done += (size_t)n;
    }
    return mp_obj_new_int_from_uint(done);
}
static MP_DEFINE_CONST_FUN_OBJ_2(vm32_write_obj, vm32_write);

// readfile(path): the file's bytes.
static mp_obj_t vm32_readfile(mp_obj_t path_in) {
    int fd = open(mp_obj_str_get_str(path_in), O_RDONLY);
    if (fd < 0) {
        mp_raise_OSError(MP_ENOENT);
    }
    // the file's size first, so that the bytes take one block of the heap (growing it in steps needs a free
    // block of each size in turn, which a heap as full as a board's may not have)
    off_t size = lseek(fd, 0, SEEK_END);
    lseek(fd, 0, SEEK_SET);
    vstr_t data;
    vstr_init(&data, size > 0 ? (size_t)size + 1 : 4096);
    for (;;) {
        char *p = vstr_add_len(&data, 4096);
        ssize_t n = read(fd, p, 4096);
        if (n < 0) {
            close(fd);
            mp_raise_OSError(MP_EIO);
        }
        data.len -= 4096 - (size_t)n;
        if (n == 0) {
            break;
        }
    }
    close(fd);
    return mp_obj_new_bytes_from_vstr(&data);
}
static MP_DEFINE_CONST_FUN_OBJ_1(vm32_readfile_obj, vm32_readfile);

// ticks_cpu(): ns modulo 2^30 (bare metal under -icount shift=0: instructions); a small int, no heap.
static mp_obj_t vm32_ticks_cpu(void) {
    return MP_OBJ_NEW_SMALL_INT(clock_ns());
}
static MP_DEFINE_CONST_FUN_OBJ_0(vm32_ticks_cpu_obj, vm32_ticks_cpu);

#if !WNCS_VM32_BARE
// timer(period_us, callback, hard): a periodic timer of the process (setitimer, SIGALRM), the VM's
// machine.Timer for the tick-jitter test. hard=1 calls callback(None) in the signal handler, whatever
// the VM is doing, with the heap and the scheduler locked: a hard IRQ, as mp_irq_dispatch runs one on the
// chip. hard=0 schedules it (mp_sched_schedule): a soft timer, run when the VM next checks for pending
// work, between bytecodes, never inside native or viper code or a blocking call. timer(0, None, 0) stops it.
MP_REGISTER_ROOT_POINTER(mp_obj_t wncs_vm32_timer_cb);
static volatile int vm32_timer_hard;
static volatile unsigned vm32_timer_errors;

static void vm32_on_alarm(int sig) {
    (void)sig;
    mp_obj_t cb = MP_STATE_VM(wncs_vm32_timer_cb);
    if (cb == MP_OBJ_NULL || cb == mp_const_none) {
        return;
    }
    if (!vm32_timer_hard) {
        mp_sched_schedule(cb, mp_const_none);
        return;
    }
    mp_sched_lock();
    gc_lock();
    nlr_buf_t nlr;
    if (nlr_push(&nlr) == 0) {
        mp_call_function_1(cb, mp_const_none);
        nlr_pop();
    } else {
        vm32_timer_errors++;   // an exception out of a hard callback (MemoryError: it allocated)
    }
    gc_unlock();
    mp_sched_unlock();
}

static mp_obj_t vm32_timer(mp_obj_t period_in, mp_obj_t cb_in, mp_obj_t hard_in) {
    mp_int_t period_us = mp_obj_get_int(period_in);
    struct itimerval it = {{0, 0}, {0, 0}};
    setitimer(ITIMER_REAL, &it, NULL);
    MP_STATE_VM(wncs_vm32_timer_cb) = period_us > 0 ? cb_in : MP_OBJ_NULL;
    vm32_timer_hard = mp_obj_is_true(hard_in);
    vm32_timer_errors = 0;
    if (period_us > 0) {
        struct sigaction sa;
        memset(&sa, 0, sizeof(sa));
        sa.sa_handler = vm32_on_alarm;
        sa.sa_flags = SA_RESTART;   // a write or read it interrupts goes on
        sigemptyset(&sa.sa_mask);
        sigaction(SIGALRM, &sa, NULL);
        it.it_interval.tv_sec = it.it_value.tv_sec = period_us / 1000000;
        it.it_interval.tv_usec = it.it_value.tv_usec = period_us % 1000000;
        setitimer(ITIMER_REAL, &it, NULL);
    }
    return mp_const_none;
}
static MP_DEFINE_CONST_FUN_OBJ_3(vm32_timer_obj, vm32_timer);

// timer_errors(): hard callbacks that raised since timer() (MemoryError: one that allocated).
static mp_obj_t vm32_timer_errors_get(void) {
    return MP_OBJ_NEW_SMALL_INT(vm32_timer_errors);
}
static MP_DEFINE_CONST_FUN_OBJ_0(vm32_timer_errors_obj, vm32_timer_errors_get);
#endif

static const mp_rom_map_elem_t vm32_globals_table[] = {
    { MP_ROM_QSTR(MP_QSTR___name__), MP_ROM_QSTR(MP_QSTR_wncs_vm32) },
    { MP_ROM_QSTR(MP_QSTR_readline), MP_ROM_PTR(&vm32_readline_obj) },
    { MP_ROM_QSTR(MP_QSTR_write), MP_ROM_PTR(&vm32_write_obj) },
    { MP_ROM_QSTR(MP_QSTR_readfile), MP_ROM_PTR(&vm32_readfile_obj) },
    { MP_ROM_QSTR(MP_QSTR_ticks_cpu), MP_ROM_PTR(&vm32_ticks_cpu_obj) },
    #if !WNCS_VM32_BARE
    { MP_ROM_QSTR(MP_QSTR_timer), MP_ROM_PTR(&vm32_timer_obj) },
    { MP_ROM_QSTR(MP_QSTR_timer_errors), MP_ROM_PTR(&vm32_timer_errors_obj) },
    #endif
};
static MP_DEFINE_CONST_DICT(vm32_globals, vm32_globals_table);

const mp_obj_module_t wncs_vm32_module = {
    .base = { &mp_type_module },
    .globals = (mp_obj_dict_t *)&vm32_globals,
};
MP_REGISTER_MODULE(MP_QSTR_wncs_vm32, wncs_vm32_module);

// ---------------------------------------------------------------- running a script
static void stderr_strn(void *env, const char *str, size_t len) {
    (void)env;
    fwrite(str, 1, len, stderr);
}
static const mp_print_t stderr_print = { NULL, stderr_strn };

static int run_file(const char *path) {
    nlr_buf_t nlr;
    if (nlr_push(&nlr) == 0) {
        mp_lexer_t *lex = mp_lexer_new_from_file(qstr_from_str(path));
        qstr source_name = lex->source_name;
        mp_parse_tree_t tree = mp_parse(lex, MP_PARSE_FILE_INPUT);
        mp_obj_t module_fun = mp_compile(&tree, source_name, false);
        mp_call_function_0(module_fun);
        nlr_pop();
        return 0;
    }
    mp_obj_base_t *exc = (mp_obj_base_t *)nlr.ret_val;
    if (mp_obj_is_subclass_fast(MP_OBJ_FROM_PTR(exc->type), MP_OBJ_FROM_PTR(&mp_type_SystemExit))) {
        mp_obj_t code = mp_obj_exception_get_value(MP_OBJ_FROM_PTR(exc));
        if (code == mp_const_none) {
            return 0;
        }
        if (mp_obj_is_int(code)) {
            return mp_obj_get_int(code) & 0xff;
        }
        mp_obj_print_helper(&stderr_print, code, PRINT_STR);
        fputc('\n', stderr);
        return 1;
    }
    mp_obj_print_exception(&stderr_print, MP_OBJ_FROM_PTR(exc));
    return 1;
}

int main(int argc, char **argv) {
    mp_cstack_init_with_sp_here(256 * 1024);
    size_t heap_size = DEFAULT_HEAP;
    int a = 1;
    if (a + 1 < argc && strcmp(argv[a], "-X") == 0 && strncmp(argv[a + 1], "heapsize=", 9) == 0) {
        heap_size = (size_t)strtoul(argv[a + 1] + 9, NULL, 0);
        a += 2;
    }
    if (a >= argc) {
        fprintf(stderr, "usage: micropython32 [-X heapsize=N] SCRIPT [ARG ...]\n");
        return 2;
    }
#if WNCS_VM32_BARE
    // bare metal: the static heap (SRAM executes on a Cortex-M); -X heapsize is ignored
    static char bare_heap[WNCS_VM32_BARE_HEAP] __attribute__((aligned(16)));
    void *heap = bare_heap;
    heap_size = sizeof bare_heap;
#else
    void *heap = mmap(NULL, heap_size, PROT_READ | PROT_WRITE | PROT_EXEC, MAP_PRIVATE | MAP_ANONYMOUS, -1, 0);
    if (heap == MAP_FAILED) {
        fprintf(stderr, "micropython32: cannot map an executable heap of %u bytes\n", (unsigned)heap_size);
        return 1;
    }
#endif
    clock_start();
    gc_init(heap, (char *)heap + heap_size);
    mp_init();

    const char *script = argv[a];
    const char *slash = strrchr(script, '/');
    mp_obj_t dir = slash ? mp_obj_new_str(script, (size_t)(slash - script)) : MP_OBJ_NEW_QSTR(MP_QSTR_);
    mp_sys_path = mp_obj_new_list(0, NULL);
    mp_obj_list_append(mp_sys_path, dir);
    mp_obj_list_init(MP_OBJ_TO_PTR(mp_sys_argv), 0);
    for (int i = a; i < argc; i++) {
        mp_obj_list_append(mp_sys_argv, mp_obj_new_str(argv[i], strlen(argv[i])));
    }

    int ret = run_file(script);
    mp_deinit();
    return ret;
}
