"""Clock mapping host <-> one controller from TIMESYNC round trips: a fitted offset and rate.

The rate is fitted, not assumed 1: the sim may run N times faster than real time, and a real
controller's crystal drifts by tens of ppm, which over a minute is milliseconds.
"""

from __future__ import annotations

import threading
import time
from collections import deque
from dataclasses import dataclass

from tdcr.errors import LinkError
from tdcr.link.channel import Channel


@dataclass(frozen=True)
class ClockSample:
    host: float  # s, time.monotonic() halfway through the round trip
    controller: float  # s, the controller's clock (its tc1) at that moment, by assumption
    rtt: float  # s, host-side round trip time


class ClockMap:
    """controller = c0 + rate * (host - h0), fitted by least squares over recent round trips.

    Only round trips close to the fastest seen are used: a slow one (a delayed packet) has an
    unknown asymmetry and would bias the offset by up to half its round-trip time.
    """

    def __init__(self, window: int = 40):
        self.samples: deque[ClockSample] = deque(maxlen=window)
        self.rate = 1.0
        self._h0 = 0.0
        self._c0 = 0.0
        self.valid = False

    def add(self, sample: ClockSample) -> None:
        self.samples.append(sample)
        self._fit()

    def _fit(self) -> None:
        best_rtt = min(s.rtt for s in self.samples)
        good = [s for s in self.samples if s.rtt <= 2.0 * best_rtt + 0.0005]
        h0 = sum(s.host for s in good) / len(good)
        c0 = sum(s.controller for s in good) / len(good)
        spread = sum((s.host - h0) ** 2 for s in good)
        span = max(s.host for s in good) - min(s.host for s in good)
        # The rate needs samples spread in time: over a few ms the timing noise dominates.
        if len(good) >= 2 and span >= 0.02:
            rate = sum((s.host - h0) * (s.controller - c0) for s in good) / spread
            if rate > 0:
                self.rate = rate
        self._h0, self._c0 = h0, c0
        self.valid = True

    def to_controller(self, host: float) -> float:
        """Controller clock (s) at a host time.monotonic() value."""
        return self._c0 + self.rate * (host - self._h0)

    def to_host(self, controller: float) -> float:
        return self._h0 + (controller - self._c0) / self.rate

    def to_controller_us(self, host: float) -> int:
        return int(round(self.to_controller(host) * 1e6))


class ClockSync:
    """Keeps a ClockMap of one controller up to date with TIMESYNC requests (tc1 = 0, ts1 = host ns)."""

    def __init__(self, channel: Channel, target_system: int, target_component: int,
                 who: str | None = None):
        self.channel = channel
        self.target_system = target_system
        self.target_component = target_component
        self.who = who or f"component {target_component}"
        self.map = ClockMap()
        self._pending: dict[int, float] = {}  # ts1 -> host send time
        self._lock = threading.Lock()
        self._new_sample = threading.Condition(self._lock)
        self._count = 0
        channel.add_listener(self._on_message)

    def close(self) -> None:
        self.channel.remove_listener(self._on_message)

    def _on_message(self, msg) -> None:
        if msg.get_type() != "TIMESYNC" or msg.get_srcComponent() != self.target_component \
                or msg.get_srcSystem() != self.target_system:
            return
        now = time.monotonic()
        if msg.tc1 == 0:
            return  # the controller's own request; controllers need not sync to the host
        with self._lock:
            sent = self._pending.pop(msg.ts1, None)
            if sent is None:
                return  # an answer to another client, or to a request we gave up on
            self.map.add(ClockSample(host=(sent + now) / 2.0, controller=msg.tc1 * 1e-9,
                                     rtt=now - sent))
            self._count += 1
            self._new_sample.notify_all()

    def request(self) -> None:
        """Send one TIMESYNC request; the answer refines the map when it comes."""
        now = time.monotonic()
        ts1 = time.monotonic_ns()
        with self._lock:
            # Forget requests that will never be answered, so the table stays small.
            for key in [k for k, sent in self._pending.items() if now - sent > 2.0]:
                del self._pending[key]
            self._pending[ts1] = now
        self.channel.send("timesync", 0, ts1)

    def sync(self, rounds: int = 8, interval: float = 0.015, timeout: float = 0.25) -> ClockMap:
        """Several round trips spread over time, enough to fit offset and rate; raises LinkError when
        the controller never answers."""
        answered = 0
        for i in range(rounds):
            with self._lock:
                before = self._count
            self.request()
            deadline = time.monotonic() + timeout
            with self._lock:
                while self._count == before:
                    left = deadline - time.monotonic()
                    if left <= 0:
                        break
                    self._new_sample.wait(left)
                answered += self._count != before
            if i < rounds - 1:
                time.sleep(interval)
        if not answered:
            raise LinkError(f"{self.who}: no answer to TIMESYNC on {self.channel.connection}; "
                            f"the host cannot time setpoints on this controller's clock")
        return self.map


class ClockRefresher:
    """A daemon thread sending one TIMESYNC request per controller every `interval` s, so the fits
    keep improving (a longer time span pins the rate down) and follow drift."""

    def __init__(self, clocks: list[ClockSync], interval: float = 0.25):
        self.clocks = clocks
        self.interval = interval
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="timesync", daemon=True)

    def start(self) -> "ClockRefresher":
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.wait(self.interval):
            for clock in self.clocks:
                try:
                    clock.request()
                except LinkError:
                    pass  # a dead link is reported by the heartbeat and liveness checks

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
