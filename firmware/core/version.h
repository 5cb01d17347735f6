/* The firmware's version and the board name it reports (TDCR_SEGMENT_INFO, AUTOPILOT_VERSION). */
#ifndef TDCR_CORE_VERSION_H
#define TDCR_CORE_VERSION_H

#define FIRMWARE_VERSION_MAJOR 0
#define FIRMWARE_VERSION_MINOR 1
#define FIRMWARE_VERSION_PATCH 0

/* Board name reported in TDCR_SEGMENT_INFO.board; each port's build defines its own. */
#ifndef TDCR_BOARD
#define TDCR_BOARD "native"
#endif

/* MAVLink's version word: major, minor, patch, release type (FIRMWARE_VERSION_TYPE). */
#define FIRMWARE_VERSION_WORD                                                           \
    (((uint32_t)FIRMWARE_VERSION_MAJOR << 24) | ((uint32_t)FIRMWARE_VERSION_MINOR << 16) | \
     ((uint32_t)FIRMWARE_VERSION_PATCH << 8) | (uint32_t)FIRMWARE_VERSION_TYPE_DEV)

#endif /* TDCR_CORE_VERSION_H */
