/* Test-only request (tilenet/agent/handlers/link_test.py): LinkDisable. */
#include "tn_internal.h"

tn_reply handle_inject_motor_fault(tn_tile *t, const tn_message *msg, uint8_t port,
                                   uint64_t now)
{
    const tn_msg_inject_motor_fault *b = &msg->body.as.inject_motor_fault;
    (void)port;
    (void)now;
    if (!(t->config.capabilities & TN_CAP_FAULT_INJECTION) || t->hal->inject_motor_fault == NULL) {
        return tn_refused(TN_NACK_NOT_CAPABLE, TN_CAP_FAULT_INJECTION);
    }
    t->hal->inject_motor_fault(t->hal->ctx, b->joint, b->kind);
    return tn_answer_none();
}

tn_reply handle_link_disable(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    const tn_msg_link_disable *b = &msg->body.as.link_disable;
    tn_port_state *target = &t->ports[b->port];
    (void)port;
    if (!(t->config.capabilities & TN_CAP_LINK_DISABLE)) {
        return tn_refused(TN_NACK_NOT_CAPABLE, TN_CAP_LINK_DISABLE);
    }
    target->disabled = b->disabled;
    if (b->disabled) {
        tn_rx_init(&target->rx);
        tn_neighbours_forget(t, tn_port_dir(t, b->port));
    }
    tn_refresh_links(t, now);
    return tn_answer_none();
}
