/* The tile core's internal interfaces: one header so each piece can be read beside its
 * Python counterpart (the modules of tilenet/agent). Not for applications: they use tn_tile.h. */
#ifndef TN_INTERNAL_H
#define TN_INTERNAL_H

#include "tn_tile.h"
#include "tn_angles.h"

/* ---- what a handler returns (tilenet.agent.context.Reply / Refused) ---- */
#define TN_ANSWER_NONE 0u    /* executed, no body: an Ack if the flag rule asks for one */
#define TN_ANSWER_BODY 1u    /* executed, answered with `body` (a typed reply) */
#define TN_ANSWER_REFUSED 2u /* refused with Nack `code` / `detail`; nothing moved */

typedef struct {
    uint8_t kind;
    uint8_t code;
    uint32_t detail;
    tn_body body;
} tn_reply;

typedef tn_reply (*tn_handler)(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);

tn_reply tn_refused(uint8_t code, uint32_t detail);
tn_reply tn_answer_none(void);

/* table (tn_table.c): the handler of a request or link-local type id, or NULL. */
tn_handler tn_handler_of(uint8_t type);

/* handlers (tn_handlers_FAMILY.c), one per request type, as the modules of tilenet/agent/handlers */
tn_reply handle_enumerate(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_assign(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_get_neighbours(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_ping(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_get_info(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_identify(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_link_state(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_set_pose(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_set_joint_angles(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_hold(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_vibrate(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_stage_pose(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_commit(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_stop(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_emergency_stop(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_resume(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_heartbeat(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_get_state(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_stream_state(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_neighbour_pose(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_set_calibration(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_get_calibration(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_get_config(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_set_config(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);
tn_reply handle_inject_motor_fault(tn_tile *t, const tn_message *msg, uint8_t port,
                                   uint64_t now);
tn_reply handle_link_disable(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now);

/* receive (tn_receive.c): receive.on_message / deliver / on_error */
void tn_on_message(tn_tile *t, uint8_t port, tn_message *msg, uint8_t *raw, uint64_t now);
void tn_on_error(tn_tile *t, uint8_t port, uint8_t kind, tn_message *msg, uint8_t *raw,
                 uint64_t now);

/* enumeration: Assign toward a neighbour that announced itself UNASSIGNED */
void tn_assign_neighbour(tn_tile *t, uint8_t port);

/* network (tn_network.c) */
uint16_t tn_next_seq(tn_tile *t);
bool tn_send_on(tn_tile *t, uint8_t port, const tn_header *h, const tn_body *body);
void tn_send_on_links(tn_tile *t, const tn_header *h, const tn_body *body);
void tn_originate(tn_tile *t, const tn_header *h, const tn_body *body);
void tn_forward(tn_tile *t, const tn_header *h, const tn_body *body, uint8_t directions,
                uint8_t arrival);
void tn_forward_frame(tn_tile *t, uint8_t *raw, size_t raw_len, uint8_t hops, uint8_t directions,
                      uint8_t arrival);
void tn_reply_route(tn_tile *t, uint8_t port, bool link_local, const tn_header *h,
                    const tn_body *body);
void tn_reply_to(tn_tile *t, uint8_t port, const tn_message *request, const tn_body *body);
tn_header tn_reply_header(const tn_tile *t, const tn_message *request);
bool tn_port_up(const tn_tile *t, uint8_t port, uint64_t now);
void tn_refresh_links(tn_tile *t, uint64_t now);
void tn_send_link_state(tn_tile *t, uint64_t now);
uint8_t tn_port_dir(const tn_tile *t, uint8_t port);
uint8_t tn_dir_port(const tn_tile *t, uint8_t direction);
bool tn_enumerated(const tn_tile *t);

/* motion (tn_motion.c): the Motion service */
void tn_pose_from_theta(const tn_tile *t, const float theta[3], float pose[3]);
void tn_current_pose_now(tn_tile *t, float pose[3]);
tn_reply tn_solve_pose(tn_tile *t, float delta, float phi, float r, bool saturate,
                       float theta[3], float pose[3], bool *saturated);
tn_reply tn_check_strain(tn_tile *t, const float pose[3], uint64_t now);
void tn_hold_measured(tn_tile *t, uint64_t now);
void tn_hold_here(tn_tile *t, uint64_t now);
void tn_stop(tn_tile *t, uint64_t now);
void tn_emergency_stop(tn_tile *t, uint64_t now);
tn_reply tn_start_move(tn_tile *t, const float theta[3], const float pose[3], uint64_t now,
                       bool saturated);
void tn_start_committed(tn_tile *t, uint64_t now);
void tn_announce(tn_tile *t, uint64_t now);
void tn_apply_variables(tn_tile *t, uint64_t now);
bool tn_latched(const tn_tile *t);
void tn_read_measured(tn_tile *t);
void tn_read_encoders(tn_tile *t, float reading[3]);

/* neighbours (tn_neighbours.c): NeighbourTable update / forget / fresh / violation; the
 * violation is the first fresh direction the target would strain, or TN_NO_PORT */
void tn_neighbours_update(tn_tile *t, uint8_t direction, uint16_t address,
                          const float current[3], const float target[3], uint64_t now);
void tn_neighbours_forget(tn_tile *t, uint8_t direction);
bool tn_neighbours_fresh(const tn_tile *t, uint8_t direction, uint64_t now);
uint8_t tn_neighbours_violation(const tn_tile *t, const float target[3], uint64_t now);

/* reports (tn_reports.c) */
void tn_state_report(tn_tile *t, tn_body *out);
void tn_neighbour_report(tn_tile *t, uint64_t now, tn_body *out);
void tn_send_state(tn_tile *t, uint16_t dst);
void tn_report_neighbours(tn_tile *t, uint64_t now);
float tn_start_stream(tn_tile *t, float rate, uint16_t dst, uint64_t now);

/* setpoint loop (tn_setpoint_loop.c): setpoint_loop.tick / housekeeping / watchdog_trip */
void tn_tick(tn_tile *t, uint64_t now);
void tn_housekeeping(tn_tile *t, uint64_t now);
/* Command the motors to the setpoint through the calibration (zero offset, direction);
 * `feedforward` false commands zero velocity. */
void tn_command_motors(tn_tile *t, bool feedforward);
void tn_watchdog_trip(tn_tile *t, uint64_t now);
void tn_motor_fault_trip(tn_tile *t, uint64_t now);
void tn_indicate(tn_tile *t, uint64_t now); /* the Identify blink, from the tick */

/* watchdog (tn_watchdog.c): HeartbeatWatchdog */
bool tn_watchdog_armed(const tn_watchdog *wd);
void tn_watchdog_feed(tn_watchdog *wd, uint64_t now);
bool tn_watchdog_check(tn_watchdog *wd, uint64_t now);
void tn_watchdog_resume(tn_watchdog *wd);
void tn_watchdog_set_timeout(tn_watchdog *wd, uint32_t timeout_us, uint64_t now);

/* streaming (tn_streaming.c): StreamPacer */
float tn_stream_start(tn_stream_pacer *s, float rate_hz, float cap_hz, uint64_t now);
void tn_stream_stop(tn_stream_pacer *s);
bool tn_stream_due(tn_stream_pacer *s, uint64_t now);

/* persistence (tn_store.c): one record, calibration and configuration */
void tn_store_load(tn_tile *t);
bool tn_store_save(tn_tile *t);

#endif /* TN_INTERNAL_H */
