"""The SITL launcher: the simulated boards and bus run as hardware would, beside a loaded host."""

from __future__ import annotations

import os

from tdcr import sim


def test_sim_boards_and_bus_run_at_raised_priority_where_allowed(start_sim):
    state = start_sim("extended", bus="can", fresh=True)
    pids = [c.pid for c in state.controllers] + [state.bus.pid]
    # Root (CI, this machine) may raise priority; elsewhere the launcher leaves the default.
    expected = sim.HARDWARE_NICENESS if os.geteuid() == 0 else os.getpriority(os.PRIO_PROCESS, 0)
    assert [os.getpriority(os.PRIO_PROCESS, pid) for pid in pids] == [expected] * len(pids)
