/* Stub: the Arduino / Teensyduino API main.cpp calls (declarations only; see README.md). */
#ifndef TN_STUB_ARDUINO_H
#define TN_STUB_ARDUINO_H
#include <stddef.h>
#include <stdint.h>

uint32_t micros(void);
void delay(uint32_t ms);

/* Digital pins (Teensy 4.x: the on-board LED is pin 13). */
#define LED_BUILTIN 13
#define OUTPUT 1
#define HIGH 1
#define LOW 0
void pinMode(uint8_t pin, uint8_t mode);
void digitalWrite(uint8_t pin, uint8_t value);

class Stream {
  public:
    int available();
    int read();
    int availableForWrite();
    size_t write(const uint8_t *buffer, size_t size);
};

class HardwareSerial : public Stream {
  public:
    void begin(uint32_t baud);
    void addMemoryForRead(void *buffer, size_t length);
    void addMemoryForWrite(void *buffer, size_t length);
};

class usb_serial_class : public Stream {
  public:
    void begin(long baud);
};

extern usb_serial_class Serial;
extern HardwareSerial Serial1, Serial2, Serial3, Serial4;

/* i.MX RT1062 OCOTP fuses: the chip's unique id (imxrt.h). */
extern volatile uint32_t HW_OCOTP_CFG0;
extern volatile uint32_t HW_OCOTP_CFG1;
#endif
