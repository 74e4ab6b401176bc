/* wncs_fresh.c -- see wncs_fresh.h. */
#include "wncs_fresh.h"

void wncs_fresh_init(wncs_fresh_t *f, uint8_t max_age)
{
    f->sent = 0u;
    f->floor = 0u;
    f->max_age = max_age;
    f->last_verdict = WNCS_FRESH_UNSENT;
}

uint8_t wncs_fresh_next_sample(const wncs_fresh_t *f)
{
    return (uint8_t)(f->sent & 0xFFu);
}

void wncs_fresh_sent(wncs_fresh_t *f)
{
    f->sent++;
}

uint8_t wncs_fresh_find(const wncs_fresh_t *f, uint8_t answer, uint32_t *k)
{
    uint32_t last;
    uint8_t age;
    if (f->sent == 0u) {
        return WNCS_FRESH_UNSENT;
    }
    last = f->sent - 1u;
    age = (uint8_t)((uint8_t)(last & 0xFFu) - answer); /* 0..255 samples before the last one sent */
    if ((uint32_t)age > last) {                          /* before sample 0: never sent */
        return WNCS_FRESH_UNSENT;
    }
    if (age > f->max_age) {
        return WNCS_FRESH_TOO_OLD;
    }
    *k = last - (uint32_t)age;
    return *k < f->floor ? WNCS_FRESH_REPEATED : WNCS_FRESH_OK;
}

uint8_t wncs_fresh_accept(wncs_fresh_t *f, uint8_t answer)
{
    uint32_t k = 0u;
    f->last_verdict = wncs_fresh_find(f, answer, &k);
    if (f->last_verdict != WNCS_FRESH_OK) {
        return 0u;
    }
    f->floor = k + 1u;
    return 1u;
}

void wncs_fresh_stop(wncs_fresh_t *f)
{
    f->floor = f->sent;
}
