"""The web dashboard of `tdcr ui`: backend (the one adapter to the robot), server (aiohttp), static page."""

DEFAULT_PORT = 8470  # the page's TCP port unless --port says otherwise
