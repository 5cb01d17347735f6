/* bxCAN bit timing: the sample point closest to a target with a given SJW, and its tolerance. */
#include "ports/stm32f4/can_timing.h"

uint32_t can_timing_tolerance_ppm(uint8_t quanta, uint8_t tseg2, uint8_t sjw)
{
    uint32_t by_sjw = (uint32_t)sjw * 1000000u / (20u * quanta);
    uint32_t by_phase = (uint32_t)tseg2 * 1000000u / (2u * (13u * quanta - tseg2));
    return by_sjw < by_phase ? by_sjw : by_phase;
}

static uint16_t distance(uint16_t a, uint16_t b)
{
    return a > b ? (uint16_t)(a - b) : (uint16_t)(b - a);
}

bool can_timing_plan(uint32_t clock_hz, uint32_t bitrate, uint16_t target_permille,
                     uint8_t sjw_min, can_timing_t *out)
{
    bool found = false;
    for (uint32_t prescaler = 1; bitrate > 0 && prescaler <= 1024u; prescaler++) {
        uint64_t per_bit = (uint64_t)prescaler * bitrate;
        if (clock_hz % per_bit != 0) {
            continue;   /* the bit rate must be exact: a CAN bus allows no rate error */
        }
        uint32_t quanta = (uint32_t)(clock_hz / per_bit);
        for (uint32_t tseg2 = sjw_min < 1 ? 1 : sjw_min; tseg2 <= 8u; tseg2++) {
            if (quanta < 1u + 1u + tseg2 || quanta - 1u - tseg2 > 16u) {
                continue;
            }
            uint32_t tseg1 = quanta - 1u - tseg2;
            can_timing_t t = {
                .prescaler = (uint16_t)prescaler,
                .tseg1 = (uint8_t)tseg1,
                .tseg2 = (uint8_t)tseg2,
                .sjw = (uint8_t)(tseg2 < 4u ? tseg2 : 4u),
                .quanta = (uint8_t)quanta,
                .sample_permille = (uint16_t)((1u + tseg1) * 1000u / quanta),
            };
            if (t.sjw < sjw_min) {
                continue;
            }
            t.tolerance_ppm = can_timing_tolerance_ppm(t.quanta, t.tseg2, t.sjw);
            uint16_t d = distance(t.sample_permille, target_permille);
            uint16_t best = found ? distance(out->sample_permille, target_permille) : UINT16_MAX;
            if (!found || d < best || (d == best && t.tolerance_ppm > out->tolerance_ppm)) {
                *out = t;
                found = true;
            }
        }
    }
    return found;
}

uint32_t can_timing_btr(const can_timing_t *t)
{
    return ((uint32_t)(t->sjw - 1u) << 24) | ((uint32_t)(t->tseg2 - 1u) << 20) |
           ((uint32_t)(t->tseg1 - 1u) << 16) | (uint32_t)(t->prescaler - 1u);
}
