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


# A fitted rate outside this is not a clock (the sim's --time-scale spans 0.01 to 1000).
RATE_MIN, RATE_MAX = 1e-3, 1e3
# Once the rate is known from samples this far apart (host s), one refit may change it by at most
# RATE_STEP: crystals drift by ppm and a sim's rate is fixed, so a bigger jump is noise (a loaded
# sim answering late, a host stall between two samples), not a change of clock.
RATE_SETTLED_SPAN = 1.0
RATE_STEP = 0.01
# A sample whose controller time is further than this many robust standard deviations (and the
# round trip) from the fit through the others is an outlier and is left out.
OUTLIER_SIGMAS = 5.0
# Round trips shorter than this weigh as much as it (a host's clock reads and scheduling jitter
# make shorter ones no more trustworthy, and one lucky sample must not outweigh all others).
MIN_WEIGHTED_RTT = 0.0002


class ClockMap:
    """controller = c0 + rate * (host - h0), fitted by weighted least squares over recent round trips.

    Only round trips close to the fastest seen are used: a slow one (a delayed packet) has an
    unknown asymmetry and would bias the offset by up to half its round-trip time. Of those,
    samples far off the line through the rest are outliers and left out, and the rate is bounded
    (RATE_MIN..RATE_MAX, and RATE_STEP per refit once settled).
    """

    def __init__(self, window: int = 100):  # 10 s of ClockRefresher's samples
        self.samples: deque[ClockSample] = deque(maxlen=window)
        self.rate = 1.0
        self._h0 = 0.0
        self._c0 = 0.0
        self.valid = False
        self._rate_span = 0.0  # host s spanned by the samples of the newest accepted rate
        self.outliers = 0  # samples left out of the newest fit

    def add(self, sample: ClockSample) -> None:
        self.samples.append(sample)
        self._fit()

    def best_rtt(self) -> float:
        """The fastest round trip seen (host s); 0 before any sample."""
        return min((s.rtt for s in self.samples), default=0.0)

    @staticmethod
    def _line(samples: list[ClockSample]) -> tuple[float, float, float | None]:
        """(h0, c0, rate) of the weighted least-squares line; rate None when the samples span too
        little. A sample's error is half the difference of its two legs, so at most half its round
        trip: weights 1 / rtt^2 let the fastest round trips set the line, and the fit moves
        smoothly (no jump when a new fastest one arrives, as a hard cut would make)."""
        rate = None
        weights = [1.0 / max(s.rtt, MIN_WEIGHTED_RTT) ** 2 for s in samples]
        total = sum(weights)
        h0 = sum(w * s.host for w, s in zip(weights, samples)) / total
        c0 = sum(w * s.controller for w, s in zip(weights, samples)) / total
        spread = sum(w * (s.host - h0) ** 2 for w, s in zip(weights, samples))
        span = max(s.host for s in samples) - min(s.host for s in samples)
        # The rate needs samples spread in time: over a few ms the timing noise dominates.
        if len(samples) >= 2 and span >= 0.02 and spread > 0:
            rate = sum(w * (s.host - h0) * (s.controller - c0) for w, s in zip(weights, samples)) / spread
        return h0, c0, rate

    def _fit(self) -> None:
        best_rtt = self.best_rtt()
        good = [s for s in self.samples if s.rtt <= 2.0 * best_rtt + 0.0005]
        h0, c0, rate = self._line(good)
        if rate is None:
            # The fast round trips came too close together for a rate (one lucky sample among slow
            # ones on a loaded host): the rate from all of them, which span more time, rather than
            # keeping 1.0, which for a sim at --time-scale 4 is a clock a quarter as fast. The
            # offset stays the fast ones'.
            rate = self._line(list(self.samples))[2]
        if len(good) >= 5 and rate is not None:
            residuals = [s.controller - (c0 + rate * (s.host - h0)) for s in good]
            ordered = sorted(abs(r) for r in residuals)
            sigma = 1.4826 * ordered[len(ordered) // 2]  # robust: the median absolute residual
            limit = OUTLIER_SIGMAS * sigma + rate * best_rtt
            kept = [s for s, r in zip(good, residuals) if abs(r) <= limit]
            self.outliers = len(good) - len(kept)
            if self.outliers and len(kept) >= 2:
                good = kept
                h0, c0, rate = self._line(good)
        if rate is not None and RATE_MIN < rate < RATE_MAX:
            span = max(s.host for s in good) - min(s.host for s in good)
            if self._rate_span >= RATE_SETTLED_SPAN:
                rate = min(max(rate, self.rate * (1 - RATE_STEP)), self.rate * (1 + RATE_STEP))
            self.rate = rate
            self._rate_span = max(self._rate_span, span)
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
    keep improving (a longer time span pins the rate down) and follow drift.

    Ten a second: on a loaded host most round trips are slow and only the fastest few set the fit,
    so how soon after connecting two controllers agree depends on how many come. Replayed
    TIMESYNC samples of 2-segment moves beside `make test-system` and two busy loops (2 cores,
    2026-12-24): at 4 a second (window 40) the two maps differed by up to 1.8 ms in the first 5 s
    and 0.4 ms later; at 10 (window 100), 0.8 and 0.2 ms. A request and its answer are about 30
    bytes each (MAVLink 2, unsigned)."""

    def __init__(self, clocks: list[ClockSync], interval: float = 0.1):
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
