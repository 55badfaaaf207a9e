"""landerd: lands an ArduPilot quadcopter on a static or moving platform with an NMPC-CBF."""

__version__ = "0.1.0"
