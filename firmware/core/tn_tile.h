/* One tile of the array: its state as plain data (`tn_tile`), the HAL it runs on, and the
 * four calls an application makes. No heap, no OS, no globals: everything a tile knows
 * lives in its own `tn_tile`, so a host process can run a whole array of them.
 *
 * Shape (docs/architecture.md; the Python agent, tilenet/agent, has the same pieces):
 *   receive  (tn_receive.c)   bytes → frames → route → deliver / forward / nack
 *   table    (tn_table.c)     type id → handle_*(tile, msg, port, now) → tn_reply
 *   handlers (tn_handlers_FAMILY.c) one function per request, grouped by family
 *   motion   (tn_motion.c)    IK, saturation, strain check, trajectory start/stop
 *   network  (tn_network.c)   send, originate, forward (one path: re-frame with hops)
 *   loop     (tn_setpoint_loop.c) the fixed-rate tick: setpoints, watchdog, housekeeping
 * Times are µs on the HAL's monotonic clock; poses array frame (δ, φ, r) rad and mm;
 * joint angles rad from the tile's base plane.
 */
#ifndef TN_TILE_H
#define TN_TILE_H

#include <stdbool.h>
#include <stddef.h>
#include <stdint.h>

#include "generated/tn_catalogue.h"
#include "tn_frame.h"
#include "tn_kinematics.h"
#include "tn_motor_faults.h"
#include "tn_reply_cache.h"
#include "tn_route.h"
#include "tn_setpoints.h"

/* ---- the HAL: what a board (or the host simulator) provides ---- */
typedef struct {
    void *ctx;
    /* Queue one whole frame on a port (TN_PORT_N..W physical, or TN_PORT_USB); false when
     * it does not fit (the tile counts it dropped). Never blocks. */
    bool (*write)(void *ctx, uint8_t port, const uint8_t *frame, size_t len);
    /* Read up to cap received bytes from a port (tn_tile_poll only); returns the count. */
    size_t (*read)(void *ctx, uint8_t port, uint8_t *buf, size_t cap);
    /* Motor angle loops: shaft angle targets (rad, multi-turn) and velocity feed-forward
     * (rad/s), calibration already applied by the core. */
    void (*motor_command)(void *ctx, const float shaft_angle[3], const float shaft_velocity[3]);
    /* 14-bit single-turn encoder counts (AS5048A), 0..16383. Returns a bit per leg whose
     * reading is invalid (the sensor's error flag, a parity error), 0 when all are good. */
    uint8_t (*encoder_read)(void *ctx, uint16_t counts[3]);
    /* Persistent storage of one record (calibration and configuration); load returns
     * false when nothing valid is stored, save false when it could not be made durable. */
    bool (*store_load)(void *ctx, uint8_t *buf, size_t len);
    bool (*store_save)(void *ctx, const uint8_t *buf, size_t len);
    /* Monotonic microseconds (tn_tile_poll only). */
    uint64_t (*micros)(void *ctx);
    /* The status LED on or off (Identify blinks it at 2 Hz); NULL when the board has none. */
    void (*indicator)(void *ctx, bool on);
    /* TEST ONLY (Capability.FAULT_INJECTION): make leg `joint` (0..2) show fault `kind`
     * (TN_MOTOR_FAULT_*, 0 clears it) in what the core reads, or hold its setpoint; never
     * move a leg. NULL on release boards (InjectMotorFault → Nack NOT_CAPABLE). */
    void (*inject_motor_fault)(void *ctx, uint8_t joint, uint8_t kind);
} tn_hal;

/* ---- construction-time settings (tilenet.agent.AgentConfig) ---- */
typedef struct {
    char firmware[24];
    uint8_t firmware_len;
    uint8_t unique_id[16];
    uint8_t unique_id_len;
    uint32_t capabilities;     /* TN_CAP_* */
    uint8_t connected;         /* bit per physical port with a cable (bit 4 = USB) */
    uint32_t neighbour_period_us; /* NeighbourPose refresh, also link liveness */
    uint32_t linkstate_period_us; /* LinkState refresh (§9.4: ≤ 1 s) */
    uint32_t link_timeout_us;     /* a port is down after this long without a frame */
    float stream_share;           /* fraction of the root link a state stream may use */
} tn_tile_config;

/* The array geometry the strain check needs (tilenet.geometry.ArrayGeometry defaults). */
typedef struct {
    float spacing;          /* D, mm, base centre to base centre */
    float material_length;  /* L, mm, free sheet between plate edges */
    float effector_width;   /* E_W, mm */
    float effector_height;  /* E_H, mm, plate top above O_E */
} tn_array_geometry;

