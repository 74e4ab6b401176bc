/*
 * wncs_host.cpp -- the host layer of the wncs emulator: the Arduino core shim (Arduino.h),
 * the host board layer (wncs_board.h) and the extern "C" hooks Python drives (ctypes).
 *
 * One generated node (src/main.cpp + lib/wncs/wncs_*) is linked with this file into one shared
 * library; each node instance is its own copy of the library, so its globals are its own.
 *
 * Hooks (all extern "C", default visibility; everything else is hidden):
 *   wncs_host_abi()                       ABI version of these hooks
 *   wncs_host_setup(now_ms)               set millis(), call setup()
 *   wncs_host_bind(tx, cap, lens, n, pwm) the caller's buffers for wncs_host_step
 *   wncs_host_step(now, rx, n, tick)      set millis(), push n bytes to the link RX FIFO,
 *                                         raise a tick with `tick` encoder counts if tick >= 0,
 *                                         call loop() once, move the link TX bytes to the
 *                                         bound buffer (one chunk per write call); returns
 *                                         the number of chunks (+0x10000 if the PWM was written)
 *   wncs_host_set_time / wncs_host_loop / wncs_host_tick / wncs_host_push / wncs_host_pop /
 *   wncs_host_pending                     the same, one piece at a time, for any port
 *   wncs_host_pwm(out[3])                 last duty Q12, its board counts, number of PWM writes
 *   wncs_host_frames(out, cap)            CRC-valid frames the node read from its link (shadow
 *                                         decoder: the generated wncs_protocol.h parser with its
 *                                         sequence window disabled), with millis() and the loop
 *                                         call index at which they were read
 *   wncs_host_counters(out[7])            that decoder's counters (frames, bad_header, bad_crc,
 *                                         resync, skipped, duplicate = 0, stale = 0)
 *   wncs_host_capture(port, on)           keep (1) or discard (0) what a port transmits
 *   wncs_host_set_session(s)              what wncs_board_session() returns (an authenticated plant's boot)
 *   wncs_host_set_analog(pin, value)      what analogRead(pin) returns
 *   wncs_host_sat_events()                wncs_sat_events of the fixed-point runtime
 */
#include <Arduino.h>
#include <string>
#include <vector>
#include <stdio.h>

#include "wncs_host.h"
#include "wncs_fixed.h"
#include "wncs_protocol.h"

#define WNCS_API extern "C" __attribute__((visibility("default")))

#ifndef WNCS_HOST_PWM_MAX
#error "compile with -DWNCS_HOST_PWM_MAX=<board PWM full scale>"
#endif

#define WNCS_HOST_ABI 3
#define WNCS_HOST_PORTS 4
#define WNCS_HOST_LINK_PORT 1
#define WNCS_HOST_MAX_PAYLOAD 16
static_assert(WNCS_MAX_FRAME_LEN - 4u - WNCS_LINK_TAG_LEN <= WNCS_HOST_MAX_PAYLOAD - 2,
              "a payload does not fit FrameRecord.payload");

void setup();
void loop();

