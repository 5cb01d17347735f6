"""Streams a trajectory to every controller as timed setpoints on its own clock; stops safely on trouble.

Rate and lead time are on the robot's clock (the controllers' clocks): setpoints 1/rate apart,
each due `lead` after it is sent. With scale = the controllers' clock rate (1 for hardware, N
for a sim N times faster than real time), setpoint k is due at host time h_k = h_0 + k / (rate
* scale), carries the trajectory at robot time k / rate, is stamped with h_k mapped to each
controller's clock, and is sent lead / scale host seconds early. So every controller reaches
point k at the same instant, and host jitter below the lead never reaches the actuators
(design.md section 3, like Klipper). The spacing on the robot's clock stays the same at any
time scale.

The lead of a planned motion is as long as the controllers' setpoint queues allow (auto_lead):
a host that stalls for a moment (a GC pause, a busy laptop: design.md section 7.5 asks for
250 ms) sends nothing meanwhile, and the controllers go on through what is queued; when the host
wakes it sends the ticks it missed at once. A tick that could no longer reach a controller before
it is due is never sent stale: the rest of the plan is re-timed instead (moved later by the
stall), so the controllers hold the last queued point and then go on along the same path.
Interactive jogging passes a short lead, so a key acts at once.

On Ctrl-C the controllers are disarmed (the lead screws hold the pose); on a fault or a lost
controller every other controller is e-stopped. Nothing ever keeps moving without the host.
"""

from __future__ import annotations

import contextlib
import math
import gc
import statistics
import threading
import time
from dataclasses import dataclass
from typing import Callable

import numpy as np

from tdcr import protocol
from tdcr.errors import LinkError, LinkLostError, MotionError, MotionInterrupted
from tdcr.link import RobotLink, state_name
from tdcr.motion.trajectory import Trajectory

ARMED = 3
FAULT_NOT_HOMED = 256  # a condition, not a fault that stops motion
# Host-side bounds for fast sims: Python cannot keep a steadier beat than about this.
MAX_HOST_RATE_HZ = 500.0
MIN_HOST_LEAD_S = 0.01
# Each controller's stamps follow its own clock fit, but their spacing stays within SLEW of the
# planned robot-clock period: enough to track controllers whose clocks run a few percent apart
# (crystals, a loaded sim), while a bad refit can speed a step up by at most 25 %. Plans use 95 %
# of the rated speed and the firmware rejects steps above SP_SPEED_TOL (1.5) times it.
SLEW = 0.25
# A move is done when every cable is this close to its end length (m). At the seed's tendon
# radius (35 mm) a cable error e tilts a 0.22 m segment's tip by about 3 e, so this keeps the tip
# within a few tenths of a millimetre; the firmware's PID_TOL_MM is 0.05 mm.
SETTLE_TOLERANCE = 0.0001
SETTLE_TIMEOUT = 3.0  # robot s past the trajectory's end before a move is reported unsettled
# The automatic lead keeps this many points of every controller's queue free: the last tick may
# land a little earlier than planned (SLEW), and a retried tick must still fit ...
QUEUE_MARGIN = 4
# ... and as many as fit in this much host time: a loaded sim's clock falls behind the wall clock
# by tens of milliseconds now and then (it is a process, not a crystal), and every host
# millisecond of that is `time scale` milliseconds of queue on its clock.
CLOCK_SLACK_HOST_S = 0.04
# ... and is at most this long (robot s): a host that dies outright leaves at most this much
# planned motion to run before the controllers' watchdog holds.
MAX_AUTO_LEAD_S = 1.0
# When the controller does not report its queue (older firmware): the old fixed lead.
FALLBACK_LEAD_S = 0.1
# A tick is sent only while it can still reach the controllers before it is due: this many of
# the link's fastest round trips ahead (at least MIN_HOST_LEAD_S); later, the plan is re-timed.
MIN_AHEAD_RTTS = 4
MIN_AHEAD_LEAD_FRACTION = 0.25


