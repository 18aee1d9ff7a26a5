"""Dynamixel MX-28 backend (Protocol 1.0 and 2.0) over the ROBOTIS dynamixel_sdk."""

from .backend import DynamixelBackend, ScanResult, scan  # noqa: F401
from .config import DynamixelConfig, JointServo, load_config  # noqa: F401
