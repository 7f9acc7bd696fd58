"""pymavlink as an independent peer of `flightd sim`.

Usage: MAVLINK20=1 python3 sim_commands.py PORT

Connects to the sim's UDP port like a GCS, checks what the sim publishes (HEARTBEAT,
GLOBAL_POSITION_INT, LOCAL_POSITION_NED decoded by pymavlink) and that it obeys pymavlink's
commands: SET_MESSAGE_INTERVAL, GUIDED, arm, takeoff to 10 m, a SET_POSITION_TARGET_LOCAL_NED,
LOITER. Prints OK and exits 0 on success; prints FAIL: ... and exits 1 otherwise.
Every wait has a generous deadline (CI runs on two loaded cores).
"""
import os
import sys
import time

os.environ.setdefault("MAVLINK20", "1")
from pymavlink import mavutil  # noqa: E402

DEADLINE_S = 40.0


def fail(msg):
    print("FAIL: " + msg, flush=True)
    sys.exit(1)


def main():
    port = int(sys.argv[1])
    m = mavutil.mavlink_connection(
        "udpout:127.0.0.1:%d" % port, source_system=255, source_component=190, dialect="ardupilotmega"
    )
    mav = mavutil.mavlink

    def gcs_heartbeat():
        m.mav.heartbeat_send(mav.MAV_TYPE_GCS, mav.MAV_AUTOPILOT_INVALID, 0, 0, 0)

    def wait(what, type_, pred, deadline_s=DEADLINE_S):
        end = time.time() + deadline_s
        last = None
        next_hb = 0.0
        while time.time() < end:
            if time.time() > next_hb:
                gcs_heartbeat()
                next_hb = time.time() + 1.0
            msg = m.recv_match(type=type_, blocking=True, timeout=0.5)
            if msg is None:
                continue
            if msg.get_srcSystem() != 1 or msg.get_srcComponent() != 1:
                fail("%s from system %d component %d, expected 1/1" % (type_, msg.get_srcSystem(), msg.get_srcComponent()))
            last = msg
            if pred(msg):
                return msg
        fail("timed out waiting for %s; last %s: %s" % (what, type_, last))

    def command(cmd, params, expect=mav.MAV_RESULT_ACCEPTED):
        p = list(params) + [0.0] * (7 - len(params))
        for _ in range(8):
            m.mav.command_long_send(1, 1, cmd, 0, *p)
            end = time.time() + 2.0
            while time.time() < end:
                ack = m.recv_match(type="COMMAND_ACK", blocking=True, timeout=0.5)
                if ack is not None and ack.command == cmd:
                    if ack.result != expect:
                        fail("command %d: result %d, expected %d" % (cmd, ack.result, expect))
                    return
        fail("no COMMAND_ACK for command %d" % cmd)

    # The sim answers whoever sent to it last: say hello until it talks back.
    hb = wait("first HEARTBEAT", "HEARTBEAT", lambda h: True)
    if hb.type != mav.MAV_TYPE_QUADROTOR or hb.autopilot != mav.MAV_AUTOPILOT_ARDUPILOTMEGA:
        fail("heartbeat type %d autopilot %d" % (hb.type, hb.autopilot))
    if hb.custom_mode != 0 or hb.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED:
        fail("boot state should be STABILIZE disarmed: %s" % hb)
    if not hb.base_mode & mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED:
        fail("custom mode flag missing: %s" % hb)

    # Ask for position at 10 Hz and an unknown stream (refused).
    command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, [33, 100000])
    command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, [32, 100000])
    command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, [9999, 100000], expect=mav.MAV_RESULT_UNSUPPORTED)

    # Disarmed in LAND cannot arm: the ACK says so.
    command(mav.MAV_CMD_DO_SET_MODE, [mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 9])
    command(mav.MAV_CMD_COMPONENT_ARM_DISARM, [1], expect=mav.MAV_RESULT_FAILED)

    # GUIDED, arm, take off to 10 m.
    command(mav.MAV_CMD_DO_SET_MODE, [mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 4])
    wait("GUIDED in the heartbeat", "HEARTBEAT", lambda h: h.custom_mode == 4)
    command(mav.MAV_CMD_COMPONENT_ARM_DISARM, [1])
    wait("armed in the heartbeat", "HEARTBEAT", lambda h: h.base_mode & mav.MAV_MODE_FLAG_SAFETY_ARMED)
    command(mav.MAV_CMD_NAV_TAKEOFF, [0, 0, 0, 0, 0, 0, 10])
    g = wait("relative_alt ~10 m", "GLOBAL_POSITION_INT", lambda g: abs(g.relative_alt - 10000) < 300)
    loc = wait("LOCAL_POSITION_NED z ~ -10", "LOCAL_POSITION_NED", lambda p: abs(p.z + 10.0) < 0.3)
    if abs(loc.x) > 0.5 or abs(loc.y) > 0.5:
        fail("takeoff drifted: %s" % loc)
    # Disarming in the air is refused.
    command(mav.MAV_CMD_COMPONENT_ARM_DISARM, [0], expect=mav.MAV_RESULT_FAILED)

    # A position target in LOCAL_NED: 6 m north, 4 m west, 12 m up; position only (3576).
    goal = (6.0, -4.0, -12.0)
    mask = 0b110111111000
    end = time.time() + DEADLINE_S
    reached = None
    while time.time() < end and reached is None:
        m.mav.set_position_target_local_ned_send(
            0, 1, 1, mav.MAV_FRAME_LOCAL_NED, mask, goal[0], goal[1], goal[2], 0, 0, 0, 0, 0, 0, 0, 0
        )
        gcs_heartbeat()
        t_end = time.time() + 0.5
        while time.time() < t_end:
            p = m.recv_match(type="LOCAL_POSITION_NED", blocking=True, timeout=0.2)
            if p is not None and abs(p.x - goal[0]) < 0.3 and abs(p.y - goal[1]) < 0.3 and abs(p.z - goal[2]) < 0.3:
                reached = p
                break
    if reached is None:
        fail("never reached the LOCAL_NED target %s" % (goal,))
    # GLOBAL_POSITION_INT agrees: 12 m above home.
    wait("relative_alt ~12 m", "GLOBAL_POSITION_INT", lambda g: abs(g.relative_alt - 12000) < 300)

    # HOME_POSITION as a stream at 2 Hz.
    command(mav.MAV_CMD_SET_MESSAGE_INTERVAL, [242, 500000])
    h = wait("HOME_POSITION", "HOME_POSITION", lambda h: True)
    if abs(h.latitude - g.lat) > 20000 or abs(h.longitude - g.lon) > 20000:
        fail("home %s far from the vehicle %s" % (h, g))

    # LOITER.
    command(mav.MAV_CMD_DO_SET_MODE, [mav.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, 5])
    wait("LOITER in the heartbeat", "HEARTBEAT", lambda h: h.custom_mode == 5)
    # And back to GUIDED through pymavlink's own mode API (SET_MODE or DO_SET_MODE).
    m.target_system, m.target_component = 1, 1
    m.set_mode(4)
    wait("GUIDED again", "HEARTBEAT", lambda h: h.custom_mode == 4)
    print("OK", flush=True)


if __name__ == "__main__":
    main()
