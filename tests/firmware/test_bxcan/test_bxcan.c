/* Unity suite for the STM32F4 bxCAN driver, against a RAM register block (a thread plays the INAK handshake). */
#include <pthread.h>
#include <sched.h>
#include <stdint.h>
#include <string.h>
#include <unity.h>

#include "core/can_transport.h"
/* The thread playing the hardware may wait for a CPU on a loaded machine: poll long enough
 * (the no-hardware case then takes a few hundred ms). */
#define BXCAN_INIT_POLLS 200000000u
#include "ports/stm32f4/can_bxcan.h"

static bxcan_regs_t fake;
#define BXCAN_BASE ((uintptr_t)&fake)
#include "ports/stm32f4/can_bxcan.c"

#define NODE 5

/* The part of the hardware the driver waits for: MSR.INAK follows MCR.INRQ. */
static volatile bool hardware_on, hardware_running;
static pthread_t hardware;

static void *hardware_loop(void *arg)
{
    (void)arg;
    hardware_running = true;
    while (hardware_on) {
        if (fake.MCR & MCR_INRQ) {
            fake.MSR |= MSR_INAK;
        } else {
            fake.MSR &= ~MSR_INAK;
        }
    }
    return NULL;
}

static void hardware_start(void)
{
    hardware_on = true;
    hardware_running = false;
    TEST_ASSERT_EQUAL_INT(0, pthread_create(&hardware, NULL, hardware_loop, NULL));
    while (!hardware_running) {
        sched_yield();
    }
}

static void hardware_stop(void)
{
    if (hardware_on) {
        hardware_on = false;
        pthread_join(hardware, NULL);
    }
}

void setUp(void)
{
    memset(&fake, 0, sizeof fake);
    memset(&drv, 0, sizeof drv);
}

void tearDown(void)
{
    hardware_stop();
}

static void init_ok(void)
{
    hardware_start();
    TEST_ASSERT_TRUE(bxcan_init(NODE, BXCAN_BTR_1MBIT_40MHZ));
    hardware_stop();
    fake.TSR = TSR_TME(0) | TSR_TME(1) | TSR_TME(2);  /* reset value: every mailbox empty */
}

/* Whether the filter banks let a data frame with this extended id into FIFO0. */
static bool passes(uint32_t id)
{
    uint32_t reg = (id << XIR_ID_SHIFT) | XIR_IDE;
    for (unsigned bank = 0; bank < 28; bank++) {
        bool active = fake.FA1R & (1u << bank);
        bool mask_mode = !(fake.FM1R & (1u << bank)) && (fake.FS1R & (1u << bank));
        bool fifo0 = !(fake.FFA1R & (1u << bank));
        if (active && mask_mode && fifo0 &&
            ((reg ^ fake.filter[bank].FR1) & fake.filter[bank].FR2) == 0) {
            return true;
        }
    }
    return false;
}

static uint32_t fragment_id(uint8_t source, uint8_t destination)
{
    can_id_fields_t f = {.priority = CAN_PRIORITY_SETPOINT, .source = source,
                         .destination = destination, .kind = CAN_KIND_START};
    return can_id_pack(&f);
}

static uint32_t service_id(uint8_t source, uint8_t destination)
{
    can_id_fields_t f = {.priority = CAN_PRIORITY_SERVICE, .service = true, .source = source,
                         .destination = destination, .tag = 0x123};
    return can_id_pack(&f);
}

/* A frame arriving in FIFO0 mailbox 0, as the hardware presents it. */
static void arrive(uint32_t rir, uint8_t dlc, uint32_t lo, uint32_t hi)
{
    fake.rx[0].RIR = rir;
    fake.rx[0].RDTR = dlc;
    fake.rx[0].RDLR = lo;
    fake.rx[0].RDHR = hi;
    fake.RF0R = (fake.RF0R & ~RF0R_FMP0_MASK) | 1u;
}

