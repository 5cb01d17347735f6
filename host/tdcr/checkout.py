"""Where the source checkout is when tdcr runs from one, None when it runs from an installed wheel.

A checkout has what only it can provide: the dialect generator (protocol/), the firmware and its
PlatformIO project (so `tdcr flash` and `tdcr sim start` can build), the parameter table's
sources. An installed wheel carries what it needs of those, generated when it was built
(host/setup.py), and every caller asks here which of the two it has, never assumes.
"""

from __future__ import annotations

import pathlib

PACKAGE = pathlib.Path(__file__).resolve().parent


def root() -> pathlib.Path | None:
    """The checkout this package's source lives in (REPO with REPO/host/tdcr == this package)."""
    candidate = PACKAGE.parents[1]
    if (PACKAGE.parent.name == "host" and (candidate / "protocol" / "tdcr.xml").is_file()
            and (candidate / "platformio.ini").is_file()):
        return candidate
    return None


def packaged(name: str) -> pathlib.Path:
    """A file the wheel's build step generated into the package (tdcr/_generated/NAME)."""
    return PACKAGE / "_generated" / name
