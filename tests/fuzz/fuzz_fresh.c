/*
 * libFuzzer target: the plant's freshness gate (firmware/wncs_fresh.c) under any sequence of
 * sends, answers and failsafe stops. Each input byte pair is one operation:
 *   op % 4 == 0: a sensor frame sent;  == 1: a control frame answering sample byte `arg` arrives;
 *   == 2: a failsafe stop;  == 3: `arg % 8` sensor frames sent.
 * The properties of wncs_fresh.h are checked against a model that keeps the full sample numbers:
 *   - an applied answer names a sample that was sent, at most max_age samples before the last one;
 *   - applied samples strictly increase (no duplicate, replayed or reordered answer is applied);
 *   - after a stop, only samples sent after it are applied;
 *   - a refused answer is refused for one of those reasons (the gate is not stricter than its spec).
 */
#include <stdint.h>
#include <stdlib.h>
#include "wncs_fresh.h"

#define CHECK(c) do { if (!(c)) { abort(); } } while (0)

int LLVMFuzzerTestOneInput(const uint8_t *data, size_t size)
{
    wncs_fresh_t f;
    uint32_t sent = 0u, stop_at = 0u;
    int64_t last_applied = -1;
    uint8_t max_age;
    size_t i;
    if (size < 1u) {
        return 0;
    }
    max_age = data[0];
    wncs_fresh_init(&f, max_age);
    for (i = 1u; i + 1u < size; i += 2u) {
        uint8_t op = (uint8_t)(data[i] % 4u), arg = data[i + 1u];
        if (op == 0u || op == 3u) {
            uint8_t n = op == 0u ? 1u : (uint8_t)(arg % 8u), j;
            for (j = 0u; j < n; j++) {
                CHECK(wncs_fresh_next_sample(&f) == (uint8_t)(sent & 0xFFu));
                wncs_fresh_sent(&f);
                sent++;
            }
        } else if (op == 1u) {
            /* the model: the latest sent sample whose low byte is arg */
            int64_t k = -1;
            uint8_t ok;
            if (sent > 0u) {
                uint32_t last = sent - 1u;
                uint8_t age = (uint8_t)((uint8_t)last - arg);
                if ((uint32_t)age <= last) {
                    k = (int64_t)(last - age);
                }
            }
            ok = (uint8_t)(k >= 0 && (int64_t)(sent - 1u) - k <= (int64_t)max_age && k > last_applied
                           && k >= (int64_t)stop_at);
            CHECK(wncs_fresh_accept(&f, arg) == ok);
            if (ok) {
                CHECK(k < (int64_t)sent && k > last_applied && k >= (int64_t)stop_at);
                last_applied = k;
                CHECK(f.last_verdict == WNCS_FRESH_OK);
            } else {
                CHECK(f.last_verdict != WNCS_FRESH_OK);
            }
        } else {
            wncs_fresh_stop(&f);
            stop_at = sent;
        }
    }
    return 0;
}
