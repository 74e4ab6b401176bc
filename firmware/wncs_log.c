/* wncs_log.c -- see wncs_log.h. */
#include "wncs_log.h"


enum { ST_IDLE = 0, ST_HEADER, ST_FIELD, ST_DIGITS, ST_LF };

/* the "header" of an empty line (in flash like every header): the line is just "\r\n" */
static const char k_empty[1] WNCS_PROGMEM = "";

static const uint32_t k_pow10[10] WNCS_PROGMEM = {
    1000000000ul, 100000000ul, 10000000ul, 1000000ul, 100000ul, 10000ul, 1000ul, 100ul, 10ul, 1ul
};

void wncs_log_init(wncs_log_t *l)
{
    /* idle, nothing dropped; the rest is written before it is read (v, n, field, header by
       wncs_log_line; digits, nd, id by format_field) */
    l->dropped = 0u;
    l->state = ST_IDLE;
}

uint8_t wncs_log_idle(const wncs_log_t *l)
{
    return (uint8_t)(l->state == ST_IDLE);
}

uint8_t wncs_log_line(wncs_log_t *l, const char *header, const int32_t *v, uint8_t n)
{
    uint8_t i;
    if (l->state != ST_IDLE) {
        if (l->dropped != 0xFFFFu) {
            l->dropped++;
        }
        return 0u;
    }
    if (n > WNCS_LOG_MAX_FIELDS) {
        n = WNCS_LOG_MAX_FIELDS;
    }
    for (i = 0u; i < n; i++) {
        l->v[i] = v[i];
    }
    l->n = n;
    l->field = 0u;
    if (header == 0 && n == 0u) {
        header = k_empty;
    }
    l->header = header;
    l->state = header != 0 ? ST_HEADER : ST_FIELD;
    return 1u;
}

/* The decimal text of field l->field into l->digits, by subtracting powers of ten (no division). */
static void format_field(wncs_log_t *l)
{
    int32_t x = l->v[l->field];
    uint32_t m = x < 0 ? (uint32_t)0u - (uint32_t)x : (uint32_t)x; /* |INT32_MIN| fits uint32 */
    uint8_t i, nd = 0u, started = 0u;
    if (x < 0) {
        l->digits[nd++] = '-';
    }
    for (i = 0u; i < 10u; i++) {
        uint32_t p = WNCS_READ_U32(&k_pow10[i]);
        char d = '0';
        while (m >= p) { /* at most 9 times (4 for the first place: m < 4.3e9) */
            m -= p;
            d++;
        }
        if (d != '0' || started || i == 9u) {
            l->digits[nd++] = d;
            started = 1u;
        }
    }
    l->nd = nd;
    l->id = 0u;
}

int wncs_log_next(wncs_log_t *l)
{
    char c;
    switch (l->state) {
    case ST_HEADER:
        c = WNCS_LOG_TEXT_BYTE(l->header);
        if (c != '\0') {
            l->header++;
            return (unsigned char)c;
        }
        l->state = ST_LF;
        return '\r';
    case ST_FIELD:
        format_field(l);
        l->state = ST_DIGITS;
        /* fall through */
    case ST_DIGITS:
        if (l->id < l->nd) {
            return (unsigned char)l->digits[l->id++];
        }
        l->field++;
        if (l->field < l->n) {
            l->state = ST_FIELD;
            return ',';
        }
        l->state = ST_LF;
        return '\r';
    case ST_LF: /* after the header (fields follow, if any) or after the last field */
        l->state = l->field < l->n ? ST_FIELD : ST_IDLE;
        return '\n';
    default:
        return -1;
    }
}
