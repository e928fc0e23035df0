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


def command_name(controlword: int) -> str:
    """What a controlword asks a drive, for logs."""
    if controlword & FAULT_RESET:
        return "fault reset"
    if controlword & 0x0002 == 0:
        return "disable voltage"
    if controlword & 0x0007 == 0x0002:
        return "quick stop"
    return {0x0006: "shutdown", 0x0007: "switch on", 0x000F: "enable operation"}.get(
        controlword & 0x000F, f"0x{controlword:04X}") + (" + new set-point" if controlword & 0x0010 else "")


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


# Error codes (0x603F), as CiA 402 / CiA 301 (EMCY) tabulate the common ones.
ERROR_CODES = {
    0x0000: "no error",
    0x1000: "generic error",
    0x2110: "short circuit / earth leakage (input)",
    0x2211: "over-current in the drive (internal)",
    0x2220: "continuous over-current",
    0x2230: "short circuit / earth leakage (device)",
    0x2240: "earth leakage",
    0x2250: "short circuit, phase to phase",
    0x2310: "over-current",
    0x2320: "short circuit at the motor output",
    0x2330: "earth fault at the motor output",
    0x3110: "mains over-voltage",
    0x3120: "mains under-voltage",
    0x3130: "mains phase failure",
    0x3210: "DC-link over-voltage",
    0x3220: "DC-link under-voltage",
    0x3230: "DC-link load error",
    0x4110: "ambient over-temperature",
    0x4210: "device over-temperature",
    0x4310: "drive over-temperature",
    0x4410: "supply over-temperature",
    0x5112: "supply low voltage (24 V)",
    0x5113: "supply low voltage (5 V)",
    0x5210: "measurement circuit fault",
    0x5400: "power section fault",
    0x5441: "safe torque off active (STO input)",
    0x5530: "data storage (EEPROM) fault",
    0x6010: "software reset (watchdog)",
    0x6100: "internal software error",
    0x6320: "parameter error",
    0x7110: "brake chopper fault",
    0x7121: "motor blocked",
    0x7303: "resolver 1 fault",
    0x7305: "incremental encoder 1 fault",
    0x7306: "incremental encoder 2 fault",
    0x7310: "speed error (over-speed)",
    0x7320: "position sensor error",
    0x7500: "communication error",
    0x7510: "serial interface error",
    0x8110: "CAN overrun",
    0x8120: "CAN error passive",
    0x8130: "life guard / heartbeat error",
    0x8140: "recovered from bus-off",
    0x8400: "velocity control error",
    0x8500: "position control error",
    0x8611: "following error",
    0x8612: "position limit (reference limit)",
    0x8700: "sync controller error",
    0x9000: "external error",
    0xFF00: "manufacturer-specific error",
}

_CLASSES = {
    0x1: "generic", 0x2: "current", 0x3: "voltage", 0x4: "temperature", 0x5: "device hardware",
    0x6: "device software", 0x7: "additional modules", 0x8: "monitoring", 0x9: "external", 0xF: "device-specific",
}


def describe_error(code: int) -> str:
    """An error code in plain words: ``following error (0x8611)``; an unknown one by its class."""
    if code in ERROR_CODES:
        return f"{ERROR_CODES[code]} (0x{code:04X})"
    family = _CLASSES.get(code >> 12)
    return f"error 0x{code:04X}" + (f" ({family} class)" if family else "")
