/* Entry point of the sim port: the real firmware main loop, in lockstep with a simulated plant. */
#include <errno.h>
#include <getopt.h>
#include <signal.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include "core/app.h"
#include "core/can_transport.h"
#include "core/events.h"
#include "core/params.h"
#include "ports/sim/sim.h"

#ifndef PIO_UNIT_TESTING

/* One plant/firmware step per simulated 100 us: 10 plant steps per 1 kHz control tick, so the
 * loop sees time advance in realistic increments between its ticks. */
#define SIM_STEP_US 100u
#define SIM_STEPS_PER_SLICE 10u

static volatile sig_atomic_t stop_requested;

static void on_signal(int sig)
{
    (void)sig;
    stop_requested = 1;
}

/* The link's traffic both ways; a CAN node id the host assigned is kept in flash. */
static void service_link(void)
{
    uint8_t assigned;
    if (sim_board_service_link(&assigned)) {
        storage_keep_can_node(app_instance(), assigned);
    }
}

static void usage(FILE *out)
{
    fprintf(out,
            "usage: tdcr-sim (--port PORT | --can HOST:PORT:CHANNEL) [options]\n"
            "  --index N          controller index (unique id, default 0)\n"
            "  --actuators 3|6    factory-default actuator count (default 3)\n"
            "  --port PORT        UDP port on 127.0.0.1 for MAVLink\n"
            "  --can H:P:CH       MAVLink over CAN instead: the socketcand bus at H:P, channel CH\n"
            "                     (python -m tdcr.can.busim); node id from CAN_NODE_ID\n"
            "  --time-scale S     simulated seconds per wall second (default 1)\n"
            "  --seed N           seed of the encoder noise (default 1)\n"
            "  --flash FILE       file that holds the flash pages (default: RAM only)\n"
            "  --counts-per-mm C  encoder resolution of the plant (default 20)\n"
            "  --noise C          encoder count jitter, counts peak-to-peak (default 0)\n"
            "  --backlash MM      actuator backlash (default 0)\n"
            "  --deadband F       static-friction deadband, fraction of full duty (default 0.08)\n"
            "  --plant-log FILE   write the plant's true output positions and duties as CSV\n"
            "                     (time_us on the controller's clock; ports/sim/plant_log.h)\n"
            "  --plant-log-period US  one line per US of simulated time (default 1000)\n"
            "  --stroke MM        the actuators' travel between their hard stops (default 150)\n"
            "  --start MM         where every actuator starts, mm from its retracted stop (default 75:\n"
            "                     tdcr sim passes the robot file's home_position, the straight pose)\n");
}

static bool parse_double(const char *text, const char *name, double min, double max, double *out)
{
    char *end = NULL;
    errno = 0;
    double v = strtod(text, &end);
    if (errno != 0 || end == text || *end != '\0' || !(v >= min && v <= max)) {
        fprintf(stderr, "tdcr-sim: %s must be a number in [%g, %g], got '%s'\n", name, min, max,
                text);
        return false;
    }
    *out = v;
    return true;
}

/* Every operator message also goes to the sim's log (stdout): on a lossy link the STATUSTEXT
 * naming a cause may never reach the host, and a failed test still wants to know it. */
static void log_event(const event_t *event)
{
    printf("tdcr-sim: t %.3f s: [%u] %s\n", (double)hal_micros() * 1e-6, (unsigned)event->severity,
           event->text);
    fflush(stdout);
}

