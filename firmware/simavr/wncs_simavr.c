/*
 * wncs simavr harness: one ATmega328P running a generated Uno ELF, driven from Python through ctypes
 * (wncs.sim.simavr). Built against Debian's libsimavr-dev by wncs.sim.simavr.build_harness().
 *
 * What it connects (everything the board layer of templates/boards/uno.h.j2 touches):
 *   - link UART (USART0): bytes queued with the cycle at which their stop bit ends go into simavr's
 *     UART input one byte time earlier (simavr raises RXC one byte time after an input byte when its
 *     FIFO is empty); a byte that ends while two received bytes are still unread (UDR plus the one-
 *     deep receive buffer of the ATmega) is a hardware overrun (DOR): counted, and dropped as the
 *     chip would. What the firmware writes to UDR0 is recorded with its cycle.
 *   - encoder: rising edges queued by cycle drive INT0 (PD2), each a pulse of a fixed width.
 *   - PWM on pin 9 (OC1A): simavr does not drive OC1A in the 8-bit phase-correct mode Arduino's
 *     analogWrite uses, so the duty is read from the registers after every instruction: with COM1A1
 *     set in TCCR1A it is OCR1A, otherwise the pin is a plain output (analogWrite(0/255) and
 *     digitalWrite clear COM1A1) and the duty is 0 or 255 from PORTB1. Changes are recorded by cycle.
 *   - soft log (SoftwareSerial TX on a pin): decoded as an 8N1 UART from the port's output register,
 *     sampled in the middle of each bit.
 *   - context accounting: interrupt entries (PC lands in the vector table) and RETI give the cycles
 *     spent per vector and in the main context; a profiler sums main-context cycles from any "start"
 *     address to the next "stop" address (the bench's and the budget test's step measurement).
 *   - resets: the PC at 0 after an instruction is a reset (the watchdog's, simavr models the WDT);
 *     counted, and the harness's own timers are re-armed.
 */
#include <stdint.h>
#include <stdlib.h>
#include <string.h>

#include "sim_avr.h"
#include "sim_elf.h"
#include "sim_irq.h"
#include "sim_io.h"
#include "sim_cycle_timers.h"
#include "avr_ioport.h"
#include "avr_uart.h"
#include "sim_interrupts.h"

#define WS_ABI 1
#define WS_VEC_END 0x68u /* ATmega328P: 26 vectors of 4 bytes */
#define WS_NVEC 26
#define WS_Q 8192        /* power of two */
#define WS_QM (WS_Q - 1)
#define WS_RETI 0x9518u

/* register addresses in the data space (ATmega328P) */
#define R_PORTB 0x25
#define R_DDRB 0x24
#define R_TCCR1A 0x80
#define R_OCR1AL 0x88
#define R_OCR1AH 0x89
#define R_MCUSR 0x54

typedef struct { uint64_t c; uint32_t v; } ws_ev_t;
typedef struct { ws_ev_t e[WS_Q]; uint32_t head, tail; } ws_queue_t;

static int q_put(ws_queue_t *q, uint64_t c, uint32_t v) {
  if (q->head - q->tail >= WS_QM) return -1; /* full */
  q->e[q->head & WS_QM].c = c; q->e[q->head & WS_QM].v = v; q->head++;
  return 0;
}
static int q_empty(const ws_queue_t *q) { return q->head == q->tail; }
static ws_ev_t *q_front(ws_queue_t *q) { return &q->e[q->tail & WS_QM]; }
static void q_pop(ws_queue_t *q) { q->tail++; }

