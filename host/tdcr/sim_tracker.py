"""The sim's motion tracker: where a sim robot's tip really is, from its plants' true actuator positions and the robot file's [plant] (the hidden geometry, tendon offsets, stretch and tracker frame), with a tracker's noise.

A lab calibrates with a tracker (motion capture, a video in Tracker) that sees the real robot; in
SITL the real robot is the [plant] table (docs/robot.md). The sim controllers log their plants'
true output positions (sim.py, plant_log.h); this module turns them into cable pulls, the pulls
into the tip through the tendon mechanics of the robot the [plant] describes
(calibration.model.predict_tips: slack, stretch, offsets, the real geometry), and the tip into
the tracker's frame, plus Gaussian noise of [plant] tracker_noise per axis. What it never uses is
anything the firmware believes: the encoder counts, the homing, the cable lengths it reports.

Clocks: the tracker's clock is controller 0's (s). Every sim process logs the CLOCK_MONOTONIC
instant of its clock 0 (hal_sim.c), which places the other controllers' logs on it. A tdcr
recording counts its own time from its start: `tdcr calibrate fit --time-offset auto` finds the
offset between the two (calibration/data.py), as it would for a real tracker.

Pulls from positions: a plant's output position x is mm from its retracted end stop, and the sim
robot is assembled straight, every cable just taut plus its hidden offset, where its plants
power up: the robot file's home_position (sim.py passes it as tdcr-sim --start). Moving x toward
the pulling end ("retract", the default: smaller x; "extend": larger) shortens the cable by the
distance moved (docs/robot.md, "Actuator position"), so the pull past home is the same whether
the firmware was homed on the end stops or by `--method current`.
"""

from __future__ import annotations

import csv
import dataclasses
import math
import pathlib
import re

import numpy as np

from tdcr import sim
from tdcr.errors import UsageError
from tdcr.robot import Robot, load_robot

DEFAULT_RATE_HZ = 20.0  # a video tracker's pace; motion capture runs faster
_CLOCK = re.compile(r"clock 0 us at monotonic (-?\d+) ns, time scale ([0-9.eE+-]+)")


@dataclasses.dataclass
class Track:
    """Tracker samples: times on the tracker's clock, the tip and the true pulls behind it."""

    t: np.ndarray  # (M,) s, controller 0's clock
    xyz: np.ndarray  # (M, 3) m, in the tracker's frame (or the robot's base frame)
    pulls: np.ndarray  # (M, actuators) m, the true pulls past home (no noise)

    def write(self, path: str | pathlib.Path, title: str = "") -> None:
        """t,x,y,z CSV in s and m: the form `tdcr calibrate fit --tracker` and `tdcr validate` read."""
        try:
            with open(path, "w", newline="", encoding="utf-8") as handle:
                handle.write(f"# {title or 'tdcr sim tracker'}; t in s on the tracker's clock, x,y,z in m\n")
                writer = csv.writer(handle)
                writer.writerow(["t", "x", "y", "z"])
                for t, p in zip(self.t, self.xyz):
                    writer.writerow([f"{t:.4f}", f"{p[0]:.6f}", f"{p[1]:.6f}", f"{p[2]:.6f}"])
        except OSError as exc:
            raise UsageError(f"{path}: cannot write: {exc}") from None


def clock_start_ns(controller: sim.SimController) -> float:
    """The CLOCK_MONOTONIC instant (ns) of a sim controller's clock 0, from its log (the last
    start there: a reboot re-executes the program, which starts a new clock and plant log)."""
    try:
        text = pathlib.Path(controller.log).read_text(errors="replace")
    except OSError as exc:
        raise sim.SimError(f"cannot read the log of sim controller {controller.index}: {exc}") from None
    found = _CLOCK.findall(text)
    if not found:
        raise sim.SimError(f"{controller.log}: no 'clock 0 us at monotonic' line: is it a tdcr-sim log?")
    return float(found[-1][0])


