/* hal.h for the sim port: simulated clock and actuators, MAVLink over UDP or CAN, flash in a file. */
#define _DEFAULT_SOURCE
#include "hal/hal.h"
#include "core/can_serial.h"
#include "ports/sim/can_client.h"
#include "ports/sim/plant_log.h"
#include "ports/sim/sim.h"

#include <arpa/inet.h>
#include <errno.h>
#include <fcntl.h>
#include <netinet/in.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>
#include <sys/socket.h>
#include <time.h>
#include <unistd.h>

#define RX_BUFFER_SIZE 8192
#define TX_BUFFER_SIZE 8192
#define MAX_PEERS 4
#define RESET_CAUSE_ENV "TDCR_SIM_RESET_CAUSE"  /* set across hal_reboot's re-exec */
#define PEER_TIMEOUT_NS 10000000000ll  /* forget a client silent for 10 s of wall time */
#define CAN_CONNECT_TIMEOUT_MS 5000

typedef struct {
    struct sockaddr_in addr;
    int64_t last_heard_ns;
} peer_t;

static struct {
    sim_options_t options;
    plant_t plant;
    uint64_t sim_time_us;
    int64_t wall_start_ns;
    int sock;
    peer_t peers[MAX_PEERS];
    uint8_t rx[RX_BUFFER_SIZE];
    size_t rx_head, rx_tail;   /* ring: head = next write, tail = next read */
    uint8_t tx[TX_BUFFER_SIZE];
    size_t tx_len;
    uint8_t flash[SIM_FLASH_PAGES][SIM_FLASH_PAGE_SIZE];
    char **argv;
    bool can_mode;             /* --can: the link runs over the simulated CAN bus          */
    bool can_started;          /* sim_board_can_start has run                              */
    sim_can_client_t can_client;
    can_driver_t can_driver;
    can_serial_t can;
    uint32_t rx_dropped;       /* bytes lost because the receive ring was full              */
    bool driver_enabled;       /* the firmware's driver-enable line (docs/firmware.md)       */
    int16_t duty[HAL_MAX_CHANNELS]; /* as commanded; the plant sees it only while enabled      */
} board;

static int64_t wall_ns(void)
{
    struct timespec ts;
    clock_gettime(CLOCK_MONOTONIC, &ts);
    return (int64_t)ts.tv_sec * 1000000000ll + ts.tv_nsec;
}

static bool flash_save(void)
{
    if (board.options.flash_path == NULL) {
        return true;
    }
    /* Write a new file and rename it over the old one, so a killed process never leaves a
     * half-written image (the core's two-copy store handles torn pages on real parts). */
    char tmp[4096];
    snprintf(tmp, sizeof tmp, "%s.tmp", board.options.flash_path);
    FILE *f = fopen(tmp, "wb");
    if (f == NULL) {
        return false;
    }
    bool ok = fwrite(board.flash, sizeof board.flash, 1, f) == 1;
    ok = (fclose(f) == 0) && ok;
    return ok && rename(tmp, board.options.flash_path) == 0;
}

static bool flash_load(void)
{
    memset(board.flash, 0xFF, sizeof board.flash);  /* erased NOR flash reads 0xFF */
    if (board.options.flash_path == NULL) {
        return true;
    }
    FILE *f = fopen(board.options.flash_path, "rb");
    if (f == NULL) {
        return errno == ENOENT ? flash_save() : false;  /* factory-fresh board */
    }
    size_t n = fread(board.flash, 1, sizeof board.flash, f);
    fclose(f);
    /* A file from before the key page (2 pages) reads as those pages and an erased key page. */
    if (n != sizeof board.flash && n != 2u * SIM_FLASH_PAGE_SIZE) {
        fprintf(stderr, "tdcr-sim: flash file %s has %zu bytes, expected %zu; delete it to "
                "start factory-fresh\n", board.options.flash_path, n, sizeof board.flash);
        return false;
    }
    return true;
}

