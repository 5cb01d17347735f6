/* Signing key persistence: one CRC-checked record in its own hal flash page, and a timestamp log. */
#include "core/key_store.h"

#include <stddef.h>
#include <string.h>

#include "core/crc32.h"
#include "hal/hal.h"

#define FLAG_KEYED 1u

typedef struct {
    uint32_t magic;
    uint16_t version;
    uint16_t flags;
    uint8_t key[KEY_STORE_KEY_BYTES];
    uint32_t timestamp_lo;
    uint32_t timestamp_hi;
    uint32_t crc;               /* over everything before it */
} key_record_t;

typedef struct {
    uint32_t lo;
    uint16_t hi;
    uint16_t check;             /* low half of the CRC-32 of lo and hi, inverted */
} stamp_entry_t;

_Static_assert(sizeof(key_record_t) == 52, "record layout is part of the flash format");
_Static_assert(sizeof(key_record_t) <= KEY_STORE_LOG_OFFSET, "record overlaps the log");
_Static_assert(sizeof(stamp_entry_t) == 8, "log entry layout is part of the flash format");

#define TIMESTAMP_MASK 0xFFFFFFFFFFFFull   /* 48 bits */

/* Index of the first unwritten log entry, found at load (UINT32_MAX: not known yet). */
static uint32_t next_entry = UINT32_MAX;

static bool usable(void)
{
    return hal_flash_page_count() > KEY_STORE_PAGE &&
           hal_flash_page_size() >= KEY_STORE_LOG_OFFSET + 2u * sizeof(stamp_entry_t);
}

static uint32_t log_capacity(void)
{
    return (hal_flash_page_size() - KEY_STORE_LOG_OFFSET) / (uint32_t)sizeof(stamp_entry_t);
}

/* All bytes the erased value (0xFF on real flash, 0x00 on some emulators). */
static bool blank(const void *p, size_t len)
{
    const uint8_t *b = p;
    for (size_t i = 1; i < len; i++) {
        if (b[i] != b[0]) {
            return false;
        }
    }
    return b[0] == 0xFF || b[0] == 0x00;
}

static uint16_t entry_check(uint32_t lo, uint16_t hi)
{
    uint8_t bytes[6] = {(uint8_t)lo, (uint8_t)(lo >> 8), (uint8_t)(lo >> 16), (uint8_t)(lo >> 24),
                        (uint8_t)hi, (uint8_t)(hi >> 8)};
    return (uint16_t)~crc32_final(crc32_update(CRC32_INIT, bytes, sizeof bytes));
}

static uint32_t record_crc(const key_record_t *r)
{
    return crc32_final(crc32_update(CRC32_INIT, r, offsetof(key_record_t, crc)));
}

key_store_status_t key_store_load(key_store_contents_t *out)
{
    memset(out, 0, sizeof *out);
    next_entry = UINT32_MAX;
    if (!usable()) {
        return KEY_STORE_UNAVAILABLE;
    }
    key_record_t r;
    if (!hal_flash_read(KEY_STORE_PAGE, 0, &r, sizeof r)) {
        return KEY_STORE_CORRUPT;
    }
    if (blank(&r, sizeof r)) {
        next_entry = 0;
        return KEY_STORE_BLANK;
    }
    if (r.magic != KEY_STORE_MAGIC || r.version != KEY_STORE_VERSION || record_crc(&r) != r.crc) {
        return KEY_STORE_CORRUPT;
    }
    out->keyed = (r.flags & FLAG_KEYED) != 0;
    memcpy(out->key, r.key, sizeof out->key);
    out->timestamp = ((uint64_t)r.timestamp_hi << 32 | r.timestamp_lo) & TIMESTAMP_MASK;
    uint32_t capacity = log_capacity();
    next_entry = capacity;
    for (uint32_t i = 0; i < capacity; i++) {
        stamp_entry_t e;
        hal_flash_read(KEY_STORE_PAGE, KEY_STORE_LOG_OFFSET + i * (uint32_t)sizeof e, &e, sizeof e);
        if (blank(&e, sizeof e)) {
            next_entry = i;   /* entries are appended in order: the rest is unwritten */
            break;
        }
        if (e.check == entry_check(e.lo, e.hi)) {
            uint64_t t = (uint64_t)e.hi << 32 | e.lo;
            out->timestamp = t > out->timestamp ? t : out->timestamp;
        }
    }
    memset(&r, 0, sizeof r);   /* no copy of the key left on the stack */
    return KEY_STORE_LOADED;
}

bool key_store_write(const key_store_contents_t *c)
{
    next_entry = UINT32_MAX;
    if (!usable() || !hal_flash_erase(KEY_STORE_PAGE)) {
        return false;
    }
    key_record_t r = {
        .magic = KEY_STORE_MAGIC,
        .version = KEY_STORE_VERSION,
        .flags = c->keyed ? FLAG_KEYED : 0u,
        .timestamp_lo = (uint32_t)c->timestamp,
        .timestamp_hi = (uint32_t)((c->timestamp & TIMESTAMP_MASK) >> 32),
    };
    memcpy(r.key, c->key, sizeof r.key);
    r.crc = record_crc(&r);
    bool ok = hal_flash_program(KEY_STORE_PAGE, 0, &r, sizeof r);
    key_record_t check;
    ok = ok && hal_flash_read(KEY_STORE_PAGE, 0, &check, sizeof check) &&
         memcmp(&check, &r, sizeof r) == 0;
    memset(&r, 0, sizeof r);
    memset(&check, 0, sizeof check);
    if (ok) {
        next_entry = 0;
    }
    return ok;
}

bool key_store_log_timestamp(const key_store_contents_t *c)
{
    if (!usable()) {
        return false;
    }
    if (next_entry >= log_capacity()) {
        return key_store_write(c);   /* log full (or state unknown): a fresh page */
    }
    uint64_t t = c->timestamp & TIMESTAMP_MASK;
    stamp_entry_t e = {.lo = (uint32_t)t, .hi = (uint16_t)(t >> 32)};
    e.check = entry_check(e.lo, e.hi);
    uint32_t offset = KEY_STORE_LOG_OFFSET + next_entry * (uint32_t)sizeof e;
    next_entry++;   /* a failed or torn entry is skipped, never written twice */
    return hal_flash_program(KEY_STORE_PAGE, offset, &e, sizeof e);
}

bool key_store_erase(void)
{
    next_entry = 0;
    return usable() && hal_flash_erase(KEY_STORE_PAGE);
}
