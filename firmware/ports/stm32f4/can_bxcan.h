/* bxCAN (CAN1) driver of the STM32F4 port: 1 Mbit/s, node filters, RX FIFO0 interrupt ring, bus-off recovery. */
#ifndef TDCR_STM32F4_CAN_BXCAN_H
#define TDCR_STM32F4_CAN_BXCAN_H

/*
 * Register level, no vendor headers. The port enables the peripheral clock (RCC_APB1ENR bit 25,
 * CAN1EN), muxes the pins (PA11 = CAN1_RX, PA12 = CAN1_TX, or PB8/PB9; alternate function 9),
 * points the CAN1_RX0_IRQHandler vector (IRQ 20) at bxcan_rx0_isr(), CAN1_TX (19) at
 * bxcan_tx_isr() and CAN1_SCE (22) at bxcan_sce_isr(), enables them in the NVIC, then calls
 * bxcan_init(). The main loop calls bxcan_poll() and hands bxcan_driver() to
 * can_serial_poll(); when bxcan_poll() reports a bus-off recovery the port calls
 * can_serial_restart_partial() (docs/can.md, "Bus-off and errors").
 *
 * The interrupt handler only copies frames into an integer ring (no floats, no allocation); the
 * main loop takes them out, so the ring is the only state the two share.
 */

#include <stdbool.h>
#include <stdint.h>

#include "core/can_transport.h"

/* The bxCAN register block (RM0390 section 30.9). The driver reaches it through BXCAN_BASE,
 * which a host test points at a RAM copy of this struct. */
typedef struct {
    volatile uint32_t TIR, TDTR, TDLR, TDHR;
} bxcan_tx_mailbox_t;

typedef struct {
    volatile uint32_t RIR, RDTR, RDLR, RDHR;
} bxcan_rx_mailbox_t;

typedef struct {
    volatile uint32_t FR1, FR2;
} bxcan_filter_t;

typedef struct {
    volatile uint32_t MCR, MSR, TSR, RF0R, RF1R, IER, ESR, BTR;   /* 0x000 */
    uint32_t reserved0[88];                                        /* 0x020 */
    bxcan_tx_mailbox_t tx[3];                                      /* 0x180 */
    bxcan_rx_mailbox_t rx[2];                                      /* 0x1B0 */
    uint32_t reserved1[12];                                        /* 0x1D0 */
    volatile uint32_t FMR, FM1R;                                   /* 0x200 */
    uint32_t reserved2;
    volatile uint32_t FS1R;                                        /* 0x20C */
    uint32_t reserved3;
    volatile uint32_t FFA1R;                                       /* 0x214 */
    uint32_t reserved4;
    volatile uint32_t FA1R;                                        /* 0x21C */
    uint32_t reserved5[8];
    bxcan_filter_t filter[28];                                     /* 0x240 */
} bxcan_regs_t;

/* 40 MHz APB1 (from the HSE) / 2 = 20 MHz, 1 + 16 + 3 = 20 time quanta per bit: 1 Mbit/s,
 * sample point 85 %, SJW 3, +-0.58 % clock tolerance (what can_timing_plan computes; docs/can.md). */
#define BXCAN_BTR_1MBIT_40MHZ 0x022F0001u

#ifndef BXCAN_RX_RING
#define BXCAN_RX_RING 32u           /* frames between the interrupt and the main loop (power of 2) */
#endif
#ifndef BXCAN_INIT_POLLS
#define BXCAN_INIT_POLLS 100000u    /* bound on INAK waits (ms at 168 MHz): QEMU's CAN is a stub that never acks */
#endif

/* Filter banks, all 32-bit mask mode into FIFO0. */
enum { BXCAN_FILTER_NODE = 0, BXCAN_FILTER_BROADCAST = 1, BXCAN_FILTER_HOST_SERVICE = 2 };

typedef struct {
    uint32_t frames_received;      /* extended frames put in the ring                         */
    uint32_t rx_ring_full;         /* frames lost because the main loop fell behind           */
    uint32_t rx_overruns;          /* FIFO0 overruns (FOVR0): the hardware lost a frame       */
    uint32_t bus_off_events;       /* times the controller went bus-off                       */
    uint32_t tx_aborted;           /* mailboxes aborted after a bus-off recovery              */
    uint32_t tx_frames_lost;       /* of them, frames whose end fragment was aborted: lost    */
} bxcan_stats_t;

/* Enter initialization, set 1 Mbit/s (btr), automatic bus-off recovery (ABOM), transmit in
 * request order (TXFP, so a frame's fragments leave in order), the filters for node_id
 * (CAN_NODE_UNASSIGNED until assigned), the FIFO0 interrupts, and leave initialization. False
 * when the peripheral never acknowledges (no CAN, e.g. under QEMU): the driver then stays off. */
bool bxcan_init(uint8_t node_id, uint32_t btr);

/* Reprogram the own-node filter after the host assigned a node id. */
void bxcan_set_node(uint8_t node_id);

/* The driver seam (send: a free TX mailbox; receive: the RX ring). */
can_driver_t bxcan_driver(void);

/* Body of CAN1_RX0_IRQHandler: copy every pending FIFO0 frame into the ring. */
void bxcan_rx0_isr(void);

/* Body of CAN1_TX_IRQHandler: a mailbox became free. Only acknowledges it: the interrupt's job
 * is to wake the main loop from WFI so the next fragments follow at once, not a SysTick later. */
void bxcan_tx_isr(void);

/* Body of CAN1_SCE_IRQHandler: the controller went bus-off. Latches it (so a bus-off and its
 * recovery between two main-loop passes is not missed) and acknowledges it; bxcan_poll() counts
 * it and handles the recovery. Integers only. */
void bxcan_sce_isr(void);

/* Main loop: watch for bus-off (latched by the interrupt, or seen in ESR); true once when the
 * controller is back on the bus after one (pending mailboxes were aborted: call
 * can_serial_restart_partial(), which resends each partly sent frame whole; frames whose end
 * fragment was aborted are counted in tx_frames_lost). */
bool bxcan_poll(void);

const bxcan_stats_t *bxcan_stats(void);

#endif /* TDCR_STM32F4_CAN_BXCAN_H */
