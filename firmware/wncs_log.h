/*
 * wncs_log.h -- a log line that never delays control.
 *
 * Printing a line in the per-frame step would delay control: on the Uno the log port is a TX-only
 * SoftwareSerial, which blocks (interrupts off) ~87 us per byte at 115200 baud, 4.7 ms for a 50-byte
 * line and 13 ms with the header line, while link bytes wait.
 *
 * So the step only *stores* the line's integers (wncs_log_line: a copy of at most
 * WNCS_LOG_MAX_FIELDS int32 values, no formatting, no division); wncs_log_next() formats a field
 * when it gets to it, without division (powers of ten, in flash, are subtracted), returns one
 * character per call, and the sketch's loop()
 * writes at most WNCS_LOG_BYTES_PER_LOOP characters per pass and none while link bytes are
 * waiting. A line that arrives while the previous one is still being sent is dropped and counted
 * (`dropped`): the log is rate-limited to what the port can carry in the link's quiet time.
 * The text is what Print::print/println would have written: decimal integers separated by ',',
 * lines ended by "\r\n"; an optional header line (in flash on AVR: WNCS_PROGMEM) goes first.
 */
#ifndef WNCS_LOG_H
#define WNCS_LOG_H

#include <stdint.h>
#include "wncs_fixed.h"

#ifdef __cplusplus
extern "C" {
#endif

#define WNCS_LOG_MAX_FIELDS 10u

#define WNCS_LOG_TEXT_BYTE(p) WNCS_READ_CHAR(p) /* program memory where the architecture has it (wncs_arch.h) */

typedef struct {
    int32_t v[WNCS_LOG_MAX_FIELDS]; /* the line's values                                   */
    const char *header;             /* header text still to send (flash on AVR), or 0      */
    char digits[11];                /* the field being written: sign and digits             */
    uint8_t nd, id;                 /* characters in digits, next one to send               */
    uint16_t dropped;               /* lines dropped because the previous one was not sent */
    uint8_t n;                      /* fields in the line; 0: nothing pending              */
    uint8_t field;                  /* field being written                                 */
    uint8_t state;                  /* internal                                            */
} wncs_log_t;

void wncs_log_init(wncs_log_t *l);
/* 1 if nothing is waiting to be sent. */
uint8_t wncs_log_idle(const wncs_log_t *l);
/* Queue a line of n (<= WNCS_LOG_MAX_FIELDS) values, after the header line if header != 0.
 * Returns 1, or 0 if the previous line is still being sent (this one is dropped and counted). */
uint8_t wncs_log_line(wncs_log_t *l, const char *header, const int32_t *v, uint8_t n);
/* The next character to send, or -1 if the line is complete. */
int wncs_log_next(wncs_log_t *l);

#ifdef __cplusplus
}
#endif

#endif /* WNCS_LOG_H */
