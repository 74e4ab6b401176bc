// SPDX-License-Identifier: MIT
// Module wncs_shim: what the boards' firmware has in C and the project's `time` and `machine` shims
// (firmware/mpy/host/) are otherwise Python functions for. On a VM that has it (the project's 32-bit VM;
// MicroPython's own ports built with USER_C_MODULES=firmware/mpy/vm32/usermod) the shims bind these, so
// that a step's count is the node's Python and not the shim's, as on the chip.
//
// clock(now, us): the emulator's clock, the shim's lists NOW and US (ms, and the us offset within it);
// ticks_ms(), ticks_us(), ticks_diff(a, b), ticks_add(a, d): MicroPython's ticks functions on it, modulo
// 2^30 as the boards' (the shim's formulas: ticks_us = (NOW mod 2^20) * 1000 + US).
//
// Fifo(ident, rx_cap, tx_cap, max_chunks): the byte FIFOs of the `machine` shim's UART, as the board's
// driver is C. The node's side: any(), readinto(buf[, nbytes]) (None when empty), write(buf) (each call's
// end recorded as a chunk); the emulator's: push(data), take() -> (bytes, [chunk ends]), clear_tx(),
// tx_pending(), set_fail(flag) (any() and readinto() then raise OSError EIO, as a failing driver does).
//
// PinValue(pin[, level]), PwmDuty(pwm): the `machine` shim's Pin.value([v]) and PWM.duty_u16([v]) of one
// object, in C as the board's are; the shim binds one to each Pin and PWM it makes. A pin's level is held
// in its PinValue; a PWM's state stays in its Python attributes (`duty`, `writes`), which the emulator reads.
#include <string.h>

#include "py/mperrno.h"
#include "py/objlist.h"
#include "py/runtime.h"

MP_REGISTER_ROOT_POINTER(mp_obj_t wncs_shim_clock_now);
MP_REGISTER_ROOT_POINTER(mp_obj_t wncs_shim_clock_us);
#define SHIM_TICKS_MASK (0x3FFFFFFFu)
#define SHIM_TICKS_HALF (0x20000000u)

static mp_uint_t shim_list_head(mp_obj_t list) {
    if (list == MP_OBJ_NULL) {
        mp_raise_msg(&mp_type_RuntimeError, MP_ERROR_TEXT("wncs_shim.clock() not set"));
    }
    size_t len;
    mp_obj_t *items;
    mp_obj_list_get(list, &len, &items);
    return len ? (mp_uint_t)mp_obj_int_get_truncated(items[0]) : 0;
}

static mp_obj_t shim_clock(mp_obj_t now_in, mp_obj_t us_in) {
    if (!mp_obj_is_type(now_in, &mp_type_list) || !mp_obj_is_type(us_in, &mp_type_list)) {
        mp_raise_TypeError(MP_ERROR_TEXT("clock(now, us): two lists"));
    }
    MP_STATE_VM(wncs_shim_clock_now) = now_in;
    MP_STATE_VM(wncs_shim_clock_us) = us_in;
    return mp_const_none;
}
static MP_DEFINE_CONST_FUN_OBJ_2(shim_clock_obj, shim_clock);

static mp_obj_t shim_ticks_ms(void) {
    return MP_OBJ_NEW_SMALL_INT(shim_list_head(MP_STATE_VM(wncs_shim_clock_now)) & SHIM_TICKS_MASK);
}
static MP_DEFINE_CONST_FUN_OBJ_0(shim_ticks_ms_obj, shim_ticks_ms);

static mp_obj_t shim_ticks_us(void) {
    mp_uint_t ms = shim_list_head(MP_STATE_VM(wncs_shim_clock_now)) & 0xFFFFFu;
    mp_uint_t us = shim_list_head(MP_STATE_VM(wncs_shim_clock_us));
    return MP_OBJ_NEW_SMALL_INT((ms * 1000u + us) & SHIM_TICKS_MASK);
}
static MP_DEFINE_CONST_FUN_OBJ_0(shim_ticks_us_obj, shim_ticks_us);

static mp_obj_t shim_ticks_diff(mp_obj_t a_in, mp_obj_t b_in) {
    mp_uint_t d = ((mp_uint_t)mp_obj_get_int_truncated(a_in) - (mp_uint_t)mp_obj_get_int_truncated(b_in) + SHIM_TICKS_HALF)
                  & SHIM_TICKS_MASK;
    return MP_OBJ_NEW_SMALL_INT((mp_int_t)d - (mp_int_t)SHIM_TICKS_HALF);
}
static MP_DEFINE_CONST_FUN_OBJ_2(shim_ticks_diff_obj, shim_ticks_diff);