typedef struct ws {
  avr_t *avr;
  avr_uart_t *uart;
  avr_io_read_t udr_read; void *udr_param; /* simavr's own UDR0 read handler, wrapped */
  avr_cycle_timer_t rxc_timer;             /* simavr's "RXC after one byte time" timer, found at run time */
  avr_irq_t *uart_in, *int0;
  elf_firmware_t *fw;
  /* link */
  ws_queue_t rx, tx;
  uint32_t rx_overruns, rx_fifo_max, rx_pushed, rx_raised;
  /* encoder */
  ws_queue_t enc;
  uint32_t enc_width, enc_raised;
  uint8_t enc_level;
  uint64_t enc_fall;
  /* pwm */
  ws_queue_t pwm;
  int32_t pwm_now;
  /* soft log */
  ws_queue_t soft;
  uint16_t soft_addr; uint8_t soft_mask, soft_last, soft_busy, soft_bits, soft_byte;
  uint32_t soft_bit_cycles; uint64_t soft_t0; uint32_t soft_framing;
  /* contexts */
  uint8_t isr_depth, isr_vec;
  uint64_t isr_cycles[WS_NVEC], isr_max[WS_NVEC], isr_cur;
  uint32_t isr_count[WS_NVEC];
  uint64_t isr_first[WS_NVEC], isr_last[WS_NVEC];
  /* hang: the main context stuck at one instruction (interrupts still run), to test the watchdog */
  uint8_t hang; uint32_t hang_pc;
  uint64_t main_cycles;
  /* profiler */
  uint8_t *marks; uint32_t flash_size;
  uint8_t prof_on; uint64_t prof_acc, prof_t0;
  uint32_t traps;   /* entries into "trap" addresses (flag 4) while the profiler is on */
  uint32_t *hist;   /* cycles per instruction word inside profiled intervals (NULL: off) */
  ws_queue_t prof;
  /* resets */
  uint32_t resets; uint64_t last_reset_cycle; uint8_t last_mcusr;
} ws_t;

/* ------------------------------------------------------------------ timers */
static avr_cycle_count_t rx_timer(avr_t *avr, avr_cycle_count_t when, void *param);
static avr_cycle_count_t enc_timer(avr_t *avr, avr_cycle_count_t when, void *param);

/* simavr presents a received byte one byte time after it is input, and the next one a byte time after
 * each UDR read, and its byte time counts 11 bits for 8N1. The harness inputs each byte when its stop
 * bit ends, so a byte in simavr's FIFO has arrived: on the real chip RXC is set at once (and stays set
 * while the two-level receive buffer holds a byte). rxc_now() cancels simavr's delayed RXC and raises
 * it now. The RXC timer's function is simavr-internal, and the UART's transmit pump is a cycle timer
 * with the same parameter (the UART), so it is told apart by when it appears: uart_input() notes the
 * UART's pending timers, inputs the byte, and the one new timer is the receive pump (simavr starts it
 * when a byte enters an empty FIFO). Cancelling the transmit pump instead would strand a byte in the
 * transmitter (UDRE never set again): the firmware would wait on its full ring until the watchdog. */
#define WS_UART_TIMERS 8
static int uart_timers(ws_t *w, avr_cycle_timer_t *fn) {
  int n = 0;
  for (avr_cycle_timer_slot_p t = w->avr->cycle_timers.timer; t && n < WS_UART_TIMERS; t = t->next)
    if (t->param == (void *)w->uart) fn[n++] = t->timer;
  return n;
}

static void uart_input(ws_t *w, uint8_t v) {
  avr_cycle_timer_t before[WS_UART_TIMERS], after[WS_UART_TIMERS];
  int nb = w->rxc_timer ? 0 : uart_timers(w, before);
  avr_raise_irq(w->uart_in, v);
  if (w->rxc_timer) return;
  int na = uart_timers(w, after);
  for (int i = 0; i < na && !w->rxc_timer; i++) {
    int seen = 0;
    for (int j = 0; j < nb && !seen; j++) seen = after[i] == before[j];
    if (!seen) w->rxc_timer = after[i];
  }
}

static void rxc_now(ws_t *w) {
  if (w->rxc_timer) avr_cycle_timer_cancel(w->avr, w->rxc_timer, w->uart);
  avr_raise_interrupt(w->avr, &w->uart->rxc);
}

