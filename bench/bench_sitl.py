#!/usr/bin/env python3
"""SITL benchmark: setpoint-to-telemetry latency, streaming rate and jitter, host CPU per segment count.

Runs the real sim firmware (one process per segment, real time) and the host's own link and
streamer, as `tdcr move` uses them. Printed as tables; nothing here is a pass/fail test.
"""

from __future__ import annotations

import os
import pathlib
import statistics
import sys
import tempfile
import time

import numpy as np

REPO = pathlib.Path(__file__).resolve().parent.parent
sys.path.insert(0, str(REPO / "host"))

from tdcr import protocol, sim  # noqa: E402
from tdcr import robot as robot_description  # noqa: E402
from tdcr.link import RobotLink  # noqa: E402
from tdcr.motion import KinematicModel, Streamer, joint_move  # noqa: E402

HOME_METHOD_CURRENT = 1
MAV_CMD_SET_MESSAGE_INTERVAL = 511


def robot_file(segments: int, folder: pathlib.Path) -> pathlib.Path:
    """A chain of `segments` prototype segments (cables of distal ones run through the others)."""
    text = ['name = "bench"', "[actuator]", "stroke = 0.150", "max_speed = 0.0057", "home_position = 0.075",
            "max_pull_force = 1500.0", "max_push_force = 1200.0"]
    for k in range(segments):
        # Each segment's holes turned by 120 / segments degrees from the last: all 3 x segments
        # holes of the base disks evenly apart (the robot file refuses holes that collide).
        offset = 120.0 / segments * k
        text += ["[[segments]]", "length = 0.22", "tendon_radius = 0.035", "sections = 7",
                 f"tendon_angles_deg = [{90 + offset:g}, {210 + offset:g}, {(330 + offset) % 360:g}]",
                 "extensible = false", "max_curvature = 7.142857142857143"]
    path = folder / f"bench_{segments}.toml"
    path.write_text("\n".join(text) + "\n")
    return path


def p99(values) -> float:
    return float(np.percentile(values, 99))


def ready_link(state) -> RobotLink:
    link = RobotLink.connect(state.connections, timeout=5.0)
    link.home(HOME_METHOD_CURRENT)
    link.telemetry.wait(lambda t: all(
        not link.fault_flags(c) & protocol.TDCR_FAULT_NOT_HOMED for c in link.controllers), 5.0)
    link.arm()
    return link


def measure_latency(folder: pathlib.Path, seconds: float = 6.0) -> dict:
    """Host send of a setpoint -> first TDCR_CABLE_STATE that shows its seq (telemetry every 2 ms)."""
    robot = robot_description.load_robot(str(robot_file(1, folder)))
    state = sim.start(robot, "bench", time_scale=1.0, fresh=True)
    try:
        with ready_link(state) as link:
            link.controllers[0].commands.send(MAV_CMD_SET_MESSAGE_INTERVAL,
                                              [protocol.MAVLINK_MSG_ID_TDCR_CABLE_STATE, 2000])
            sent: dict[int, float] = {}
            latencies: list[float] = []
            seen = [0]

            def on_record(record) -> None:
                seq = getattr(record, "setpoint_seq", None)
                if seq is None or seq <= seen[0]:
                    return
                seen[0] = seq
                if seq in sent:
                    latencies.append(record.received - sent[seq])

            link.telemetry.subscribe(on_record)
            hold = list(link.telemetry.cable_states[0].length)
            clock = link.controllers[0].clock
            deadline = time.monotonic() + seconds
            while time.monotonic() < deadline:
                now = time.monotonic()
                seq = link.send_setpoint(0, clock.map.to_controller_us(now + 0.1), hold)
                sent[seq] = now
                time.sleep(0.02)
            link.disarm()
        return {"n": len(latencies), "median_ms": statistics.median(latencies) * 1e3,
                "p99_ms": p99(latencies) * 1e3}
    finally:
        sim.stop()


