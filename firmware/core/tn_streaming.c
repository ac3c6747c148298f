/* When the next frame of a state stream is due (tilenet/agent/streaming.py, StreamPacer).
 * Times are µs on the HAL clock, rates Hz. */
#include "tn_internal.h"

float tn_stream_start(tn_stream_pacer *s, float rate_hz, float cap_hz, uint64_t now)
{
    float granted = rate_hz < cap_hz ? rate_hz : cap_hz;
    if (!(granted > 0.0f)) {
        tn_stream_stop(s);
        return 0.0f;
    }
    s->active = true;
    s->granted_hz = granted;
    s->period_us = (uint32_t)(1e6f / granted + 0.5f);
    s->next_due_us = now;
    return granted;
}

void tn_stream_stop(tn_stream_pacer *s)
{
    s->active = false;
    s->granted_hz = 0.0f;
    s->period_us = 0u;
}

bool tn_stream_due(tn_stream_pacer *s, uint64_t now)
{
    uint64_t next;
    if (!s->active || now < s->next_due_us) return false;
    next = s->next_due_us + s->period_us;
    s->next_due_us = next <= now ? now + s->period_us : next; /* behind: skip, no burst */
    return true;
}
