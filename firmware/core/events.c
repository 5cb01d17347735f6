/* Operator message queue: fixed ring of STATUSTEXT-sized strings, no allocation. */
#include "core/events.h"

#include <stdarg.h>
#include <stdio.h>

#include "hal/hal.h"

/* Posted from the control tick (faults) and the main loop (replies, notices): the ring is
 * changed with the tick masked; the text is formatted before, outside that section. */

static event_t queue[EVENT_QUEUE_LEN];
static uint8_t head;   /* index of the oldest message */
static uint8_t count;
static uint32_t dropped;
static events_observer_t observer;

void events_set_observer(events_observer_t fn)
{
    observer = fn;
}

void events_reset(void)
{
    head = 0;
    count = 0;
    dropped = 0;
}

void events_post(event_severity_t severity, const char *fmt, ...)
{
    event_t event = {.severity = (uint8_t)severity};
    va_list args;
    va_start(args, fmt);
    vsnprintf(event.text, sizeof event.text, fmt, args);
    va_end(args);
    if (observer != NULL) {
        observer(&event);
    }
    uint32_t token = hal_lock();
    if (count == EVENT_QUEUE_LEN) {
        dropped++;
    } else {
        queue[(head + count) % EVENT_QUEUE_LEN] = event;
        count++;
    }
    hal_unlock(token);
}

bool events_pop(event_t *out)
{
    uint32_t token = hal_lock();
    bool any = count > 0;
    if (any) {
        *out = queue[head];
        head = (uint8_t)((head + 1) % EVENT_QUEUE_LEN);
        count--;
    }
    hal_unlock(token);
    return any;
}

uint32_t events_dropped(void)
{
    return dropped;
}
