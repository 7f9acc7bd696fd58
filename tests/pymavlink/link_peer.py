#!/usr/bin/env python3
"""An independent MAVLink peer for `flightd link`: pymavlink plays the autopilot.

Listens as the autopilot (udpin), sends what ArduPilot Copter sends (HEARTBEAT in GUIDED,
HOME_POSITION, LOCAL_POSITION_NED, EXTENDED_SYS_STATE in the air, and GPS_GLOBAL_ORIGIN only when asked with
MAV_CMD_REQUEST_MESSAGE, as GCS_Common.cpp does), with an EKF origin ~35 m from home and
2 m lower, and checks what the link sends:
  - MAV_CMD_REQUEST_MESSAGE for GPS_GLOBAL_ORIGIN (49);
  - its HEARTBEAT: MAV_TYPE_ONBOARD_CONTROLLER, MAV_AUTOPILOT_INVALID, component 191;
  - SET_MESSAGE_INTERVAL requests (COMMAND_LONG 511): all twelve streams of
    docs/link.md, each at its documented interval;
  - SET_POSITION_TARGET_LOCAL_NED: coordinate_frame, type_mask, NED values about the EKF
    origin, converted from the ENU setpoint the test published (--expect-ned N,E,D about
    home; this script adds home's offset from the origin itself) and --expect-yaw RAD;
  - with --key HEX: every frame from the link is signed and the signature validates.

Prints one JSON line with what it saw; exit 0 when every check passed, 1 otherwise.
Run with MAVLINK20=1 in the environment.
"""
import argparse
import json
import math
import os
import sys
import time

if os.environ.get("MAVLINK20") != "1":
    print("link_peer.py: set MAVLINK20=1 before running", file=sys.stderr)
    sys.exit(2)

try:
    from pymavlink import mavutil
except ImportError as e:  # CI installs pymavlink==2.4.50
    print(f"link_peer.py: pymavlink is missing ({e}); pip install pymavlink==2.4.50", file=sys.stderr)
    sys.exit(2)

GUIDED = 4
# docs/link.md, "What it sends": every stream the link asks for, with its interval in µs.
STREAM_INTERVALS_US = {
    0: 1e6,  # HEARTBEAT
    33: 4e4,  # GLOBAL_POSITION_INT, 25 Hz
    32: 4e4,  # LOCAL_POSITION_NED, 25 Hz
    30: 4e4,  # ATTITUDE, 25 Hz
    1: 5e5,  # SYS_STATUS
    147: 1e6,  # BATTERY_STATUS
    24: 2e5,  # GPS_RAW_INT
    242: 1e6,  # HOME_POSITION
    193: 5e5,  # EKF_STATUS_REPORT
    245: 5e5,  # EXTENDED_SYS_STATE
    85: 2e5,  # POSITION_TARGET_LOCAL_NED
    158: 5e5,  # MOUNT_STATUS
}
REQUIRED_STREAMS = set(STREAM_INTERVALS_US)
HOME = (37.4275, -122.1702, 30.0)
# The EKF origin: where the autopilot was powered up, ~22 m south, ~27 m east, 2 m lower.
ORIGIN = (37.4273, -122.1699, 28.0)


def home_about_origin_ned():
    """Home's NED offset from the EKF origin, m (WGS84 radii of curvature at the origin:
    exact to well under a millimetre over tens of metres)."""
    a, e2 = 6378137.0, 6.69437999014e-3
    lat = math.radians(ORIGIN[0])
    s2 = math.sin(lat) ** 2
    meridian = a * (1 - e2) / (1 - e2 * s2) ** 1.5
    normal = a / math.sqrt(1 - e2 * s2)
    north = math.radians(HOME[0] - ORIGIN[0]) * meridian
    east = math.radians(HOME[1] - ORIGIN[1]) * normal * math.cos(lat)
    down = -(HOME[2] - ORIGIN[2])
    return [north, east, down]


