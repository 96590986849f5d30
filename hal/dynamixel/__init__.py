"""Dynamixel Protocol 2.0: the pure codec (protocol2), the X-series control table, and the SDK driver.

Rules: `protocol2` and `control_table` are pure; `driver` is the only module here that imports
dynamixel_sdk, so importing this package does not import the SDK.
"""

from hal.dynamixel.protocol2 import bus_time_ms

__all__ = ["bus_time_ms"]
