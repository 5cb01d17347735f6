"""Which robot file and which connections a command or a script talks to, when it does not say."""

from __future__ import annotations

from typing import Sequence

from tdcr import robot as robot_description
from tdcr import sim
from tdcr.errors import LinkError
from tdcr.robot import Robot


def robot_name(given: str | None = None) -> str:
    """The robot file or name given, else the one the running sim runs, else the default robot.
    With explicit connections and no robot named, the sim's robot is still the guess (the help of
    every command says so): a robot on other connections needs its file named."""
    if given:
        return given
    state = sim.read_state() if sim.running_connections() else None
    return state.robot if state is not None else robot_description.DEFAULT_ROBOT


def sim_connection(index: int) -> str | None:
    """The running sim's connection for controller `index`, None when it runs no such controller."""
    if not sim.running_connections():
        return None
    for controller in sim.read_state().controllers:
        if controller.index == index:
            return controller.connection
    return None


def connections(robot: Robot | None, explicit: Sequence[str] = ()) -> list[str]:
    """The explicit connections if given; else each controller's connection from the robot file,
    the running sim's for controllers without one (or without a robot file). The same connection
    given twice is opened once."""
    if explicit:
        return list(dict.fromkeys(explicit))
    configs = robot.controller_configs() if robot is not None else ()
    if not any(c.connection for c in configs):
        running = sim.running_connections()
        if not running:
            raise LinkError("no connection: give --connect CONN, add `connection = \"...\"` to the robot "
                            "file's [[controllers]], or start the sim with `tdcr sim start`")
        return running
    found = []
    for config in configs:
        connection = config.connection or sim_connection(config.index)
        if connection is None:
            raise LinkError(f"{robot.source}: controller {config.index} has no `connection` and no sim "
                            f"runs it: add one to its [[controllers]] table or `tdcr sim start --robot FILE`")
        found.append(connection)
    return list(dict.fromkeys(found))