static uint8_t udr_read(avr_t *avr, avr_io_addr_t addr, void *param) {
  ws_t *w = (ws_t *)param;
  uint8_t v = w->udr_read(avr, addr, w->udr_param);
  uart_fifo_t *f = &w->uart->input;
  if (f->write != f->read) rxc_now(w); /* the next byte has arrived already: RXC stays set */
  return v;
}


static void arm_rx(ws_t *w) {
  avr_cycle_timer_cancel(w->avr, rx_timer, w);
  if (q_empty(&w->rx)) return;
  uint64_t due = q_front(&w->rx)->c;
  uint64_t now = w->avr->cycle;
  avr_cycle_timer_register(w->avr, due > now ? due - now : 1, rx_timer, w);
}

static avr_cycle_count_t rx_timer(avr_t *avr, avr_cycle_count_t when, void *param) {
  ws_t *w = (ws_t *)param;
  (void)when;
  while (!q_empty(&w->rx)) {
    ws_ev_t *e = q_front(&w->rx);
    if (e->c > avr->cycle) break;
    uart_fifo_t *f = &w->uart->input; /* simavr's receive FIFO: the byte in UDR and those behind it */
    uint32_t unread = ((uint32_t)f->write + uart_fifo_fifo_size - f->read) & (uart_fifo_fifo_size - 1u);
    if (unread + 1u > w->rx_fifo_max) w->rx_fifo_max = unread + 1u;
    if (unread >= 2u) {
      w->rx_overruns++; /* UDR and the receive buffer full when this byte's stop bit ends: DOR */
    } else {
      uart_input(w, (uint8_t)(e->v & 0xFFu));
      w->rx_raised++;
      rxc_now(w);
    }
    q_pop(&w->rx);
  }
  arm_rx(w);
  return 0;
}

static void arm_enc(ws_t *w) {
  avr_cycle_timer_cancel(w->avr, enc_timer, w);
  uint64_t now = w->avr->cycle, due;
  if (w->enc_level) due = w->enc_fall;
  else if (!q_empty(&w->enc)) due = q_front(&w->enc)->c;
  else return;
  avr_cycle_timer_register(w->avr, due > now ? due - now : 1, enc_timer, w);
}

static avr_cycle_count_t enc_timer(avr_t *avr, avr_cycle_count_t when, void *param) {
  ws_t *w = (ws_t *)param;
  (void)when;
  if (w->enc_level) {
    if (avr->cycle >= w->enc_fall) { avr_raise_irq(w->int0, 0); w->enc_level = 0; }
  }
  if (!w->enc_level && !q_empty(&w->enc) && q_front(&w->enc)->c <= avr->cycle) {
    q_pop(&w->enc);
    avr_raise_irq(w->int0, 1);
    w->enc_level = 1;
    w->enc_fall = avr->cycle + w->enc_width;
    w->enc_raised++;
  }
  arm_enc(w);
  return 0;
}

/* ------------------------------------------------------------------ outputs */
static void uart_out(struct avr_irq_t *irq, uint32_t value, void *param) {
  ws_t *w = (ws_t *)param;
  (void)irq;
  (void)q_put(&w->tx, w->avr->cycle, value & 0xFFu);
}

static int32_t pwm_effective(const avr_t *avr) {
  const uint8_t *d = avr->data;
  if (!(d[R_DDRB] & 0x02u)) return -1;                  /* pin 9 not an output */
  if (d[R_TCCR1A] & 0x80u) return (int32_t)(d[R_OCR1AL] | (d[R_OCR1AH] << 8)); /* COM1A1: OC1A is PWM */
  return (d[R_PORTB] & 0x02u) ? 255 : 0;
}

static avr_cycle_count_t soft_timer(avr_t *avr, avr_cycle_count_t when, void *param);

static void soft_poll(ws_t *w) {
  /* start bit: the TX pin falls while idle */
  uint8_t lvl = (uint8_t)((w->avr->data[w->soft_addr] & w->soft_mask) != 0u);
  if (!w->soft_busy && w->soft_last && !lvl) {
    w->soft_busy = 1; w->soft_bits = 0; w->soft_byte = 0; w->soft_t0 = w->avr->cycle;
    avr_cycle_timer_register(w->avr, w->soft_bit_cycles + w->soft_bit_cycles / 2u, soft_timer, w);
  }
  w->soft_last = lvl;
}