static mp_obj_t shim_ticks_add(mp_obj_t a_in, mp_obj_t d_in) {
    mp_uint_t t = ((mp_uint_t)mp_obj_get_int_truncated(a_in) + (mp_uint_t)mp_obj_get_int_truncated(d_in)) & SHIM_TICKS_MASK;
    return MP_OBJ_NEW_SMALL_INT(t);
}
static MP_DEFINE_CONST_FUN_OBJ_2(shim_ticks_add_obj, shim_ticks_add);

typedef struct _shim_fifo_t {
    mp_obj_base_t base;
    mp_int_t ident;
    byte *rx;
    size_t rx_cap, rx_head, rx_tail;
    byte *tx;
    size_t tx_cap, tx_len;
    size_t *ends;
    size_t max_chunks, n_chunks;
    bool fail;
} shim_fifo_t;

static const mp_obj_type_t shim_fifo_type;

static mp_obj_t shim_fifo_make_new(const mp_obj_type_t *type, size_t n_args, size_t n_kw, const mp_obj_t *args) {
    mp_arg_check_num(n_args, n_kw, 4, 4, false);
    shim_fifo_t *f = mp_obj_malloc(shim_fifo_t, type);
    f->ident = mp_obj_get_int(args[0]);
    f->rx_cap = (size_t)mp_obj_get_int(args[1]);
    f->tx_cap = (size_t)mp_obj_get_int(args[2]);
    f->max_chunks = (size_t)mp_obj_get_int(args[3]);
    f->rx = m_new(byte, f->rx_cap);
    f->tx = m_new(byte, f->tx_cap);
    f->ends = m_new(size_t, f->max_chunks);
    f->rx_head = f->rx_tail = f->tx_len = f->n_chunks = 0;
    f->fail = false;
    return MP_OBJ_FROM_PTR(f);
}

static void shim_fifo_check(shim_fifo_t *f) {
    if (f->fail) {
        mp_raise_OSError(MP_EIO);
    }
}

static mp_obj_t shim_fifo_any(mp_obj_t self_in) {
    shim_fifo_t *f = MP_OBJ_TO_PTR(self_in);
    shim_fifo_check(f);
    return MP_OBJ_NEW_SMALL_INT(f->rx_tail - f->rx_head);
}
static MP_DEFINE_CONST_FUN_OBJ_1(shim_fifo_any_obj, shim_fifo_any);

static mp_obj_t shim_fifo_readinto(size_t n_args, const mp_obj_t *args) {
    shim_fifo_t *f = MP_OBJ_TO_PTR(args[0]);
    shim_fifo_check(f);
    mp_buffer_info_t buf;
    mp_get_buffer_raise(args[1], &buf, MP_BUFFER_WRITE);
    size_t n = f->rx_tail - f->rx_head;
    if (n == 0) {
        return mp_const_none;
    }
    size_t m = buf.len;
    if (n_args > 2) {
        mp_int_t k = mp_obj_get_int(args[2]);
        if (k >= 0 && (size_t)k < m) {
            m = (size_t)k;
        }
    }
    if (n > m) {
        n = m;
    }
    memcpy(buf.buf, f->rx + f->rx_head, n);
    f->rx_head += n;
    if (f->rx_head == f->rx_tail) {
        f->rx_head = f->rx_tail = 0;
    }
    return MP_OBJ_NEW_SMALL_INT(n);
}
static MP_DEFINE_CONST_FUN_OBJ_VAR_BETWEEN(shim_fifo_readinto_obj, 2, 3, shim_fifo_readinto);

static mp_obj_t shim_fifo_write(mp_obj_t self_in, mp_obj_t data_in) {
    shim_fifo_t *f = MP_OBJ_TO_PTR(self_in);
    mp_buffer_info_t buf;
    mp_get_buffer_raise(data_in, &buf, MP_BUFFER_READ);
    size_t m = buf.len;
    if (m > f->tx_cap - f->tx_len) {
        m = f->tx_cap - f->tx_len;
    }
    memcpy(f->tx + f->tx_len, buf.buf, m);
    f->tx_len += m;
    if (f->n_chunks < f->max_chunks) {
        f->ends[f->n_chunks++] = f->tx_len;
    }
    return MP_OBJ_NEW_SMALL_INT(buf.len);
}
static MP_DEFINE_CONST_FUN_OBJ_2(shim_fifo_write_obj, shim_fifo_write);

