"""The parameter client over a link that delays, duplicates, reorders and drops: late and repeated
answers never confirm or refuse a write they do not belong to."""

from __future__ import annotations

import pytest

from lossy_params import COMPONENT, SYSTEM, Faults, LossyParamChannel
from tdcr.errors import ParamError
from tdcr.link.params import ParamClient

TIMEOUT = 0.05  # s per try: the link's delays below are counted in it

TABLE = {f"SEG1_ANG{k}": (90.0 + 120 * (k - 1), 0.0, 360.0) for k in (1, 2, 3)}
TABLE |= {f"P{k:02d}": (float(k), -100.0, 100.0) for k in range(20)}


@pytest.fixture
def link():
    made = []

    def make(faults: Faults | None = None, seed: int = 1):
        channel = LossyParamChannel(TABLE, faults, seed)
        made.append(channel)
        return channel, ParamClient(channel, SYSTEM, COMPONENT, timeout=TIMEOUT, retries=5,
                                    who="controller 0")

    yield make
    for channel in made:
        channel.close()


def slow_first_answer(link):
    """A link whose answers come later than the client's pause for a list stream: it asks again,
    and both streams come, the second while the next requests are answered."""
    channel, params = link(Faults(delay=(1.5 * TIMEOUT, 1.5 * TIMEOUT)))
    listed = params.list()
    assert channel.requests.count("param_request_list") == 2
    return channel, params, listed


def test_a_write_is_confirmed_by_its_value_not_by_an_older_answer_on_its_way(link):
    # CI saw this: a second list stream still carried SEG1_ANG1 = 90 when provisioning wrote
    # 29.99 and took it for the controller's refusal. Here the last names of the table are
    # written while the second stream brings their old values.
    channel, params, listed = slow_first_answer(link)
    assert list(listed) == list(TABLE)  # each value once, in index order
    assert [p.index for p in listed.values()] == list(range(len(TABLE)))
    for name in ("P19", "P18", "P17"):
        assert params.set(name, 42.5).value == 42.5
        assert channel.values[name] == 42.5


def test_a_refused_write_names_the_value_the_controller_keeps(link):
    channel, params = link()
    params.list()
    with pytest.raises(ParamError, match=r"P03 = 500.0 was not taken; the controller keeps 3.0"):
        params.set("P03", 500.0)
    assert channel.values["P03"] == 3.0
    # Nothing older could be in flight, so the first answer settled it: one try, not six.
    assert channel.requests.count("param_set") == 1


def test_a_refusal_is_still_recognised_while_older_answers_may_be_in_flight(link):
    channel, params, _ = slow_first_answer(link)
    with pytest.raises(ParamError, match="P19 = 500.0 was not taken; the controller keeps 19.0"):
        params.set("P19", 500.0)
    assert channel.values["P19"] == 19.0


def test_reads_match_the_name_asked_for(link):
    channel, params = link()
    params.list()
    channel.deliver_later(channel.stale("P04", 77.0), delay=0.0)  # another name's answer first
    assert params.get("P05").value == 5.0


def test_a_read_that_may_be_stale_is_confirmed_by_asking_again(link):
    channel, params, _ = slow_first_answer(link)
    channel.values["P19"] = 60.0  # changed (by another client) after the streams left
    assert params.get("P19").value == 60.0  # not the 19.0 the second stream brings first


def test_an_unknown_name_is_a_clear_error(link):
    _, params = link()
    with pytest.raises(ParamError, match="no parameter 'NOPE'"):
        params.get("NOPE")


@pytest.mark.parametrize("seed", range(6))
def test_provisioning_over_a_link_that_delays_duplicates_reorders_and_drops(link, seed):
    # Delays up to twice the per-try timeout (answers cross the next try), 30 % duplicated,
    # 15 % of answers and 10 % of requests lost.
    faults = Faults(delay=(0.0, 2 * TIMEOUT), duplicate=0.3, drop=0.15, drop_requests=0.1)
    channel, params = link(faults, seed)
    listed = params.list()
    assert {name: p.value for name, p in listed.items()} == pytest.approx(
        {name: value for name, (value, _, _) in TABLE.items()})
    wanted = {f"P{k:02d}": 10.0 * k - 150.0 for k in range(19, 9, -1)}  # last first: hit by streams
    wanted |= {f"SEG1_ANG{k}": 29.99 + 100 * k for k in (1, 2, 3)}
    for name, value in wanted.items():
        assert params.set(name, value).value == pytest.approx(value), name
    for name, value in wanted.items():
        assert params.get(name).value == pytest.approx(value), name
    assert {name: channel.values[name] for name in wanted} == pytest.approx(wanted)
    with pytest.raises(ParamError, match="P05 = 1000.0 was not taken; the controller keeps 5.0"):
        params.set("P05", 1000.0)
