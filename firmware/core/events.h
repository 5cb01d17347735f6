/* A small queue of operator messages (STATUSTEXT) that core modules post and the link sends. */
#ifndef TDCR_CORE_EVENTS_H
#define TDCR_CORE_EVENTS_H

#include <stdbool.h>
#include <stdint.h>

#define EVENT_TEXT_LEN 50   /* MAVLink STATUSTEXT carries 50 characters              */
#define EVENT_QUEUE_LEN 8   /* messages waiting to be sent; older ones are kept first */

/* Severities use the MAVLink MAV_SEVERITY numbering so the link passes them through. */
typedef enum {
    EVENT_EMERGENCY = 0,
    EVENT_ALERT = 1,
    EVENT_CRITICAL = 2,
    EVENT_ERROR = 3,
    EVENT_WARNING = 4,
    EVENT_NOTICE = 5,
    EVENT_INFO = 6,
    EVENT_DEBUG = 7,
} event_severity_t;

typedef struct {
    uint8_t severity;
    char text[EVENT_TEXT_LEN + 1];
} event_t;

/* Drop every pending message and the drop counter. */
void events_reset(void);

/* Queue a printf-formatted message (truncated to 50 chars); when full, the newest is dropped
 * and counted, because the first message of a burst usually names the cause. */
void events_post(event_severity_t severity, const char *fmt, ...)
#if defined(__GNUC__)
    __attribute__((format(printf, 2, 3)))
#endif
    ;

/* Take the oldest pending message into out; false if none. */
bool events_pop(event_t *out);

/* Messages lost because the queue was full (since the last reset). */
uint32_t events_dropped(void);

/* A port may see every message as it is posted (the sim writes them to its log, so a test that
 * fails on a lossy link can still read why); NULL for none. Called in the poster's context. */
typedef void (*events_observer_t)(const event_t *event);
void events_set_observer(events_observer_t observer);

#endif /* TDCR_CORE_EVENTS_H */
