/* MAVLink 2 message signing: the key, the check of incoming signatures with the spec's replay
 * rules per (link id, system, component) stream, and the timestamp our own signed frames carry. */
#ifndef TDCR_CORE_SIGNING_H
#define TDCR_CORE_SIGNING_H

#include <stdbool.h>
#include <stdint.h>

#include "core/key_store.h"
#include "core/transport.h"

/*
 * Timestamps are the spec's: 48 bits of 10 us units since 2015-01-01 00:00 UTC, in the signature
 * of every signed frame. A stream's frame is accepted only when its timestamp is above the
 * stream's last one (a replay is not). A stream not yet seen is accepted only when its timestamp
 * is at most SIGNING_NEW_STREAM_WINDOW below the newest timestamp known (the spec's minute) and
 * above new_stream_floor: the timestamp saved in flash before the last power cycle, raised to the
 * last timestamp of any stream evicted from the table, so forgetting a stream (the table holds
 * SIGNING_STREAMS, the oldest goes) or rebooting never re-opens its recorded frames to replay.
 * The board has no wall clock: the newest timestamp known is the saved one, +1 for every frame
 * we sign (mavgen), and any newer timestamp a correctly signed frame carries. (Not the board's
 * clock: the sim's runs faster than real time, and hosts run on wall time.)
 */
#ifndef SIGNING_STREAMS
#define SIGNING_STREAMS 6
#endif
#define SIGNING_NEW_STREAM_WINDOW 6000000ull   /* 60 s in 10 us units                          */
#define SIGNING_PERSIST_STEP 1000000ull        /* save the timestamp every 10 s of its advance  */
#define SIGNING_TIMESTAMP_MAX 0xFFFFFFFFFFFFull

typedef enum {
    SIGNING_NOT_REQUIRED = 0,   /* no key installed: everything is taken, signed or not         */
    SIGNING_VALID,              /* correctly signed, fresh: the stream's timestamp advanced     */
    SIGNING_UNSIGNED,           /* keyed, and the frame carries no signature                   */
    SIGNING_BAD_SIGNATURE,      /* not signed with our key (or the key record is lost)          */
    SIGNING_REPLAY,             /* timestamp not above the stream's last (or the floor)         */
    SIGNING_OLD_TIMESTAMP,      /* a new stream more than a minute behind the newest timestamp  */
} signing_verdict_t;

typedef struct {
    uint64_t last;              /* newest timestamp accepted from this stream                  */
    uint8_t link_id, sysid, compid;
} signing_stream_t;

typedef struct {
    mavlink_signing_t mav;      /* mavgen's state: key, our timestamp, SIGN_OUTGOING once keyed */
    bool keyed;                 /* signed frames are required                                  */
    bool key_lost;              /* the key record is corrupt: nothing verifies until re-keyed   */
    key_store_status_t boot_status;
    uint64_t new_stream_floor;
    uint64_t persisted;         /* newest timestamp saved to flash                              */
    bool persist_failed;        /* said once                                                    */
    bool was_active;            /* the outputs were on at the last signing_service              */
    uint8_t stream_count;
    signing_stream_t streams[SIGNING_STREAMS];
    uint32_t unsigned_refused;  /* state-changing frames refused for lacking a signature        */
    uint32_t signature_refused; /* signed frames refused: replay, old timestamp (bad signatures:
                                   the receiver's tdcr_rx_t.signature_rejects)                  */
    bool frame_verified;        /* the receiver checked the signature of the frame it hands over */
} signing_t;

/* Boot: load the key and saved timestamp from flash; once keyed, our frames are signed. */
void signing_init(signing_t *s);

/* Whether a signed frame's signature was made with our key (false without a key): the receiver's
 * check (tdcr_rx_t.check_signed), so that a signed frame cut short never takes the next one. */
bool signing_signature_matches(const signing_t *s, const mavlink_message_t *msg);

/* What to make of a frame (counts nothing: the dispatcher decides and counts). signature_ok is
 * the receiver's signing_signature_matches for this frame; a signed frame that is fresh for its
 * stream then advances the stream. */
signing_verdict_t signing_check(signing_t *s, const mavlink_message_t *msg, bool signature_ok);

/* Main loop: save the newest timestamp when it moved on by SIGNING_PERSIST_STEP, or at all after
 * the outputs went off, while they are off. */
void signing_service(signing_t *s, bool outputs_active);

/* Save the newest timestamp now (outputs off only: flash): before a signed state-changing
 * message is acted on, so that it cannot be replayed after a power cycle. */
void signing_persist(signing_t *s);

/* SETUP_SIGNING: install key (all zeros = remove, unsigned frames taken again), our timestamp at
 * least initial_timestamp. Saved to flash first; false (nothing changed) if that failed. */
bool signing_setup(signing_t *s, const uint8_t key[KEY_STORE_KEY_BYTES], uint64_t initial_timestamp);

/* Factory wipe: key and saved timestamp gone (flash and RAM). False if the erase failed. */
bool signing_wipe(signing_t *s);

/* A verdict in a few words, for STATUSTEXT. */
const char *signing_verdict_text(signing_verdict_t v);

#endif /* TDCR_CORE_SIGNING_H */
