"""Hardware abstraction for AVIS-II: ports, real drivers, the simulated world and device emulators.

Rules:
- Every device library (dynamixel_sdk, serial, gpiozero, mujoco) is imported under `hal/` and only here.
- `hal` never imports `avisd` or `controller`.
- No device library's error type or integer result code leaves `hal/`: drivers raise `hal.errors`.
"""