static mp_obj_t shim_fifo_push(mp_obj_t self_in, mp_obj_t data_in) {
    shim_fifo_t *f = MP_OBJ_TO_PTR(self_in);
    mp_buffer_info_t buf;
    mp_get_buffer_raise(data_in, &buf, MP_BUFFER_READ);
    size_t n = f->rx_tail - f->rx_head;
    if (f->rx_head) {
        memmove(f->rx, f->rx + f->rx_head, n);
        f->rx_head = 0;
        f->rx_tail = n;
    }
    size_t m = buf.len;
    if (m > f->rx_cap - f->rx_tail) {
        m = f->rx_cap - f->rx_tail;
    }
    memcpy(f->rx + f->rx_tail, buf.buf, m);
    f->rx_tail += m;
    return mp_const_none;
}
static MP_DEFINE_CONST_FUN_OBJ_2(shim_fifo_push_obj, shim_fifo_push);

static mp_obj_t shim_fifo_take(mp_obj_t self_in) {
    shim_fifo_t *f = MP_OBJ_TO_PTR(self_in);
    mp_obj_t items[2];
    items[0] = mp_obj_new_bytes(f->tx, f->tx_len);
    items[1] = mp_obj_new_list(f->n_chunks, NULL);
    mp_obj_list_t *ends = MP_OBJ_TO_PTR(items[1]);
    for (size_t i = 0; i < f->n_chunks; i++) {
        ends->items[i] = MP_OBJ_NEW_SMALL_INT(f->ends[i]);
    }
    f->tx_len = f->n_chunks = 0;
    return mp_obj_new_tuple(2, items);
}
static MP_DEFINE_CONST_FUN_OBJ_1(shim_fifo_take_obj, shim_fifo_take);

static mp_obj_t shim_fifo_clear_tx(mp_obj_t self_in) {
    shim_fifo_t *f = MP_OBJ_TO_PTR(self_in);
    f->tx_len = f->n_chunks = 0;
    return mp_const_none;
}
static MP_DEFINE_CONST_FUN_OBJ_1(shim_fifo_clear_tx_obj, shim_fifo_clear_tx);

static mp_obj_t shim_fifo_tx_pending(mp_obj_t self_in) {
    shim_fifo_t *f = MP_OBJ_TO_PTR(self_in);
    return MP_OBJ_NEW_SMALL_INT(f->tx_len);
}
static MP_DEFINE_CONST_FUN_OBJ_1(shim_fifo_tx_pending_obj, shim_fifo_tx_pending);

static mp_obj_t shim_fifo_set_fail(mp_obj_t self_in, mp_obj_t flag_in) {
    shim_fifo_t *f = MP_OBJ_TO_PTR(self_in);
    f->fail = mp_obj_is_true(flag_in);
    return mp_const_none;
}
static MP_DEFINE_CONST_FUN_OBJ_2(shim_fifo_set_fail_obj, shim_fifo_set_fail);

static const mp_rom_map_elem_t shim_fifo_locals_table[] = {
    { MP_ROM_QSTR(MP_QSTR_any), MP_ROM_PTR(&shim_fifo_any_obj) },
    { MP_ROM_QSTR(MP_QSTR_readinto), MP_ROM_PTR(&shim_fifo_readinto_obj) },
    { MP_ROM_QSTR(MP_QSTR_write), MP_ROM_PTR(&shim_fifo_write_obj) },
    { MP_ROM_QSTR(MP_QSTR_push), MP_ROM_PTR(&shim_fifo_push_obj) },
    { MP_ROM_QSTR(MP_QSTR_take), MP_ROM_PTR(&shim_fifo_take_obj) },
    { MP_ROM_QSTR(MP_QSTR_clear_tx), MP_ROM_PTR(&shim_fifo_clear_tx_obj) },
    { MP_ROM_QSTR(MP_QSTR_tx_pending), MP_ROM_PTR(&shim_fifo_tx_pending_obj) },
    { MP_ROM_QSTR(MP_QSTR_set_fail), MP_ROM_PTR(&shim_fifo_set_fail_obj) },
};
static MP_DEFINE_CONST_DICT(shim_fifo_locals, shim_fifo_locals_table);

static MP_DEFINE_CONST_OBJ_TYPE(
    shim_fifo_type, MP_QSTR_Fifo, MP_TYPE_FLAG_NONE,
    make_new, shim_fifo_make_new,
    locals_dict, &shim_fifo_locals
    );

// ------------------------------------------------------------------ Pin.value, PWM.duty_u16

typedef struct {
    mp_obj_base_t base;
    mp_obj_t owner;   // the shim's Pin or PWM object
    mp_int_t level;   // PinValue: the pin's level, held here as a board's driver holds it in its register
} shim_accessor_t;

