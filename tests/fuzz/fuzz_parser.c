/*
 * libFuzzer target: the generated frame parser (wncs_protocol.h), byte by byte.
 * Invariants checked on every input (abort() on violation, which libFuzzer reports):
 *   - the parser buffer never holds more than WNCS_MAX_FRAME_LEN bytes;
 *   - every accepted message is frame_len bytes that were fed, followed only by the p.n bytes the
 *     parser still holds (a frame found while rescanning a false sync may leave bytes behind it),
 *     and those bytes are what wncs_encode_<msg> makes of the message (so no corrupted frame is
 *     ever accepted: its CRC over header, payload and CRC-extra matches) and what
 *     wncs_decode_<msg> accepts;
 *   - counters.frames counts the accepted messages.
 * Built with clang -fsanitize=fuzzer,address,undefined (tests/firmware/test_fuzz.py).
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>
#include "wncs_protocol.h"

#define CHECK(c) do { if (!(c)) { abort(); } } while (0)

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    static wncs_parser_t p;
    uint8_t hist[WNCS_MAX_FRAME_LEN];
    uint8_t nhist = 0u;
    uint32_t accepted = 0u;
    size_t i;
    wncs_parser_init(&p);
    for (i = 0; i < size; i++) {
        uint8_t id, out[WNCS_MAX_FRAME_LEN], len = 0u;
        if (nhist == WNCS_MAX_FRAME_LEN) {
            memmove(hist, hist + 1, WNCS_MAX_FRAME_LEN - 1u);
            nhist--;
        }
        hist[nhist++] = data[i];
        id = wncs_parser_feed(&p, data[i]);
        CHECK(p.n <= WNCS_MAX_FRAME_LEN);
        if (id == 0u) {
            continue;
        }
        accepted++;
        if (id == WNCS_MSG_SENSOR) {
            wncs_sensor_t m;
            len = wncs_encode_sensor(&p.msg.sensor, out);
            CHECK(nhist >= len + p.n && memcmp(out, hist + nhist - p.n - len, len) == 0);
            CHECK(wncs_decode_sensor(hist + nhist - p.n - len, len, &m) == 1u);
            CHECK(m.sample == p.msg.sensor.sample && m.counts == p.msg.sensor.counts && m.echo == p.msg.sensor.echo
                  && m.hold_ms == p.msg.sensor.hold_ms && m.status == p.msg.sensor.status);
        } else if (id == WNCS_MSG_CONTROL) {
            wncs_control_t m;
            len = wncs_encode_control(&p.msg.control, out);
            CHECK(nhist >= len + p.n && memcmp(out, hist + nhist - p.n - len, len) == 0);
            CHECK(wncs_decode_control(hist + nhist - p.n - len, len, &m) == 1u);
            CHECK(m.seq == p.msg.control.seq && m.answer == p.msg.control.answer && m.duty == p.msg.control.duty);
        } else {
            CHECK(0);
        }
    }
    CHECK(p.counters.frames == accepted);
    return 0;
}
