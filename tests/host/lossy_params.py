"""An in-process stand-in for a Channel to one controller's parameters, over a link that delays,
duplicates, reorders and drops: the parameter client's tests drive it to see what late or
repeated answers do.

The controller side follows the MAVLink parameter protocol as the firmware does: PARAM_SET is
answered with the value kept (the old one when the new one is out of range), PARAM_REQUEST_READ by
name or index, PARAM_REQUEST_LIST with every parameter in index order, a few ms apart.
"""

from __future__ import annotations

import heapq
import random
import threading
import time
from dataclasses import dataclass

from tdcr.link.channel import Waiter

SYSTEM, COMPONENT = 1, 25
REAL32 = 9


@dataclass
class Message:
    """The fields of a pymavlink PARAM_VALUE that the parameter client reads."""
    param_id: str
    param_value: float
    param_type: int
    param_count: int
    param_index: int

    def get_type(self) -> str:
        return "PARAM_VALUE"

    def get_srcSystem(self) -> int:
        return SYSTEM

    def get_srcComponent(self) -> int:
        return COMPONENT


@dataclass
class Faults:
    """What the link does to each answer (each request, for drop_requests)."""
    delay: tuple[float, float] = (0.0, 0.0)  # uniform, s: different delays reorder answers
    duplicate: float = 0.0  # probability an answer arrives twice (each copy its own delay)
    drop: float = 0.0  # probability an answer is lost
    drop_requests: float = 0.0  # probability a request never reaches the controller
    stream_gap: float = 0.002  # s between the values of one list stream


class LossyParamChannel:
    """Channel API used by ParamClient (send, waiter, add/remove_listener, connection)."""

    connection = "lossy-test-link"

    def __init__(self, params: dict[str, tuple[float, float, float]], faults: Faults | None = None,
                 seed: int = 1):
        """params: name -> (value, min, max), in index order (all REAL32)."""
        self.names = list(params)
        self.values = {name: value for name, (value, _, _) in params.items()}
        self.ranges = {name: (low, high) for name, (_, low, high) in params.items()}
        self.faults = faults or Faults()
        self.requests: list[str] = []  # message names as they were sent
        self.sets: list[tuple[str, float]] = []  # PARAM_SETs that reached the controller
        self._rng = random.Random(seed)
        self._listeners: list = []
        self._queue: list[tuple[float, int, Message]] = []
        self._seq = 0
        self._lock = threading.Condition()
        self._closed = False
        self._thread = threading.Thread(target=self._deliver, daemon=True)
        self._thread.start()

    # -- Channel API ---------------------------------------------------------------------------
    def add_listener(self, listener) -> None:
        with self._lock:
            self._listeners = self._listeners + [listener]

    def remove_listener(self, listener) -> None:
        with self._lock:
            self._listeners = [item for item in self._listeners if item is not listener]

    def waiter(self, predicate) -> Waiter:
        return Waiter(self, predicate)

    def send(self, message_name: str, *args) -> None:
        self.requests.append(message_name)
        if self._rng.random() < self.faults.drop_requests:
            return
        if message_name == "param_request_list":
            for k, name in enumerate(self.names):
                self._answer(name, extra_delay=k * self.faults.stream_gap)
        elif message_name == "param_request_read":
            _, _, raw, index = args
            name = raw.decode() if index < 0 else (self.names[index] if index < len(self.names) else None)
            if name in self.values:
                self._answer(name)
        elif message_name == "param_set":
            _, _, raw, value, _ = args
            name = raw.decode()
            if name not in self.values:
                return
            self.sets.append((name, value))
            low, high = self.ranges[name]
            if low <= value <= high:
                self.values[name] = value
            self._answer(name)
        else:
            raise AssertionError(f"unexpected {message_name}")

    # -- the lossy link ------------------------------------------------------------------------
    def _answer(self, name: str, extra_delay: float = 0.0) -> None:
        """Queue the answer carrying the value in force now (the controller answers at once)."""
        msg = Message(name, self.values[name], REAL32, len(self.names), self.names.index(name))
        copies = 2 if self._rng.random() < self.faults.duplicate else 1
        for _ in range(copies):
            if self._rng.random() < self.faults.drop:
                continue
            due = time.monotonic() + extra_delay + self._rng.uniform(*self.faults.delay)
            with self._lock:
                self._seq += 1
                heapq.heappush(self._queue, (due, self._seq, msg))
                self._lock.notify()

    def deliver_later(self, msg: Message, delay: float) -> None:
        """Put an answer on the link by hand (a test's own late or stale one)."""
        with self._lock:
            self._seq += 1
            heapq.heappush(self._queue, (time.monotonic() + delay, self._seq, msg))
            self._lock.notify()

    def stale(self, name: str, value: float) -> Message:
        return Message(name, value, REAL32, len(self.names), self.names.index(name))

    def _deliver(self) -> None:
        with self._lock:
            while not self._closed:
                if not self._queue:
                    self._lock.wait(0.1)
                    continue
                due, _, msg = self._queue[0]
                wait = due - time.monotonic()
                if wait > 0:
                    self._lock.wait(wait)
                    continue
                heapq.heappop(self._queue)
                listeners = self._listeners
                self._lock.release()
                try:
                    for listener in listeners:
                        listener(msg)
                finally:
                    self._lock.acquire()

    def close(self) -> None:
        with self._lock:
            self._closed = True
            self._lock.notify()
        self._thread.join(timeout=1.0)
