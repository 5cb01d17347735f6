"""Baseline for bench_jog.py: the jog as it was before continuous jogging (commit 0474960), unchanged.

Each key press moved the wanted tip one step; a planner thread planned a line move to it and the
feed streamed that move, stop and go. Kept here only to measure against in the same run.

Original docstring: Interactive jog: keys move the tip target in steps; a stream follows it and a text screen shows the state.

Works on a terminal (cbreak mode, screen redrawn in place) and on a pipe or pty (frames printed
when they change), so tests can drive it by writing keys to its input.
"""

from __future__ import annotations

import os
import select
import time
from concurrent.futures import Future, ThreadPoolExecutor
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
        self.wanted_tip = self.target_tip.copy()  # where the keys point; the planner follows
        # Before streaming starts: the first solve that needs the IK seed table (straight toward
        # +x is on the workspace's boundary: every warm start misses) would build it then.
        model.prepare_ik()
        self.messages = ["ready"]
        self.quit = False
        self._move: Trajectory | None = None
        self._planner = ThreadPoolExecutor(max_workers=1, thread_name_prefix="jog-planner")
        self._planning: Future | None = None  # the next move, being planned
        self._move_start = 0.0
        self._measured: np.ndarray | None = None
        self._last_frame = ""
        self._last_draw = 0.0
        self._tty = hasattr(out, "isatty") and out.isatty()

    # -- feed --------------------------------------------------------------------------------
    # Keys only move `wanted_tip`. Solving IK for it and planning the move (a line takes many IK
    # solves) run on the planner thread, so the streaming loop that calls sample() and done()
    # never waits for them and the setpoints stay on time; meanwhile the robot holds its pose.
    def sample(self, robot_time: float):
        if self._move is not None and robot_time - self._move_start >= self._move.duration:
            self.commanded = self._move.end
            self._move = None
        if self._move is None:
            if self._planning is None and not np.array_equal(self.wanted_tip, self.target_tip):
                self._planning = self._planner.submit(self._plan, self.commanded.copy(),
                                                      self.target_cables.copy(), self.wanted_tip.copy())
            if self._planning is not None and self._planning.done():
                planned, self._planning = self._planning.result(), None
                if planned is not None:
                    self._move = planned
                    self._move_start = robot_time
        if self._move is None:
            return self.commanded, np.zeros_like(self.commanded)
        return self._move.sample(robot_time - self._move_start)

    def _plan(self, start: np.ndarray, near: np.ndarray, tip: np.ndarray) -> Trajectory | None:
        """The move toward tip, or None (and a message) when it is out of reach (planner thread)."""
        outcome = self.model.solve(tip, near_cables=near)
        if not outcome.reachable and outcome.error >= 0.5 * self.step:
            self.say("unreachable: " + outcome.reason(tip))
            self.wanted_tip = self.target_tip  # the next key steps from where the robot goes
            return None
        if outcome.reachable:
            self.say("moving to target")
        else:
            self.say(f"moving to the nearest reachable point, {outcome.error * 1000:.1f} mm from the step's target")
        self.target_tip, self.target_cables = outcome.position, outcome.cables
        if np.array_equal(self.wanted_tip, tip):
            self.wanted_tip = self.target_tip  # aim where the robot can go, not at the unreachable point
        try:
            return line_move(self.model, start, self.target_tip, self.speed_scale)
        except MotionError:
            # The straight line leaves the workspace although the target is inside: go in joint space.
            return joint_move(self.model, start, self.target_cables, self.speed_scale)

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
            self.set_target(self.wanted_tip + self.step * np.array(KEYS[key], dtype=float))

    def set_target(self, tip: np.ndarray) -> None:
        """Aim at tip, or at its nearest reachable point when that is less than half a step away (a
        2-DOF segment reaches only a curved surface, so most x/y steps land just off it)."""
        self.wanted_tip = np.asarray(tip, dtype=float)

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