bool sim_board_open(const sim_options_t *options, const plant_config_t *plant, uint64_t seed)
{
    board.options = *options;
    plant_init(&board.plant, plant, seed);
    board.wall_start_ns = wall_ns();
    /* Ground truth for tests that check the host's clock mapping: simulated time 0 is this
     * CLOCK_MONOTONIC instant, and simulated time runs time_scale times faster from there. */
    printf("tdcr-sim: clock 0 us at monotonic %lld ns, time scale %g\n",
           (long long)board.wall_start_ns, options->time_scale);
    fflush(stdout);
    if (!flash_load()) {
        fprintf(stderr, "tdcr-sim: cannot use flash file %s: %s\n", options->flash_path,
                strerror(errno));
        return false;
    }
    if (options->plant_log != NULL &&
        !plant_log_open(options->plant_log, options->actuators, options->plant_log_period_us)) {
        fprintf(stderr, "tdcr-sim: cannot write the plant log %s: %s\n", options->plant_log,
                strerror(errno));
        return false;
    }
    if (options->can_bus != NULL) {
        board.can_mode = true;
        board.sock = -1;
        if (!sim_can_connect(&board.can_client, options->can_bus, CAN_CONNECT_TIMEOUT_MS)) {
            return false;
        }
        board.can_driver = sim_can_driver(&board.can_client);
        return true;
    }
    board.sock = socket(AF_INET, SOCK_DGRAM, 0);
    if (board.sock < 0) {
        perror("tdcr-sim: socket");
        return false;
    }
    struct sockaddr_in addr = {0};
    addr.sin_family = AF_INET;
    addr.sin_port = htons(options->udp_port);
    addr.sin_addr.s_addr = htonl(INADDR_LOOPBACK);
    if (bind(board.sock, (struct sockaddr *)&addr, sizeof addr) != 0) {
        fprintf(stderr, "tdcr-sim: cannot listen on udp 127.0.0.1:%u: %s\n",
                (unsigned)options->udp_port, strerror(errno));
        return false;
    }
    fcntl(board.sock, F_SETFL, O_NONBLOCK);
    return true;
}

void sim_board_set_argv(char **argv)
{
    board.argv = argv;
}

void sim_board_advance(uint32_t dt_us)
{
    board.sim_time_us += dt_us;
    plant_step(&board.plant, dt_us * 1e-6);
    plant_log_sample(&board.plant, board.sim_time_us);
}

void sim_board_close(void)
{
    plant_log_close();
}

static void remember_peer(const struct sockaddr_in *from, int64_t now)
{
    int oldest = 0;
    for (int i = 0; i < MAX_PEERS; i++) {
        peer_t *p = &board.peers[i];
        if (p->last_heard_ns != 0 && p->addr.sin_port == from->sin_port &&
            p->addr.sin_addr.s_addr == from->sin_addr.s_addr) {
            p->last_heard_ns = now;
            return;
        }
        if (p->last_heard_ns < board.peers[oldest].last_heard_ns) {
            oldest = i;
        }
    }
    board.peers[oldest].addr = *from;  /* a new client replaces the longest-silent one */
    board.peers[oldest].last_heard_ns = now;
}

void sim_board_can_start(uint8_t node)
{
    if (!board.can_mode) {
        return;
    }
    uint8_t uid[HAL_UNIQUE_ID_BYTES];
    hal_unique_id(uid);
    can_serial_init(&board.can, uid, node, CAN_CLASSIC_MAX_DATA, hal_micros());
    /* The bus runs in wall time, the firmware in simulated time: keep the reassembly timeout
     * at its real 100 ms of wall time, or a fast sim would time out frames still arriving. */
    board.can.rx.timeout_us = (uint32_t)(CAN_RX_TIMEOUT_DEFAULT_US * board.options.time_scale);
    board.can_started = true;
}

