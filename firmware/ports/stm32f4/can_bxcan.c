/* bxCAN (CAN1) driver of the STM32F4 port: 1 Mbit/s, node filters, RX FIFO0 interrupt ring, bus-off recovery. */
#include "ports/stm32f4/can_bxcan.h"

#include <stddef.h>

#ifndef BXCAN_BASE
#define BXCAN_BASE 0x40006400u      /* CAN1 on every STM32F4 */
#endif
#define CAN ((bxcan_regs_t *)(BXCAN_BASE))

#define MCR_INRQ (1u << 0)
#define MCR_SLEEP (1u << 1)
#define MCR_TXFP (1u << 2)
#define MCR_ABOM (1u << 6)
#define MSR_INAK (1u << 0)
#define MSR_ERRI (1u << 2)
#define TSR_ABRQ(mb) (1u << (7u + 8u * (mb)))
#define TSR_TME(mb) (1u << (26u + (mb)))
#define TSR_RQCP(mb) (1u << (8u * (mb)))
#define RF0R_FMP0_MASK 3u
#define RF0R_FOVR0 (1u << 4)
#define RF0R_RFOM0 (1u << 5)
#define IER_TMEIE (1u << 0)
#define IER_FMPIE0 (1u << 1)
#define IER_FOVIE0 (1u << 3)
#define IER_BOFIE (1u << 10)
#define IER_ERRIE (1u << 15)
#define ESR_BOFF (1u << 2)
#define FMR_FINIT (1u << 0)
#define XIR_TXRQ (1u << 0)          /* TIR: request transmission                    */
#define XIR_RTR (1u << 1)
#define XIR_IDE (1u << 2)           /* extended (29-bit) identifier                 */
#define XIR_ID_SHIFT 3u
#define FIFO0_DEPTH 3u
#define FILTER_BANKS_USED 3u

/* Frames as the interrupt leaves them: integers only, 8 data bytes as the mailbox holds them. */
typedef struct {
    uint32_t id;
    uint32_t lo, hi;
    uint8_t dlc;
} rx_entry_t;

static struct {
    bool running;
    bool bus_off;
    volatile uint32_t bus_off_irqs;   /* bus-offs the error interrupt saw (written there only) */
    uint32_t bus_off_irqs_seen;       /* how many of them the main loop has handled           */
    rx_entry_t ring[BXCAN_RX_RING];
    volatile uint32_t head;         /* written by the interrupt only   */
    volatile uint32_t tail;         /* written by the main loop only   */
    bxcan_stats_t stats;
} drv;

/* The ISR and the main loop run on one core: ordering the ring entry before the index against
 * the compiler is all that is needed. */
static inline void ring_fence(void)
{
    __atomic_signal_fence(__ATOMIC_SEQ_CST);
}

static bool wait_inak(bool set)
{
    for (uint32_t i = 0; i < BXCAN_INIT_POLLS; i++) {
        if (((CAN->MSR & MSR_INAK) != 0) == set) {
            return true;
        }
    }
    return false;
}

/* A 32-bit mask filter over the extended id: the bits in mask must equal those of id. */
static void set_filter(unsigned bank, uint32_t id, uint32_t mask)
{
    CAN->filter[bank].FR1 = (id << XIR_ID_SHIFT) | XIR_IDE;
    CAN->filter[bank].FR2 = (mask << XIR_ID_SHIFT) | XIR_IDE | XIR_RTR;  /* data frames, extended */
}

