/* The heartbeat watchdog with its latch (tilenet/agent/watchdog.py, HeartbeatWatchdog):
 * armed by a Heartbeat, it trips once when the deadline passes without another, latches
 * (motion is refused LATCHED) and disarms; Resume clears the latch and leaves it disarmed
 * until the next Heartbeat (docs/protocol.md §8.2). Times are µs on the HAL clock. */
#include "tn_internal.h"

bool tn_watchdog_armed(const tn_watchdog *wd) { return wd->armed; }

void tn_watchdog_feed(tn_watchdog *wd, uint64_t now)
{
    wd->armed = true; /* a latch stays set */
    wd->deadline_us = now + wd->timeout_us;
}

bool tn_watchdog_check(tn_watchdog *wd, uint64_t now)
{
    if (!wd->armed || wd->latched || now < wd->deadline_us) return false;
    wd->latched = true;
    wd->trips += 1u;
    wd->armed = false; /* after Resume, the next heartbeat arms it again */
    return true;
}

void tn_watchdog_resume(tn_watchdog *wd)
{
    wd->latched = false;
    wd->armed = false;
}

void tn_watchdog_set_timeout(tn_watchdog *wd, uint32_t timeout_us, uint64_t now)
{
    if (wd->armed) wd->deadline_us = now + timeout_us;
    wd->timeout_us = timeout_us;
}
