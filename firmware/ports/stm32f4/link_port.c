/* The host link of the stm32f4 port: hal_serial_* backed by the USART or by CAN1 (LINK_PORT). */
#include "ports/stm32f4/link_port.h"
#include "ports/stm32f4/can_timing.h"

#include "core/app.h"
#include "core/can_serial.h"
#include "core/events.h"
#include "core/params.h"
#include "hal/hal.h"
#include "ports/stm32f4/board.h"
#include "ports/stm32f4/can_bxcan.h"
#include "ports/stm32f4/clock.h"
#include "ports/stm32f4/gpio.h"
#include "ports/stm32f4/serial.h"

/* 1 Mbit/s, sample point as near 87.5 % as the clock allows with SJW >= 3 (docs/can.md). */
#define CAN_BITRATE 1000000u
#define CAN_SAMPLE_TARGET_PERMILLE 875u
#define CAN_SJW_MIN 3u

/* RAM is tight (16 KiB budget): the link not in use costs nothing. */
static union {
    serial_rings_t serial;
    can_serial_t can;
} buffers;

static enum { LINK_NOT_STARTED, LINK_ON_SERIAL, LINK_ON_CAN } state;
static can_driver_t can_driver;

static void enable_irq(unsigned irqn)
{
    NVIC_IPR[irqn] = (uint8_t)(IRQ_PRIORITY_SERIAL << 4);  /* the link's frames, like its bytes */
    NVIC_ISER(irqn / 32u) = 1u << (irqn % 32u);
}

void CAN1_TX_IRQHandler(void)
{
    bxcan_tx_isr();
}

void CAN1_RX0_IRQHandler(void)
{
    bxcan_rx0_isr();
}

void CAN1_SCE_IRQHandler(void)
{
    bxcan_sce_isr();
}

/* CAN_NODE_ID 0 is "unassigned" in the parameter, CAN_NODE_UNASSIGNED (126) on the bus. */
static uint8_t stored_node(void)
{
    int node = params_get_int(P_CAN_NODE_ID);
    return node == PARAM_CAN_NODE_UNASSIGNED ? CAN_NODE_UNASSIGNED : (uint8_t)node;
}

static bool start_can(const clock_tree_t *clocks)
{
    /* Only from the external clock: the HSI's 1 % (more over temperature) is beyond what any
     * 1 Mbit/s bit timing tolerates, so such a node would fill a real bus with error frames. */
    can_timing_t timing;
    if (!clocks->from_hse ||
        !can_timing_plan(clocks->apb1_hz, CAN_BITRATE, CAN_SAMPLE_TARGET_PERMILLE, CAN_SJW_MIN,
                         &timing)) {
        return false;
    }
    RCC->APB1ENR |= RCC_APB1ENR_CAN1;
    (void)RCC->APB1ENR;  /* the clock is on before the first register access */
    /* PA11 = CAN1_RX, PA12 = CAN1_TX (AF9); PB8/PB9 carry PWM on a 6-actuator board. */
    const pin_t rx = {GPIOA, 11, 9};
    const pin_t tx = {GPIOA, 12, 9};
    gpio_configure(&rx, PIN_ALTERNATE_PULL_UP);
    gpio_configure(&tx, PIN_ALTERNATE);
    uint8_t uid[HAL_UNIQUE_ID_BYTES];
    hal_unique_id(uid);
    uint8_t node = stored_node();
    can_serial_init(&buffers.can, uid, node, CAN_CLASSIC_MAX_DATA, hal_micros());
    if (!bxcan_init(node, can_timing_btr(&timing))) {
        return false;
    }
    can_driver = bxcan_driver();
    enable_irq(CAN1_TX_IRQN);
    enable_irq(CAN1_RX0_IRQN);
    enable_irq(CAN1_SCE_IRQN);
    return true;
}

void link_port_start(void)
{
    const clock_tree_t *clocks = clock_tree();
    if (params_get_int(P_LINK_PORT) == LINK_PORT_CAN) {
        if (start_can(clocks)) {
            state = LINK_ON_CAN;
            return;
        }
        /* The bxCAN stays in initialization mode (off the bus); the USART gets the RAM. */
        events_post(EVENT_WARNING, "LINK_PORT 1: CAN did not start, link on serial");
    }
    serial_init(clocks, &buffers.serial);
    state = LINK_ON_SERIAL;
}

void link_port_poll(void)
{
    if (state == LINK_ON_SERIAL) {
        serial_poll();
    } else if (state == LINK_ON_CAN) {
        if (bxcan_poll()) {
            can_serial_restart_partial(&buffers.can);
        }
        uint8_t assigned;
        if (can_serial_poll(&buffers.can, &can_driver, hal_micros(), &assigned)) {
            bxcan_set_node(assigned);
            storage_keep_can_node(app_instance(), assigned);
        }
    }
}

size_t hal_serial_read(uint8_t *buf, size_t max)
{
    switch (state) {
    case LINK_ON_SERIAL: return serial_read(buf, max);
    case LINK_ON_CAN: return can_serial_read(&buffers.can, buf, max);
    default: return 0;
    }
}

size_t hal_serial_write(const uint8_t *buf, size_t len)
{
    switch (state) {
    case LINK_ON_SERIAL: return serial_write(buf, len);
    case LINK_ON_CAN: return can_serial_write(&buffers.can, buf, len);
    default: return 0;
    }
}

/* The USART is the Nucleo's ST-LINK virtual COM port (USB to this board); CAN is a shared bus. */
bool hal_link_is_local(void)
{
    return state == LINK_ON_SERIAL;
}

void hal_link_counters(hal_link_counters_t *out)
{
    out->rx_overruns = serial_rx_dropped();   /* 0 while the USART is not in use */
    out->can_errors = 0u;
    if (state == LINK_ON_CAN) {
        const bxcan_stats_t *bus = bxcan_stats();
        out->can_errors = can_serial_frames_lost(&buffers.can) + bus->rx_overruns +
                          bus->rx_ring_full + bus->bus_off_events + bus->tx_frames_lost;
    }
}
