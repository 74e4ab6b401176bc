/*
 * A stand-in for the Arduino SAM core's Arduino.h (arduino/ArduinoCore-sam 1.6.x), for
 * tests/firmware/test_compiler_warnings.py: the SAM core is not packaged in Debian, so the generated Due sketch
 * (src/main.cpp + include/wncs_board.h) is compiled with arm-none-eabi-g++ against the
 * declarations it uses, with the core's own signatures and typedefs (byte, boolean: a parameter
 * named `byte` shadows the typedef, as with the real core). Declarations only: compiled, not linked.
 */
#ifndef WNCS_TEST_SAM_ARDUINO_H
#define WNCS_TEST_SAM_ARDUINO_H

#include <stdint.h>
#include <stddef.h>
#include <string.h>

typedef bool boolean;
typedef uint8_t byte;
typedef unsigned int word;

#define HIGH 0x1
#define LOW 0x0
#define INPUT 0x0
#define OUTPUT 0x1
#define INPUT_PULLUP 0x2
#define CHANGE 2
#define FALLING 3
#define RISING 4
#define DEC 10
#define HEX 16
#define A0 54
#define A1 55
#define LED_BUILTIN 13
#define digitalPinToInterrupt(p) ((p) < 79 ? (p) : -1)

extern "C" {
uint32_t millis(void);
uint32_t micros(void);
void delay(uint32_t ms);
void pinMode(uint32_t ulPin, uint32_t ulMode);
void digitalWrite(uint32_t ulPin, uint32_t ulVal);
int digitalRead(uint32_t ulPin);
uint32_t analogRead(uint32_t ulPin);
void analogWrite(uint32_t ulPin, uint32_t ulValue);
void analogReadResolution(int res);
void analogWriteResolution(int res);
void attachInterrupt(uint32_t pin, void (*callback)(void), uint32_t mode);
int sysTickHook(void);
}
static inline void __disable_irq(void) { __asm volatile("cpsid i" ::: "memory"); }
static inline void __enable_irq(void) { __asm volatile("cpsie i" ::: "memory"); }
#define noInterrupts() __disable_irq()
#define interrupts() __enable_irq()

class __FlashStringHelper;
#define F(string_literal) (reinterpret_cast<const __FlashStringHelper *>(string_literal))

class Print {
public:
    virtual ~Print() {}
    virtual size_t write(uint8_t) = 0;
    virtual size_t write(const uint8_t *buffer, size_t size);
    size_t write(const char *str);
    size_t print(const __FlashStringHelper *);
    size_t print(const char[]);
    size_t print(char);
    size_t print(unsigned char, int = DEC);
    size_t print(int, int = DEC);
    size_t print(unsigned int, int = DEC);
    size_t print(long, int = DEC);
    size_t print(unsigned long, int = DEC);
    size_t print(double, int = 2);
    size_t println(const __FlashStringHelper *);
    size_t println(const char[]);
    size_t println(char);
    size_t println(unsigned char, int = DEC);
    size_t println(int, int = DEC);
    size_t println(unsigned int, int = DEC);
    size_t println(long, int = DEC);
    size_t println(unsigned long, int = DEC);
    size_t println(double, int = 2);
    size_t println(void);
};

class Stream : public Print {
public:
    virtual int available() = 0;
    virtual int read() = 0;
    virtual int peek() = 0;
    virtual void flush() = 0;
};

class UARTClass : public Stream {
public:
    void begin(const uint32_t dwBaudRate);
    void end(void);
    int available(void);
    int peek(void);
    int read(void);
    void flush(void);
    size_t write(const uint8_t c);
    using Print::write;
    operator bool() { return true; }
};

class USARTClass : public UARTClass {};

extern UARTClass Serial;
extern USARTClass Serial1;
extern USARTClass Serial2;
extern USARTClass Serial3;

/* cores/arduino/watchdog.h (C++ linkage, as in the core) */
void watchdogEnable(uint32_t timeout);
void watchdogDisable(void);
void watchdogReset(void);
void watchdogSetup(void);

#endif
