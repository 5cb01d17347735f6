"""A standard MAVLink client (pymavlink's mavutil, none of tdcr's link code) talks to a sim controller."""

from __future__ import annotations

import time

from pymavlink import mavutil

from tdcr import protocol


def _gcs(connection: str):
    # A GCS announces itself first; the sim answers whoever talks to it.
    link = mavutil.mavlink_connection(connection, source_system=255, source_component=190)
    link.mav.heartbeat_send(mavutil.mavlink.MAV_TYPE_GCS, mavutil.mavlink.MAV_AUTOPILOT_INVALID, 0, 0, 0)
    return link


def test_mavutil_sees_heartbeat_lists_and_sets_parameters(start_sim):
    state = start_sim("prototype")
    link = _gcs(state.connections[0])
    try:
        hb = link.recv_match(type="HEARTBEAT", blocking=True, timeout=5)
        assert hb is not None, "no HEARTBEAT from the sim controller"
        assert hb.get_srcComponent() == 25  # MAV_COMP_ID_USER1 + controller index 0
        link.target_system, link.target_component = hb.get_srcSystem(), hb.get_srcComponent()

        link.mav.param_request_list_send(link.target_system, link.target_component)
        params: dict[str, float] = {}
        expected = None
        deadline = time.monotonic() + 10
        while time.monotonic() < deadline and (expected is None or len(params) < expected):
            msg = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=1)
            if msg is not None:
                params[msg.param_id] = msg.param_value
                expected = msg.param_count
        assert expected is not None and len(params) == expected, f"got {len(params)} of {expected} parameters"
        assert params["WDG_TIMEOUT_MS"] == 200

        # PARAM_SET is always answered with PARAM_VALUE: the new value when accepted ...
        link.param_set_send("WDG_TIMEOUT_MS", 300, mavutil.mavlink.MAV_PARAM_TYPE_INT32)
        reply = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
        assert reply is not None and reply.param_id == "WDG_TIMEOUT_MS" and reply.param_value == 300
        # ... and the unchanged value when out of range.
        link.param_set_send("WDG_TIMEOUT_MS", 1e9, mavutil.mavlink.MAV_PARAM_TYPE_INT32)
        reply = link.recv_match(type="PARAM_VALUE", blocking=True, timeout=3)
        assert reply is not None and reply.param_value == 300
    finally:
        link.close()
