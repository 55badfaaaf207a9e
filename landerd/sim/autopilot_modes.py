"""ArduCopter's modes as the stand-in flies them: the numbers, and which it flies, arms in, or
flies only with a horizontal position estimate."""

from __future__ import annotations

from landerd.io.mavlink_codec import COPTER_MODE_NAMES, COPTER_MODES

# ArduCopter custom modes: the one table, in io/mavlink_codec (the stand-in speaks its numbers)
MODES = COPTER_MODES
MODE_NAMES = COPTER_MODE_NAMES
POSITION_MODES = {"GUIDED", "LOITER", "RTL", "POSHOLD", "BRAKE", "AUTO"}
FLYABLE_MODES = {"STABILIZE", "ALT_HOLD", "GUIDED", "LOITER", "LAND", "POSHOLD", "BRAKE",
                 "GUIDED_NOGPS", "RTL"}  # fmt: skip
ARMABLE_MODES = FLYABLE_MODES - {"LAND", "RTL", "BRAKE"}
