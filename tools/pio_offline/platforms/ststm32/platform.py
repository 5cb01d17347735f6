"""tdcr offline ststm32 platform: the system arm-none-eabi toolchain, no packages to fetch."""

from platformio.public import PlatformBase


class Ststm32Platform(PlatformBase):
    pass
