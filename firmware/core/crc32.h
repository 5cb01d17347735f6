/* CRC-32 (IEEE 802.3, reflected 0xEDB88320, as zlib) for the parameter store. */
#ifndef TDCR_CORE_CRC32_H
#define TDCR_CORE_CRC32_H

#include <stddef.h>
#include <stdint.h>

#define CRC32_INIT 0xFFFFFFFFu

/* Continue a CRC over len bytes; start with CRC32_INIT, finish with crc32_final. */
uint32_t crc32_update(uint32_t crc, const void *data, size_t len);

/* Final XOR: crc32_final(crc32_update(CRC32_INIT, "123456789", 9)) == 0xCBF43926. */
uint32_t crc32_final(uint32_t crc);

#endif /* TDCR_CORE_CRC32_H */
