"""hal.sim.render: offscreen snapshots (where the machine can render), the PNG writer, viewer fallback."""

from __future__ import annotations

import struct
import zlib
from pathlib import Path

import numpy as np
import pytest

from hal.sim import render


def read_png_rgb(path: Path) -> np.ndarray:
    """Decode the 8-bit RGB, filter-0 PNGs that render.write_png writes."""
    data = path.read_bytes()
    assert data[:8] == b"\x89PNG\r\n\x1a\n"
    pos, idat, size = 8, b"", (0, 0)
    while pos < len(data):
        (n,) = struct.unpack(">I", data[pos : pos + 4])
        tag, body = data[pos + 4 : pos + 8], data[pos + 8 : pos + 8 + n]
        if tag == b"IHDR":
            size = struct.unpack(">II", body[:8])
        elif tag == b"IDAT":
            idat += body
        pos += 12 + n
    w, h = size
    raw = np.frombuffer(zlib.decompress(idat), dtype=np.uint8).reshape(h, 1 + 3 * w)
    return raw[:, 1:].reshape(h, w, 3)


def test_png_writer_round_trips_pixels(tmp_path: Path) -> None:
    rgb = np.random.default_rng(0).integers(0, 256, size=(7, 5, 3), dtype=np.uint8)
    render.write_png(tmp_path / "x.png", rgb)
    assert np.array_equal(read_png_rgb(tmp_path / "x.png"), rgb)


def test_headless_machine_renders_with_egl() -> None:
    assert render.gl_backend({}) == "egl"


def test_display_selects_glfw_and_mujoco_gl_wins() -> None:
    assert render.gl_backend({"DISPLAY": ":0"}) == "glfw"
    assert render.gl_backend({"DISPLAY": ":0", "MUJOCO_GL": "osmesa"}) == "osmesa"


def test_viewer_without_display_is_one_line(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    with pytest.raises(render.RenderUnavailable) as info:
        render.PassiveViewer(object())
    assert "needs a display" in str(info.value) and "\n" not in str(info.value)


def test_snapshot_shows_the_robot_on_the_pipe(tmp_path: Path) -> None:
    from hal.sim import make_world

    world = make_world("straight")
    try:
        path = render.snapshot(world, tmp_path / "snap.png", 320, 240)
    except render.RenderUnavailable as exc:
        pytest.skip(f"this machine cannot render offscreen: {exc}")
    rgb = read_png_rgb(path).astype(int)
    assert rgb.shape == (240, 320, 3)
    orange = (rgb[..., 0] > 150) & (rgb[..., 1] > 50) & (rgb[..., 1] < 170) & (rgb[..., 2] < 80)
    grey = (abs(rgb[..., 0] - rgb[..., 2]) < 20) & (rgb[..., 1] > 60)
    assert orange.sum() > 200, "no robot (orange) pixels in the side view"
    assert grey.sum() > 2000, "no pipe (grey) pixels in the side view"


def test_sim_snapshot_ticks_write_pngs(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    import json

    from avisd.cli import main

    out = tmp_path / "snaps"
    argv = ["sim", "straight", "--max-sim-s", "0.5", "--json", "--snapshot-ticks", "2,5"]
    main([*argv, "--snapshot-dir", str(out), "--snapshot-size", "160x120"])
    captured = capsys.readouterr()
    if "cannot render" in captured.err:
        pytest.skip(f"this machine cannot render offscreen: {captured.err.strip()}")
    snaps = json.loads(captured.out)["trials"][0]["snapshots"]
    assert [Path(p).name for p in snaps] == ["straight-tick000002.png", "straight-tick000005.png"]
    assert all(read_png_rgb(Path(p)).shape == (120, 160, 3) for p in snaps)


def test_sim_view_without_display_says_so_and_runs_on(
    monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    import json

    from avisd.cli import main

    monkeypatch.delenv("DISPLAY", raising=False)
    monkeypatch.delenv("WAYLAND_DISPLAY", raising=False)
    main(["sim", "straight", "--max-sim-s", "0.5", "--json", "--view"])
    captured = capsys.readouterr()
    assert captured.err.count("--view needs a display") == 1
    assert json.loads(captured.out)["trials"][0]["ticks"] >= 10


def test_viewer_opens_syncs_and_closes_on_a_display() -> None:
    if not render.has_display():
        pytest.skip("no display (DISPLAY/WAYLAND_DISPLAY unset); e.g. run under xvfb-run to test --view")
    from hal.sim import make_world

    world = make_world("straight")
    viewer = render.PassiveViewer(world, min_interval_s=0.0)
    try:
        assert viewer.is_running()
        world.step_ticks(3)
        viewer.sync()
    finally:
        viewer.close()
    assert not viewer.is_running()
