/* MAVLink 2 signing: incoming signature and replay checks, our timestamp, the key's lifecycle. */
#include "core/signing.h"

#include <string.h>

#include "core/events.h"

/* The 48-bit timestamp of a signed frame's signature block (bytes 1-6, little-endian). */
static uint64_t timestamp_of(const mavlink_message_t *msg)
{
    uint64_t t = 0;
    for (int i = 6; i >= 1; i--) {
        t = t << 8 | msg->signature[i];
    }
    return t;
}

/* Compare without an early exit, so the time taken says nothing about how many bytes matched. */
static bool same_bytes(const uint8_t *a, const uint8_t *b, unsigned n)
{
    uint8_t diff = 0;
    for (unsigned i = 0; i < n; i++) {
        diff |= (uint8_t)(a[i] ^ b[i]);
    }
    return diff == 0;
}

/* The spec's signature: the first 48 bits of SHA-256(key, header, payload, CRC, link id,
 * timestamp), as mavgen's mavlink_signature_check computes it (the header is the 10 bytes from
 * magic, laid out packed in mavlink_message_t). */
bool signing_signature_matches(const signing_t *s, const mavlink_message_t *msg)
{
    if (!s->keyed || s->key_lost) {
        return false;
    }
    mavlink_sha256_ctx ctx;
    uint8_t expected[6];
    mavlink_sha256_init(&ctx);
    mavlink_sha256_update(&ctx, s->mav.secret_key, sizeof s->mav.secret_key);
    mavlink_sha256_update(&ctx, &msg->magic, MAVLINK_NUM_HEADER_BYTES);
    mavlink_sha256_update(&ctx, _MAV_PAYLOAD(msg), msg->len);
    mavlink_sha256_update(&ctx, msg->ck, 2);
    mavlink_sha256_update(&ctx, msg->signature, 7);
    mavlink_sha256_final_48(&ctx, expected);
    return same_bytes(expected, &msg->signature[7], sizeof expected);
}

static void set_key(signing_t *s, bool keyed, const uint8_t key[KEY_STORE_KEY_BYTES])
{
    s->keyed = keyed;
    memcpy(s->mav.secret_key, key, sizeof s->mav.secret_key);
    s->mav.flags = keyed ? MAVLINK_SIGNING_FLAG_SIGN_OUTGOING : 0u;
    s->mav.link_id = 0;
    mavlink_get_channel_status(MAVLINK_COMM_0)->signing = keyed && !s->key_lost ? &s->mav : NULL;
}

void signing_init(signing_t *s)
{
    memset(s, 0, sizeof *s);
    key_store_contents_t c;
    s->boot_status = key_store_load(&c);
    if (s->boot_status == KEY_STORE_CORRUPT) {
        /* Fail closed: a key we can no longer read still means commands must be signed; nothing
         * verifies until a new key is installed (SETUP_SIGNING needs a signature too, so that
         * is a factory wipe over the local serial link: docs/signing.md). */
        s->key_lost = true;
        set_key(s, true, c.key);
        events_post(EVENT_ERROR, "signing key record corrupt: commands refused");
    } else {
        set_key(s, c.keyed, c.key);
        if (s->boot_status == KEY_STORE_LOADED && c.keyed) {
            events_post(EVENT_INFO, "signing: key installed, unsigned commands refused");
        }
    }
    memset(&c.key, 0, sizeof c.key);
    s->mav.timestamp = c.timestamp;
    s->persisted = c.timestamp;
    s->new_stream_floor = c.timestamp;
}

static signing_stream_t *find_stream(signing_t *s, uint8_t link_id, uint8_t sysid, uint8_t compid)
{
    for (uint8_t i = 0; i < s->stream_count; i++) {
        signing_stream_t *st = &s->streams[i];
        if (st->link_id == link_id && st->sysid == sysid && st->compid == compid) {
            return st;
        }
    }
    return NULL;
}

/* A slot for a new stream: a free one, else the one heard from longest ago, whose last
 * timestamp raises the floor (its recorded frames stay refused after it is forgotten). */
static signing_stream_t *new_stream(signing_t *s)
{
    if (s->stream_count < SIGNING_STREAMS) {
        return &s->streams[s->stream_count++];
    }
    signing_stream_t *oldest = &s->streams[0];
    for (uint8_t i = 1; i < SIGNING_STREAMS; i++) {
        if (s->streams[i].last < oldest->last) {
            oldest = &s->streams[i];
        }
    }
    if (oldest->last > s->new_stream_floor) {
        s->new_stream_floor = oldest->last;
    }
    return oldest;
}

