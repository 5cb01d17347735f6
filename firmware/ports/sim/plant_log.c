/* The sim's ground truth for tests: the plant's true output positions, as CSV lines. */
#include "ports/sim/plant_log.h"

#include <stdio.h>

#define FLUSH_EVERY_US 20000u

static struct {
    FILE *file;
    unsigned channels;
    uint32_t period_us;
    uint64_t next_us, next_flush_us;
    char buffer[65536];
} log_state;

bool plant_log_open(const char *path, unsigned channels, uint32_t period_us)
{
    log_state.file = fopen(path, "w");
    if (log_state.file == NULL) {
        return false;
    }
    setvbuf(log_state.file, log_state.buffer, _IOFBF, sizeof log_state.buffer);
    log_state.channels = channels > HAL_MAX_CHANNELS ? HAL_MAX_CHANNELS : channels;
    log_state.period_us = period_us > 0 ? period_us : 1;
    log_state.next_us = 0;
    log_state.next_flush_us = 0;
    fprintf(log_state.file, "# tdcr-sim plant log: controller time us, true output position mm "
                            "per channel (from the retracted stop), plant duty per channel\n");
    fprintf(log_state.file, "time_us");
    for (unsigned i = 0; i < log_state.channels; i++) {
        fprintf(log_state.file, ",out%u_mm", i);
    }
    for (unsigned i = 0; i < log_state.channels; i++) {
        fprintf(log_state.file, ",duty%u", i);
    }
    fprintf(log_state.file, "\n");
    fflush(log_state.file);
    return true;
}

void plant_log_sample(const plant_t *plant, uint64_t now_us)
{
    if (log_state.file == NULL || now_us < log_state.next_us) {
        return;
    }
    log_state.next_us = now_us + log_state.period_us;
    fprintf(log_state.file, "%llu", (unsigned long long)now_us);
    for (unsigned i = 0; i < log_state.channels; i++) {
        fprintf(log_state.file, ",%.4f", plant->act[i].output_mm);
    }
    for (unsigned i = 0; i < log_state.channels; i++) {
        fprintf(log_state.file, ",%.4f", plant->act[i].duty);
    }
    fputc('\n', log_state.file);
    if (now_us >= log_state.next_flush_us) {
        fflush(log_state.file);
        log_state.next_flush_us = now_us + FLUSH_EVERY_US;
    }
}

void plant_log_close(void)
{
    if (log_state.file != NULL) {
        fclose(log_state.file);
        log_state.file = NULL;
    }
}
