/* The Cortex-M7 size image: one tile core and the buffers a board gives it. */
#ifndef TN_ARM_IMAGE_H
#define TN_ARM_IMAGE_H

/* Receive/transmit buffers the Teensy glue adds per UART (addMemoryForRead/Write):
 * two frames in (§2.2), four frames out. USB CDC buffers belong to the USB stack. */
#define TN_BOARD_RX_BYTES 512u
#define TN_BOARD_TX_BYTES 1024u

#endif /* TN_ARM_IMAGE_H */
