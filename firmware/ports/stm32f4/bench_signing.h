/* make bench only: the signing cost measurement of the QEMU bench image (bench_signing.c). */
#ifndef TDCR_STM32F4_BENCH_SIGNING_H
#define TDCR_STM32F4_BENCH_SIGNING_H

/* Time receiving and sending signed against unsigned setpoint frames; posts STATUSTEXT lines. */
void bench_signing_run(void);

#endif /* TDCR_STM32F4_BENCH_SIGNING_H */
