"""Pictures of the simulated world: offscreen PNG snapshots and MuJoCo's passive viewer.

Rules:
- mujoco is imported here (hal/sim/ only) and lazily, inside the functions; avisd calls these functions
  and never imports mujoco itself.
- The GL back end: $MUJOCO_GL if set (egl, osmesa, glfw), else glfw when a display exists ($DISPLAY or
  $WAYLAND_DISPLAY), else egl (headless: Mesa's EGL or a GPU driver). The offscreen GL context is made
  here, per renderer, so the choice holds even if mujoco was imported before.
- Rendering never takes a run down: whatever stops it (no display, no EGL, no GL library) is one
  `RenderUnavailable` line; callers print it and go on.
- The scene is read under the world's lock (the bus worker thread may be stepping the physics).
- The side camera: a free camera on the robot's centre of mass, looking along +y at the x-z plane the
  scenario pipelines lie in, so the crawl direction is to the right and up is up (hal/sim/model.py).
- The passive viewer is synced at most every `min_interval_s` of wall time (time.monotonic: display
  pacing, not control timing), so drawing never slows the tick; the viewer's own thread draws.
"""

from __future__ import annotations

import os
import struct
import threading
import time
import warnings
import zlib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

BACKENDS = ("egl", "osmesa", "glfw")


class RenderUnavailable(RuntimeError):
    """This machine cannot render (one line: why, and what would help)."""


@dataclass(frozen=True)
class SideCamera:
    """A free camera tracking the robot, seen from its right side (the pipeline plane is x-z)."""

    distance_m: float = 1.4
    azimuth_deg: float = 90.0  # looking along +y: x (the crawl direction) to the right
    elevation_deg: float = -12.0  # a little from above, so the pipe's crown shows
    lookat_up_m: float = 0.05  # aim a little above the centre of mass


def has_display(environ: Mapping[str, str] = os.environ) -> bool:
    return bool(environ.get("DISPLAY") or environ.get("WAYLAND_DISPLAY"))


def gl_backend(environ: Mapping[str, str] = os.environ) -> str:
    """The GL back end offscreen rendering will use (see the module rules)."""
    chosen = environ.get("MUJOCO_GL", "").strip().lower()
    if chosen in BACKENDS:
        return chosen
    return "glfw" if has_display(environ) else "egl"


def _gl_context(backend: str, width: int, height: int) -> Any:
    try:
        if backend == "egl":
            if os.environ.get("PYOPENGL_PLATFORM", "egl").lower() != "egl":
                platform = os.environ["PYOPENGL_PLATFORM"]
                raise RenderUnavailable(f"MUJOCO_GL=egl needs PYOPENGL_PLATFORM=egl (it is {platform!r})")
            from mujoco.egl import GLContext
        elif backend == "osmesa":
            from mujoco.osmesa import GLContext
        else:
            from mujoco.glfw import GLContext
        return GLContext(width, height)
    except RenderUnavailable:
        raise
    except Exception as exc:  # ImportError, OSError, the back end's own errors: all mean "cannot render"
        hint = (
            "install Mesa's EGL (libegl1, libgl1-mesa-dri) or a GPU driver, or set MUJOCO_GL=osmesa"
            if backend == "egl"
            else "check the display and its GL driver"
        )
        detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
        raise RenderUnavailable(
            f"cannot render offscreen with MUJOCO_GL={backend} ({detail}); {hint}"
        ) from None


