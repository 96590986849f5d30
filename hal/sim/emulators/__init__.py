"""Device emulators on ptys: a Protocol 2.0 servo bus and the sensor board, speaking the real wire formats.

Rules: pure Python plus the HAL's own codecs; no device library is imported (clients connect with the
real dynamixel_sdk / pyserial through the pty path). Each emulator runs in one daemon thread, stops on
`stop()`, and is backed by a standalone model or a pluggable plant/source object.
"""
