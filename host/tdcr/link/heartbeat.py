"""The ground station's own HEARTBEAT, sent at 1 Hz on every channel (controllers and UDP peers need it)."""

from __future__ import annotations

import threading

from tdcr.errors import LinkError
from tdcr.link.channel import Channel

MAV_TYPE_GCS = 6
MAV_AUTOPILOT_INVALID = 8
MAV_STATE_ACTIVE = 4


def send_gcs_heartbeat(channel: Channel) -> None:
    channel.send("heartbeat", MAV_TYPE_GCS, MAV_AUTOPILOT_INVALID, 0, 0, MAV_STATE_ACTIVE)


class HeartbeatSender:
    """A daemon thread that sends the GCS heartbeat on each channel every `interval` seconds."""

    def __init__(self, channels: list[Channel], interval: float = 1.0):
        self.channels = channels
        self.interval = interval
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, name="gcs heartbeat", daemon=True)

    def start(self) -> "HeartbeatSender":
        self._thread.start()
        return self

    def _run(self) -> None:
        while not self._stop.is_set():
            for channel in self.channels:
                if channel.closed:
                    continue
                try:
                    send_gcs_heartbeat(channel)
                except LinkError:
                    pass  # a dead link shows up as missing controller heartbeats, reported there
            self._stop.wait(self.interval)

    def stop(self) -> None:
        self._stop.set()
        if self._thread.is_alive():
            self._thread.join(timeout=1.0)
