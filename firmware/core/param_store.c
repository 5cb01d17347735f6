/* Parameter persistence: two CRC-checked copies in hal flash pages, newest valid one wins. */
#include "core/param_store.h"

#include <string.h>

#include "core/crc32.h"
#include "core/params.h"
#include "hal/hal.h"

typedef struct {
    uint32_t magic;
    uint16_t version;
    uint16_t entry_size;
    uint32_t length;            /* payload bytes */
    uint32_t sequence;
    uint32_t crc;               /* over the fields above and the payload */
} store_header_t;

typedef struct {
    char name[PARAM_NAME_LEN];  /* NUL-padded, not terminated when 16 long */
    float value;
} store_entry_t;

_Static_assert(sizeof(store_header_t) == 20, "header layout is part of the flash format");
_Static_assert(sizeof(store_entry_t) == 20, "entry layout is part of the flash format");

#define HEADER_CRC_BYTES offsetof(store_header_t, crc)
#define SLOT_COUNT 2

uint32_t param_store_bytes_needed(void)
{
    return (uint32_t)(sizeof(store_header_t) + PARAM_COUNT * sizeof(store_entry_t));
}

static bool store_usable(void)
{
    return hal_flash_page_count() >= SLOT_COUNT &&
           hal_flash_page_size() >= param_store_bytes_needed();
}

/* An erased page (0xFF on real flash, 0x00 in QEMU) is "blank", anything else invalid is bad. */
static bool header_is_blank(const store_header_t *h)
{
    const uint8_t *b = (const uint8_t *)h;
    for (size_t i = 1; i < sizeof *h; i++) {
        if (b[i] != b[0]) {
            return false;
        }
    }
    return b[0] == 0xFF || b[0] == 0x00;
}

typedef enum { SLOT_VALID, SLOT_BLANK, SLOT_BAD } slot_state_t;

static slot_state_t check_slot(uint8_t slot, store_header_t *h)
{
    if (!hal_flash_read(slot, 0, h, sizeof *h)) {
        return SLOT_BAD;
    }
    if (header_is_blank(h)) {
        return SLOT_BLANK;
    }
    if (h->magic != PARAM_STORE_MAGIC || h->version != PARAM_STORE_VERSION ||
        h->entry_size != sizeof(store_entry_t) || h->length % sizeof(store_entry_t) != 0 ||
        h->length > hal_flash_page_size() - sizeof *h) {
        return SLOT_BAD;
    }
    uint32_t crc = crc32_update(CRC32_INIT, h, HEADER_CRC_BYTES);
    for (uint32_t off = 0; off < h->length; off += sizeof(store_entry_t)) {
        store_entry_t e;
        if (!hal_flash_read(slot, (uint32_t)sizeof *h + off, &e, sizeof e)) {
            return SLOT_BAD;
        }
        crc = crc32_update(crc, &e, sizeof e);
    }
    return crc32_final(crc) == h->crc ? SLOT_VALID : SLOT_BAD;
}

/* Sequence a is newer than b (wrap-safe). */
static bool newer(uint32_t a, uint32_t b)
{
    return (int32_t)(a - b) > 0;
}

/* Index of the newest valid slot or -1; fills states/headers for both. */
static int newest_valid(slot_state_t states[SLOT_COUNT], store_header_t headers[SLOT_COUNT])
{
    int best = -1;
    for (uint8_t s = 0; s < SLOT_COUNT; s++) {
        states[s] = check_slot(s, &headers[s]);
        if (states[s] == SLOT_VALID &&
            (best < 0 || newer(headers[s].sequence, headers[best].sequence))) {
            best = s;
        }
    }
    return best;
}

param_store_report_t param_store_load(void)
{
    param_store_report_t report = {0};
    params_reset_defaults(false);
    if (!store_usable()) {
        report.status = PARAM_STORE_UNAVAILABLE;
        return report;
    }
    slot_state_t states[SLOT_COUNT];
    store_header_t headers[SLOT_COUNT];
    int best = newest_valid(states, headers);
    if (best < 0) {
        bool all_blank = states[0] == SLOT_BLANK && states[1] == SLOT_BLANK;
        report.status = all_blank ? PARAM_STORE_BLANK : PARAM_STORE_CORRUPT;
        return report;
    }
    report.status = PARAM_STORE_LOADED;
    report.slot = (uint8_t)best;
    report.sequence = headers[best].sequence;
    report.other_copy_bad = states[1 - best] == SLOT_BAD;
    for (uint32_t off = 0; off < headers[best].length; off += sizeof(store_entry_t)) {
        store_entry_t e;
        hal_flash_read((uint32_t)best, (uint32_t)sizeof(store_header_t) + off, &e, sizeof e);
        int id = params_find(e.name);
        if (id >= 0 && params_set((param_id_t)id, e.value, false) == PARAM_SET_OK) {
            report.entries_applied++;
        } else {
            report.entries_ignored++;
        }
    }
    return report;
}

bool param_store_save(void)
{
    if (!store_usable()) {
        return false;
    }
    slot_state_t states[SLOT_COUNT];
    store_header_t headers[SLOT_COUNT];
    int best = newest_valid(states, headers);
    uint8_t target = best == 0 ? 1 : 0;
    store_header_t h = {
        .magic = PARAM_STORE_MAGIC,
        .version = PARAM_STORE_VERSION,
        .entry_size = sizeof(store_entry_t),
        .length = PARAM_COUNT * sizeof(store_entry_t),
        .sequence = best >= 0 ? headers[best].sequence + 1 : 1,
    };
    if (!hal_flash_erase(target)) {
        return false;
    }
    uint32_t crc = crc32_update(CRC32_INIT, &h, HEADER_CRC_BYTES);
    for (int i = 0; i < PARAM_COUNT; i++) {
        store_entry_t e;
        memset(&e, 0, sizeof e);
        memcpy(e.name, params_def((param_id_t)i)->name,
               strlen(params_def((param_id_t)i)->name));
        e.value = params_get((param_id_t)i);
        crc = crc32_update(crc, &e, sizeof e);
        uint32_t off = (uint32_t)(sizeof h + (uint32_t)i * sizeof e);
        if (!hal_flash_program(target, off, &e, sizeof e)) {
            return false;
        }
    }
    h.crc = crc32_final(crc);
    /* The header goes last: until it is complete this copy is invalid and the old one rules. */
    if (!hal_flash_program(target, 0, &h, sizeof h)) {
        return false;
    }
    store_header_t check;
    return check_slot(target, &check) == SLOT_VALID && check.sequence == h.sequence;
}

bool param_store_erase(void)
{
    if (!store_usable()) {
        return false;
    }
    bool ok = true;
    for (uint8_t s = 0; s < SLOT_COUNT; s++) {
        ok = hal_flash_erase(s) && ok;
    }
    return ok;
}