class SnapshotRenderer:
    """Offscreen pictures of one SimWorld (make it, call snapshot() at chosen ticks, close() it)."""

    def __init__(
        self,
        world: Any,
        width: int = 640,
        height: int = 480,
        *,
        camera: SideCamera | None = None,
        backend: str | None = None,
    ) -> None:
        import mujoco

        self.world = world
        self.width, self.height = width, height
        self.camera = camera or SideCamera()
        model = world.model
        if width > model.vis.global_.offwidth or height > model.vis.global_.offheight:
            raise RenderUnavailable(
                f"snapshot {width}x{height} is larger than the model's offscreen buffer "
                f"{model.vis.global_.offwidth}x{model.vis.global_.offheight}"
            )
        self.backend = backend or gl_backend()
        with warnings.catch_warnings():  # GLFW warns on stderr before failing: keep it to our one line
            warnings.simplefilter("ignore")
            self._gl = _gl_context(self.backend, width, height)
            try:
                self._gl.make_current()
                self._ctx = mujoco.MjrContext(model, mujoco.mjtFontScale.mjFONTSCALE_150.value)
                mujoco.mjr_setBuffer(mujoco.mjtFramebuffer.mjFB_OFFSCREEN.value, self._ctx)
            except Exception as exc:  # a context that cannot be made current: same one-line report
                self._gl.free()
                detail = str(exc).split(",")[0]
                raise RenderUnavailable(
                    f"cannot render offscreen with MUJOCO_GL={self.backend} ({detail})"
                ) from None
        self._scene = mujoco.MjvScene(model, maxgeom=2000)
        self._option = mujoco.MjvOption()
        self._cam = mujoco.MjvCamera()
        self._cam.type = mujoco.mjtCamera.mjCAMERA_FREE.value
        self._rect = mujoco.MjrRect(0, 0, width, height)
        self._root = model.body("hind_foot").id

    def render(self, label: str = "") -> NDArray[np.uint8]:
        """The current picture, (height, width, 3) RGB, top row first; `label` goes top left."""
        import mujoco

        w = self.world
        cam = self.camera
        lock = getattr(w, "_lock", None)
        if lock is not None:
            lock.acquire()
        try:
            com = np.array(w.data.subtree_com[self._root], dtype=float)
            self._cam.lookat[:] = com + np.array([0.0, 0.0, cam.lookat_up_m])
            self._cam.distance = cam.distance_m
            self._cam.azimuth = cam.azimuth_deg
            self._cam.elevation = cam.elevation_deg
            mujoco.mjv_updateScene(
                w.model, w.data, self._option, None, self._cam, mujoco.mjtCatBit.mjCAT_ALL.value, self._scene
            )
        finally:
            if lock is not None:
                lock.release()
        self._gl.make_current()
        mujoco.mjr_render(self._rect, self._scene, self._ctx)
        if label:
            mujoco.mjr_overlay(
                mujoco.mjtFont.mjFONT_NORMAL.value,
                mujoco.mjtGridPos.mjGRID_TOPLEFT.value,
                self._rect,
                label,
                "",
                self._ctx,
            )
        rgb = np.empty((self.height, self.width, 3), dtype=np.uint8)
        mujoco.mjr_readPixels(rgb, None, self._rect, self._ctx)
        return np.flipud(rgb)

    def snapshot(self, path: str | Path, *, label: str = "") -> Path:
        """Render now and write a PNG; `label` is drawn in the top-left corner."""
        p = Path(path)
        p.parent.mkdir(parents=True, exist_ok=True)
        write_png(p, self.render(label))
        return p

    def close(self) -> None:
        ctx = getattr(self, "_ctx", None)
        if ctx is not None:
            self._gl.make_current()
            ctx.free()
            self._ctx = None
        gl = getattr(self, "_gl", None)
        if gl is not None:
            gl.free()
            self._gl = None


def snapshot(
    world: Any,
    path_png: str | Path,
    width: int = 640,
    height: int = 480,
    *,
    camera: SideCamera | None = None,
) -> Path:
    """One offscreen PNG of the world now (raises RenderUnavailable when the machine cannot render)."""
    r = SnapshotRenderer(world, width, height, camera=camera)
    try:
        return r.snapshot(path_png)
    finally:
        r.close()


def write_png(path: str | Path, rgb: NDArray[np.uint8]) -> None:
    """An 8-bit RGB PNG, written with zlib (no imaging library needed under hal/)."""
    h, w, _ = rgb.shape
    raw = b"".join(b"\x00" + rgb[y].tobytes() for y in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data)) + tag + data + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)
        )

    png = (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 2, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(raw, 6))
        + chunk(b"IEND", b"")
    )
    Path(path).write_bytes(png)


class PassiveViewer:
    """MuJoCo's viewer window on a running SimWorld; sync() from the loop's observer, close() at the end."""

    def __init__(self, world: Any, *, min_interval_s: float = 1 / 30) -> None:
        if not has_display():
            raise RenderUnavailable(
                "--view needs a display (DISPLAY or WAYLAND_DISPLAY is not set); running without the viewer"
            )
        try:
            import mujoco.viewer

            before = set(threading.enumerate())
            self._handle: Any = mujoco.viewer.launch_passive(world.model, world.data)
            # The viewer's render thread: joined at close(), or GLFW's atexit terminate races it (segfault).
            self._threads = [t for t in threading.enumerate() if t not in before]
        except Exception as exc:  # no GLFW, no GL on the display, macOS without mjpython
            detail = str(exc).splitlines()[0] if str(exc) else type(exc).__name__
            raise RenderUnavailable(f"cannot open the MuJoCo viewer ({detail}); running without it") from None
        self.world = world
        self.min_interval_s = min_interval_s
        self._last_s = -float("inf")
        with self._handle.lock():
            cam = self._handle.cam  # follow the robot; the user can still turn and zoom
            cam.type = mujoco.mjtCamera.mjCAMERA_TRACKING.value
            cam.trackbodyid = world.model.body("hind_foot").id
            cam.azimuth, cam.elevation, cam.distance = 90.0, -12.0, 1.4

    def sync(self) -> None:
        """Copy the world into the viewer, at most every min_interval_s of wall time; cheap otherwise."""
        now_s = time.monotonic()
        if now_s - self._last_s < self.min_interval_s or not self._handle.is_running():
            return
        self._last_s = now_s
        lock = getattr(self.world, "_lock", None)
        if lock is not None:
            lock.acquire()
        try:
            self._handle.sync()
        finally:
            if lock is not None:
                lock.release()

    def is_running(self) -> bool:
        return bool(self._handle.is_running())

    def close(self, timeout_s: float = 5.0) -> None:
        """Close the window and wait (bounded) for the viewer's thread to finish drawing."""
        self._handle.close()
        for t in self._threads:
            t.join(timeout=timeout_s)