def measure_streaming(segments: int, folder: pathlib.Path) -> dict:
    """A joint move of every segment streamed at 50 Hz; host send timing, controller acceptance, CPU."""
    robot = robot_description.load_robot(str(robot_file(segments, folder)))
    state = sim.start(robot, "bench", time_scale=1.0, fresh=True)
    try:
        with ready_link(state) as link:
            model = KinematicModel(robot, link.segments)
            link.telemetry.wait(lambda t: all(k in t.cable_states for k in range(segments)), 3.0)
            start = np.concatenate([np.asarray(link.telemetry.cable_states[k].length) for k in range(segments)])
            goal = start.copy()
            goal[0::3] -= 0.010  # every segment's first tendon pulls 10 mm: ~2 s at the speed limit
            goal[1::3] += 0.005
            goal[2::3] += 0.005
            send_times: dict[int, list[float]] = {k: [] for k in range(segments)}
            send = link.send_setpoint

            def timed_send(segment, *args, **kwargs):
                send_times[segment].append(time.monotonic())
                return send(segment, *args, **kwargs)

            link.send_setpoint = timed_send
            accepted_before = _accepted(link)
            cpu0, wall0 = time.process_time(), time.monotonic()
            result = Streamer(link, model.slices).run(joint_move(model, start, goal))
            cpu, wall = time.process_time() - cpu0, time.monotonic() - wall0
            time.sleep(1.2)  # the next CONTROLLER_STATUS (1 Hz) carries the final counts
            accepted = _accepted(link) - accepted_before
            link.disarm()
        intervals = np.concatenate([np.diff(v) for v in send_times.values()])
        return {
            "segments": segments,
            "setpoints": result.setpoints * segments,
            "rate_hz": 1.0 / float(np.mean(intervals)),
            "jitter_p99_ms": p99(np.abs(intervals - 0.02)) * 1e3,
            "accepted": accepted,
            "cpu_percent": 100.0 * cpu / wall,
            "cpu_ms_per_segment_s": 1e3 * cpu / wall / segments,
        }
    finally:
        sim.stop()


def _accepted(link: RobotLink) -> int:
    return sum(getattr(link.telemetry.statuses.get(c.component_id), "setpoints_accepted", 0)
               for c in link.controllers)


def main() -> int:
    sim.build_sim_binary()
    with tempfile.TemporaryDirectory() as tmp:
        folder = pathlib.Path(tmp)
        os.environ["TDCR_SIM_DIR"] = str(folder / "sim")
        latency = measure_latency(folder)
        print("Setpoint -> telemetry latency (1 controller, real time, telemetry every 2 ms, UDP loopback)")
        print(f"  samples {latency['n']}, median {latency['median_ms']:.2f} ms, p99 {latency['p99_ms']:.2f} ms")
        print("  (includes up to 2 ms until the next telemetry frame and 1 ms of the sim's link slice)\n")
        rows = [measure_streaming(n, folder) for n in (1, 2, 4, 8)]
    print("Streaming at 50 Hz per segment (real time), one 3-actuator sim controller per segment")
    print(f"{'segments':>8} {'sent':>6} {'accepted':>8} {'host Hz':>8} {'jitter p99':>11} {'host CPU':>9} "
          f"{'CPU/segment':>12} {'vs 1 seg':>9}")
    base = rows[0]["cpu_percent"]
    for r in rows:
        print(f"{r['segments']:>8} {r['setpoints']:>6} {r['accepted']:>8} {r['rate_hz']:>8.2f} "
              f"{r['jitter_p99_ms']:>8.2f} ms {r['cpu_percent']:>8.1f}% {r['cpu_ms_per_segment_s']:>9.1f} ms/s "
              f"{r['cpu_percent'] / base:>8.2f}x")
    print("jitter: |interval between a segment's setpoints - 20 ms| on the host; the controllers "
          "interpolate timed setpoints, so it does not reach the actuators")
    return 0


if __name__ == "__main__":
    sys.exit(main())
