"""Terminal keys for jogging: bytes to key names (arrows, page up/down as escape sequences), read on a thread.

A terminal sends an arrow as ESC [ A (or ESC O A in application-cursor mode), page up as ESC [ 5 ~,
and ESC alone as one byte: the same first byte. A sequence arrives in one write from the
terminal, so the decoder waits ESCAPE_TIMEOUT for the rest of it before it calls an ESC a key:
a lone ESC is reported that much later, and an arrow is never mistaken for one (a split sequence
whose rest never comes is dropped as "unknown", never reported as ESC).
"""

from __future__ import annotations

import codecs
import os
import select
import threading
import time
from typing import Callable

ESCAPE_TIMEOUT = 0.1  # s: vim's ttimeoutlen is 100 ms too
_CSI_FINAL = {"A": "up", "B": "down", "C": "right", "D": "left", "H": "home", "F": "end"}
_CSI_TILDE = {"1": "home", "7": "home", "4": "end", "8": "end", "2": "insert", "3": "delete",
              "5": "pageup", "6": "pagedown"}
_CONTROL = {"\r": "enter", "\n": "enter", "\t": "tab", "\x7f": "backspace", "\x08": "backspace"}


class KeyDecoder:
    """Incremental decoder: feed it bytes as they arrive, collect key names."""

    def __init__(self, escape_timeout: float = ESCAPE_TIMEOUT):
        self.escape_timeout = escape_timeout
        self._text = codecs.getincrementaldecoder("utf-8")("replace")
        self._pending = ""  # an escape sequence not yet complete
        self._since = 0.0  # when its ESC arrived

    def feed(self, data: bytes, now: float | None = None) -> list[str]:
        now = time.monotonic() if now is None else now
        keys: list[str] = []
        text = self._text.decode(data)
        for char in text:
            if self._pending == "\x1b" and char == "\x1b":
                keys.append("esc")  # ESC ESC: the first was a lone ESC; the second may start a sequence
                self._since = now
                continue
            if self._pending:
                self._pending += char
                done = self._finish(self._pending)
                if done is not None:
                    keys.extend(done)
                    self._pending = ""
                continue
            if char == "\x1b":
                self._pending, self._since = char, now
            else:
                keys.append(_CONTROL.get(char, char))
        return keys

    def _finish(self, seq: str) -> list[str] | None:
        """Keys for a pending sequence, or None while it may still grow."""
        second = seq[1]
        if second == "[":
            if len(seq) < 3:
                return None
            final = seq[-1]
            if "\x40" <= final <= "\x7e" and len(seq) > 2:
                params = seq[2:-1]
                if final == "~":
                    return [_CSI_TILDE.get(params.split(";")[0], "unknown")]
                return [_CSI_FINAL.get(final, "unknown")]
            if len(seq) > 16:
                return ["unknown"]  # not a sequence any terminal sends
            return None
        if second == "O":
            if len(seq) < 3:
                return None
            return [_CSI_FINAL.get(seq[2], "unknown")]
        return ["alt-" + second]  # Alt+key sends ESC key: not a quit

    def flush(self, now: float | None = None) -> list[str]:
        """Keys that time has settled: a lone ESC once ESCAPE_TIMEOUT passed without more."""
        now = time.monotonic() if now is None else now
        if self._pending and now - self._since >= self.escape_timeout:
            lone = self._pending == "\x1b"
            self._pending = ""
            return ["esc"] if lone else ["unknown"]
        return []

    def deadline(self) -> float | None:
        """When flush() may next report something, or None."""
        return self._since + self.escape_timeout if self._pending else None


class TerminalKeys:
    """Reads keys from a file descriptor on its own thread and hands each to `on_key`; cbreak mode
    (keys as typed, no echo; Ctrl-C still interrupts) while open on a terminal. "eof" when the input
    closes. `on_idle` is called at least every `idle` s (the screen redraws from it)."""

    def __init__(self, fd: int, on_key: Callable[[str], None], on_idle: Callable[[], None] | None = None,
                 idle: float = 0.05, escape_timeout: float = ESCAPE_TIMEOUT):
        self.fd = fd
        self.on_key = on_key
        self.on_idle = on_idle
        self.idle = idle
        self.decoder = KeyDecoder(escape_timeout)
        self._saved = None
        self._stop = threading.Event()
        self._thread: threading.Thread | None = None
        self.error: BaseException | None = None
        if os.isatty(fd):
            import termios
            import tty
            self._saved = termios.tcgetattr(fd)
            tty.setcbreak(fd)

    def start(self) -> "TerminalKeys":
        self._thread = threading.Thread(target=self._run, name="jog-keys", daemon=True)
        self._thread.start()
        return self

    def _run(self) -> None:
        try:
            while not self._stop.is_set():
                deadline = self.decoder.deadline()
                wait = self.idle if deadline is None else max(0.0, min(self.idle, deadline - time.monotonic()))
                ready = select.select([self.fd], [], [], wait)[0]
                keys: list[str] = []
                if ready:
                    chunk = os.read(self.fd, 256)
                    if not chunk:
                        keys = self.decoder.flush(float("inf")) + ["eof"]
                        for key in keys:
                            self.on_key(key)
                        return
                    keys = self.decoder.feed(chunk)
                keys += self.decoder.flush()
                for key in keys:
                    self.on_key(key)
                if self.on_idle is not None:
                    self.on_idle()
        except BaseException as exc:  # the jog sees it and stops
            self.error = exc
            self.on_key("eof")

    def close(self) -> None:
        self._stop.set()
        if self._thread is not None and self._thread is not threading.current_thread():
            self._thread.join(timeout=1.0)
        if self._saved is not None:
            import termios
            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
            self._saved = None