static avr_cycle_count_t soft_timer(avr_t *avr, avr_cycle_count_t when, void *param) {
  ws_t *w = (ws_t *)param;
  uint8_t lvl = (uint8_t)((avr->data[w->soft_addr] & w->soft_mask) != 0u);
  (void)when;
  if (w->soft_bits < 8u) {
    w->soft_byte = (uint8_t)(w->soft_byte | (lvl << w->soft_bits));
    w->soft_bits++;
    return avr->cycle + w->soft_bit_cycles; /* absolute time of the next sample */
  }
  if (!lvl) w->soft_framing++;
  else (void)q_put(&w->soft, w->soft_t0, w->soft_byte);
  w->soft_busy = 0;
  w->soft_last = lvl;
  return 0;
}

/* ------------------------------------------------------------------ API */
int ws_abi(void) { return WS_ABI; }

static void ws_close_(ws_t *w) {
  if (!w) return;
  if (w->avr) { avr_terminate(w->avr); free(w->avr); }
  free(w->marks);
  free(w->hist);
  free(w->fw);
  free(w);
}

void ws_close(ws_t *w) { ws_close_(w); }

ws_t *ws_open(const char *elf, uint32_t freq_hz) {
  ws_t *w = (ws_t *)calloc(1, sizeof(ws_t));
  if (!w) return NULL;
  w->fw = (elf_firmware_t *)calloc(1, sizeof(elf_firmware_t));
  if (!w->fw || elf_read_firmware(elf, w->fw) != 0) { free(w->fw); free(w); return NULL; }
  strcpy(w->fw->mmcu, "atmega328p");
  w->fw->frequency = freq_hz;
  w->avr = avr_make_mcu_by_name("atmega328p");
  if (!w->avr) { free(w->fw); free(w); return NULL; }
  avr_init(w->avr);
  w->avr->log = 0;
  avr_load_firmware(w->avr, w->fw);
  w->avr->frequency = freq_hz;
  for (avr_io_t *io = w->avr->io_port; io; io = io->next)
    if (io->kind && !strcmp(io->kind, "uart")) w->uart = (avr_uart_t *)io;
  if (!w->uart) { ws_close_(w); return NULL; }
  uint32_t flags = 0; /* no stdio echo, no usleep while the firmware polls */
  avr_ioctl(w->avr, AVR_IOCTL_UART_SET_FLAGS('0'), &flags);
  w->uart_in = avr_io_getirq(w->avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_INPUT);
  avr_irq_register_notify(avr_io_getirq(w->avr, AVR_IOCTL_UART_GETIRQ('0'), UART_IRQ_OUTPUT), uart_out, w);
  w->int0 = avr_io_getirq(w->avr, AVR_IOCTL_IOPORT_GETIRQ('D'), 2);
  {
    int io = AVR_DATA_TO_IO(w->uart->r_udr);
    w->udr_read = w->avr->io[io].r.c; w->udr_param = w->avr->io[io].r.param;
    w->avr->io[io].r.c = udr_read; w->avr->io[io].r.param = w;
  }
  w->enc_width = freq_hz / 50000u; /* 20 us pulses */
  w->pwm_now = -2;
  w->flash_size = w->avr->flashend + 1u;
  w->marks = (uint8_t *)calloc(w->flash_size, 1);
  w->last_mcusr = 0;
  return w;
}

/* Run until the cycle counter reaches `until`. stop_on_pwm: return early right after an instruction
 * that changed the effective PWM duty. Returns 0 (reached), 1 (PWM changed), 2 (reset seen), -1 (the
 * core stopped or crashed). */
