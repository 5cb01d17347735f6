/* The sim's ground truth for tests: the plant's true output positions, written to a file. */
#ifndef TDCR_SIM_PLANT_LOG_H
#define TDCR_SIM_PLANT_LOG_H

#include <stdbool.h>
#include <stdint.h>

#include "ports/sim/plant.h"

/*
 * `tdcr-sim --plant-log PATH`: every period_us of simulated time one CSV line
 *     time_us,out0_mm,...,outN-1_mm,duty0,...,dutyN-1
 * time_us is the controller's own clock (hal_micros, extended: TDCR_CABLE_STATE.time_usec
 * counts the same), outK_mm the plant's output position of channel K (what moves the cable:
 * mm from the retracted hard stop, never what the firmware believes), dutyK the duty the plant
 * is driven with (-1..1; 0 while the driver-enable line is off). A first line starting with '#'
 * says so. Written through a buffer flushed every 20 ms of simulated time and at exit, so a
 * reader sees the plant at most that far behind. host/tdcr/sim.py reads it (read_plant_log).
 */

/* Open (truncate) the log for the first `channels` channels; false with errno set on failure. */
bool plant_log_open(const char *path, unsigned channels, uint32_t period_us);

/* Record the plant at simulated time now_us if a period has passed since the last line. */
void plant_log_sample(const plant_t *plant, uint64_t now_us);

/* Flush and close (at exit, and before a reboot re-executes the program). */
void plant_log_close(void);

#endif /* TDCR_SIM_PLANT_LOG_H */