namespace {

struct Port {
    std::string rx;            /* bytes not yet read, from rx_pos on */
    size_t rx_pos = 0;
    std::string tx;            /* transmitted, not yet popped */
    std::vector<uint32_t> ends; /* end offset in tx of each write chunk */
    bool chunk_open = false;   /* the last chunk came from write(byte): later bytes extend it */
    bool capture = true;
    unsigned long baud = 0;
};

struct FrameRecord {          /* 24 bytes, mirrored by a numpy dtype in wncs.emulator */
    uint32_t t_ms;
    uint32_t loop_index;
    uint8_t id;
    uint8_t len;
    uint8_t payload[WNCS_HOST_MAX_PAYLOAD - 2];
};

struct Host {
    uint32_t now_ms = 0;
    uint32_t loops = 0;
    Port ports[WNCS_HOST_PORTS];
    uint8_t tick_flag = 0;
    uint16_t tick_counts = 0;
    uint32_t ticks_missed = 0;  /* ticks raised before the previous one was taken */
    uint16_t pwm_q12 = 0;
    uint16_t pwm_counts = 0;
    uint32_t pwm_writes = 0;
    uint16_t analog[128] = {0};
    uint8_t pins_out[128] = {0};
    wncs_parser_t shadow;
    uint32_t session = 1u;      /* what wncs_board_session() returns (wncs_host_set_session) */
    std::vector<FrameRecord> frames;
    uint8_t *bind_tx = 0;
    uint32_t bind_tx_cap = 0;
    uint16_t *bind_lens = 0;
    uint32_t bind_lens_cap = 0;
    uint32_t *bind_pwm = 0;
    Host();
};

#if WNCS_LINK_TAG_LEN
/* The shadow decoder records every CRC-valid frame: it checks no tag (it has no key) and keeps no window. */
uint8_t shadow_accept_all(void *, uint8_t, const uint8_t *) { return WNCS_AUTH_OK; }
#endif

Host::Host()
{
    wncs_parser_init(&shadow);
#if WNCS_LINK_TAG_LEN
    wncs_parser_set_auth(&shadow, shadow_accept_all, 0);
#endif
}

Host host;

void shadow_feed(uint8_t b)
{
    uint8_t id = wncs_parser_feed(&host.shadow, b);
    uint8_t i;
    for (i = 0u; i <= WNCS_MAX_MSG_ID; i++) {
        host.shadow.have_seq[i] = 0u; /* no sequence window: record every CRC-valid frame */
    }
    if (id == 0u) {
        return;
    }
    FrameRecord r;
    memset(&r, 0, sizeof r);
    r.t_ms = host.now_ms;
    r.loop_index = host.loops;
    r.id = id;
    switch (id) {
    case WNCS_MSG_SENSOR:
        wncs_pack_sensor(&host.shadow.msg.sensor, r.payload);
        r.len = (uint8_t)WNCS_SENSOR_PAYLOAD_LEN;
        break;
    case WNCS_MSG_CONTROL:
        wncs_pack_control(&host.shadow.msg.control, r.payload);
        r.len = (uint8_t)WNCS_CONTROL_PAYLOAD_LEN;
        break;
    default:
        return;
    }
    host.frames.push_back(r);
}

size_t emit(int port, const uint8_t *buf, size_t len, bool chunk)
{
    Port &p = host.ports[port];
    if (!p.capture) {
        return len;
    }
    p.tx.append(reinterpret_cast<const char *>(buf), len);
    if (chunk || !p.chunk_open || p.ends.empty()) {
        p.ends.push_back((uint32_t)p.tx.size());
    } else {
        p.ends.back() = (uint32_t)p.tx.size();
    }
    p.chunk_open = !chunk;
    return len;
}

} // namespace

HardwareSerial Serial(0);
HardwareSerial Serial1(1);
HardwareSerial Serial2(2);
HardwareSerial Serial3(3);

void HardwareSerial::begin(unsigned long baud) { host.ports[port_].baud = baud; }

int HardwareSerial::available(void)
{
    Port &p = host.ports[port_];
    return (int)(p.rx.size() - p.rx_pos);
}

int HardwareSerial::read(void)
{
    Port &p = host.ports[port_];
    if (p.rx_pos >= p.rx.size()) {
        return -1;
    }
    uint8_t b = (uint8_t)p.rx[p.rx_pos++];
    if (p.rx_pos == p.rx.size()) {
        p.rx.clear();
        p.rx_pos = 0;
    }
    if (port_ == WNCS_HOST_LINK_PORT) {
        shadow_feed(b);
    }
    return b;
}

int HardwareSerial::peek(void)
{
    Port &p = host.ports[port_];
    return p.rx_pos < p.rx.size() ? (uint8_t)p.rx[p.rx_pos] : -1;
}

size_t HardwareSerial::write(uint8_t b) { return emit(port_, &b, 1u, false); }
size_t HardwareSerial::write(const uint8_t *buf, size_t len) { return emit(port_, buf, len, true); }

size_t HardwareSerial::print_u(unsigned long long v, int base)
{
    char tmp[72];
    int i = (int)sizeof tmp;
    if (base < 2 || base > 16) base = 10;
    do {
        tmp[--i] = "0123456789ABCDEF"[v % (unsigned)base];
        v /= (unsigned)base;
    } while (v != 0u);
    return emit(port_, reinterpret_cast<const uint8_t *>(tmp + i), sizeof tmp - (size_t)i, false);
}

size_t HardwareSerial::print_s(long long v, int base)
{
    if (v < 0 && base == 10) {
        size_t n = write(static_cast<uint8_t>('-'));
        return n + print_u(0ull - (unsigned long long)v, base);
    }
    return print_u((unsigned long long)v, base);
}

