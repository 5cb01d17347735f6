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
 * A frame cut short whose claimed length reaches beyond everything received so far would still
 * hold back the good frames after it until enough bytes came to fail its CRC; when the sender
 * then falls silent (the last frame was an e-stop), that could be forever. So when the input
 * pauses, tdcr_rx_pause() looks inside the incomplete frame: a complete frame with a valid CRC
 * there means the outer one was cut short (senders never nest frames), and that frame is
 * returned. Each candidate start is checked once, when its last byte has arrived.
 *
 * Signed frames (MAVLINK_IFLAG_SIGNED) end with a 13-byte signature block that no CRC covers: a
 * signed frame cut short inside it would take the first bytes of the next frame as its
 * signature. So a signed frame counts as framed only when check_signed (set by the user; NULL
 * refuses every signed frame) says its signature is right: otherwise it is rejected like a bad
 * CRC, and the next frame's start is found inside it. Whether the frame is fresh (replay
 * rules) is not the receiver's question.
 *
 * Use (include the generated "tdcr/mavlink.h" with your MAVLink configuration first):
 *     tdcr_rx_t rx; tdcr_rx_init(&rx);
 *     on every received byte c:
 *         tdcr_rx_push(&rx, c);
 *         while (tdcr_rx_next(&rx, &msg)) handle(&msg);
 *     when no more bytes are waiting (the end of a read):
 *         while (tdcr_rx_pause(&rx, &msg)) { handle(&msg); while (tdcr_rx_next(&rx, &msg)) handle(&msg); }
 * Drain with tdcr_rx_next() after every push: one byte can complete more than one frame.
 */

#include <stdbool.h>
#include <stdint.h>
#include <string.h>

#include "tdcr/mavlink.h"

/* The frame being parsed plus the one byte pushed since the last drain. */
#define TDCR_RX_BUF_LEN (MAVLINK_MAX_PACKET_LEN + 1u)

/* True when a signed frame's signature is right (the receiver frames it), false to reject it. */
typedef bool (*tdcr_rx_signed_check_t)(void *context, const mavlink_message_t *msg);

typedef struct {
    uint8_t buf[TDCR_RX_BUF_LEN]; /* buf[0] is the current frame's start byte while parsing */
    uint16_t len;                 /* bytes held */
    uint16_t fed;                 /* bytes of buf already given to the parser */
    uint16_t checked;             /* candidates inside the pending frame ending here or before
                                     were already tried by tdcr_rx_pause() */
    bool start_reused;            /* buf[0] is the last byte of the previous good frame: not
                                     counted as a bad frame when it starts none */
    mavlink_message_t work;       /* the parser's frame under construction */
    mavlink_status_t status;      /* the parser's state (own, not a MAVLink channel) */
    uint32_t frames_ok;           /* good frames returned */
    uint32_t frames_bad;          /* frame candidates rejected (CRC, CRC_EXTRA, header, cut short) */
    uint32_t crc_errors;          /* of those, rejected for the CRC (or CRC_EXTRA, signature) */
    uint32_t overruns;            /* bytes lost because tdcr_rx_next() was not called */
    uint32_t signature_rejects;   /* signed frames whose signature check_signed refused (not in
                                     frames_bad) */
    tdcr_rx_signed_check_t check_signed;
    void *check_context;
} tdcr_rx_t;

static inline void tdcr_rx_init(tdcr_rx_t *rx)
{
    memset(rx, 0, sizeof *rx);
    rx->status.parse_state = MAVLINK_PARSE_STATE_IDLE;
}

/* Whether a complete frame with a good CRC is taken: unsigned ones are, signed ones when their
 * signature checks out. */
static inline bool tdcr_rx_signature_ok_(tdcr_rx_t *rx, const mavlink_message_t *msg)
{
    return !(msg->incompat_flags & MAVLINK_IFLAG_SIGNED) ||
           (rx->check_signed != NULL && rx->check_signed(rx->check_context, msg));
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
    rx->checked = (uint16_t)(rx->checked > n ? (uint16_t)(rx->checked - n) : 0u);
}

/* The frame starting at buf[0] is bad: retry from the byte after its start. */
static inline void tdcr_rx_reject_(tdcr_rx_t *rx, bool crc)
{
    if (!rx->start_reused) {
        rx->frames_bad++;
        rx->crc_errors += crc ? 1u : 0u;
    }
    rx->start_reused = false;
    rx->status.parse_state = MAVLINK_PARSE_STATE_IDLE;
    rx->fed = 1;
    tdcr_rx_consume_(rx, 1);
}

