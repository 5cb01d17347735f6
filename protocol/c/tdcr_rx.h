/* MAVLink 2 receiver that resynchronizes after a bad frame without losing the next good one. */
#ifndef TDCR_RX_H
#define TDCR_RX_H

/*
 * Why: mavlink_parse_char() consumes a corrupt or truncated frame's whole claimed length, so a
 * frame cut short swallows the good frame that follows it. This receiver keeps the bytes of the
 * frame being parsed; when it fails (bad CRC or CRC_EXTRA, bad header) it drops only the start
 * byte and parses the kept bytes again, so the next frame start inside them is found. The host
 * (tdcr.protocol.FrameReader) does the same. Memory: one frame buffer, no allocation.
 *
 * Use (include the generated "tdcr/mavlink.h" with your MAVLink configuration first):
 *     tdcr_rx_t rx; tdcr_rx_init(&rx);
 *     on every received byte c:
 *         tdcr_rx_push(&rx, c);
 *         while (tdcr_rx_next(&rx, &msg)) handle(&msg);
 * Drain with tdcr_rx_next() after every push: one byte can complete more than one frame.
 */

#include <stdbool.h>
#include <stdint.h>
#include <string.h>

#include "tdcr/mavlink.h"

/* The frame being parsed plus the one byte pushed since the last drain. */
#define TDCR_RX_BUF_LEN (MAVLINK_MAX_PACKET_LEN + 1u)

typedef struct {
    uint8_t buf[TDCR_RX_BUF_LEN]; /* buf[0] is the current frame's start byte while parsing */
    uint16_t len;                 /* bytes held */
    uint16_t fed;                 /* bytes of buf already given to the parser */
    mavlink_message_t work;       /* the parser's frame under construction */
    mavlink_status_t status;      /* the parser's state (own, not a MAVLink channel) */
    uint32_t frames_ok;           /* good frames returned */
    uint32_t frames_bad;          /* frame candidates rejected (CRC, CRC_EXTRA, header) */
    uint32_t overruns;            /* bytes lost because tdcr_rx_next() was not called */
} tdcr_rx_t;

static inline void tdcr_rx_init(tdcr_rx_t *rx)
{
    memset(rx, 0, sizeof *rx);
    rx->status.parse_state = MAVLINK_PARSE_STATE_IDLE;
}

/* Queue one received byte; false (byte lost, counted) if the caller did not drain. */
static inline bool tdcr_rx_push(tdcr_rx_t *rx, uint8_t c)
{
    if (rx->len >= TDCR_RX_BUF_LEN) {
        rx->overruns++;
        return false;
    }
    rx->buf[rx->len++] = c;
    return true;
}

/* Drop the first n held bytes. */
static inline void tdcr_rx_consume_(tdcr_rx_t *rx, uint16_t n)
{
    memmove(rx->buf, rx->buf + n, (size_t)(rx->len - n));
    rx->len = (uint16_t)(rx->len - n);
    rx->fed = (uint16_t)(rx->fed - n);
}

/* Parse held bytes; true with *out set when a good frame completed (call again until false). */
static inline bool tdcr_rx_next(tdcr_rx_t *rx, mavlink_message_t *out)
{
    while (rx->fed < rx->len) {
        const bool idle = rx->status.parse_state <= MAVLINK_PARSE_STATE_IDLE;
        const uint8_t c = rx->buf[rx->fed++];
        const uint8_t r = mavlink_frame_char_buffer(&rx->work, &rx->status, c, NULL, NULL);
        const bool now_idle = rx->status.parse_state <= MAVLINK_PARSE_STATE_IDLE;
        if (r == MAVLINK_FRAMING_OK) {
            memcpy(out, &rx->work, sizeof *out);
            tdcr_rx_consume_(rx, rx->fed);
            rx->frames_ok++;
            return true;
        }
        if (r == MAVLINK_FRAMING_BAD_CRC || r == MAVLINK_FRAMING_BAD_SIGNATURE || (!idle && now_idle)) {
            /* The frame starting at buf[0] is bad: retry from the byte after its start. */
            rx->frames_bad++;
            rx->status.parse_state = MAVLINK_PARSE_STATE_IDLE;
            rx->fed = 1;
            tdcr_rx_consume_(rx, 1);
        } else if (idle && now_idle) {
            tdcr_rx_consume_(rx, rx->fed); /* a byte outside any frame */
        }
    }
    return false;
}

#endif /* TDCR_RX_H */
