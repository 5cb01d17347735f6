"""Headless Debian chromium driven by selenium through chromium-driver, for the dashboard's tests and benchmark.

No browser or driver is downloaded: selenium is given Debian's binaries, so it never starts its
driver manager. The flags are those this machine's closed network needs (background networking
off, or chromium's own connections are refused) plus software WebGL for the 3D view.
"""

from __future__ import annotations

import io
import pathlib
import shutil
import subprocess
import tempfile

CHROMIUM = pathlib.Path("/usr/bin/chromium")
CHROMEDRIVER = pathlib.Path("/usr/bin/chromedriver")
APT_LINE = "apt-get install -y chromium chromium-driver"
FLAGS = ["--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--enable-unsafe-swiftshader", "--disable-extensions", "--mute-audio"]


def missing() -> str:
    """'' when chromium and chromium-driver are installed, else what to run."""
    absent = [str(p) for p in (CHROMIUM, CHROMEDRIVER) if not p.is_file()]
    if absent:
        return f"{', '.join(absent)} missing: run as root `{APT_LINE}` (or `make deps`)"
    return ""


class Browser:
    """One headless chromium with a fresh profile; quit() removes the profile."""

    def __init__(self, width: int = 1400, height: int = 900):
        problem = missing()
        if problem:
            raise RuntimeError(problem)
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
        self.profile = tempfile.mkdtemp(prefix="tdcr-chromium-")
        options = webdriver.ChromeOptions()
        options.binary_location = str(CHROMIUM)
        for flag in FLAGS + [f"--user-data-dir={self.profile}", f"--window-size={width},{height}"]:
            options.add_argument(flag)
        options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
        try:
            self.driver = webdriver.Chrome(service=Service(str(CHROMEDRIVER), log_output=subprocess.DEVNULL),
                                           options=options)
        except BaseException:
            shutil.rmtree(self.profile, ignore_errors=True)
            raise
        self.console: list[dict] = []

    def logs(self) -> list[dict]:
        """Every console entry so far (chromedriver hands each out once; kept here)."""
        self.console += self.driver.get_log("browser")
        return self.console

    def errors(self) -> list[dict]:
        return [entry for entry in self.logs() if entry["level"] == "SEVERE"]

    def pixels(self, element_id: str):
        """The element as it is on screen now: an (h, w, 3) uint8 array from a screenshot."""
        import numpy as np
        from PIL import Image
        from selenium.webdriver.common.by import By
        png = self.driver.find_element(By.ID, element_id).screenshot_as_png
        return np.asarray(Image.open(io.BytesIO(png)).convert("RGB"))

    def quit(self) -> None:
        try:
            self.driver.quit()
        finally:
            shutil.rmtree(self.profile, ignore_errors=True)

    def __enter__(self) -> "Browser":
        return self

    def __exit__(self, *exc) -> None:
        self.quit()


class UiServer:
    """`tdcr ui --no-browser --port 0` in a process of its own; stop() ends it as Ctrl-C would."""

    def __init__(self, *args: str, env: dict | None = None, timeout: float = 60.0):
        import os
        import re
        import sys
        import time
        self.process = subprocess.Popen([sys.executable, "-m", "tdcr", "ui", "--no-browser", "--port", "0", *args],
                                        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                                        env=dict(os.environ if env is None else env))
        deadline = time.monotonic() + timeout
        self.output: list[str] = []
        self.url = ""
        while time.monotonic() < deadline:
            line = self.process.stdout.readline()
            if not line:
                break
            self.output.append(line)
            match = re.search(r"serving (http://\S+)", line)
            if match:
                self.url = match.group(1)
                break
        if not self.url:
            self.process.kill()
            _, err = self.process.communicate(timeout=10)
            raise RuntimeError(f"tdcr ui did not start: {''.join(self.output)}{err}")

    @property
    def pid(self) -> int:
        return self.process.pid

    def stop(self, timeout: float = 15.0) -> tuple[int, str, str]:
        """SIGTERM (handled as Ctrl-C: disarm, close), then the exit code and what it printed."""
        import signal
        if self.process.poll() is None:
            self.process.send_signal(signal.SIGTERM)
        try:
            out, err = self.process.communicate(timeout=timeout)
        except subprocess.TimeoutExpired:
            self.process.kill()
            out, err = self.process.communicate()
        return self.process.returncode, "".join(self.output) + out, err
