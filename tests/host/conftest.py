"""Fixtures of every host test: no test sees the user's running sim or signing keys."""

from __future__ import annotations

import pytest


@pytest.fixture(autouse=True)
def _own_sim_state(tmp_path_factory, monkeypatch):
    """The sim's state folder is per user (~/.local/state/tdcr/sim): a sim the user runs must not
    become the default target of a host test, nor a test's commands reach it."""
    monkeypatch.setenv("TDCR_SIM_DIR", str(tmp_path_factory.mktemp("sim-state")))


@pytest.fixture(autouse=True)
def _own_config_and_state(tmp_path_factory, monkeypatch):
    """A signing key the user keeps for a robot (~/.config/tdcr/keys/<robot>.key) would make every
    test of that robot sign; its timestamps live in ~/.local/state/tdcr/signing."""
    monkeypatch.setenv("XDG_CONFIG_HOME", str(tmp_path_factory.mktemp("config")))
    monkeypatch.setenv("XDG_STATE_HOME", str(tmp_path_factory.mktemp("state")))