/* Parse held bytes; true with *out set when a good frame completed (call again until false). */
static inline bool tdcr_rx_next(tdcr_rx_t *rx, mavlink_message_t *out)
{
    while (rx->fed < rx->len) {
        const bool idle = rx->status.parse_state <= MAVLINK_PARSE_STATE_IDLE;
        const uint8_t c = rx->buf[rx->fed++];
        if (idle && c != MAVLINK_STX) {
            /* Not a MAVLink 2 start (MAVLink 1 frames are not taken: the dialect needs 2, and
             * each accepted start is another chance for noise to pass a 16-bit CRC). */
            tdcr_rx_consume_(rx, rx->fed);
            continue;
        }
        const uint8_t r = mavlink_frame_char_buffer(&rx->work, &rx->status, c, NULL, NULL);
        const bool now_idle = rx->status.parse_state <= MAVLINK_PARSE_STATE_IDLE;
        if (r == MAVLINK_FRAMING_OK && !tdcr_rx_signature_ok_(rx, &rx->work)) {
            /* Its signature may be the next frame's first bytes: look for that start inside. */
            rx->signature_rejects += rx->start_reused ? 0u : 1u;
            rx->start_reused = true;   /* counted here, not again as a bad frame */
            tdcr_rx_reject_(rx, false);
            continue;
        }
        if (r == MAVLINK_FRAMING_OK) {
            memcpy(out, &rx->work, sizeof *out);
            /* A frame cut by its last byte is completed by the next frame's start byte whenever
             * its CRC's high byte happens to be 0xFD (1 in 256): so a good frame ending in a
             * start byte leaves that byte to be tried as the next frame's start as well. */
            const bool reuse = c == MAVLINK_STX;
            tdcr_rx_consume_(rx, reuse ? (uint16_t)(rx->fed - 1u) : rx->fed);
            rx->fed = 0;
            rx->start_reused = reuse;
            rx->frames_ok++;
            return true;
        }
        if (!now_idle && rx->fed == 3u && (rx->buf[2] & ~MAVLINK_IFLAG_SIGNED)) {
            /* An incompatibility flag we do not know: the frame cannot be understood. */
            tdcr_rx_reject_(rx, false);
        } else if (r == MAVLINK_FRAMING_BAD_CRC || r == MAVLINK_FRAMING_BAD_SIGNATURE ||
                   (!idle && now_idle)) {
            tdcr_rx_reject_(rx, r != MAVLINK_FRAMING_INCOMPLETE);
        } else if (idle && now_idle) {
            tdcr_rx_consume_(rx, rx->fed); /* a byte outside any frame */
        }
    }
    return false;
}

/* Where the frame starting at buf[s] ends (one past its last byte) by its header, or 0 when its
 * header has not arrived or buf[s] starts none. */
static inline uint16_t tdcr_rx_frame_end_(const tdcr_rx_t *rx, uint16_t s)
{
    if (rx->buf[s] == MAVLINK_STX && s + 2u < rx->len && !(rx->buf[s + 2u] & ~MAVLINK_IFLAG_SIGNED)) {
        const uint16_t signature =
            (rx->buf[s + 2u] & MAVLINK_IFLAG_SIGNED) ? MAVLINK_SIGNATURE_BLOCK_LEN : 0u;
        return (uint16_t)(s + MAVLINK_NUM_NON_PAYLOAD_BYTES + rx->buf[s + 1u] + signature);
    }
    return 0u;
}

/* The input paused with every byte parsed: if the frame in progress holds a complete frame with
 * a valid CRC, the outer frame was cut short. Drop it up to the end of the inner one and return
 * that (true, *out set); then drain with tdcr_rx_next() and call again. *out is scratch space
 * otherwise. */
static inline bool tdcr_rx_pause(tdcr_rx_t *rx, mavlink_message_t *out)
{
    if (rx->fed < rx->len || rx->status.parse_state <= MAVLINK_PARSE_STATE_IDLE) {
        return false;
    }
    for (uint16_t s = 1; s < rx->len; s++) {
        const uint16_t end = tdcr_rx_frame_end_(rx, s);
        if (end == 0u || end > rx->len || end <= rx->checked) {
            continue; /* incomplete yet, or tried at an earlier pause */
        }
        mavlink_status_t st;
        memset(&st, 0, sizeof st);
        st.parse_state = MAVLINK_PARSE_STATE_IDLE;
        for (uint16_t k = s; k < end; k++) {
            if (mavlink_frame_char_buffer(out, &st, rx->buf[k], NULL, NULL) == MAVLINK_FRAMING_OK &&
                tdcr_rx_signature_ok_(rx, out)) {
                rx->frames_bad += rx->start_reused ? 0u : 1u; /* the outer frame, cut short */
                rx->status.parse_state = MAVLINK_PARSE_STATE_IDLE;
                tdcr_rx_consume_(rx, (uint16_t)(k + 1u));
                rx->fed = 0;
                rx->checked = 0;
                rx->start_reused = false;
                rx->frames_ok++;
                return true;
            }
        }
    }
    rx->checked = rx->len;
    return false;
}

#endif /* TDCR_RX_H */
