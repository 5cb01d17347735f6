/* Operator message queue: fixed ring of STATUSTEXT-sized strings, no allocation. */
#include "core/events.h"

#include <stdarg.h>
#include <stdio.h>

static event_t queue[EVENT_QUEUE_LEN];
static uint8_t head;   /* index of the oldest message */
static uint8_t count;
static uint32_t dropped;

void events_reset(void)
{
    head = 0;
    count = 0;
    dropped = 0;
}

void events_post(event_severity_t severity, const char *fmt, ...)
{
    if (count == EVENT_QUEUE_LEN) {
        dropped++;
        return;
    }
    event_t *slot = &queue[(head + count) % EVENT_QUEUE_LEN];
    slot->severity = (uint8_t)severity;
    va_list args;
    va_start(args, fmt);
    vsnprintf(slot->text, sizeof slot->text, fmt, args);
    va_end(args);
    count++;
}

bool events_pop(event_t *out)
{
    if (count == 0) {
        return false;
    }
    *out = queue[head];
    head = (uint8_t)((head + 1) % EVENT_QUEUE_LEN);
    count--;
    return true;
}

uint32_t events_dropped(void)
{
    return dropped;
}
