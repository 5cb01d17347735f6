/* Operator message queue: fixed ring of STATUSTEXT-sized strings, no allocation. */
#include "core/events.h"

#include <stdarg.h>
#include <stdio.h>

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
    if (count == EVENT_QUEUE_LEN) {
        dropped++;
        return;
    }
    queue[(head + count) % EVENT_QUEUE_LEN] = event;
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
