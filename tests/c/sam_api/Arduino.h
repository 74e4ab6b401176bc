/*
 * The parts of the Arduino SAM core's API (ArduinoCore-sam, cores/arduino) that the generated Due
 * sketches use, declared with the core's signatures, for a compile check of the sketch with
 * arm-none-eabi-g++ (the SAM core is not packaged in Debian). Declarations only: nothing links.
 * As in the core, watchdog.h is included outside extern "C" (C++ linkage), and init() calls
 * watchdogSetup(), whose weak default disables the WDT.
 */
#ifndef WNCS_SAM_API_ARDUINO_H
#define WNCS_SAM_API_ARDUINO_H
#include <stddef.h>
#include <stdint.h>

#define HIGH 0x1
#define LOW 0x0
#define INPUT 0x0
#define OUTPUT 0x1
#define INPUT_PULLUP 0x2
#define RISING 4
#define A0 54

#ifdef __cplusplus
extern "C" {
#endif
extern void pinMode(uint32_t dwPin, uint32_t dwMode);
extern void digitalWrite(uint32_t dwPin, uint32_t dwVal);
extern void analogWrite(uint32_t ulPin, uint32_t ulValue);
extern uint32_t analogRead(uint32_t ulPin);
extern void analogReadResolution(int res);
extern void analogWriteResolution(int res);
extern uint32_t millis(void);
extern uint32_t micros(void);
extern void attachInterrupt(uint32_t pin, void (*callback)(void), uint32_t mode);
/* the true random number generator (CMSIS sam3x8e.h, libsam pmc.h and trng.h) */
typedef struct Trng Trng;
#define TRNG ((Trng *)0x400BC000U)
#define ID_TRNG 41
#define TRNG_ISR_DATRDY (0x1u << 0)
extern uint32_t pmc_enable_periph_clk(uint32_t ul_id);
extern void trng_enable(Trng *p_trng);
extern uint32_t trng_get_interrupt_status(Trng *p_trng);
extern uint32_t trng_read_output_data(Trng *p_trng);
static inline void __disable_irq(void) { __asm volatile ("cpsid i" : : : "memory"); }
static inline void __enable_irq(void) { __asm volatile ("cpsie i" : : : "memory"); }
#ifdef __cplusplus
}
#endif
#define digitalPinToInterrupt(p) (p)

class __FlashStringHelper;
#define F(string_literal) (reinterpret_cast<const __FlashStringHelper *>(string_literal))

class Print {
public:
    size_t write(uint8_t c);
    size_t write(const uint8_t *buffer, size_t size);
    size_t print(const __FlashStringHelper *s);
    size_t print(const char s[]);
    size_t print(char c);
    size_t print(unsigned char n, int base = 10);
    size_t print(int n, int base = 10);
    size_t print(unsigned int n, int base = 10);
    size_t print(long n, int base = 10);
    size_t print(unsigned long n, int base = 10);
    size_t println(const __FlashStringHelper *s);
    size_t println(const char s[]);
    size_t println(char c);
    size_t println(unsigned char n, int base = 10);
    size_t println(int n, int base = 10);
    size_t println(unsigned int n, int base = 10);
    size_t println(long n, int base = 10);
    size_t println(unsigned long n, int base = 10);
    size_t println(void);
};

class UARTClass : public Print {
public:
    void begin(const uint32_t dwBaudRate);
    int available(void);
    int read(void);
    operator bool() { return true; }
};

extern UARTClass Serial;
extern UARTClass Serial1;
extern UARTClass Serial2;
extern UARTClass Serial3;

/* cores/arduino/watchdog.h */
void watchdogEnable(uint32_t timeout);
void watchdogDisable(void);
void watchdogReset(void);
void watchdogSetup(void);

#endif
