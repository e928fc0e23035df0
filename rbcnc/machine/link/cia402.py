"""CiA 402 (IEC 61800-7-201) words and states, as drive-link.md tabulates them."""

from __future__ import annotations

# controlwords
SHUTDOWN = 0x0006
SWITCH_ON = 0x0007
ENABLE_OPERATION = 0x000F
NEW_SET_POINT = 0x001F  # enable operation + bit 4
QUICK_STOP = 0x0002
DISABLE_VOLTAGE = 0x0000
FAULT_RESET = 0x0080

# statusword states (masked with 0x006F; fault with 0x004F)
STATE_MASK = 0x006F
FAULT_MASK = 0x004F
SWITCH_ON_DISABLED = 0x0040
READY_TO_SWITCH_ON = 0x0021
SWITCHED_ON = 0x0023
OPERATION_ENABLED = 0x0027
QUICK_STOP_ACTIVE = 0x0007
FAULT = 0x0008

TARGET_REACHED = 1 << 10
INTERNAL_LIMIT = 1 << 11
SET_POINT_ACK = 1 << 12

PROFILE_POSITION = 1


def is_fault(statusword: int) -> bool:
    return statusword & FAULT_MASK == FAULT


def state_name(statusword: int) -> str:
    if is_fault(statusword):
        return "fault"
    return {
        SWITCH_ON_DISABLED: "switch on disabled",
        READY_TO_SWITCH_ON: "ready to switch on",
        SWITCHED_ON: "switched on",
        OPERATION_ENABLED: "operation enabled",
        QUICK_STOP_ACTIVE: "quick stop active",
    }.get(statusword & STATE_MASK, f"statusword 0x{statusword:04X}")