static void test_init_sets_1_mbit_abom_request_order_and_leaves_init_mode(void)
{
    init_ok();
    TEST_ASSERT_EQUAL_HEX32(0x022F0001u, fake.BTR);
    TEST_ASSERT_TRUE(fake.MCR & MCR_ABOM);
    TEST_ASSERT_TRUE(fake.MCR & MCR_TXFP);
    TEST_ASSERT_FALSE(fake.MCR & MCR_SLEEP);
    TEST_ASSERT_FALSE(fake.MCR & MCR_INRQ);
    TEST_ASSERT_FALSE(fake.MCR & (1u << 4));  /* NART: automatic retransmission stays on */
    TEST_ASSERT_FALSE(fake.FMR & FMR_FINIT);
    /* Receive into the ring; a freed mailbox and bus-off wake the main loop. */
    TEST_ASSERT_EQUAL_HEX32(IER_FMPIE0 | IER_FOVIE0 | IER_TMEIE | IER_BOFIE | IER_ERRIE, fake.IER);
}

static void test_tx_and_error_interrupts_acknowledge_their_flags_only(void)
{
    init_ok();
    fake.TSR = 0;
    bxcan_tx_isr();
    /* Writing the three RQCP bits (rc_w1) clears the request-completed flags; no ABRQ, no other bit. */
    TEST_ASSERT_EQUAL_HEX32((1u << 0) | (1u << 8) | (1u << 16), fake.TSR);
    fake.MSR = 0;
    bxcan_sce_isr();
    TEST_ASSERT_EQUAL_HEX32(MSR_ERRI, fake.MSR & ~MSR_INAK);  /* INAK is the fake hardware's */
}

static void test_filters_take_our_node_broadcast_and_host_service_frames_only(void)
{
    init_ok();
    TEST_ASSERT_TRUE(passes(fragment_id(CAN_NODE_HOST, NODE)));
    TEST_ASSERT_TRUE(passes(fragment_id(CAN_NODE_HOST, CAN_NODE_BROADCAST)));
    TEST_ASSERT_TRUE(passes(service_id(CAN_NODE_HOST, CAN_NODE_BROADCAST)));
    TEST_ASSERT_TRUE(passes(service_id(CAN_NODE_HOST, 9)));       /* QUERY/ASSIGN to any id */
    TEST_ASSERT_FALSE(passes(fragment_id(CAN_NODE_HOST, NODE + 1)));  /* another controller's */
    TEST_ASSERT_FALSE(passes(fragment_id(7, CAN_NODE_HOST)));     /* a node's telemetry */
    TEST_ASSERT_FALSE(passes(service_id(7, CAN_NODE_HOST)));      /* another node's announcement */

    bxcan_set_node(11);  /* assigned a new id: the node filter follows */
    TEST_ASSERT_TRUE(passes(fragment_id(CAN_NODE_HOST, 11)));
    TEST_ASSERT_FALSE(passes(fragment_id(CAN_NODE_HOST, NODE)));
    TEST_ASSERT_FALSE(fake.FMR & FMR_FINIT);
}

static void test_init_without_a_responding_peripheral_gives_up_and_stays_off(void)
{
    /* QEMU: CAN registers read 0 and ignore writes, so INAK never comes. */
    TEST_ASSERT_FALSE(bxcan_init(NODE, BXCAN_BTR_1MBIT_40MHZ));
    fake.TSR = TSR_TME(0) | TSR_TME(1) | TSR_TME(2);
    can_driver_t d = bxcan_driver();
    can_frame_t f = {.id = fragment_id(NODE, CAN_NODE_HOST), .dlc = 8};
    TEST_ASSERT_FALSE(d.send(d.ctx, &f));
    TEST_ASSERT_FALSE(bxcan_poll());
}

static void test_send_fills_a_free_mailbox_and_refuses_when_all_are_busy(void)
{
    init_ok();
    can_driver_t d = bxcan_driver();
    can_frame_t f = {.id = fragment_id(NODE, CAN_NODE_HOST), .dlc = 6,
                     .data = {0x11, 0x22, 0x33, 0x44, 0x55, 0x66}};
    fake.TSR = TSR_TME(1);  /* only mailbox 1 free */
    TEST_ASSERT_TRUE(d.send(d.ctx, &f));
    TEST_ASSERT_EQUAL_HEX32((f.id << 3) | XIR_IDE | XIR_TXRQ, fake.tx[1].TIR);
    TEST_ASSERT_EQUAL_UINT32(6, fake.tx[1].TDTR);
    TEST_ASSERT_EQUAL_HEX32(0x44332211u, fake.tx[1].TDLR);
    TEST_ASSERT_EQUAL_HEX32(0x00006655u, fake.tx[1].TDHR);
    TEST_ASSERT_EQUAL_HEX32(0, fake.tx[0].TIR);
    fake.TSR = 0;
    TEST_ASSERT_FALSE(d.send(d.ctx, &f));
}