@contextlib.contextmanager
def _short_gc_pauses():
    """Keep the garbage collector's full passes away from what existed before streaming began.

    A full collection stops every thread of the process while it walks every tracked object: in a
    process holding a few hundred thousand (a long session, a test run) that was measured at
    0.3-0.44 s, longer than the controllers' 200 ms setpoint watchdog. Frozen objects are skipped
    by collections; they are handed back to the collector when streaming ends.
    """
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def disarm_after_interrupt(link: RobotLink) -> MotionInterrupted:
    """Disarm every controller after Ctrl-C; the error to raise, saying whether that worked."""
    problems = link.stop_all(estop=False)
    message = "interrupted: every controller was disarmed (the lead screws hold the pose)"
    if problems:
        message += "; stopping also failed: " + "; ".join(problems)
    return MotionInterrupted(message)


@dataclass
class Progress:
    fraction: float  # 0..1 of the trajectory's duration
    robot_time: float  # s into the trajectory on the robot's clock, of the tick just sent
    target: np.ndarray  # commanded cable lengths
    measured: np.ndarray | None  # newest measured cable lengths (None before telemetry)
    tip_target: np.ndarray | None
    # s into the trajectory that the controllers are at now: robot_time less the lead (negative
    # until the first tick is due). Measurements belong to this time, not to robot_time.
    robot_now: float = 0.0


@dataclass
class StreamResult:
    setpoints: int  # ticks sent (one setpoint per segment each)
    host_seconds: float
    robot_seconds: float
    measured: np.ndarray | None  # cable lengths measured at the end
    settled: bool  # measured within tolerance of the final target
    late_ticks: int  # ticks the host sent later than their lead allowed
    retimed: float = 0.0  # robot s the plan was moved later because the host stalled
    dropped: int = 0  # setpoints the controllers ignored as late or finding the queue full, as
                      # far as their last TDCR_CONTROLLER_STATUS (1 Hz) tells


class Feed:
    """What a stream sends: cable lengths and velocities at each robot time, until it says done."""

    def sample(self, robot_time: float) -> tuple[np.ndarray, np.ndarray]:
        raise NotImplementedError

    def done(self, robot_now: float, measured: np.ndarray | None) -> bool:
        """Called after each tick with the robot time now due at the controllers."""
        raise NotImplementedError

    def progress(self, robot_time: float, lengths: np.ndarray, measured: np.ndarray | None) -> Progress:
        return Progress(0.0, robot_time, lengths, measured, None)


class TrajectoryFeed(Feed):
    """A trajectory, then its end held until the cables are within tolerance or a timeout passes."""

    def __init__(self, trajectory: Trajectory, settle_tolerance: float, settle_timeout: float):
        self.trajectory = trajectory
        self.settle_tolerance = settle_tolerance
        self.settle_timeout = settle_timeout
        self.settled = False

    def sample(self, robot_time):
        return self.trajectory.sample(min(robot_time, self.trajectory.duration))

    def done(self, robot_now, measured):
        past_end = robot_now - self.trajectory.duration
        if past_end < 0:
            return False
        if measured is not None and np.max(np.abs(measured - self.trajectory.end)) <= self.settle_tolerance:
            self.settled = True
            return True
        return past_end >= self.settle_timeout

    def progress(self, robot_time, lengths, measured):
        duration = self.trajectory.duration
        fraction = min(robot_time / duration, 1.0) if duration > 0 else 1.0
        return Progress(fraction, min(robot_time, duration), lengths, measured,
                        self.trajectory.tip_at(min(robot_time, duration)))