class SimTracker:
    """The simulated tracker of a running (or stopped, its files kept) sim whose robot has a [plant]."""

    def __init__(self, state: sim.SimState | None = None, robot: Robot | None = None):
        state = state or sim.read_state()
        if state is None:
            raise sim.SimError("no sim was started (`tdcr sim start --robot FILE` with a [plant] table)")
        robot = robot or load_robot(state.robot)
        if robot.plant is None:
            raise UsageError(f"{robot.source}: no [plant] table, so the sim has no hidden truth to track: "
                             f"add one (docs/robot.md) and restart the sim")
        missing = [c.index for c in state.controllers if not c.plant_log]
        if missing:
            raise sim.SimError(f"sim controller(s) {missing} run without a plant log: start the sim again "
                               f"with this robot file (a [plant] turns the logs on)")
        self.state = state
        self.robot = robot
        self.hidden = robot.plant.robot(robot)
        configs = {c.index: c for c in robot.controller_configs()}
        first_tendon = np.cumsum([0] + [seg.tendon_count for seg in robot.segments])
        # Per controller: (global tendon index, pull = sign * x + base) for each channel.
        self._channels: dict[int, list[tuple[int, float, float]]] = {}
        for c in state.controllers:
            config = configs.get(c.index)
            if config is None or tuple(config.segments) != tuple(c.segments):
                raise UsageError(f"{robot.source}: its controllers differ from the running sim's (controller "
                                 f"{c.index} drives segments {list(c.segments)} there): restart the sim with it")
            assembled = robot.actuator.home_position  # m from the retracted stop: where the plants start
            sign, base = ((1.0, -assembled) if config.cable_pull == "extend" else (-1.0, assembled))
            self._channels[c.index] = [(int(first_tendon[seg]) + k, sign, base)
                                       for seg in config.segments for k in range(3)]
        reference = clock_start_ns(state.controllers[0])
        # Controller j's clock (us) = the tracker's (s) * 1e6 + this.
        self._clock_shift_us = {c.index: (reference - clock_start_ns(c)) * state.time_scale / 1e3
                                for c in state.controllers}

    @property
    def noise(self) -> float:
        return self.robot.plant.tracker_noise

    def _logs(self) -> dict[int, sim.PlantLog]:
        logs = {}
        for c in self.state.controllers:
            log = sim.read_plant_log(c.plant_log)
            if len(log.time_us) < 2:
                raise sim.SimError(f"{c.plant_log}: fewer than 2 samples: has the sim run yet?")
            logs[c.index] = log
        return logs

    def span(self, logs: dict[int, sim.PlantLog] | None = None) -> tuple[float, float]:
        """The tracker-clock interval (s) every controller's plant log covers."""
        logs = logs or self._logs()
        starts = [(log.time_us[0] - self._clock_shift_us[i]) / 1e6 for i, log in logs.items()]
        ends = [(log.time_us[-1] - self._clock_shift_us[i]) / 1e6 for i, log in logs.items()]
        return max(starts), min(ends)

    def pulls(self, times: np.ndarray, logs: dict[int, sim.PlantLog] | None = None) -> np.ndarray:
        """True pulls past home (M, actuators), m, at tracker times (s) inside span()."""
        logs = logs or self._logs()
        times = np.asarray(times, dtype=float)
        out = np.full((len(times), self.robot.actuator_count), np.nan)
        for index, log in logs.items():
            local = times * 1e6 + self._clock_shift_us[index]
            for channel, (tendon, sign, base) in enumerate(self._channels[index]):
                x = np.interp(local, log.time_us, log.output_mm[:, channel]) / 1e3
                out[:, tendon] = sign * x + base
        return out

    def tips(self, pulls: np.ndarray, base_frame: bool = False) -> np.ndarray:
        """The real tip (M, 3), m, for true pulls: in the tracker's frame, or the robot's base frame."""
        from tdcr.calibration.model import predict_tips
        robot = self.hidden
        if base_frame:
            robot = dataclasses.replace(robot, calibration=dataclasses.replace(
                robot.calibration, frame_rotation=(0.0, 0.0, 0.0), frame_translation=(0.0, 0.0, 0.0)))
        return predict_tips(robot, pulls)

    def record(self, rate: float = DEFAULT_RATE_HZ, since: float | None = None, seed: int = 1,
               base_frame: bool = False, noise: bool = True) -> Track:
        """Samples at `rate` Hz of the tracker's clock over what the plant logs cover (from `since`
        s on), with the tracker's noise (seeded by seed and the first sample's time, so two
        exports of different motions do not share it)."""
        if not (math.isfinite(rate) and 0 < rate <= 1000):
            raise UsageError(f"--rate {rate}: expected a rate in (0, 1000] Hz")
        logs = self._logs()
        start, end = self.span(logs)
        if since is not None:
            start = max(start, since)
        first = math.ceil(start * rate)
        times = np.arange(first, math.floor(end * rate) + 1) / rate
        if len(times) < 2:
            raise sim.SimError(f"the plant logs cover {start:.2f} .. {end:.2f} s of the tracker's clock: "
                               f"too little to sample at {rate:g} Hz")
        pulls = self.pulls(times, logs)
        xyz = self.tips(pulls, base_frame)
        if noise and self.noise > 0:
            rng = np.random.default_rng([seed, first])
            xyz = xyz + rng.normal(0.0, self.noise, xyz.shape)
        return Track(times, xyz, pulls)

    def now(self, base_frame: bool = False) -> tuple[float, np.ndarray]:
        """(tracker time, tip) of the newest sample every plant log has, without noise: the
        sim's ground truth (the logs trail the sim by at most 20 ms of its time)."""
        logs = self._logs()
        _, end = self.span(logs)
        pulls = self.pulls(np.array([end]), logs)
        return end, self.tips(pulls, base_frame)[0]
