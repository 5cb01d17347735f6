/* make bench only (env qemu_bench_signing): what MAVLink signing costs on the Cortex-M4 build,
 * timed by the board's own clock; run under QEMU with -icount shift=0, where that clock counts
 * executed instructions (1 ns each). bench/bench_signing.py reads the STATUSTEXT it posts. */
#ifdef TDCR_BENCH_SIGNING
#include "ports/stm32f4/bench_signing.h"

#include <string.h>

#include "core/events.h"
#include "core/signing.h"
#include "hal/hal.h"

#define ROUNDS 200u

static mavlink_status_t host_status;
static mavlink_signing_t host_signing;
static signing_t controller;
static volatile uint32_t sink;   /* keeps the measured work from being optimized away */

static bool check_signed(void *context, const mavlink_message_t *msg)
{
    return signing_signature_matches(context, msg);
}

/* A setpoint as a host sends it (signed when host_status has signing on), serialized. */
static uint16_t setpoint_frame(uint8_t *frame, uint32_t seq)
{
    mavlink_message_t msg;
    const float lengths[3] = {0.22f, 0.221f, 0.219f}, velocities[3] = {0.001f, 0.0f, -0.001f};
    mavlink_msg_tdcr_cable_setpoint_pack_status(255, 190, &host_status, &msg, 1000000u + seq, seq,
                                                lengths, velocities, 1, 25, 0, 1);
    return mavlink_msg_to_send_buffer(frame, &msg);
}

/* Microseconds (instructions / 1000 under -icount shift=0) to receive ROUNDS frames. */
static uint32_t receive_us(bool signed_frames)
{
    static uint8_t frames[ROUNDS][MAVLINK_MAX_PACKET_LEN];
    static uint16_t lengths[ROUNDS];
    host_status.signing = signed_frames ? &host_signing : NULL;
    for (uint32_t i = 0; i < ROUNDS; i++) {
        lengths[i] = setpoint_frame(frames[i], i);
    }
    tdcr_rx_t rx;
    tdcr_rx_init(&rx);
    rx.check_signed = check_signed;
    rx.check_context = &controller;
    mavlink_message_t msg;
    uint32_t start = hal_micros();
    for (uint32_t i = 0; i < ROUNDS; i++) {
        for (uint16_t k = 0; k < lengths[i]; k++) {
            tdcr_rx_push(&rx, frames[i][k]);
            while (tdcr_rx_next(&rx, &msg)) {
                sink += signing_check(&controller, &msg, signed_frames) == SIGNING_VALID;
            }
        }
    }
    return hal_micros() - start;
}

/* Microseconds to pack and serialize ROUNDS of our telemetry frames, signed or not. */
static uint32_t send_us(bool signed_frames)
{
    host_status.signing = signed_frames ? &host_signing : NULL;
    uint8_t frame[MAVLINK_MAX_PACKET_LEN];
    uint32_t start = hal_micros();
    for (uint32_t i = 0; i < ROUNDS; i++) {
        sink += setpoint_frame(frame, i);
    }
    return hal_micros() - start;
}

void bench_signing_run(void)
{
    static const uint8_t key[32] = {1, 2, 3, 4, 5, 6, 7, 8, 9, 10, 11, 12, 13, 14, 15, 16,
                                    17, 18, 19, 20, 21, 22, 23, 24, 25, 26, 27, 28, 29, 30, 31, 32};
    memset(&controller, 0, sizeof controller);
    controller.keyed = true;
    memcpy(controller.mav.secret_key, key, sizeof key);
    memset(&host_signing, 0, sizeof host_signing);
    memcpy(host_signing.secret_key, key, sizeof key);
    host_signing.flags = MAVLINK_SIGNING_FLAG_SIGN_OUTGOING;
    host_signing.timestamp = 100000000000ull;
    uint32_t rx_plain = receive_us(false), rx_signed = receive_us(true);
    uint32_t tx_plain = send_us(false), tx_signed = send_us(true);
    events_post(EVENT_INFO, "bench: rounds %u", (unsigned)ROUNDS);
    events_post(EVENT_INFO, "bench: rx unsigned %lu us", (unsigned long)rx_plain);
    events_post(EVENT_INFO, "bench: rx signed %lu us", (unsigned long)rx_signed);
    events_post(EVENT_INFO, "bench: tx unsigned %lu us", (unsigned long)tx_plain);
    events_post(EVENT_INFO, "bench: tx signed %lu us", (unsigned long)tx_signed);
}
#endif
