"""COMMAND_LONG / COMMAND_INT handling: every command gets exactly one COMMAND_ACK.

``handle`` returns a MAV_RESULT to acknowledge now, or None when the command was handed to the
simulation and its ACK follows once the outcome is known (DO_SET_MISSION_CURRENT re-plans).
Messages a command asks for are sent after its ACK (the order QGC and MAVSDK expect).
"""

from __future__ import annotations

import math
from typing import TYPE_CHECKING, Callable

from pymavlink.dialects.v20 import common as mavlink

from .streams import STREAM_NAMES

if TYPE_CHECKING:
    from .bridge import MavlinkBridge

CAPABILITIES = (mavlink.MAV_PROTOCOL_CAPABILITY_MISSION_INT | mavlink.MAV_PROTOCOL_CAPABILITY_COMMAND_INT
                | mavlink.MAV_PROTOCOL_CAPABILITY_MAVLINK2 | mavlink.MAV_PROTOCOL_CAPABILITY_PARAM_ENCODE_C_CAST)
SW_VERSION = (0, 1, 0)
FIRMWARE_VERSION_TYPE_DEV = 0

# Commands that only read: allowed from unsigned peers when signing is on. Everything else writes.
READ_ONLY_COMMANDS = {mavlink.MAV_CMD_REQUEST_MESSAGE, mavlink.MAV_CMD_GET_MESSAGE_INTERVAL,
                      mavlink.MAV_CMD_GET_HOME_POSITION, mavlink.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES,
                      mavlink.MAV_CMD_REQUEST_PROTOCOL_VERSION}
SERVED_ON_REQUEST = {mavlink.MAVLINK_MSG_ID_AUTOPILOT_VERSION, mavlink.MAVLINK_MSG_ID_HOME_POSITION,
                     mavlink.MAVLINK_MSG_ID_MESSAGE_INTERVAL} | set(STREAM_NAMES)

After = Callable[[], None]     # sent after the ACK


def autopilot_version(bridge: "MavlinkBridge") -> object:
    major, minor, patch = SW_VERSION
    sw = (major << 24) | (minor << 16) | (patch << 8) | FIRMWARE_VERSION_TYPE_DEV
    return bridge.link.mav.autopilot_version_encode(CAPABILITIES, sw, 0, 0, 0, b"4dcosim\0", b"\0" * 8, b"\0" * 8,
                                                    0, 0, 0x4D000000 + bridge.options.system_id)


def handle(bridge: "MavlinkBridge", command: int, p: tuple[float, ...], partner: tuple[int, int],
           after: list[After]) -> int | None:
    """Act on one command; returns the MAV_RESULT (or None: ACK deferred). ``after`` collects replies."""
    R = mavlink
    if command in (R.MAV_CMD_REQUEST_MESSAGE, R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES, R.MAV_CMD_GET_HOME_POSITION):
        if command == R.MAV_CMD_REQUEST_AUTOPILOT_CAPABILITIES:
            msg_id = R.MAVLINK_MSG_ID_AUTOPILOT_VERSION
        elif command == R.MAV_CMD_GET_HOME_POSITION:
            msg_id = R.MAVLINK_MSG_ID_HOME_POSITION
        else:
            if not math.isfinite(p[0]):
                return R.MAV_RESULT_DENIED
            msg_id = int(p[0])
        if msg_id not in SERVED_ON_REQUEST:
            return R.MAV_RESULT_UNSUPPORTED
        if msg_id == R.MAVLINK_MSG_ID_AUTOPILOT_VERSION:
            after.append(lambda: bridge.send(autopilot_version(bridge)))
        elif msg_id == R.MAVLINK_MSG_ID_MESSAGE_INTERVAL:
            if not (math.isfinite(p[1]) and 0 <= p[1] <= 65535):   # MESSAGE_INTERVAL.message_id is uint16
                return R.MAV_RESULT_DENIED
            name = STREAM_NAMES.get(int(p[1]))
            interval = bridge.schedule.interval_us(name) if name else 0
            after.append(lambda: bridge.send(bridge.link.mav.message_interval_encode(int(p[1]), interval)))
        else:
            name = STREAM_NAMES.get(msg_id) or "HOME_POSITION"
            if not bridge.can_build(name):
                return R.MAV_RESULT_TEMPORARILY_REJECTED      # no simulation state yet
            after.append(lambda: bridge.send_stream(name))
        return R.MAV_RESULT_ACCEPTED
    if command == R.MAV_CMD_SET_MESSAGE_INTERVAL:
        name = STREAM_NAMES.get(int(p[0]) if math.isfinite(p[0]) else -1)
        if name is None:
            return R.MAV_RESULT_UNSUPPORTED
        try:
            bridge.set_stream_rate_interval(name, p[1])
        except ValueError as exc:
            bridge.statustext(mavlink.MAV_SEVERITY_WARNING, str(exc))
            return R.MAV_RESULT_DENIED
        return R.MAV_RESULT_ACCEPTED
    if command == R.MAV_CMD_GET_MESSAGE_INTERVAL:
        msg_id = int(p[0]) if math.isfinite(p[0]) else -1
        if not 0 <= msg_id <= 65535:   # MESSAGE_INTERVAL.message_id is uint16
            return R.MAV_RESULT_DENIED
        name = STREAM_NAMES.get(msg_id)
        interval = bridge.schedule.interval_us(name) if name else 0     # 0 = not available
        after.append(lambda: bridge.send(bridge.link.mav.message_interval_encode(msg_id, interval)))
        return R.MAV_RESULT_ACCEPTED
    if command == R.MAV_CMD_DO_SET_MISSION_CURRENT:
        return bridge.set_mission_current(int(p[0]) if math.isfinite(p[0]) else -1, partner, command)
    if command == R.MAV_CMD_MISSION_START:
        return R.MAV_RESULT_ACCEPTED if bridge.running else R.MAV_RESULT_TEMPORARILY_REJECTED
    if command == R.MAV_CMD_COMPONENT_ARM_DISARM:
        return R.MAV_RESULT_ACCEPTED if p[0] == 1 else R.MAV_RESULT_DENIED   # in flight: cannot disarm
    return R.MAV_RESULT_UNSUPPORTED
