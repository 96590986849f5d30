"""The Arduino Nano sensor board: wire codec (pure), asyncio serial driver, reference firmware (C).

Rules: `codec` is pure and is the reference for the wire format; `driver` is the only module here
that imports pyserial.
"""