size_t HardwareSerial::print(double v, int digits)
{
    char tmp[64];
    int n = snprintf(tmp, sizeof tmp, "%.*f", digits, v);
    return emit(port_, reinterpret_cast<const uint8_t *>(tmp), n > 0 ? (size_t)n : 0u, false);
}

/* ---------------------------------------------------------------- Arduino core functions */
extern "C" {
uint32_t millis(void) { return host.now_ms; }
uint32_t micros(void) { return host.now_ms * 1000u; }
void delay(uint32_t ms) { (void)ms; }
void delayMicroseconds(uint32_t us) { (void)us; }
void pinMode(uint8_t pin, uint8_t mode) { (void)pin; (void)mode; }
void digitalWrite(uint8_t pin, uint8_t value) { host.pins_out[pin & 127u] = value; }
int digitalRead(uint8_t pin) { return host.pins_out[pin & 127u]; }
int analogRead(uint8_t pin) { return host.analog[pin & 127u]; }
void analogWrite(uint8_t pin, int value) { (void)pin; (void)value; }
void analogWriteResolution(int bits) { (void)bits; }
void analogReadResolution(int bits) { (void)bits; }

/* ---------------------------------------------------------------- board layer */
void wncs_host_board_init(uint8_t with_encoder, uint8_t with_tick)
{
    (void)with_encoder;
    (void)with_tick;
    host.pwm_q12 = 0u;
    host.pwm_counts = 0u;
}

uint8_t wncs_host_tick_take(uint16_t *counts)
{
    uint8_t f = host.tick_flag;
    host.tick_flag = 0u;
    *counts = host.tick_counts;
    return f;
}

uint32_t wncs_host_session(void) { return host.session; }

void wncs_host_pwm_write_q12(uint16_t duty_q12)
{
    if (duty_q12 > WNCS_DUTY_Q12_MAX) duty_q12 = WNCS_DUTY_Q12_MAX;
    host.pwm_q12 = duty_q12;
    /* the boards' own conversion (templates/boards/<board>.h.j2) */
    host.pwm_counts = wncs_q12_to_counts(duty_q12, (uint16_t)(WNCS_HOST_PWM_MAX));
    host.pwm_writes++;
}
} /* extern "C" */

/* ---------------------------------------------------------------- hooks for Python */
WNCS_API int wncs_host_abi(void) { return WNCS_HOST_ABI; }

WNCS_API int wncs_host_pwm_max(void) { return WNCS_HOST_PWM_MAX; }

WNCS_API int wncs_host_word_bits(void) { return WNCS_WORD_BITS; }

WNCS_API void wncs_host_set_time(uint32_t now_ms) { host.now_ms = now_ms; }

/* The session wncs_board_session() draws at the next setup() (an authenticated plant). */
WNCS_API void wncs_host_set_session(uint32_t session) { host.session = session; }

WNCS_API void wncs_host_setup(uint32_t now_ms)
{
    host.now_ms = now_ms;
    setup();
}

WNCS_API void wncs_host_loop(void)
{
    host.loops++;
    loop();
}

WNCS_API void wncs_host_tick(uint16_t counts)
{
    if (host.tick_flag) host.ticks_missed++;
    host.tick_counts = counts;
    host.tick_flag = 1u;
}

WNCS_API void wncs_host_push(int port, const uint8_t *data, uint32_t len)
{
    if (port < 0 || port >= WNCS_HOST_PORTS || len == 0u) return;
    host.ports[port].rx.append(reinterpret_cast<const char *>(data), len);
}

WNCS_API uint32_t wncs_host_pending(int port)
{
    if (port < 0 || port >= WNCS_HOST_PORTS) return 0u;
    return (uint32_t)host.ports[port].tx.size();
}

/* Move up to cap transmitted bytes of a port to buf; returns how many. */
WNCS_API uint32_t wncs_host_pop(int port, uint8_t *buf, uint32_t cap)
{
    if (port < 0 || port >= WNCS_HOST_PORTS) return 0u;
    Port &p = host.ports[port];
    uint32_t n = (uint32_t)p.tx.size();
    if (n > cap) n = cap;
    memcpy(buf, p.tx.data(), n);
    p.tx.erase(0, n);
    size_t k = 0;
    while (k < p.ends.size() && p.ends[k] <= n) k++;
    p.ends.erase(p.ends.begin(), p.ends.begin() + (long)k);
    for (auto &e : p.ends) e -= n;
    if (p.tx.empty()) p.chunk_open = false;
    return n;
}