static void test_interrupt_rings_frames_in_order_and_the_main_loop_reads_them(void)
{
    init_ok();
    can_driver_t d = bxcan_driver();
    uint32_t id = fragment_id(CAN_NODE_HOST, NODE);
    arrive((id << 3) | XIR_IDE, 8, 0x04030201u, 0x08070605u);
    bxcan_rx0_isr();
    TEST_ASSERT_EQUAL_HEX32(0, fake.RF0R & RF0R_FMP0_MASK);  /* released with RFOM0 */
    arrive((0x123u << 21), 2, 0xBEEF, 0);                    /* standard id: not ours */
    bxcan_rx0_isr();
    arrive(((id + (1u << 4)) << 3) | XIR_IDE, 3, 0x00CCBBAAu, 0);
    bxcan_rx0_isr();

    can_frame_t f;
    TEST_ASSERT_TRUE(d.receive(d.ctx, &f));
    TEST_ASSERT_EQUAL_HEX32(id, f.id);
    TEST_ASSERT_EQUAL_UINT8(8, f.dlc);
    const uint8_t expect[8] = {1, 2, 3, 4, 5, 6, 7, 8};
    TEST_ASSERT_EQUAL_MEMORY(expect, f.data, 8);
    TEST_ASSERT_TRUE(d.receive(d.ctx, &f));
    TEST_ASSERT_EQUAL_HEX32(id + (1u << 4), f.id);
    TEST_ASSERT_EQUAL_UINT8(3, f.dlc);
    TEST_ASSERT_EQUAL_HEX8(0xCC, f.data[2]);
    TEST_ASSERT_FALSE(d.receive(d.ctx, &f));
    TEST_ASSERT_EQUAL_UINT32(2, bxcan_stats()->frames_received);
}

static void test_a_full_ring_and_a_fifo_overrun_are_counted_not_fatal(void)
{
    init_ok();
    for (uint32_t k = 0; k < BXCAN_RX_RING + 5; k++) {
        arrive(((fragment_id(CAN_NODE_HOST, NODE) + k) << 3) | XIR_IDE, 1, k, 0);
        bxcan_rx0_isr();
    }
    TEST_ASSERT_EQUAL_UINT32(5, bxcan_stats()->rx_ring_full);
    fake.RF0R = RF0R_FOVR0;
    bxcan_rx0_isr();
    TEST_ASSERT_EQUAL_UINT32(1, bxcan_stats()->rx_overruns);
    can_driver_t d = bxcan_driver();
    can_frame_t f;
    for (uint32_t k = 0; k < BXCAN_RX_RING; k++) {
        TEST_ASSERT_TRUE(d.receive(d.ctx, &f));
        TEST_ASSERT_EQUAL_UINT8((uint8_t)k, f.data[0]);  /* the oldest kept, in order */
    }
    TEST_ASSERT_FALSE(d.receive(d.ctx, &f));
}

static void test_bus_off_stops_sending_and_recovery_aborts_mailboxes_once(void)
{
    init_ok();
    can_driver_t d = bxcan_driver();
    can_frame_t f = {.id = fragment_id(NODE, CAN_NODE_HOST), .dlc = 8};
    fake.ESR = ESR_BOFF;
    TEST_ASSERT_FALSE(bxcan_poll());
    TEST_ASSERT_EQUAL_UINT32(1, bxcan_stats()->bus_off_events);
    TEST_ASSERT_FALSE(d.send(d.ctx, &f));
    TEST_ASSERT_FALSE(bxcan_poll());  /* still off: counted once */
    TEST_ASSERT_EQUAL_UINT32(1, bxcan_stats()->bus_off_events);

    fake.TSR = TSR_TME(1);  /* mailboxes 0 and 2 still hold fragments from before */
    fake.ESR = 0;           /* ABOM: back after 128 x 11 recessive bits */
    TEST_ASSERT_TRUE(bxcan_poll());
    TEST_ASSERT_EQUAL_UINT32(2, bxcan_stats()->tx_aborted);
    TEST_ASSERT_EQUAL_HEX32(TSR_ABRQ(2), fake.TSR);  /* the last abort request written */
    TEST_ASSERT_FALSE(bxcan_poll());
    fake.TSR = TSR_TME(0) | TSR_TME(1) | TSR_TME(2);
    TEST_ASSERT_TRUE(d.send(d.ctx, &f));
}

