/*
 * arch/avr/wncs_mem_avr.h -- const tables in the AVR's program memory (avr-libc's pgmspace).
 *
 * The delay table of the adaptive predictor (2 KiB), the exact delay's weights and the log's header line
 * live in flash, not in the 2 KiB of SRAM; they are read with pgm_read_*. WNCS_NO_PROGMEM keeps them in
 * RAM (a test build that reads them through plain pointers).
 */
#ifndef WNCS_MEM_AVR_H
#define WNCS_MEM_AVR_H

#if !defined(WNCS_NO_PROGMEM)
#  include <avr/pgmspace.h>
#  define WNCS_PROGMEM PROGMEM
#  if WNCS_WORD_BITS == 16
#    define WNCS_READ_COEF(p) ((wncs_coef_t)pgm_read_word(p))
#  else
#    define WNCS_READ_COEF(p) ((wncs_coef_t)pgm_read_dword(p))
#  endif
#  define WNCS_READ_CHAR(p) ((char)pgm_read_byte(p))
#  define WNCS_READ_U32(p) ((uint32_t)pgm_read_dword(p))
#endif

#endif /* WNCS_MEM_AVR_H */
