"""tdcr offline native platform: host gcc, no packages to fetch."""

from platformio.public import PlatformBase


class NativePlatform(PlatformBase):
    pass
