/* MAVLink frame transport: resynchronizing receive, transmit ring of whole frames. */
#include "core/transport.h"

#include <string.h>

#include "hal/hal.h"

mavlink_status_t *mavlink_get_channel_status(uint8_t chan)
{
    static mavlink_status_t status[MAVLINK_COMM_NUM_BUFFERS];
    return &status[chan < MAVLINK_COMM_NUM_BUFFERS ? chan : 0];
}

void transport_init(transport_t *t, uint8_t sysid, uint8_t compid)
{
    memset(t, 0, sizeof *t);
    t->sysid = sysid;
    t->compid = compid;
    tdcr_rx_init(&t->rx);
    mavlink_status_t *status = mavlink_get_channel_status(MAVLINK_COMM_0);
    status->flags &= (uint8_t)~MAVLINK_STATUS_FLAG_OUT_MAVLINK1;
    status->signing = NULL;   /* until core/signing.c has a key */
}

void transport_receive(transport_t *t, const uint8_t *bytes, uint32_t len,
                       transport_handler_t handler, void *context)
{
    for (uint32_t i = 0; i < len; i++) {
        tdcr_rx_push(&t->rx, bytes[i]);   /* never full: drained after every byte */
        while (tdcr_rx_next(&t->rx, &t->rx_frame)) {
            handler(context, &t->rx_frame);
        }
    }
    /* The end of what arrived: a frame cut short that still waits for its claimed length must
     * not hold back a complete frame (an e-stop) received after it. */
    while (tdcr_rx_pause(&t->rx, &t->rx_frame)) {
        handler(context, &t->rx_frame);
        while (tdcr_rx_next(&t->rx, &t->rx_frame)) {
            handler(context, &t->rx_frame);
        }
    }
}

void transport_poll(transport_t *t, transport_handler_t handler, void *context)
{
    uint8_t bytes[64];
    size_t n;
    while ((n = hal_serial_read(bytes, sizeof bytes)) > 0) {
        transport_receive(t, bytes, (uint32_t)n, handler, context);
    }
}

uint16_t transport_room(const transport_t *t)
{
    return (uint16_t)(TRANSPORT_TX_BUFFER - t->tx_len);
}

uint16_t transport_pending(const transport_t *t)
{
    return t->tx_len;
}

bool transport_send(transport_t *t, const mavlink_message_t *msg, transport_class_t kind)
{
    uint8_t frame[MAVLINK_MAX_PACKET_LEN];
    uint16_t len = mavlink_msg_to_send_buffer(frame, msg);
    uint16_t needed = (uint16_t)(len + (kind == TRANSPORT_TELEMETRY ? TRANSPORT_TX_RESERVE : 0));
    if (transport_room(t) < needed) {
        t->frames_dropped_tx++;
        return false;
    }
    for (uint16_t i = 0; i < len; i++) {
        t->tx[(t->tx_head + t->tx_len + i) % TRANSPORT_TX_BUFFER] = frame[i];
    }
    t->tx_len = (uint16_t)(t->tx_len + len);
    return true;
}

void transport_flush(transport_t *t)
{
    while (t->tx_len > 0) {
        uint16_t contiguous = (uint16_t)(TRANSPORT_TX_BUFFER - t->tx_head);
        uint16_t chunk = t->tx_len < contiguous ? t->tx_len : contiguous;
        size_t sent = hal_serial_write(&t->tx[t->tx_head], chunk);
        t->tx_head = (uint16_t)((t->tx_head + sent) % TRANSPORT_TX_BUFFER);
        t->tx_len = (uint16_t)(t->tx_len - sent);
        if (sent < chunk) {
            return;   /* the port is full: the rest goes next pass */
        }
    }
}

bool transport_addressed_to_us(const transport_t *t, uint8_t target_system,
                               uint8_t target_component)
{
    return (target_system == 0 || target_system == t->sysid) &&
           (target_component == 0 || target_component == t->compid);
}