def main():
    ap = argparse.ArgumentParser()
    ap.add_argument("--port", type=int, required=True)
    ap.add_argument("--expect-ned", required=True)
    ap.add_argument("--expect-yaw", type=float, required=True)
    ap.add_argument("--key", default=None, help="64 hex digits: expect signed frames")
    ap.add_argument("--timeout", type=float, default=30.0)
    a = ap.parse_args()
    about_home = [float(v) for v in a.expect_ned.split(",")]
    expect = [x + o for x, o in zip(about_home, home_about_origin_ned())]

    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{a.port}", source_system=1, source_component=1)
    if a.key:
        key = bytes.fromhex(a.key)
        # Accept unsigned frames so they reach the count below: without the callback
        # pymavlink turns them into BAD_DATA ("Invalid signature"), which the loop skips,
        # and a link leaking unsigned frames would pass. A frame with a bad signature is
        # accepted too and counted both here and in mav.signing.badsig_count.
        conn.setup_signing(key, sign_outgoing=True, allow_unsigned_callback=lambda _mav, _msgid: True)
    mav = conn.mav

    seen = {
        "heartbeat": None,
        "streams": [],
        "target": None,
        "targets": 0,
        "signed_frames": 0,
        "unsigned_frames": 0,
        "bad_data": 0,
        "origin_requests": 0,
        "targets_before_origin": 0,
    }
    errors = []
    deadline = time.monotonic() + a.timeout
    next_hb = 0.0
    boot = time.monotonic()
    while time.monotonic() < deadline:
        now = time.monotonic()
        if now >= next_hb:
            next_hb = now + 0.2
            try:
                mav.heartbeat_send(
                    mavutil.mavlink.MAV_TYPE_QUADROTOR,
                    mavutil.mavlink.MAV_AUTOPILOT_ARDUPILOTMEGA,
                    mavutil.mavlink.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | mavutil.mavlink.MAV_MODE_FLAG_SAFETY_ARMED,
                    GUIDED,
                    mavutil.mavlink.MAV_STATE_ACTIVE,
                )
                mav.home_position_send(
                    int(HOME[0] * 1e7), int(HOME[1] * 1e7), int(HOME[2] * 1000), 0, 0, 0, [1, 0, 0, 0], 0, 0, 0
                )
                # Hovering at the planned point (the first setpoint of a session must be
                # near the vehicle), airborne with the take-off complete.
                mav.local_position_ned_send(int((now - boot) * 1000), expect[0], expect[1], expect[2], 0, 0, 0)
                mav.extended_sys_state_send(
                    mavutil.mavlink.MAV_VTOL_STATE_UNDEFINED, mavutil.mavlink.MAV_LANDED_STATE_IN_AIR
                )
            except Exception:
                # No peer address yet (udpin learns it from the first datagram).
                pass
        m = conn.recv_match(blocking=True, timeout=0.05)
        if m is None:
            continue
        t = m.get_type()
        if t == "BAD_DATA":
            seen["bad_data"] += 1
            continue
        if m.get_srcComponent() != 191:
            continue
        if getattr(m, "_signed", False):
            seen["signed_frames"] += 1
        else:
            seen["unsigned_frames"] += 1
        if t == "HEARTBEAT" and seen["heartbeat"] is None:
            seen["heartbeat"] = {
                "type": m.type,
                "autopilot": m.autopilot,
                "sysid": m.get_srcSystem(),
                "compid": m.get_srcComponent(),
            }
        elif t == "COMMAND_LONG" and m.command == mavutil.mavlink.MAV_CMD_SET_MESSAGE_INTERVAL:
            seen["streams"].append([int(m.param1), float(m.param2)])
        elif t == "COMMAND_LONG" and m.command == mavutil.mavlink.MAV_CMD_REQUEST_MESSAGE:
            mav.command_ack_send(m.command, mavutil.mavlink.MAV_RESULT_ACCEPTED)
            if int(m.param1) == 49:
                seen["origin_requests"] += 1
                mav.gps_global_origin_send(
                    round(ORIGIN[0] * 1e7), round(ORIGIN[1] * 1e7), round(ORIGIN[2] * 1000), 0
                )
        elif t == "SET_POSITION_TARGET_LOCAL_NED":
            if seen["origin_requests"] == 0:
                seen["targets_before_origin"] += 1
            seen["targets"] += 1
            seen["target"] = {
                "frame": m.coordinate_frame,
                "type_mask": m.type_mask,
                "ned": [m.x, m.y, m.z],
                "vel": [m.vx, m.vy, m.vz],
                "acc": [m.afx, m.afy, m.afz],
                "yaw": m.yaw,
                "target_system": m.target_system,
                "target_component": m.target_component,
            }
        done = (
            seen["heartbeat"] is not None
            and REQUIRED_STREAMS <= {s[0] for s in seen["streams"]}
            and seen["targets"] >= 5
        )
        if done:
            break

    hb = seen["heartbeat"]
    if hb is None:
        errors.append("no HEARTBEAT from component 191")
    else:
        if hb["type"] != mavutil.mavlink.MAV_TYPE_ONBOARD_CONTROLLER:
            errors.append(f"heartbeat type {hb['type']} is not MAV_TYPE_ONBOARD_CONTROLLER (18)")
        if hb["autopilot"] != mavutil.mavlink.MAV_AUTOPILOT_INVALID:
            errors.append(f"heartbeat autopilot {hb['autopilot']} is not MAV_AUTOPILOT_INVALID (8)")
    if seen["origin_requests"] == 0:
        errors.append("GPS_GLOBAL_ORIGIN (49) never requested with MAV_CMD_REQUEST_MESSAGE")
    if seen["targets_before_origin"] > 0:
        errors.append(f"{seen['targets_before_origin']} targets sent before the EKF origin was known")
    seen["expect_ned"] = expect
    missing = REQUIRED_STREAMS - {s[0] for s in seen["streams"]}
    if missing:
        errors.append(f"no SET_MESSAGE_INTERVAL for message ids {sorted(missing)}")
    for msg_id, interval in seen["streams"]:
        want = STREAM_INTERVALS_US.get(msg_id)
        if want is None:
            errors.append(f"SET_MESSAGE_INTERVAL for message id {msg_id}, which the link does not need")
        elif abs(interval - want) > 1e-3 * want:
            errors.append(f"message id {msg_id} asked every {interval} µs, expected {want}")
    tgt = seen["target"]
    if tgt is None:
        errors.append("no SET_POSITION_TARGET_LOCAL_NED")
    else:
        if tgt["frame"] != mavutil.mavlink.MAV_FRAME_LOCAL_NED:
            errors.append(f"coordinate_frame {tgt['frame']} is not MAV_FRAME_LOCAL_NED (1)")
        if tgt["type_mask"] != 0:
            errors.append(f"type_mask {tgt['type_mask']} is not 0 (pos+vel+acc+yaw+yaw rate: every field used)")
        for i, (got, want) in enumerate(zip(tgt["ned"], expect)):
            if abs(got - want) > 0.02:
                errors.append(f"NED[{i}] = {got}, expected {want}")
        if abs(math.remainder(tgt["yaw"] - a.expect_yaw, 2 * math.pi)) > 1e-4:
            errors.append(f"yaw {tgt['yaw']} expected {a.expect_yaw}")
        if (tgt["target_system"], tgt["target_component"]) != (1, 1):
            errors.append("target is not system 1 component 1")
    if a.key:
        sig = mav.signing
        seen["goodsig"] = sig.goodsig_count
        seen["badsig"] = sig.badsig_count
        if seen["unsigned_frames"] > 0:
            errors.append(f"{seen['unsigned_frames']} unsigned frames from the link")
        if sig.goodsig_count == 0 or sig.badsig_count > 0:
            errors.append(f"signatures: {sig.goodsig_count} good, {sig.badsig_count} bad")
    seen["errors"] = errors
    print(json.dumps(seen))
    sys.exit(0 if not errors else 1)


if __name__ == "__main__":
    main()