int ws_run(ws_t *w, uint64_t until, int stop_on_pwm) {
  avr_t *avr = w->avr;
  const uint8_t *flash = avr->flash;
  while (avr->cycle < until) {
    uint32_t pc0 = avr->pc;
    uint64_t c0 = avr->cycle;
    uint16_t op = (uint16_t)(flash[pc0] | (flash[pc0 + 1u] << 8));
    uint8_t in_isr = w->isr_depth;
    int st = avr_run(avr);
    uint64_t dc = avr->cycle - c0;
    if (st == cpu_Done || st == cpu_Crashed) return -1;
    uint32_t pc = avr->pc;
    if (in_isr) {
      w->isr_cur += dc;
      if (op == WS_RETI) {
        w->isr_depth--;
        if (!w->isr_depth) {
          w->isr_cycles[w->isr_vec] += w->isr_cur;
          if (w->isr_cur > w->isr_max[w->isr_vec]) w->isr_max[w->isr_vec] = w->isr_cur;
        }
      }
    } else {
      w->main_cycles += dc;
      if (w->prof_on) {
        w->prof_acc += dc;
        if (w->hist && pc0 < w->flash_size) w->hist[pc0 >> 1] += (uint32_t)dc;
      }
      if (w->hang) {
        if (w->hang == 1) { w->hang_pc = pc0; w->hang = 2; }
        if (pc >= WS_VEC_END) avr->pc = pc = w->hang_pc; /* undo the step (an interrupt taken stays taken) */
      }
    }
    if (pc == 0u) { /* reset (watchdog, or a jump to 0) */
      w->resets++;
      w->last_reset_cycle = avr->cycle;
      w->last_mcusr = avr->data[R_MCUSR];
      w->isr_depth = 0; w->prof_on = 0; w->enc_level = 0; w->hang = 0;
      arm_rx(w); arm_enc(w);
      return 2;
    }
    if (pc < WS_VEC_END && !(in_isr && op != WS_RETI && pc0 < WS_VEC_END)) {
      /* an interrupt was taken: the PC is at its vector */
      if (!w->isr_depth) {
        w->isr_vec = (uint8_t)(pc / 4u); w->isr_cur = 0;
        if (!w->isr_count[w->isr_vec]) w->isr_first[w->isr_vec] = avr->cycle;
        w->isr_last[w->isr_vec] = avr->cycle;
        w->isr_count[w->isr_vec]++;
      }
      w->isr_depth++;
    } else if (!w->isr_depth && pc < w->flash_size) {
      uint8_t m = w->marks[pc];
      if (m) {
        if ((m & 4u) && w->prof_on) w->traps++;
        if ((m & 2u) && w->prof_on) { (void)q_put(&w->prof, w->prof_t0, (uint32_t)w->prof_acc); w->prof_on = 0; }
        if ((m & 1u) && !w->prof_on) { w->prof_on = 1; w->prof_acc = 0; w->prof_t0 = avr->cycle; }
      }
    }
    if (w->soft_mask) soft_poll(w);
    int32_t p = pwm_effective(avr);
    if (p != w->pwm_now) {
      w->pwm_now = p;
      (void)q_put(&w->pwm, avr->cycle, (uint32_t)p);
      if (stop_on_pwm) return 1;
    }
  }
  return 0;
}

uint64_t ws_cycle(ws_t *w) { return w->avr->cycle; }
uint32_t ws_pc(ws_t *w) { return w->avr->pc; }
int32_t ws_pwm_now(ws_t *w) { return w->pwm_now; }

/* link: a byte whose stop bit ends at cycle `end` */
int ws_rx_push(ws_t *w, uint64_t end, uint8_t byte) {
  int r = q_put(&w->rx, end, byte);
  if (r == 0) { w->rx_pushed++; arm_rx(w); }
  return r;
}
uint32_t ws_rx_pending(ws_t *w) { return w->rx.head - w->rx.tail; }

