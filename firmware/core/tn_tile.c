/* A tile's lifecycle (tilenet/agent/tile_agent.py without the asyncio): boot, bytes in,
 * the tick, the final hold. */
#include <string.h>

#include "tn_internal.h"

void tn_tile_config_default(tn_tile_config *cfg)
{
    static const char name[] = "tilenet-fw 0.1.0";
    memset(cfg, 0, sizeof *cfg);
    memcpy(cfg->firmware, name, sizeof name - 1u);
    cfg->firmware_len = (uint8_t)(sizeof name - 1u);
    cfg->unique_id_len = 8;
    cfg->capabilities = TN_CAP_LINK_DISABLE | TN_CAP_VIBRATE | TN_CAP_STREAM_STATE |
                        TN_CAP_PERSISTENT_CALIBRATION | TN_CAP_STAGE_COMMIT;
    cfg->connected = 0x1Fu;
    cfg->neighbour_period_us = 500000u;
    cfg->linkstate_period_us = 1000000u;
    cfg->link_timeout_us = 2000000u;
    cfg->stream_share = 0.5f;
}

void tn_array_geometry_default(tn_array_geometry *g)
{
    g->spacing = 261.0f;
    g->material_length = 150.0f;
    g->effector_width = 150.0f;
    g->effector_height = 10.0f;
}

void tn_tile_init(tn_tile *t, const tn_hal *hal, const tn_tile_config *cfg,
                  const tn_array_geometry *array, uint64_t now_us)
{
    uint8_t p;
    uint32_t k;
    memset(t, 0, sizeof *t);
    tn_motor_watch_init(&t->motor);
    t->hal = hal;
    t->config = *cfg;
    t->array = *array;
    for (p = 0; p < TN_N_PORTS; ++p) {
        tn_rx_init(&t->ports[p].rx);
        t->ports[p].neighbour = TN_ADDR_UNASSIGNED;
        t->ports[p].neighbour_port = 255u;
    }
    t->address = TN_ADDR_UNASSIGNED;
    t->route.me = TN_ADDR_UNASSIGNED;
    tn_flood_init(&t->flood);
    tn_reply_cache_init(&t->replies);
    tn_tile_geometry_default(&t->geometry);
    for (k = 1; k <= TN_CFG_COUNT; ++k) t->variables[k] = tn_config_specs[k].dflt;
    t->variables[TN_CFG_THETA_MIN] = t->geometry.theta_min;
    t->variables[TN_CFG_THETA_MAX] = t->geometry.theta_max;
    tn_store_load(t);
    tn_apply_variables(t, now_us);
    tn_hold_here(t, now_us);
    t->next_tick_us = now_us + t->period_us;
    t->next_housekeeping_us = now_us;
}

void tn_tile_on_bytes(tn_tile *t, uint8_t port, const uint8_t *data, size_t len,
                      uint64_t now_us)
{
    tn_port_state *ps;
    size_t i;
    if (port >= TN_N_PORTS) return;
    ps = &t->ports[port];
    if (ps->disabled) return; /* LinkDisable: behave as a cut cable */
    for (i = 0; i < len; ++i) {
        tn_rx_event ev = tn_rx_push(&ps->rx, data[i]);
        if (ev == TN_RX_TOO_LONG) {
            t->decode_errors[TN_ERR_TOO_LONG] += 1u;
        } else if (ev == TN_RX_BLOCK) {
            tn_message msg;
            uint8_t kind = tn_decode_block(ps->rx.buf, ps->rx.len, &msg);
            /* rx.buf now holds the raw frame, which forwarding re-frames in place. */
            if (kind == TN_DECODE_OK) {
                tn_on_message(t, port, &msg, ps->rx.buf, now_us);
            } else {
                tn_on_error(t, port, kind, &msg, ps->rx.buf, now_us);
            }
            tn_rx_next(&ps->rx);
        }
    }
}

void tn_tile_poll(tn_tile *t)
{
    uint8_t buf[64];
    uint8_t p;
    uint64_t now = t->hal->micros(t->hal->ctx);
    for (p = 0; p < TN_N_PORTS; ++p) {
        size_t n;
        if (!(t->config.connected & (1u << p))) continue;
        while ((n = t->hal->read(t->hal->ctx, p, buf, sizeof buf)) > 0) {
            tn_tile_on_bytes(t, p, buf, n, now);
        }
    }
    if (now >= t->next_tick_us) {
        /* Absolute deadlines; more than one period late re-anchors (no burst). */
        t->next_tick_us += t->period_us;
        if (now >= t->next_tick_us) t->next_tick_us = now + t->period_us;
        tn_tick(t, now);
    }
}

void tn_tile_tick(tn_tile *t, uint64_t now_us) { tn_tick(t, now_us); }

void tn_tile_final_hold(tn_tile *t, uint64_t now_us)
{
    tn_hold_measured(t, now_us);
    tn_gen_tick(&t->gen, now_us, &t->setpoint);
    t->have_setpoint = true;
    tn_command_motors(t, false); /* no velocity feed-forward: the core stops here */
}