/* ---- per-port state (tilenet.agent.ports.PortState) ---- */
typedef struct {
    tn_rx rx;
    bool disabled; /* test-only LinkDisable */
    bool heard;
    uint64_t last_rx_us;
    uint16_t neighbour;     /* address heard on this port, UNASSIGNED if none */
    uint8_t neighbour_port; /* the peer's physical port, 255 unknown */
    bool miswired;
    uint32_t rx_frames, tx_frames, tx_dropped;
} tn_port_state;

/* What one neighbour last announced, by array direction (NeighbourPoseEntry). */
typedef struct {
    bool known;
    uint16_t address;
    uint64_t heard_us;
    float current[3];
    float target[3];
} tn_neighbour_entry;

typedef struct {
    bool active;
    uint16_t batch;
    float theta[3];
    float pose[3];
    bool saturated;
} tn_staged;

typedef struct {
    bool active;
    uint64_t start_us;
    float theta[3];
    float pose[3];
} tn_pending_start;

typedef struct {
    bool armed;
    bool latched;
    uint64_t deadline_us;
    uint32_t timeout_us;
    uint32_t trips;
} tn_watchdog;

typedef struct {
    bool active;
    uint16_t dst;
    float granted_hz;
    uint32_t period_us;
    uint64_t next_due_us;
} tn_stream_pacer;

typedef struct {
    uint32_t executed, duplicates, refused, forwarded, route_drops, flood_duplicates;
    uint32_t responses_ignored, ticks, tx_dropped, store_failures;
} tn_counters;

typedef struct {
    uint16_t zero[3]; /* encoder count at θ = 0 */
    bool reversed[3];
} tn_calibration;

/* The tile: all of its state (AgentState). Initialise with tn_tile_init. */
typedef struct {
    const tn_hal *hal;
    tn_tile_config config;
    tn_array_geometry array;
    tn_port_state ports[TN_N_PORTS];
    /* identity, learned at enumeration */
    uint16_t address;
    uint8_t yaw;
    uint32_t epoch; /* enumeration epoch of the assignment held (with route.root), §7.4.4 */
    bool host_attached;
    tn_route_context route;
    uint16_t seq;
    /* duplicate filters: broadcasts (flood) and unicast commands (replies replayed) */
    tn_flood_filter flood;
    tn_reply_cache replies;
    tn_query_filter queries;
    tn_neighbour_entry neighbours[4];
    /* motion */
    float variables[TN_CFG_COUNT + 1u]; /* TN_CFG_* → value in force */
    tn_tile_geometry geometry;
    tn_setpoint_generator gen;
    tn_setpoint setpoint;
    bool have_setpoint;
    float measured[3];
    float target_pose[3];
    float current_pose[3];
    bool saturated, safe_hold, calibrated, calibration_persisted;
    tn_calibration calibration;
    tn_staged staged;
    tn_pending_start pending;
    tn_watchdog watchdog;
    tn_motor_watch motor; /* encoder / stall detection and its latch */
    tn_stream_pacer stream;
    uint64_t identify_until_us; /* Identify: blink the indicator until then (0: not blinking) */
    bool indicator_on;
    /* the loop */
    uint32_t period_us;
    uint64_t next_tick_us;
    uint64_t next_housekeeping_us;
    uint64_t next_link_state_us;
    tn_counters counters;
    uint32_t decode_errors[TN_N_ERROR_KINDS];
} tn_tile;

/* Defaults: the Python agent's (tilenet-agent names, periods, every capability). */
void tn_tile_config_default(tn_tile_config *cfg);
void tn_array_geometry_default(tn_array_geometry *g);

/* Boot: load persisted calibration and configuration, hold where the legs are. */
void tn_tile_init(tn_tile *t, const tn_hal *hal, const tn_tile_config *cfg,
                  const tn_array_geometry *array, uint64_t now_us);
/* Bytes received on a physical port (or TN_PORT_USB) at now_us. */
void tn_tile_on_bytes(tn_tile *t, uint8_t port, const uint8_t *data, size_t len,
                      uint64_t now_us);
/* One setpoint period (call every period_us; tn_tile_poll does). */
void tn_tile_tick(tn_tile *t, uint64_t now_us);
/* Read every port through the HAL and run the ticks that are due. */
void tn_tile_poll(tn_tile *t);
/* Safe hold on the way out: energised, holding the last measured angles. */
void tn_tile_final_hold(tn_tile *t, uint64_t now_us);

#endif /* TN_TILE_H */