static void program_filters(uint8_t node_id)
{
    const uint32_t dest_mask = CAN_ID_NODE_MASK << CAN_ID_DEST_SHIFT;
    const uint32_t service = 1u << CAN_ID_SERVICE_SHIFT;
    const uint32_t source_mask = CAN_ID_NODE_MASK << CAN_ID_SOURCE_SHIFT;
    CAN->FMR |= FMR_FINIT;
    CAN->FA1R &= ~((1u << FILTER_BANKS_USED) - 1u);
    CAN->FM1R &= ~((1u << FILTER_BANKS_USED) - 1u);   /* mask mode        */
    CAN->FS1R |= (1u << FILTER_BANKS_USED) - 1u;      /* 32-bit scale     */
    CAN->FFA1R &= ~((1u << FILTER_BANKS_USED) - 1u);  /* into FIFO0       */
    /* Everything addressed to this node, and to every node ... */
    set_filter(BXCAN_FILTER_NODE, (uint32_t)node_id << CAN_ID_DEST_SHIFT, dest_mask);
    set_filter(BXCAN_FILTER_BROADCAST, (uint32_t)CAN_NODE_BROADCAST << CAN_ID_DEST_SHIFT, dest_mask);
    /* ... and every identity frame of the host, whatever id it addresses (QUERY, ASSIGN). The
     * other nodes' telemetry to the host never reaches the FIFO. */
    set_filter(BXCAN_FILTER_HOST_SERVICE, service | ((uint32_t)CAN_NODE_HOST << CAN_ID_SOURCE_SHIFT),
               service | source_mask);
    CAN->FA1R |= (1u << FILTER_BANKS_USED) - 1u;
    CAN->FMR &= ~FMR_FINIT;
}

bool bxcan_init(uint8_t node_id, uint32_t btr)
{
    drv.running = false;
    drv.bus_off = false;
    drv.head = drv.tail = 0;
    CAN->MCR = (CAN->MCR & ~MCR_SLEEP) | MCR_INRQ;
    if (!wait_inak(true)) {
        return false;
    }
    /* Automatic retransmission stays on (NART = 0): CAN's own answer to a lost arbitration. */
    CAN->MCR = MCR_INRQ | MCR_ABOM | MCR_TXFP;
    CAN->BTR = btr;
    program_filters(node_id);
    CAN->IER = IER_FMPIE0 | IER_FOVIE0 | IER_TMEIE | IER_BOFIE | IER_ERRIE;
    CAN->MCR &= ~MCR_INRQ;
    if (!wait_inak(false)) {
        return false;  /* never synchronised with the bus (11 recessive bits) */
    }
    drv.running = true;
    return true;
}

void bxcan_set_node(uint8_t node_id)
{
    if (drv.running) {
        program_filters(node_id);
    }
}

void bxcan_rx0_isr(void)
{
    if (CAN->RF0R & RF0R_FOVR0) {
        drv.stats.rx_overruns++;
        CAN->RF0R = RF0R_FOVR0;   /* rc_w1: writing 1 clears it */
    }
    /* At most the FIFO's depth per interrupt: the loop cannot spin on a stuck register. */
    for (unsigned n = 0; n < FIFO0_DEPTH && (CAN->RF0R & RF0R_FMP0_MASK) != 0; n++) {
        uint32_t rir = CAN->rx[0].RIR;
        rx_entry_t e = {
            .id = (rir >> XIR_ID_SHIFT) & CAN_ID_MASK,
            .lo = CAN->rx[0].RDLR,
            .hi = CAN->rx[0].RDHR,
            .dlc = (uint8_t)(CAN->rx[0].RDTR & 0xFu),
        };
        CAN->RF0R = RF0R_RFOM0;   /* release the mailbox: the next frame moves up */
        if (!(rir & XIR_IDE) || (rir & XIR_RTR)) {
            continue;  /* standard or remote frames are not ours (the filters should not pass them) */
        }
        uint32_t head = drv.head;
        if (head - drv.tail >= BXCAN_RX_RING) {
            drv.stats.rx_ring_full++;
            continue;
        }
        drv.ring[head % BXCAN_RX_RING] = e;
        ring_fence();
        drv.head = head + 1u;
        drv.stats.frames_received++;
    }
}

void bxcan_tx_isr(void)
{
    /* RQCPx are rc_w1: writing 1 clears them (and TXOK/ALST/TERR with them); 0s change nothing. */
    CAN->TSR = TSR_RQCP(0) | TSR_RQCP(1) | TSR_RQCP(2);
}

void bxcan_sce_isr(void)
{
    /* Latched here, so a bus-off that ABOM ends before the main loop looks is still seen. */
    if (CAN->ESR & ESR_BOFF) {
        drv.bus_off_irqs = drv.bus_off_irqs + 1u;
    }
    CAN->MSR = MSR_ERRI;   /* rc_w1; the other writable MSR bits are rc_w1 too and stay as they are */
}

