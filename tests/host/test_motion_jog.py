"""The jog feed off-line: what it prepares before streaming, and how it answers keys."""

import io
import os
import pathlib
import time

import numpy as np

from tdcr.kinematics.ik import seeds as seeds_module
from tdcr.motion import KinematicModel
from tdcr.motion.jog import JogFeed, KeyReader
from tdcr.robot import load_robot

THREE_SEGMENTS = pathlib.Path(__file__).parents[1] / "system" / "three_segments.toml"


def _feed(model, read_fd):
    return JogFeed(model, model.home_cables(), KeyReader(read_fd), io.StringIO(), status=lambda: [], step=0.005)


def test_the_ik_seed_table_is_built_before_streaming_not_at_the_first_key(monkeypatch):
    # From straight, a step in +x is on the workspace's boundary (straight is the longest tip z):
    # every warm start misses and the solver falls back to its seed table. Built then, it would
    # cost the first key press about half a second on 3 segments.
    built = []
    original = seeds_module.SeedTable.__init__

    def counting_init(self, *args, **kwargs):
        built.append(1)
        original(self, *args, **kwargs)

    monkeypatch.setattr(seeds_module.SeedTable, "__init__", counting_init)
    model = KinematicModel(load_robot(str(THREE_SEGMENTS)))
    read_fd, write_fd = os.pipe()
    try:
        feed = _feed(model, read_fd)
        assert built == [1]
        os.write(write_fd, b"d")
        feed.done(0.0, None)  # reads the key: the wanted tip moves 5 mm in +x
        home = model.home_cables()
        t, deadline = 0.0, time.monotonic() + 10.0
        lengths, _ = feed.sample(t)  # the planner thread takes the new target
        while np.allclose(lengths, home) and time.monotonic() < deadline:
            time.sleep(0.01)
            t += 0.02
            lengths, _ = feed.sample(t)
        assert not np.allclose(lengths, home), feed.messages  # the planned move has started
        assert built == [1]  # the plan used the table built up front
        assert np.allclose(feed.target_tip[:2], [0.005, 0.0], atol=1e-4), feed.target_tip
    finally:
        os.close(write_fd)
        os.close(read_fd)