WNCS_API void wncs_host_capture(int port, int on)
{
    if (port < 0 || port >= WNCS_HOST_PORTS) return;
    host.ports[port].capture = on != 0;
    if (!on) {
        host.ports[port].tx.clear();
        host.ports[port].ends.clear();
    }
}

/* Buffers of the caller for wncs_host_step: TX bytes, chunk lengths, PWM state (3 words). */
WNCS_API void wncs_host_bind(uint8_t *tx, uint32_t tx_cap, uint16_t *lens, uint32_t lens_cap, uint32_t *pwm_out)
{
    host.bind_tx = tx;
    host.bind_tx_cap = tx_cap;
    host.bind_lens = lens;
    host.bind_lens_cap = lens_cap;
    host.bind_pwm = pwm_out;
}

/*
 * One event of the node: set millis(), push rx_len link bytes, raise a tick with tick_counts
 * encoder counts if tick_counts >= 0, run loop() once, move the link TX to the bound buffer.
 * Returns the number of TX chunks (their lengths in the bound lens[]), plus 0x10000 if the
 * PWM was written during the call (the bound pwm_out[] then holds q12, counts, writes).
 */
WNCS_API uint32_t wncs_host_step(uint32_t now_ms, const uint8_t *rx, uint32_t rx_len, int32_t tick_counts)
{
    Port &p = host.ports[WNCS_HOST_LINK_PORT];
    uint32_t writes = host.pwm_writes;
    host.now_ms = now_ms;
    if (rx_len) p.rx.append(reinterpret_cast<const char *>(rx), rx_len);
    if (tick_counts >= 0) wncs_host_tick((uint16_t)(tick_counts > 0xFFFF ? 0xFFFF : tick_counts));
    host.loops++;
    loop();
    uint32_t flags = 0u;
    if (host.pwm_writes != writes) {
        flags = 0x10000u;
        if (host.bind_pwm) {
            host.bind_pwm[0] = host.pwm_q12;
            host.bind_pwm[1] = host.pwm_counts;
            host.bind_pwm[2] = host.pwm_writes;
        }
    }
    if (p.tx.empty() || host.bind_tx == 0) return flags;
    uint32_t nchunks = 0u, start = 0u;
    size_t k = 0;
    for (; k < p.ends.size() && nchunks < host.bind_lens_cap && nchunks < 0xFFFFu && p.ends[k] <= host.bind_tx_cap; k++) {
        host.bind_lens[nchunks++] = (uint16_t)(p.ends[k] - start);
        start = p.ends[k];
    }
    memcpy(host.bind_tx, p.tx.data(), start);
    p.tx.erase(0, start);
    p.ends.erase(p.ends.begin(), p.ends.begin() + (long)k);
    for (auto &e : p.ends) e -= start;
    if (p.tx.empty()) p.chunk_open = false;
    return flags | nchunks;
}

WNCS_API void wncs_host_pwm(uint32_t *out)
{
    out[0] = host.pwm_q12;
    out[1] = host.pwm_counts;
    out[2] = host.pwm_writes;
}

WNCS_API uint32_t wncs_host_frames(void *out, uint32_t cap)
{
    uint32_t n = (uint32_t)host.frames.size();
    if (n > cap) n = cap;
    memcpy(out, host.frames.data(), (size_t)n * sizeof(FrameRecord));
    host.frames.erase(host.frames.begin(), host.frames.begin() + n);
    return n;
}

WNCS_API uint32_t wncs_host_frame_record_size(void) { return (uint32_t)sizeof(FrameRecord); }

WNCS_API void wncs_host_counters(uint32_t *out)
{
    out[0] = host.shadow.counters.frames;
    out[1] = host.shadow.counters.bad_header;
    out[2] = host.shadow.counters.bad_crc;
    out[3] = host.shadow.counters.resync;
    out[4] = host.shadow.counters.skipped;
    out[5] = host.shadow.counters.duplicate;
    out[6] = host.shadow.counters.stale;
}

WNCS_API uint32_t wncs_host_loops(void) { return host.loops; }

WNCS_API uint32_t wncs_host_ticks_missed(void) { return host.ticks_missed; }

WNCS_API void wncs_host_set_analog(int pin, int value)
{
    host.analog[pin & 127] = (uint16_t)value;
}

WNCS_API int wncs_host_pin(int pin) { return host.pins_out[pin & 127]; }

WNCS_API uint32_t wncs_host_sat_events(void) { return (uint32_t)wncs_sat_events_get(); }
