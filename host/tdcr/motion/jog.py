"""Interactive jog: keys move the tip target in steps; a stream follows it and a text screen shows the state.

Works on a terminal (cbreak mode, screen redrawn in place) and on a pipe or pty (frames printed
when they change), so tests can drive it by writing keys to its input.
"""

from __future__ import annotations

import os
import select
import time
from typing import Callable, TextIO

import numpy as np

from tdcr import protocol
from tdcr.errors import MotionError
from tdcr.motion.model import KinematicModel
from tdcr.motion.streamer import Feed, Progress
from tdcr.motion.trajectory import Trajectory, joint_move, line_move

KEYS = {  # key -> unit direction of the tip target
    "d": (1, 0, 0), "a": (-1, 0, 0),
    "w": (0, 1, 0), "s": (0, -1, 0),
    "r": (0, 0, 1), "f": (0, 0, -1),
}
HELP = "keys: a/d -x/+x  s/w -y/+y  f/r -z/+z  +/- step x2 / /2  0 straight  q quit"
MIN_STEP, MAX_STEP = 0.0005, 0.05  # m
MESSAGES_SHOWN = 3


class KeyReader:
    """Non-blocking single-key input from a file descriptor; cbreak mode while open on a terminal."""

    def __init__(self, fd: int):
        self.fd = fd
        self.eof = False
        self._saved = None
        if os.isatty(fd):
            import termios
            import tty
            self._saved = termios.tcgetattr(fd)
            tty.setcbreak(fd)

    def read(self) -> str:
        """Every key typed since the last call ('' if none)."""
        keys = ""
        while not self.eof and select.select([self.fd], [], [], 0)[0]:
            chunk = os.read(self.fd, 64)
            if not chunk:
                self.eof = True  # the input closed: as good as 'q'
                break
            keys += chunk.decode("utf-8", "replace")
        return keys

    def close(self) -> None:
        if self._saved is not None:
            import termios
            termios.tcsetattr(self.fd, termios.TCSADRAIN, self._saved)
            self._saved = None


class JogFeed(Feed):
    """The setpoint feed of a jog session: holds still, or runs the move to the newest target."""

    def __init__(self, model: KinematicModel, start_cables: np.ndarray, keys: KeyReader, out: TextIO,
                 status: Callable[[], list[str]], speed_scale: float = 1.0, step: float = 0.005,
                 refresh_s: float = 0.2):
        self.model = model
        self.keys = keys
        self.out = out
        self.status = status  # lines describing the controllers (state, faults)
        self.speed_scale = speed_scale
        self.step = step
        self.refresh_s = refresh_s
        self.commanded = np.asarray(start_cables, dtype=float)  # end of the newest move
        self.target_tip = model.tip_from_cables(self.commanded)
        self.target_cables = self.commanded.copy()
        # Solve once before streaming starts: the first solve builds the IK seed table, which
        # would otherwise stall the setpoint stream at the first key press.
        model.solve(self.target_tip, near_cables=self.commanded)
        self.messages = ["ready"]
        self.quit = False
        self._move: Trajectory | None = None
        self._move_start = 0.0
        self._measured: np.ndarray | None = None
        self._last_frame = ""
        self._last_draw = 0.0
        self._tty = hasattr(out, "isatty") and out.isatty()

    # -- feed --------------------------------------------------------------------------------
    def sample(self, robot_time: float):
        if self._move is not None and robot_time - self._move_start >= self._move.duration:
            self.commanded = self._move.end
            self._move = None
        if self._move is None and not np.allclose(self.target_cables, self.commanded, atol=1e-7):
            self._start_move(robot_time)
        if self._move is None:
            return self.commanded, np.zeros_like(self.commanded)
        return self._move.sample(robot_time - self._move_start)

    def _start_move(self, robot_time: float) -> None:
        try:
            self._move = line_move(self.model, self.commanded, self.target_tip, self.speed_scale)
        except MotionError:
            # The straight line leaves the workspace although the target is inside: go in joint space.
            self._move = joint_move(self.model, self.commanded, self.target_cables, self.speed_scale)
        self._move_start = robot_time

    def done(self, robot_now: float, measured):
        self._measured = measured
        for key in self.keys.read():
            self.handle_key(key)
        if self.keys.eof:
            self.quit = True
        self.draw()
        return self.quit

    def progress(self, robot_time, lengths, measured):
        return Progress(0.0, robot_time, lengths, measured, self.target_tip)

    # -- keys --------------------------------------------------------------------------------
    def handle_key(self, key: str) -> None:
        if key in ("q", "Q", "\x1b"):
            self.quit = True
            self.say("quit")
        elif key == "+":
            self.step = min(self.step * 2, MAX_STEP)
            self.say(f"step {self.step * 1000:.1f} mm")
        elif key == "-":
            self.step = max(self.step / 2, MIN_STEP)
            self.say(f"step {self.step * 1000:.1f} mm")
        elif key == "0":
            self.set_target(self.model.tip_from_cables(self.model.home_cables()))
        elif key in KEYS:
            self.set_target(self.target_tip + self.step * np.array(KEYS[key], dtype=float))

    def set_target(self, tip: np.ndarray) -> None:
        """Aim at tip, or at its nearest reachable point when that is less than half a step away (a
        2-DOF segment reaches only a curved surface, so most x/y steps land just off it)."""
        outcome = self.model.solve(tip, near_cables=self.target_cables)
        if not outcome.reachable and outcome.error >= 0.5 * self.step:
            self.say("unreachable: " + outcome.reason(tip))
            return
        self.target_tip = outcome.position
        self.target_cables = outcome.cables
        if outcome.reachable:
            self.say("moving to target")
        else:
            self.say(f"moving to the nearest reachable point, {outcome.error * 1000:.1f} mm from the step's target")

    def say(self, message: str) -> None:
        self.messages.append(message)
        del self.messages[:-MESSAGES_SHOWN]

    # -- screen ------------------------------------------------------------------------------
    def frame(self) -> str:
        measured_tip = None
        if self._measured is not None:
            try:
                measured_tip = self.model.tip_from_cables(self._measured)
            except MotionError:
                measured_tip = None

        def xyz(p):
            return "   --" if p is None else "  ".join(f"{a} {round(v, 4) + 0.0:+.4f}" for a, v in zip("xyz", p))

        lines = [
            "tdcr jog   " + HELP,
            f"step {self.step * 1000:.1f} mm   speed {self.speed_scale:.0%}",
            f"target    {xyz(self.target_tip)} m",
            f"measured  {xyz(measured_tip)} m",
            "cables    " + ("--" if self._measured is None else
                            " ".join(f"{v * 1000:.2f}" for v in self._measured)) + " mm",
            *self.status(),
            *(f"> {message}" for message in self.messages),
        ]
        return "\n".join(lines)

    def draw(self, force: bool = False) -> None:
        now = time.monotonic()
        if not force and now - self._last_draw < self.refresh_s:
            return
        frame = self.frame()
        if frame == self._last_frame and not force:
            return
        self._last_draw, self._last_frame = now, frame
        if self._tty:
            self.out.write("\x1b[H\x1b[2J" + frame + "\n")
        else:
            self.out.write(frame + "\n\n")
        self.out.flush()


def controller_lines(link) -> list[str]:
    """One line per controller: name, state and fault names (for the jog screen and status)."""
    from tdcr.link import state_name
    lines = []
    for controller in link.controllers:
        flags = link.fault_flags(controller)
        faults = ", ".join(protocol.fault_names(flags)) or "none"
        lines.append(f"{controller.name}: {state_name(link.state(controller))}   faults: {faults}")
    return lines