static bool service_can(uint8_t *can_node)
{
    if (!board.can_started) {
        return false;
    }
    sim_can_pump(&board.can_client);
    uint8_t node = CAN_NODE_UNASSIGNED;
    bool assigned = can_serial_poll(&board.can, &board.can_driver, hal_micros(), &node);
    sim_can_flush(&board.can_client);
    if (assigned && can_node != NULL) {
        *can_node = node;
    }
    return assigned;
}

bool sim_board_service_link(uint8_t *can_node)
{
    if (board.can_mode) {
        return service_can(can_node);
    }
    int64_t now = wall_ns();
    if (board.tx_len > 0) {
        for (int i = 0; i < MAX_PEERS; i++) {
            peer_t *p = &board.peers[i];
            if (p->last_heard_ns == 0) {
                continue;
            }
            if (now - p->last_heard_ns > PEER_TIMEOUT_NS) {
                p->last_heard_ns = 0;
                continue;
            }
            sendto(board.sock, board.tx, board.tx_len, 0, (struct sockaddr *)&p->addr,
                   sizeof p->addr);
        }
        board.tx_len = 0;
    }
    for (;;) {
        uint8_t datagram[2048];
        struct sockaddr_in from;
        socklen_t from_len = sizeof from;
        ssize_t n = recvfrom(board.sock, datagram, sizeof datagram, 0,
                             (struct sockaddr *)&from, &from_len);
        if (n <= 0) {
            break;
        }
        remember_peer(&from, now);
        for (ssize_t i = 0; i < n; i++) {
            size_t next = (board.rx_head + 1) % RX_BUFFER_SIZE;
            if (next == board.rx_tail) {
                board.rx_dropped += (uint32_t)(n - i);  /* ring full: as a UART overrun would */
                break;
            }
            board.rx[board.rx_head] = datagram[i];
            board.rx_head = next;
        }
    }
    return false;
}

void sim_board_pace(void)
{
    int64_t due = board.wall_start_ns +
                  (int64_t)((double)board.sim_time_us * 1000.0 / board.options.time_scale);
    int64_t wait = due - wall_ns();
    if (wait > 0) {
        struct timespec ts = {wait / 1000000000ll, wait % 1000000000ll};
        nanosleep(&ts, NULL);
    }
}

/* ---- hal.h ---- */

void hal_init(void)
{
    for (uint8_t ch = 0; ch < HAL_MAX_CHANNELS; ch++) {
        plant_set_duty(&board.plant, ch, 0);
    }
}

uint32_t hal_micros(void)
{
    return (uint32_t)board.sim_time_us;
}

/* One thread in lockstep with the plant: the main loop runs the tick when it is due, so its
 * lateness is the main loop's pass (SIM_STEP_US steps). Nothing to mask. */
bool hal_tick_start(uint32_t period_us)
{
    (void)period_us;
    return false;
}

/* No stack guard to prove here (an overflow of a host process is the OS's business). */
bool hal_test_stack_overflow(void)
{
    return false;
}

uint32_t hal_lock(void)
{
    return 0;
}

void hal_unlock(uint32_t token)
{
    (void)token;
}

void hal_pwm_set(uint8_t channel, int16_t duty)
{
    if (channel < HAL_MAX_CHANNELS) {
        board.duty[channel] = duty;
        plant_set_duty(&board.plant, channel, board.driver_enabled ? duty : 0);
    }
}

uint16_t hal_encoder_count(uint8_t channel)
{
    return plant_encoder_count(&board.plant, channel);
}

size_t hal_serial_read(uint8_t *buf, size_t max)
{
    if (board.can_mode) {
        return board.can_started ? can_serial_read(&board.can, buf, max) : 0;
    }
    size_t n = 0;
    while (n < max && board.rx_tail != board.rx_head) {
        buf[n++] = board.rx[board.rx_tail];
        board.rx_tail = (board.rx_tail + 1) % RX_BUFFER_SIZE;
    }
    return n;
}

