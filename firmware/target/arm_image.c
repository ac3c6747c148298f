/* A freestanding Cortex-M7 image of one tile: the core, one static tn_tile, and the UART
 * buffers a Teensy board adds (arm_image.h), behind a HAL of stubs. It exists to be linked
 * by arm-none-eabi-gcc so `arm-none-eabi-size` reports what a tile costs in flash and RAM;
 * the real board glue is target/teensy (Arduino + SimpleFOC), which the PlatformIO
 * toolchain builds. Nothing here talks to hardware. */
#include <stdint.h>
#include <string.h>

#include "../core/tn_tile.h"
#include "arm_image.h"

/* The board's statics: the tile, and four UARTs' extra buffers. */
static tn_tile tile;
/* Filled by the UART ISR/DMA on a board; volatile so the image keeps them. */
static volatile uint8_t uart_rx[4][TN_BOARD_RX_BYTES];
static volatile uint16_t uart_rx_len[4];
static uint8_t uart_tx[4][TN_BOARD_TX_BYTES];
static volatile uint64_t clock_us;
static uint8_t flash_record[64];

static bool board_write(void *ctx, uint8_t port, const uint8_t *frame, size_t len)
{
    (void)ctx;
    if (port >= 4u || len > TN_BOARD_TX_BYTES) return false;
    memcpy(uart_tx[port], frame, len);
    return true;
}

static size_t board_read(void *ctx, uint8_t port, uint8_t *buf, size_t cap)
{
    size_t n = 0;
    (void)ctx;
    if (port >= 4u) return 0;
    while (n < cap && n < uart_rx_len[port]) {
        buf[n] = uart_rx[port][n];
        n += 1;
    }
    uart_rx_len[port] = 0;
    return n;
}

static void board_motor(void *ctx, const float shaft[3], const float velocity[3])
{
    (void)ctx;
    (void)shaft;
    (void)velocity;
}

static uint8_t board_encoders(void *ctx, uint16_t counts[3])
{
    (void)ctx;
    counts[0] = counts[1] = counts[2] = 3640u; /* ≈ 80°: inside the limits */
    return 0u;
}

static bool board_load(void *ctx, uint8_t *buf, size_t len)
{
    (void)ctx;
    memcpy(buf, flash_record, len < sizeof flash_record ? len : sizeof flash_record);
    return false;
}

static bool board_save(void *ctx, const uint8_t *buf, size_t len)
{
    (void)ctx;
    memcpy(flash_record, buf, len < sizeof flash_record ? len : sizeof flash_record);
    return true;
}

static uint64_t board_micros(void *ctx)
{
    (void)ctx;
    clock_us += 100u;
    return clock_us;
}

int main(void);
int main(void)
{
    static const tn_hal hal = {NULL, board_write, board_read, board_motor, board_encoders,
                               board_load, board_save, board_micros, NULL, NULL};
    tn_tile_config cfg;
    tn_array_geometry geom;
    tn_tile_config_default(&cfg);
    tn_array_geometry_default(&geom);
    tn_tile_init(&tile, &hal, &cfg, &geom, board_micros(NULL));
    for (;;) tn_tile_poll(&tile);
}
