/* Stub: Teensy's EEPROM emulation API (declarations only; see README.md). */
#ifndef TN_STUB_EEPROM_H
#define TN_STUB_EEPROM_H
#include <stdint.h>
class EEPROMClass {
  public:
    uint8_t read(int address);
    void update(int address, uint8_t value);
};
extern EEPROMClass EEPROM;
#endif
