/* The MAVLink signing key in a flash page of its own (hal page 2), apart from the parameters, so a
 * parameter reset or erase never touches it; with a log of the newest signing timestamp. */
#ifndef TDCR_CORE_KEY_STORE_H
#define TDCR_CORE_KEY_STORE_H

#include <stdbool.h>
#include <stdint.h>

/*
 * Page KEY_STORE_PAGE holds:
 *   offset 0   record  magic 'TDCK', version, flags (keyed), key[32], timestamp (48 bit), CRC-32
 *   offset 64  log     8-byte entries { timestamp low 32, high 16, check 16 }, appended in order
 * A write of the record erases the page. The log lets the newest signing timestamp reach flash
 * with one 8-byte program (no erase: NOR programming only clears bits) so that a frame recorded
 * before a power cycle cannot be replayed after it; only when the log is full is the page erased
 * and rewritten. A torn log entry fails its check and is skipped.
 * One page, not two copies like the parameters: the stm32f4 port has one 16 KiB sector left
 * (sector 3). A power cut between the erase and the record's write of a key change leaves the
 * board without a key (it says so at boot); docs/signing.md.
 */
#define KEY_STORE_PAGE 2u
#define KEY_STORE_MAGIC 0x4B434454u  /* "TDCK" little-endian */
#define KEY_STORE_VERSION 1u
#define KEY_STORE_KEY_BYTES 32u
#define KEY_STORE_LOG_OFFSET 64u

typedef enum {
    KEY_STORE_LOADED = 0,       /* a valid record (keyed or not)                               */
    KEY_STORE_BLANK,            /* never written: no key                                        */
    KEY_STORE_CORRUPT,          /* written but invalid: the key is lost                         */
    KEY_STORE_UNAVAILABLE,      /* the board has no third flash page                            */
} key_store_status_t;

typedef struct {
    bool keyed;
    uint8_t key[KEY_STORE_KEY_BYTES];
    uint64_t timestamp;         /* newest signing timestamp saved (10 us since 2015-01-01)      */
} key_store_contents_t;

/* Read the record and the newest logged timestamp into *out (zeros unless LOADED). */
key_store_status_t key_store_load(key_store_contents_t *out);

/* Erase the page and write *c as the new record; false if writing or verifying failed. */
bool key_store_write(const key_store_contents_t *c);

/* Log a newer timestamp (c->timestamp) after the record; rewrites the page when the log is full.
 * c is the record now in force (for that rewrite). */
bool key_store_log_timestamp(const key_store_contents_t *c);

/* Erase the page: no key, no timestamp (a factory wipe). */
bool key_store_erase(void);

#endif /* TDCR_CORE_KEY_STORE_H */