size_t hal_serial_write(const uint8_t *buf, size_t len)
{
    if (board.can_mode) {
        return board.can_started ? can_serial_write(&board.can, buf, len) : 0;
    }
    size_t room = TX_BUFFER_SIZE - board.tx_len;
    size_t n = len < room ? len : room;
    memcpy(board.tx + board.tx_len, buf, n);
    board.tx_len += n;
    return n;
}

/* The sim speaks UDP or a simulated CAN bus: never the board's own serial port. */
bool hal_link_is_local(void)
{
    return false;
}

uint32_t hal_flash_page_count(void)
{
    return SIM_FLASH_PAGES;
}

uint32_t hal_flash_page_size(void)
{
    return SIM_FLASH_PAGE_SIZE;
}

static bool in_page(uint32_t page, uint32_t offset, uint32_t len)
{
    return page < SIM_FLASH_PAGES && offset <= SIM_FLASH_PAGE_SIZE &&
           len <= SIM_FLASH_PAGE_SIZE - offset;
}

bool hal_flash_read(uint32_t page, uint32_t offset, void *dst, uint32_t len)
{
    if (!in_page(page, offset, len)) {
        return false;
    }
    memcpy(dst, &board.flash[page][offset], len);
    return true;
}

bool hal_flash_erase(uint32_t page)
{
    if (page >= SIM_FLASH_PAGES) {
        return false;
    }
    memset(board.flash[page], 0xFF, SIM_FLASH_PAGE_SIZE);
    return flash_save();
}

bool hal_flash_program(uint32_t page, uint32_t offset, const void *src, uint32_t len)
{
    if (!in_page(page, offset, len) || (offset % 4) != 0 || (len % 4) != 0) {
        return false;
    }
    const uint8_t *bytes = (const uint8_t *)src;
    for (uint32_t i = 0; i < len; i++) {
        /* NOR flash programming can only clear bits. */
        board.flash[page][offset + i] &= bytes[i];
    }
    return flash_save();
}

bool hal_estop_input(void)
{
    return false;  /* the sim has no e-stop button: `tdcr estop` is its e-stop */
}

void hal_driver_enable(bool on)
{
    /* A disabled H-bridge does not drive whatever its PWM input says. */
    board.driver_enabled = on;
    for (uint8_t ch = 0; ch < HAL_MAX_CHANNELS; ch++) {
        plant_set_duty(&board.plant, ch, on ? board.duty[ch] : 0);
    }
}

void hal_link_counters(hal_link_counters_t *out)
{
    out->rx_overruns = board.rx_dropped;
    out->can_errors = board.can_started ? can_serial_frames_lost(&board.can) : 0u;
}

void hal_watchdog_kick(void)
{
    /* The sim has no hardware watchdog; a hung process is seen by the host's link watchdog. */
}

void hal_reboot(void)
{
    sim_board_service_link(NULL);  /* let the COMMAND_ACK out first */
    sim_board_close();             /* the re-executed program starts a new plant log */
    if (board.can_mode) {
        sim_can_close(&board.can_client);
    } else {
        close(board.sock);
    }
    if (board.argv != NULL) {
        setenv(RESET_CAUSE_ENV, "software", 1);
        execv("/proc/self/exe", board.argv);
        perror("tdcr-sim: reboot (execv)");
    }
    exit(3);
}

hal_reset_cause_t hal_reset_cause(void)
{
    const char *cause = getenv(RESET_CAUSE_ENV);
    return (cause != NULL && strcmp(cause, "software") == 0) ? HAL_RESET_SOFTWARE
                                                              : HAL_RESET_POWER_ON;
}

void hal_unique_id(uint8_t out[HAL_UNIQUE_ID_BYTES])
{
    /* "TDCRSIM" + controller index: stable across restarts, distinct per controller. */
    static const char prefix[8] = "TDCRSIM";
    memcpy(out, prefix, 8);
    uint32_t index = board.options.controller_index;
    memcpy(out + 8, &index, 4);
}