// PinValue(pin[, level]), PwmDuty(pwm)
static mp_obj_t shim_accessor_make_new(const mp_obj_type_t *type, size_t n_args, size_t n_kw, const mp_obj_t *args) {
    mp_arg_check_num(n_args, n_kw, 1, 2, false);
    shim_accessor_t *a = mp_obj_malloc(shim_accessor_t, type);
    a->owner = args[0];
    a->level = (n_args > 1 && mp_obj_is_true(args[1])) ? 1 : 0;
    return MP_OBJ_FROM_PTR(a);
}

// value() -> the level; value(x) -> the level = 1 if x else 0
static mp_obj_t shim_pin_value_call(mp_obj_t self_in, size_t n_args, size_t n_kw, const mp_obj_t *args) {
    shim_accessor_t *a = MP_OBJ_TO_PTR(self_in);
    mp_arg_check_num(n_args, n_kw, 0, 1, false);
    if (n_args == 0 || args[0] == mp_const_none) {
        return MP_OBJ_NEW_SMALL_INT(a->level);
    }
    a->level = mp_obj_is_true(args[0]) ? 1 : 0;
    return mp_const_none;
}

static MP_DEFINE_CONST_OBJ_TYPE(
    shim_pin_value_type, MP_QSTR_PinValue, MP_TYPE_FLAG_NONE,
    make_new, shim_accessor_make_new,
    call, shim_pin_value_call
    );

// duty_u16() -> pwm.duty; duty_u16(v) -> 0 <= v <= 65535 (else ValueError), pwm.duty = v, pwm.writes += 1
static mp_obj_t shim_pwm_duty_call(mp_obj_t self_in, size_t n_args, size_t n_kw, const mp_obj_t *args) {
    shim_accessor_t *a = MP_OBJ_TO_PTR(self_in);
    mp_arg_check_num(n_args, n_kw, 0, 1, false);
    if (n_args == 0 || args[0] == mp_const_none) {
        return mp_load_attr(a->owner, MP_QSTR_duty);
    }
    mp_int_t v = mp_obj_get_int(args[0]);
    if (v < 0 || v > 65535) {
        mp_raise_ValueError(MP_ERROR_TEXT("duty_u16 must be 0..65535"));
    }
    mp_store_attr(a->owner, MP_QSTR_duty, MP_OBJ_NEW_SMALL_INT(v));
    mp_int_t w = mp_obj_get_int(mp_load_attr(a->owner, MP_QSTR_writes));
    mp_store_attr(a->owner, MP_QSTR_writes, mp_obj_new_int(w + 1));
    return mp_const_none;
}

static MP_DEFINE_CONST_OBJ_TYPE(
    shim_pwm_duty_type, MP_QSTR_PwmDuty, MP_TYPE_FLAG_NONE,
    make_new, shim_accessor_make_new,
    call, shim_pwm_duty_call
    );

static const mp_rom_map_elem_t shim_globals_table[] = {
    { MP_ROM_QSTR(MP_QSTR___name__), MP_ROM_QSTR(MP_QSTR_wncs_shim) },
    { MP_ROM_QSTR(MP_QSTR_clock), MP_ROM_PTR(&shim_clock_obj) },
    { MP_ROM_QSTR(MP_QSTR_ticks_ms), MP_ROM_PTR(&shim_ticks_ms_obj) },
    { MP_ROM_QSTR(MP_QSTR_ticks_us), MP_ROM_PTR(&shim_ticks_us_obj) },
    { MP_ROM_QSTR(MP_QSTR_ticks_diff), MP_ROM_PTR(&shim_ticks_diff_obj) },
    { MP_ROM_QSTR(MP_QSTR_ticks_add), MP_ROM_PTR(&shim_ticks_add_obj) },
    { MP_ROM_QSTR(MP_QSTR_Fifo), MP_ROM_PTR(&shim_fifo_type) },
    { MP_ROM_QSTR(MP_QSTR_PinValue), MP_ROM_PTR(&shim_pin_value_type) },
    { MP_ROM_QSTR(MP_QSTR_PwmDuty), MP_ROM_PTR(&shim_pwm_duty_type) },
};
static MP_DEFINE_CONST_DICT(shim_globals, shim_globals_table);

const mp_obj_module_t wncs_shim_module = {
    .base = { &mp_type_module },
    .globals = (mp_obj_dict_t *)&shim_globals,
};
MP_REGISTER_MODULE(MP_QSTR_wncs_shim, wncs_shim_module);
