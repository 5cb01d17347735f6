/* Parameter persistence in two flash pages, so a power cut during a save never loses the last
 * good set. */
#ifndef TDCR_CORE_PARAM_STORE_H
#define TDCR_CORE_PARAM_STORE_H

#include <stdbool.h>
#include <stdint.h>

/*
 * Each of hal flash pages 0 and 1 may hold one copy:
 *   header  magic 'TDCP', version, entry size, payload length, sequence, CRC-32
 *   payload entries { char name[16]; float value; } for every parameter
 * The CRC covers the header fields before it and the payload. Entries are matched by name, so
 * a firmware that adds or drops parameters still reads an older store (new ones default).
 * A save writes the page that does NOT hold the newest valid copy, header last, then verifies
 * it; until the new header is complete the old copy stays the newest valid one.
 */
#define PARAM_STORE_MAGIC 0x50434454u  /* "TDCP" little-endian */
#define PARAM_STORE_VERSION 1u

typedef enum {
    PARAM_STORE_LOADED = 0,     /* a valid copy was applied                                    */
    PARAM_STORE_BLANK,          /* never saved (erased pages): defaults, nothing wrong          */
    PARAM_STORE_CORRUPT,        /* something was written but no copy is valid: defaults, fault  */
    PARAM_STORE_UNAVAILABLE,    /* the board offers fewer than 2 pages or pages too small       */
} param_store_status_t;

typedef struct {
    param_store_status_t status;
    uint8_t slot;               /* page the values came from (LOADED)                          */
    uint32_t sequence;          /* its save counter                                             */
    uint16_t entries_applied;
    uint16_t entries_ignored;   /* unknown names or values now out of range: kept at default    */
    bool other_copy_bad;        /* the other page held something invalid (e.g. cut save)        */
} param_store_report_t;

/* Reset every parameter to its default, then apply the newest valid copy if there is one. */
param_store_report_t param_store_load(void);

/* Write the current values as a new copy; false if writing or verifying failed. */
bool param_store_save(void);

/* Erase both pages (the next boot is BLANK, with defaults). */
bool param_store_erase(void);

/* Bytes one copy needs with the current table (the page must be at least this large). */
uint32_t param_store_bytes_needed(void);

#endif /* TDCR_CORE_PARAM_STORE_H */
