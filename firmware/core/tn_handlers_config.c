/* Calibration and configuration (tilenet/agent/handlers/config.py). */
#include "tn_internal.h"

static bool moving(const tn_tile *t)
{
    return t->have_setpoint && t->setpoint.moving;
}

static tn_reply config_value(uint8_t key, float value)
{
    tn_reply r = tn_answer_none();
    r.kind = TN_ANSWER_BODY;
    r.body.type = TN_TYPE_CONFIG_VALUE;
    r.body.as.config_value.key = key;
    r.body.as.config_value.value = value;
    return r;
}

tn_reply handle_set_calibration(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    const tn_msg_set_calibration *b = &msg->body.as.set_calibration;
    int i;
    (void)port;
    if (moving(t)) return tn_refused(TN_NACK_BUSY, 0);
    for (i = 0; i < 3; ++i) {
        t->calibration.zero[i] = b->zero[i];
        t->calibration.reversed[i] = b->reversed[i];
    }
    t->calibrated = true;
    t->calibration_persisted = tn_store_save(t);
    /* The joint angles changed meaning: hold where the legs now read. */
    tn_hold_here(t, now);
    if (!t->calibration_persisted) return tn_refused(TN_NACK_BUSY, 1);
    return tn_answer_none();
}

tn_reply handle_get_calibration(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    tn_reply r = tn_answer_none();
    int i;
    (void)msg;
    (void)port;
    (void)now;
    r.kind = TN_ANSWER_BODY;
    r.body.type = TN_TYPE_CALIBRATION;
    for (i = 0; i < 3; ++i) {
        r.body.as.calibration.zero[i] = t->calibration.zero[i];
        r.body.as.calibration.reversed[i] = t->calibration.reversed[i];
    }
    r.body.as.calibration.persisted = t->calibration_persisted;
    return r;
}

tn_reply handle_get_config(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    uint8_t key = msg->body.as.get_config.key;
    (void)port;
    (void)now;
    return config_value(key, t->variables[key]);
}

/* θ limits change only while holding still, with the legs inside the new limits. */
static tn_reply set_theta_limit(tn_tile *t, uint8_t key, float value, uint64_t now)
{
    float lo = key == TN_CFG_THETA_MIN ? value : t->variables[TN_CFG_THETA_MIN];
    float hi = key == TN_CFG_THETA_MAX ? value : t->variables[TN_CFG_THETA_MAX];
    int i;
    if (!(lo < hi)) return tn_refused(TN_NACK_BAD_VALUE, key);
    if (moving(t)) return tn_refused(TN_NACK_BUSY, key);
    for (i = 0; i < 3; ++i) {
        if (t->gen.last_theta[i] < lo || t->gen.last_theta[i] > hi) {
            return tn_refused(TN_NACK_BAD_VALUE, key);
        }
    }
    t->variables[key] = value;
    tn_apply_variables(t, now);
    tn_hold_measured(t, now);
    return tn_answer_none();
}

tn_reply handle_set_config(tn_tile *t, const tn_message *msg, uint8_t port, uint64_t now)
{
    uint8_t key = msg->body.as.set_config.key;
    float value = msg->body.as.set_config.value;
    tn_reply r = tn_answer_none();
    (void)port;
    if (!(tn_config_specs[key].lo <= value && value <= tn_config_specs[key].hi)) {
        return tn_refused(TN_NACK_BAD_VALUE, key);
    }
    if (key == TN_CFG_THETA_MIN || key == TN_CFG_THETA_MAX) {
        r = set_theta_limit(t, key, value, now);
    } else if (key == TN_CFG_SETPOINT_RATE) {
        if (moving(t)) return tn_refused(TN_NACK_BUSY, key);
        t->variables[key] = value;
        tn_apply_variables(t, now);
        tn_hold_measured(t, now);
    } else if (key == TN_CFG_STREAM_RATE) {
        (void)tn_start_stream(t, value, TN_ADDR_HOST, now);
    } else {
        t->variables[key] = value;
        tn_apply_variables(t, now);
    }
    if (r.kind == TN_ANSWER_REFUSED) return r;
    (void)tn_store_save(t);
    return config_value(key, t->variables[key]);
}