static uint32_t take(ws_queue_t *q, uint64_t *c, uint32_t *v, uint32_t cap) {
  uint32_t n = 0;
  while (n < cap && !q_empty(q)) { ws_ev_t *e = q_front(q); c[n] = e->c; v[n] = e->v; q_pop(q); n++; }
  return n;
}
uint32_t ws_tx_take(ws_t *w, uint64_t *c, uint32_t *v, uint32_t cap) { return take(&w->tx, c, v, cap); }
uint32_t ws_pwm_take(ws_t *w, uint64_t *c, uint32_t *v, uint32_t cap) { return take(&w->pwm, c, v, cap); }
uint32_t ws_soft_take(ws_t *w, uint64_t *c, uint32_t *v, uint32_t cap) { return take(&w->soft, c, v, cap); }
uint32_t ws_prof_take(ws_t *w, uint64_t *c, uint32_t *v, uint32_t cap) { return take(&w->prof, c, v, cap); }

/* encoder: a rising edge on INT0 at cycle c */
int ws_enc_push(ws_t *w, uint64_t c) {
  int r = q_put(&w->enc, c, 0);
  if (r == 0 && !w->enc_level) arm_enc(w);
  return r;
}
void ws_enc_width(ws_t *w, uint32_t cycles) { w->enc_width = cycles ? cycles : 1u; }

/* soft log decoder: TX pin = bit `bit` of the data-space register `addr` (PORTx) */
void ws_soft_config(ws_t *w, uint16_t addr, uint8_t bit, uint32_t bit_cycles) {
  w->soft_addr = addr; w->soft_mask = (uint8_t)(1u << bit); w->soft_bit_cycles = bit_cycles; w->soft_last = 0; /* a start bit needs the line high (idle) first */
}

/* profiler marks: flag 1 = start, 2 = stop, 4 = trap (counted when entered inside a profiled
 * interval), at byte address pc */
int ws_mark(ws_t *w, uint32_t pc, uint8_t flag) {
  if (pc >= w->flash_size) return -1;
  w->marks[pc] |= flag;
  return 0;
}

/* per-instruction cycle histogram of the profiled intervals: on = 1 allocates and clears it; copies
 * flash_size/2 counters into out if out is not NULL; returns the number of counters */
uint32_t ws_hist(ws_t *w, int on, uint32_t *out) {
  uint32_t n = w->flash_size / 2u;
  if (on && !w->hist) w->hist = (uint32_t *)calloc(n, sizeof(uint32_t));
  if (out && w->hist) memcpy(out, w->hist, n * sizeof(uint32_t));
  return n;
}

uint8_t ws_peek(ws_t *w, uint16_t addr) { return w->avr->data[addr]; }
void ws_poke(ws_t *w, uint16_t addr, uint8_t v) { w->avr->data[addr] = v; }

/* counters: fills out[] (see wncs.sim.simavr.COUNTERS for the order) */
void ws_counters(ws_t *w, uint64_t *out) {
  out[0] = w->rx_pushed; out[1] = w->rx_raised; out[2] = w->rx_overruns; out[3] = w->rx_fifo_max;
  out[4] = w->enc_raised; out[5] = w->resets; out[6] = w->last_reset_cycle; out[7] = w->last_mcusr;
  out[8] = w->main_cycles; out[9] = w->soft_framing; out[10] = w->isr_depth; out[11] = w->traps;
}
void ws_isr_stats(ws_t *w, uint32_t *count, uint64_t *cycles, uint64_t *maxc, uint64_t *first, uint64_t *last) {
  for (int i = 0; i < WS_NVEC; i++) {
    count[i] = w->isr_count[i]; cycles[i] = w->isr_cycles[i]; maxc[i] = w->isr_max[i];
    first[i] = w->isr_first[i]; last[i] = w->isr_last[i];
  }
}

/* freeze the main context at its next instruction until a reset (1) or release it (0) */
void ws_hang(ws_t *w, int on) { w->hang = on ? 1 : 0; }

/* drop the encoder edges not yet raised (the motor's trajectory changed) */
void ws_enc_clear(ws_t *w) { w->enc.tail = w->enc.head; arm_enc(w); }
