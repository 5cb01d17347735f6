"""MAVLink link to the segment controllers: channels, discovery, identity, commands, params, telemetry, clocks."""

from tdcr.link.channel import Channel
from tdcr.link.commands import (CommandAck, CommandClient, CommandDenied, CommandFailed, CommandRejected,
                                CommandTimeout, CommandUnsupported)
from tdcr.link.heartbeat import HeartbeatSender, send_gcs_heartbeat
from tdcr.link.identity import SegmentInfo, check_dialect, discover, read_segment_infos
from tdcr.link.params import Param, ParamClient
from tdcr.link.robot_link import Controller, RobotLink, state_name
from tdcr.link.telemetry import CableState, ControllerStatus, Heartbeat, StatusText, Telemetry
from tdcr.link.timesync import ClockMap, ClockSample, ClockSync

__all__ = [
    "CableState", "Channel", "ClockMap", "ClockSample", "ClockSync", "CommandAck", "CommandClient",
    "CommandDenied", "CommandFailed", "CommandRejected", "CommandTimeout", "CommandUnsupported",
    "Controller", "ControllerStatus", "Heartbeat", "HeartbeatSender", "Param", "ParamClient",
    "RobotLink", "SegmentInfo", "StatusText", "Telemetry", "check_dialect", "discover",
    "read_segment_infos", "send_gcs_heartbeat", "state_name",
]
