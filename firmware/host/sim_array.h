/* The host build's array: R×C tile cores, each its own tn_tile, linked by in-memory byte
 * queues that deliver a frame n·10/baud µs after the line is free (8N1, store and forward
 * per frame as a UART receiver sees it at the delimiter), with SimpleFOC-like motors and a
 * 14-bit encoder per leg. Every tile is mounted at yaw 0; tile (0, 0)'s USB is the host's. */
#ifndef TN_SIM_ARRAY_H
#define TN_SIM_ARRAY_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "../core/tn_tile.h"

#define SIM_QUEUE_BYTES 4096u /* per direction of a cable: a UART TX buffer */
#define SIM_INBOX_BYTES 8192u

typedef struct {
    uint8_t data[SIM_QUEUE_BYTES];
    uint32_t head, len;    /* bytes not yet delivered, in order */
    uint64_t busy_until;   /* µs: when the line finishes the last queued frame */
    uint32_t frame_end[64]; /* delivery schedule: cumulative byte counts and their times */
    uint64_t frame_due[64];
    uint32_t frames, frame_head;
    uint32_t dropped;
} sim_line;

typedef struct {
    uint8_t data[SIM_INBOX_BYTES];
    uint32_t head, len;
} sim_inbox;

typedef struct sim_array sim_array;

/* Faults the simulated legs can be made to show (MotorFaultKind's values). */
#define SIM_FAULT_NONE 0u
#define SIM_FAULT_ENCODER_INVALID 1u /* the encoder's error flag is set */
#define SIM_FAULT_ENCODER_JUMP 2u    /* the reading jumps by a quarter turn and stays offset */
#define SIM_FAULT_STALL 3u           /* the leg stops following its commands */

typedef struct {
    sim_array *array;
    int row, col;
    tn_tile tile;
    tn_hal hal;
    sim_inbox inbox[TN_N_PORTS];
    float shaft[3];       /* true shaft angle, rad */
    float target[3];      /* commanded shaft angle, rad */
    float feedforward[3]; /* rad/s */
    uint64_t motor_t;     /* µs, motor state time */
    uint8_t fault[3];     /* injected per leg: SIM_FAULT_* */
    bool indicator_on;    /* the status LED */
    uint32_t indicator_blinks; /* times it went on (Identify) */
    uint8_t store[64];
    bool stored;
} sim_tile;

struct sim_array {
    int rows, cols;
    float baud;
    sim_tile *tiles;   /* rows × cols, row-major */
    sim_line *lines;   /* per tile, per physical port: the line it transmits on */
    uint64_t now;      /* µs, the loop's clock for this iteration */
    /* the host's USB: bytes from the root tile to the host */
    uint8_t usb_out[65536];
    uint32_t usb_out_head, usb_out_len;
    uint32_t usb_dropped;
    uint64_t frames_to_host, frames_from_host;
};

/* Allocate and boot every tile at `now` (µs); false on allocation failure. */
bool sim_array_create(sim_array *a, int rows, int cols, float baud, uint64_t now);
void sim_array_destroy(sim_array *a);
/* Deliver what the lines have finished sending, then poll every tile. */
void sim_array_step(sim_array *a, uint64_t now);
/* Bytes from the host to the root tile's USB port. */
void sim_array_from_host(sim_array *a, const uint8_t *data, size_t len);
/* The earliest time something is due (a tile tick or a frame arrival), µs. */
uint64_t sim_array_next_event(const sim_array *a);
/* Every tile to safe hold (energised, holding its measured angles). */
void sim_array_final_hold(sim_array *a, uint64_t now);

#endif /* TN_SIM_ARRAY_H */
