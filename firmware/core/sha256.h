/* SHA-256 (FIPS 180-4) under the API mavgen's headers expect (HAVE_MAVLINK_SHA256), so the
 * generated signing code uses this one implementation; the whole digest for tests. */
#ifndef TDCR_CORE_SHA256_H
#define TDCR_CORE_SHA256_H

#include <stdint.h>

/* Tells mavlink_helpers.h not to compile its own copy (mavlink_sha256.h). */
#define HAVE_MAVLINK_SHA256 1

#define SHA256_DIGEST_BYTES 32

typedef struct {
    uint32_t state[8];
    uint8_t block[64];           /* bytes of the block not yet compressed                   */
    uint32_t block_len;
    uint64_t total;              /* bytes hashed so far                                      */
} mavlink_sha256_ctx;

void mavlink_sha256_init(mavlink_sha256_ctx *ctx);
void mavlink_sha256_update(mavlink_sha256_ctx *ctx, const void *data, uint32_t len);
/* The full digest (big-endian words, as FIPS 180-4 writes it); ctx is spent afterwards. */
void sha256_final(mavlink_sha256_ctx *ctx, uint8_t digest[SHA256_DIGEST_BYTES]);
/* The first 48 bits of the digest: what a MAVLink 2 signature carries. */
void mavlink_sha256_final_48(mavlink_sha256_ctx *ctx, uint8_t result[6]);

#endif /* TDCR_CORE_SHA256_H */