static bool driver_receive(void *ctx, can_frame_t *frame)
{
    (void)ctx;
    uint32_t tail = drv.tail;
    if (tail == drv.head) {
        return false;
    }
    ring_fence();
    const rx_entry_t *e = &drv.ring[tail % BXCAN_RX_RING];
    frame->id = e->id;
    frame->dlc = e->dlc > CAN_CLASSIC_MAX_DATA ? CAN_CLASSIC_MAX_DATA : e->dlc;
    for (unsigned i = 0; i < 4; i++) {
        frame->data[i] = (uint8_t)(e->lo >> (8u * i));
        frame->data[4 + i] = (uint8_t)(e->hi >> (8u * i));
    }
    ring_fence();
    drv.tail = tail + 1u;
    return true;
}

static uint32_t pack_word(const uint8_t *bytes, uint8_t from, uint8_t dlc)
{
    uint32_t word = 0;
    for (uint8_t i = 0; i < 4 && from + i < dlc; i++) {
        word |= (uint32_t)bytes[from + i] << (8u * i);
    }
    return word;
}

static bool driver_send(void *ctx, const can_frame_t *frame)
{
    (void)ctx;
    if (!drv.running || drv.bus_off || frame->dlc > CAN_CLASSIC_MAX_DATA) {
        return false;
    }
    uint32_t tsr = CAN->TSR;
    for (unsigned mb = 0; mb < 3; mb++) {
        if (tsr & TSR_TME(mb)) {
            /* Any empty mailbox: with TXFP = 1 the hardware sends in request order. */
            bxcan_tx_mailbox_t *m = &CAN->tx[mb];
            m->TDTR = frame->dlc;
            m->TDLR = pack_word(frame->data, 0, frame->dlc);
            m->TDHR = pack_word(frame->data, 4, frame->dlc);
            m->TIR = ((frame->id & CAN_ID_MASK) << XIR_ID_SHIFT) | XIR_IDE | XIR_TXRQ;
            return true;
        }
    }
    return false;
}

can_driver_t bxcan_driver(void)
{
    can_driver_t d = {driver_send, driver_receive, NULL};
    return d;
}

/* Abort every mailbox still pending: the transport restarts each partly sent frame from its
 * first fragment; a mailbox holding a frame's *end* fragment held the rest of a frame the
 * transport has already let go of, which is lost: counted. */
static void abort_pending_mailboxes(void)
{
    uint32_t tsr = CAN->TSR;
    for (unsigned mb = 0; mb < 3; mb++) {
        if (!(tsr & TSR_TME(mb))) {
            can_id_fields_t f;
            if (can_id_unpack(CAN->tx[mb].TIR >> XIR_ID_SHIFT, &f) && !f.service &&
                f.kind == CAN_KIND_END) {
                drv.stats.tx_frames_lost++;
            }
            CAN->TSR = TSR_ABRQ(mb);
            drv.stats.tx_aborted++;
        }
    }
}

bool bxcan_poll(void)
{
    if (!drv.running) {
        return false;
    }
    bool off = (CAN->ESR & ESR_BOFF) != 0;
    uint32_t irqs = drv.bus_off_irqs;
    uint32_t unseen = irqs - drv.bus_off_irqs_seen;
    drv.bus_off_irqs_seen = irqs;
    if ((off || unseen > 0) && !drv.bus_off) {
        /* Counted once per bus-off, whether this poll or the interrupt saw it first. */
        drv.bus_off = true;
        drv.stats.bus_off_events += unseen > 0 ? unseen : 1u;
    } else if (drv.bus_off && unseen > 1) {
        drv.stats.bus_off_events += unseen - 1u;   /* more while we were already off */
    }
    if (!off && drv.bus_off) {
        /* ABOM brought us back (perhaps before this poll even saw the bus-off). */
        drv.bus_off = false;
        abort_pending_mailboxes();
        return true;
    }
    return false;
}

const bxcan_stats_t *bxcan_stats(void)
{
    return &drv.stats;
}