class Streamer:
    """Sends trajectories over a RobotLink to the segments given by `slices` (robot segment -> actuators)."""

    def __init__(self, link: RobotLink, slices: list[slice], rate_hz: float = 50.0,
                 lead_time: float | None = None, liveness_timeout: float = 0.5,
                 clock_refresh_hz: float = 10.0):
        """rate_hz and lead_time are on the robot's clock; liveness_timeout and clock_refresh_hz on
        the host's (they are about the link, not the robot). lead_time None: as much as the
        controllers' queues hold (auto_lead), for planned motions; jogging passes a short one."""
        if not rate_hz > 0 or (lead_time is not None and not lead_time > 0):
            raise MotionError("streaming rate and lead time must be positive")
        self.link = link
        self.slices = slices
        self.rate_hz = rate_hz
        self.lead_time = lead_time
        self.liveness_timeout = liveness_timeout
        self.clock_refresh_hz = clock_refresh_hz
        self.stop_event = threading.Event()  # set from another thread to stop (like Ctrl-C)
        self._stamps: dict[int, int] = {}  # component -> controller time of its last setpoint, us
        self._robot_step_us = 0.0  # robot-clock spacing of the setpoints of the current stream
        self.controllers = []
        for segment in range(len(slices)):
            controller = link.controller_of(segment)
            if controller not in self.controllers:
                self.controllers.append(controller)

    def auto_lead(self) -> float:
        """The lead (robot s) of a planned motion: the controllers' smallest setpoint queue, less
        QUEUE_MARGIN points, within their lead limit and MAX_AUTO_LEAD_S. MotionError when that
        is too short for the link (ask for a lower rate)."""
        infos = [info for c in self.controllers for info in c.segments]
        capacities = [info.queue_capacity for info in infos]
        if not infos or min(capacities) == 0:
            return FALLBACK_LEAD_S
        # A clock-rate estimate a hair above the true scale must not cost a whole point of queue.
        margin = max(QUEUE_MARGIN, math.ceil(CLOCK_SLACK_HOST_S * self.time_scale() * self.rate_hz - 0.05))
        lead = (min(capacities) - margin) / self.rate_hz
        limits = [info.lead_max for info in infos if info.lead_max > 0]
        if limits:
            lead = min(lead, 0.8 * min(limits))
        lead = min(lead, MAX_AUTO_LEAD_S)
        # The link: the lead must leave room for a stall on top of the time a tick needs to
        # arrive (_min_ahead), and hold two ticks at least.
        rtt = self._rtt()
        if lead < max(2 * self._min_ahead() * self.time_scale(), 2.0 / self.rate_hz):
            raise MotionError(
                f"setpoint rate {self.rate_hz:g} Hz: the controllers queue {min(capacities)} points, "
                f"{lead * 1000:.0f} ms ahead, too little for this link (round trip "
                f"{rtt * 1000:.1f} ms); use a lower --rate")
        return lead

    def _rtt(self) -> float:
        """The slowest controller's fastest TIMESYNC round trip (host s)."""
        return max((c.clock.map.best_rtt() for c in self.controllers), default=0.0)

    def _min_ahead(self) -> float:
        """Host s before its due time that a tick must be sent, or be re-timed."""
        return max(MIN_HOST_LEAD_S, MIN_AHEAD_RTTS * self._rtt())

    def time_scale(self) -> float:
        """Robot seconds per host second: the controllers' median clock rate."""
        return statistics.median(c.clock.map.rate for c in self.controllers)

    def measured(self) -> np.ndarray | None:
        states = self.link.telemetry.newest_cable_states()
        if not all(seg in states for seg in range(len(self.slices))):
            return None
        parts = [np.asarray(states[seg].length[:sl.stop - sl.start]) for seg, sl in enumerate(self.slices)]
        return np.concatenate(parts)

    def _fault(self) -> str:
        """'' when every controller is ARMED without latched faults, else what is wrong."""
        problems = []
        for controller in self.controllers:
            state = self.link.state(controller)
            flags = self.link.fault_flags(controller) & ~FAULT_NOT_HOMED
            if state != ARMED or flags:
                faults = ", ".join(protocol.fault_names(flags)) or "no fault flag"
                problems.append(f"{controller.name} is {state_name(state)} ({faults})")
        return "; ".join(problems)

    def _fault_unexplained(self) -> bool:
        """Some controller left ARMED but has not reported why yet."""
        return any(self.link.state(c) != ARMED and not self.link.fault_flags(c) & ~FAULT_NOT_HOMED
                   for c in self.controllers)

    def check_ready(self, wait: float = 0.5) -> None:
        """Raise MotionError unless every controller is ARMED without faults (waiting up to `wait` s
        for telemetry to show a state just commanded)."""
        if self.link.telemetry.wait(lambda _: not self._fault(), wait):
            return
        raise MotionError(f"cannot stream: {self._fault()}")

    def run(self, trajectory: Trajectory, on_progress: Callable[[Progress], None] | None = None,
            settle_tolerance: float = SETTLE_TOLERANCE,
            settle_timeout: float = SETTLE_TIMEOUT) -> StreamResult:
        """Stream the trajectory, then hold its end until the cables are within settle_tolerance (m)
        or settle_timeout robot seconds pass. Raises MotionError / LinkLostError after stopping the
        robot; raises MotionInterrupted after disarming on Ctrl-C or stop_event."""
        feed = TrajectoryFeed(trajectory, settle_tolerance, settle_timeout)
        result = self.stream(feed, on_progress)
        result.settled = feed.settled
        result.robot_seconds = trajectory.duration
        return result

    def stream(self, feed: Feed, on_progress: Callable[[Progress], None] | None = None) -> StreamResult:
        """Stream any feed until it is done, with the same safe stops as run()."""
        try:
            self.check_ready()  # the controllers are armed by now: Ctrl-C here must disarm too
        except KeyboardInterrupt:
            raise disarm_after_interrupt(self.link) from None
        started = time.monotonic()
        dropped_before = self._dropped()
        try:
            with _short_gc_pauses():
                result = self._stream(feed, on_progress, started)
            result.dropped = self._dropped() - dropped_before
            return result
        except KeyboardInterrupt:
            raise disarm_after_interrupt(self.link) from None
        except LinkLostError as exc:
            problems = self.link.stop_all(estop=True, lost=exc.lost)
            raise LinkLostError(self._stop_message(str(exc), problems, started), lost=exc.lost) from None
        except (MotionError, LinkError) as exc:
            problems = self.link.stop_all(estop=True)
            raise type(exc)(self._stop_message(str(exc), problems, started)) from None

    def _dropped(self) -> int:
        statuses = self.link.telemetry.statuses
        return sum(s.setpoints_dropped for c in self.controllers
                   if (s := statuses.get(c.component_id)) is not None)

    def _stop_message(self, message: str, problems: list[str], since: float) -> str:
        text = f"{message}; the controllers were e-stopped (clear with `tdcr clear`)"
        log = self.link.telemetry.messages_since(since)
        if log:
            text += "; controllers said: " + " | ".join(f"[{e.component_id}] {e.text}" for e in log[-5:])
        if problems:
            text += "; stopping also failed: " + "; ".join(problems)
        return text

    def _stamp(self, controller, host_due: float, first: bool, respace: bool) -> int:
        """The controller time of a tick: the clock map's, but spaced from the previous stamp by the
        planned robot-clock period within SLEW, so a refit of the map (new TIMESYNC samples) bends
        the spacing of the setpoints a little instead of making one step much faster than planned.
        first: the stream's first tick (the clock map's stamp); respace: one after a re-timing
        (its gap is longer than a period, never shorter)."""
        ideal = controller.clock.map.to_controller_us(host_due)
        previous = self._stamps.get(controller.component_id)
        if first or previous is None:
            stamp = ideal
        elif respace:
            # A re-timed tick carries on from the last setpoint's lengths: never closer to it than
            # the slew allows, or a clock refit could make that one step faster than the
            # controller's speed check accepts (seen under load as "implies speed above limit").
            stamp = max(ideal, previous + int(round(self._robot_step_us * (1 - SLEW))))
        else:
            step = self._robot_step_us  # the samples were taken this far apart in robot time
            stamp = previous + int(round(min(max(ideal - previous, step * (1 - SLEW)), step * (1 + SLEW))))
        self._stamps[controller.component_id] = stamp
        return stamp

    def _send_tick(self, lengths: np.ndarray, velocity: np.ndarray, host_due: float,
                   first: bool, respace: bool = False) -> None:
        stamps = {c.component_id: self._stamp(c, host_due, first, respace) for c in self.controllers}
        for segment, part in enumerate(self.slices):
            controller = self.link.controller_of(segment)
            self.link.send_setpoint(segment, stamps[controller.component_id], lengths[part], velocity[part],
                                    clear_queue=first)

    def _check(self) -> None:
        if self.stop_event.is_set():
            raise KeyboardInterrupt
        lost = self.link.lost(self.liveness_timeout, heartbeat_only=False)
        if lost:
            names = ", ".join(f"{c.name} on {c.channel.connection}" for c in lost)
            raise LinkLostError(f"lost {names}: nothing received for {self.liveness_timeout:g} s",
                                lost=tuple(c.component_id for c in lost))
        problem = self._fault()
        if problem:
            # A heartbeat may report FAULT before the status message with the flags arrives:
            # wait a moment for them, so the error names the fault and not just the state.
            self.link.telemetry.wait(lambda _: not self._fault_unexplained(), 0.3)
            raise MotionError(f"motion stopped: {self._fault() or problem}")

    def _stream(self, feed: Feed, on_progress, started: float) -> StreamResult:
        scale = self.time_scale()
        period = max(1.0 / (self.rate_hz * scale), 1.0 / MAX_HOST_RATE_HZ)  # host s between ticks
        robot_lead = self.auto_lead() if self.lead_time is None else self.lead_time
        lead = max(robot_lead / scale, MIN_HOST_LEAD_S)  # host s
        # A quarter of the lead at least: the link's fastest round trip says little about a
        # loaded host's next few milliseconds, and re-timing a little early costs nothing.
        min_ahead = min(max(self._min_ahead(), lead * MIN_AHEAD_LEAD_FRACTION), lead / 2)
        self.host_period, self.host_lead = period, lead
        self._robot_step_us = period * scale * 1e6
        host_start = time.monotonic() + lead
        next_refresh = time.monotonic()
        late = 0
        retimed = 0.0  # host s
        k = 0
        while True:
            host_due = host_start + k * period
            send_at = host_due - lead
            now = time.monotonic()
            respace = False
            if send_at > now:
                time.sleep(send_at - now)
            elif host_due - now < min_ahead:
                # The host stalled past what the queues hold: sent now, this tick would be due
                # before (or about when) it arrives. Move the rest of the plan later instead; the
                # controllers hold the last point they have until it comes.
                shift = now + min_ahead - host_due
                host_start += shift
                host_due += shift
                retimed += shift
                respace = True
                late += 1
            elif now - send_at > lead / 2:
                late += 1  # half the margin gone: a longer stall would have starved the queues
            self._check()
            robot_time = k * period * scale
            lengths, velocity = feed.sample(robot_time)
            self._send_tick(lengths, velocity, host_due, first=(k == 0), respace=respace)
            if time.monotonic() >= next_refresh:
                # Keep the clock fits fresh while streaming: crystals drift, fits get better.
                for controller in self.controllers:
                    controller.clock.request()
                next_refresh = time.monotonic() + 1.0 / self.clock_refresh_hz
            measured = self.measured()
            # Robot time the controllers are at now: the newest point is still `lead` ahead.
            robot_now = (time.monotonic() - host_start) * scale
            if on_progress is not None:
                progress = feed.progress(robot_time, lengths, measured)
                progress.robot_now = robot_now
                on_progress(progress)
            k += 1
            if feed.done(robot_now, measured):
                break
        return StreamResult(setpoints=k, host_seconds=time.monotonic() - started,
                            robot_seconds=k * period * scale, measured=self.measured(),
                            settled=False, late_ticks=late, retimed=retimed * scale)
