/* The sim port's board state, shared by its hal implementation and its main loop. */
#ifndef TDCR_SIM_SIM_H
#define TDCR_SIM_SIM_H

#include <stdbool.h>
#include <stdint.h>

#include "ports/sim/plant.h"

#define SIM_FLASH_PAGES 3   /* 0-1 parameters, 2 the signing key */
#define SIM_FLASH_PAGE_SIZE 4096

typedef struct {
    unsigned controller_index;   /* derives the unique id                              */
    uint16_t udp_port;           /* 127.0.0.1:udp_port                                 */
    double time_scale;           /* simulated seconds per wall second                   */
    const char *flash_path;      /* file holding the flash pages; NULL = RAM only       */
    const char *can_bus;         /* HOST:PORT:CHANNEL of a socketcand bus; NULL = UDP     */
    const char *plant_log;       /* CSV of the plant's true positions (plant_log.h); NULL = none */
    uint32_t plant_log_period_us;
    unsigned actuators;          /* channels the plant log records                      */
} sim_options_t;

/* Open the flash file and the link (the UDP socket, or the CAN bus connection with --can);
 * false (with a message on stderr) on failure. */
bool sim_board_open(const sim_options_t *options, const plant_config_t *plant, uint64_t seed);

/* Advance simulated time by dt_us and the plant with it. */
void sim_board_advance(uint32_t dt_us);

/* Start the CAN transport once the parameters are loaded: our node id (CAN_NODE_UNASSIGNED if
 * none). Does nothing in UDP mode. */
void sim_board_can_start(uint8_t node);

/* UDP: send what the core wrote since the last flush as one datagram to every known peer, and
 * take in any datagrams that arrived. CAN: move frames between the bus and the transport.
 * Call once per loop iteration. Returns true and sets *can_node when the host assigned this
 * controller a CAN node id (CAN_NODE_UNASSIGNED: took it away), which the caller persists. */
bool sim_board_service_link(uint8_t *can_node);

/* Sleep until wall time catches up with simulated time (at the time scale). */
void sim_board_pace(void);

/* Flush what must survive the process (the plant log): at exit and before a reboot. */
void sim_board_close(void);

/* The command line the process was started with, for hal_reboot's re-exec. */
void sim_board_set_argv(char **argv);

#endif /* TDCR_SIM_SIM_H */
