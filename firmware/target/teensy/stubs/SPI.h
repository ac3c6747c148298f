/* Stub: the SPI API SimpleFOC's SPI sensors take (declarations only; see README.md). */
#ifndef TN_STUB_SPI_H
#define TN_STUB_SPI_H
class SPIClass {
  public:
    void begin();
};
extern SPIClass SPI;
#define SPI_MODE1 0x04
#endif
