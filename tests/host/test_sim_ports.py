"""The sim's first UDP port: FIRST_PORT, or $TDCR_SIM_FIRST_PORT for a range of one's own."""

import pytest

from tdcr import sim


def test_first_port_comes_from_the_environment_when_set(monkeypatch):
    monkeypatch.delenv(sim.FIRST_PORT_ENV, raising=False)
    assert sim.default_first_port() == sim.FIRST_PORT
    monkeypatch.setenv(sim.FIRST_PORT_ENV, "15000")
    assert sim.default_first_port() == 15000


@pytest.mark.parametrize("text", ["abc", "80", "70000", ""])
def test_a_bad_first_port_is_refused_naming_the_variable(monkeypatch, text):
    monkeypatch.setenv(sim.FIRST_PORT_ENV, text)
    with pytest.raises(sim.SimError, match=f"{sim.FIRST_PORT_ENV}=.* is not a UDP port number"):
        sim.default_first_port()