int main(int argc, char **argv)
{
    static const struct option options[] = {
        {"index", required_argument, NULL, 'i'},     {"actuators", required_argument, NULL, 'a'},
        {"port", required_argument, NULL, 'p'},      {"time-scale", required_argument, NULL, 't'},
        {"seed", required_argument, NULL, 's'},      {"flash", required_argument, NULL, 'f'},
        {"counts-per-mm", required_argument, NULL, 'c'}, {"noise", required_argument, NULL, 'n'},
        {"backlash", required_argument, NULL, 'b'},  {"deadband", required_argument, NULL, 'd'},
        {"can", required_argument, NULL, 'C'},       {"help", no_argument, NULL, 'h'},
        {"plant-log", required_argument, NULL, 'L'}, {"plant-log-period", required_argument, NULL, 'P'},
        {"stroke", required_argument, NULL, 'S'},    {"start", required_argument, NULL, 'H'},
        {NULL, 0, NULL, 0},
    };
    sim_options_t sim = {.controller_index = 0, .udp_port = 0, .time_scale = 1.0, .flash_path = NULL,
                         .can_bus = NULL, .plant_log = NULL, .plant_log_period_us = 1000};
    double log_period = 1000;
    plant_config_t plant = plant_default_config();
    double index = 0, actuators = 3, port = 0, seed = 1;
    int opt;
    while ((opt = getopt_long(argc, argv, "", options, NULL)) != -1) {
        bool ok = true;
        switch (opt) {
        case 'i': ok = parse_double(optarg, "--index", 0, 74, &index); break;
        case 'a': ok = parse_double(optarg, "--actuators", 3, 6, &actuators); break;
        case 'p': ok = parse_double(optarg, "--port", 1, 65535, &port); break;
        case 't': ok = parse_double(optarg, "--time-scale", 0.01, 1000, &sim.time_scale); break;
        case 's': ok = parse_double(optarg, "--seed", 0, 4294967295.0, &seed); break;
        case 'f': sim.flash_path = optarg; break;
        case 'C': sim.can_bus = optarg; break;
        case 'c': ok = parse_double(optarg, "--counts-per-mm", 0.1, 10000, &plant.counts_per_mm); break;
        case 'n': ok = parse_double(optarg, "--noise", 0, 100, &plant.noise_counts); break;
        case 'b': ok = parse_double(optarg, "--backlash", 0, 10, &plant.backlash_mm); break;
        case 'd': ok = parse_double(optarg, "--deadband", 0, 0.9, &plant.deadband); break;
        case 'L': sim.plant_log = optarg; break;
        case 'P': ok = parse_double(optarg, "--plant-log-period", 100, 1000000, &log_period); break;
        case 'S': ok = parse_double(optarg, "--stroke", 1, 1000, &plant.stroke_mm); break;
        case 'H': ok = parse_double(optarg, "--start", 0, 1000, &plant.start_mm); break;
        case 'h': usage(stdout); return 0;
        default: usage(stderr); return 2;
        }
        if (!ok) {
            return 2;
        }
    }
    if ((port == 0) == (sim.can_bus == NULL) || (actuators != 3 && actuators != 6)) {
        fprintf(stderr, "tdcr-sim: %s\n", (actuators != 3 && actuators != 6)
                                               ? "--actuators must be 3 or 6"
                                               : "give one of --port and --can");
        usage(stderr);
        return 2;
    }
    if (plant.start_mm > plant.stroke_mm) {
        fprintf(stderr, "tdcr-sim: --start %g mm lies beyond the --stroke of %g mm\n", plant.start_mm,
                plant.stroke_mm);
        return 2;
    }
    sim.controller_index = (unsigned)index;
    sim.udp_port = (uint16_t)port;
    sim.actuators = (unsigned)actuators;
    sim.plant_log_period_us = (uint32_t)log_period;
    if (!sim_board_open(&sim, &plant, (uint64_t)seed)) {
        return 1;
    }
    sim_board_set_argv(argv);
    events_set_observer(log_event);
    signal(SIGTERM, on_signal);
    signal(SIGINT, on_signal);

    /* The board's wiring, as the command line says: which controller it is and how many
     * actuators it drives. Identity assigned by the host (segment index) stays in flash. */
    const app_param_override_t overrides[] = {
        {"CTRL_INDEX", (float)index},
        {"ACT_COUNT", (float)actuators},
    };
    const app_options_t app_options = {overrides, sizeof overrides / sizeof overrides[0]};
    app_init(&app_options);
    int can_node = params_get_int(P_CAN_NODE_ID);
    sim_board_can_start((uint8_t)(can_node == PARAM_CAN_NODE_UNASSIGNED ? CAN_NODE_UNASSIGNED : can_node));
    while (!stop_requested) {
        /* The socket and the wall clock are touched twice per simulated millisecond, not per
         * step (per-step syscalls would cost a quarter of a core per controller at real time):
         * before the slice, to take in what arrived while it slept, and after it, so what the
         * slice said leaves when it was said, as from a UART. Held to the next slice, every
         * reply would come a millisecond late, and the host's TIMESYNC fit, which assumes both
         * legs of a round trip take as long, would put this clock half a millisecond early. */
        service_link();
        for (unsigned step = 0; step < SIM_STEPS_PER_SLICE; step++) {
            app_poll();
            sim_board_advance(SIM_STEP_US);
        }
        service_link();
        sim_board_pace();
    }
    sim_board_close();
    return 0;
}

#endif /* PIO_UNIT_TESTING */