signing_verdict_t signing_check(signing_t *s, const mavlink_message_t *msg, bool signature_ok)
{
    if (!s->keyed) {
        return SIGNING_NOT_REQUIRED;
    }
    if (!(msg->incompat_flags & MAVLINK_IFLAG_SIGNED)) {
        return SIGNING_UNSIGNED;
    }
    if (s->key_lost || !signature_ok) {
        return SIGNING_BAD_SIGNATURE;
    }
    uint64_t t = timestamp_of(msg);
    uint8_t link_id = msg->signature[0];
    signing_stream_t *st = find_stream(s, link_id, msg->sysid, msg->compid);
    if (st != NULL) {
        if (t <= st->last) {
            return SIGNING_REPLAY;
        }
    } else {
        if (t <= s->new_stream_floor) {
            return SIGNING_REPLAY;
        }
        if (t + SIGNING_NEW_STREAM_WINDOW < s->mav.timestamp) {
            return SIGNING_OLD_TIMESTAMP;
        }
        st = new_stream(s);
        st->link_id = link_id;
        st->sysid = msg->sysid;
        st->compid = msg->compid;
    }
    st->last = t;
    if (t > s->mav.timestamp) {
        s->mav.timestamp = t;   /* our next frames go out at least this late */
    }
    return SIGNING_VALID;
}

void signing_persist(signing_t *s)
{
    if (!s->keyed || s->key_lost || s->mav.timestamp <= s->persisted) {
        return;
    }
    key_store_contents_t c = {.keyed = s->keyed, .timestamp = s->mav.timestamp};
    memcpy(c.key, s->mav.secret_key, sizeof c.key);
    bool ok = key_store_log_timestamp(&c);
    memset(c.key, 0, sizeof c.key);
    if (ok) {
        s->persisted = c.timestamp;
    } else if (!s->persist_failed) {
        s->persist_failed = true;
        events_post(EVENT_WARNING, "signing: timestamp not saved (flash)");
    }
}

void signing_service(signing_t *s, bool outputs_active)
{
    bool left_active = s->was_active && !outputs_active;
    s->was_active = outputs_active;
    if (!s->keyed || s->key_lost || outputs_active || s->persist_failed ||
        s->mav.timestamp <= s->persisted) {
        return;   /* flash only while the outputs are off (hal.h) */
    }
    if (left_active || s->mav.timestamp - s->persisted >= SIGNING_PERSIST_STEP) {
        signing_persist(s);
    }
}

bool signing_setup(signing_t *s, const uint8_t key[KEY_STORE_KEY_BYTES], uint64_t initial_timestamp)
{
    static const uint8_t zero[KEY_STORE_KEY_BYTES];
    bool keyed = !same_bytes(key, zero, KEY_STORE_KEY_BYTES);
    uint64_t t = s->mav.timestamp;
    if (initial_timestamp > t && initial_timestamp <= SIGNING_TIMESTAMP_MAX) {
        t = initial_timestamp;
    }
    key_store_contents_t c = {.keyed = keyed, .timestamp = t};
    memcpy(c.key, key, sizeof c.key);
    bool ok = key_store_write(&c);
    memset(c.key, 0, sizeof c.key);
    if (!ok) {
        return false;
    }
    s->key_lost = false;
    set_key(s, keyed, keyed ? key : zero);
    s->mav.timestamp = t;
    s->persisted = t;
    s->persist_failed = false;
    return true;
}

bool signing_wipe(signing_t *s)
{
    static const uint8_t zero[KEY_STORE_KEY_BYTES];
    if (!key_store_erase()) {
        return false;
    }
    s->key_lost = false;
    set_key(s, false, zero);
    s->persisted = 0;
    return true;
}

const char *signing_verdict_text(signing_verdict_t v)
{
    switch (v) {
    case SIGNING_UNSIGNED:
        return "unsigned";
    case SIGNING_BAD_SIGNATURE:
        return "bad signature";
    case SIGNING_REPLAY:
        return "replayed";
    case SIGNING_OLD_TIMESTAMP:
        return "timestamp too old";
    default:
        return "signed";
    }
}
