"""Fixtures of every host test: no test sees the user's running sim."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def _own_sim_state(tmp_path_factory, monkeypatch):
    """The sim's state folder is per user (~/.local/state/tdcr/sim): a sim the user runs must not
    become the default target of a host test, nor a test's commands reach it."""
    monkeypatch.setenv("TDCR_SIM_DIR", str(tmp_path_factory.mktemp("sim-state")))