static can_frame_t fragment(uint8_t counter, can_kind_t kind)
{
    can_id_fields_t f = {.priority = CAN_PRIORITY_SETPOINT, .source = NODE,
                         .destination = CAN_NODE_HOST, .kind = kind, .counter = counter};
    return (can_frame_t){.id = can_id_pack(&f), .dlc = 8};
}

static void test_a_bus_off_and_its_recovery_between_two_polls_is_seen_by_the_interrupt(void)
{
    init_ok();
    can_driver_t d = bxcan_driver();
    can_frame_t f = fragment(1, CAN_KIND_MIDDLE);
    fake.TSR = TSR_TME(0) | TSR_TME(1) | TSR_TME(2);
    TEST_ASSERT_TRUE(d.send(d.ctx, &f));        /* mailbox 0 pending */
    fake.TSR = TSR_TME(1) | TSR_TME(2);
    /* Bus-off: the error interrupt runs; ABOM brings the node back before the main loop polls. */
    fake.ESR = ESR_BOFF;
    bxcan_sce_isr();
    fake.ESR = 0;
    TEST_ASSERT_TRUE(bxcan_poll());             /* the recovery: restart the partial frame */
    TEST_ASSERT_EQUAL_UINT32(1, bxcan_stats()->bus_off_events);
    TEST_ASSERT_EQUAL_UINT32(1, bxcan_stats()->tx_aborted);
    TEST_ASSERT_EQUAL_UINT32(0, bxcan_stats()->tx_frames_lost);   /* a middle: resent whole */
    TEST_ASSERT_EQUAL_HEX32(TSR_ABRQ(0), fake.TSR);
    TEST_ASSERT_FALSE(bxcan_poll());
    TEST_ASSERT_EQUAL_UINT32(1, bxcan_stats()->bus_off_events);
}

static void test_an_aborted_end_fragment_counts_its_frame_lost_and_a_poll_seen_bus_off_once(void)
{
    init_ok();
    can_driver_t d = bxcan_driver();
    can_frame_t end = fragment(3, CAN_KIND_END), start = fragment(0, CAN_KIND_START);
    fake.TSR = TSR_TME(0) | TSR_TME(1) | TSR_TME(2);
    TEST_ASSERT_TRUE(d.send(d.ctx, &end));      /* mailbox 0: the end of a frame let go of */
    fake.TSR = TSR_TME(1) | TSR_TME(2);
    TEST_ASSERT_TRUE(d.send(d.ctx, &start));    /* mailbox 1: the start of the next one */
    fake.TSR = TSR_TME(2);
    fake.ESR = ESR_BOFF;
    bxcan_sce_isr();                            /* the interrupt and the poll both see it */
    TEST_ASSERT_FALSE(bxcan_poll());
    TEST_ASSERT_EQUAL_UINT32(1, bxcan_stats()->bus_off_events);
    fake.ESR = 0;
    TEST_ASSERT_TRUE(bxcan_poll());
    TEST_ASSERT_EQUAL_UINT32(2, bxcan_stats()->tx_aborted);
    TEST_ASSERT_EQUAL_UINT32(1, bxcan_stats()->tx_frames_lost);
    TEST_ASSERT_EQUAL_UINT32(1, bxcan_stats()->bus_off_events);
}

int main(void)
{
    UNITY_BEGIN();
    RUN_TEST(test_init_sets_1_mbit_abom_request_order_and_leaves_init_mode);
    RUN_TEST(test_tx_and_error_interrupts_acknowledge_their_flags_only);
    RUN_TEST(test_filters_take_our_node_broadcast_and_host_service_frames_only);
    RUN_TEST(test_init_without_a_responding_peripheral_gives_up_and_stays_off);
    RUN_TEST(test_send_fills_a_free_mailbox_and_refuses_when_all_are_busy);
    RUN_TEST(test_interrupt_rings_frames_in_order_and_the_main_loop_reads_them);
    RUN_TEST(test_a_full_ring_and_a_fifo_overrun_are_counted_not_fatal);
    RUN_TEST(test_bus_off_stops_sending_and_recovery_aborts_mailboxes_once);
    RUN_TEST(test_a_bus_off_and_its_recovery_between_two_polls_is_seen_by_the_interrupt);
    RUN_TEST(test_an_aborted_end_fragment_counts_its_frame_lost_and_a_poll_seen_bus_off_once);
    return UNITY_END();
}
