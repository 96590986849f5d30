"""Import direction, enforced by reading every module's imports (ast), plus: every module imports cleanly.

avisd never imports a device library; hal never imports avisd or controller; controller never imports
avisd, hal, asyncio, logging or time (it is pure numpy).
"""

from __future__ import annotations

import ast
import importlib
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
DEVICE_LIBS = {"dynamixel_sdk", "serial", "gpiozero", "mujoco", "lgpio", "RPi"}
FORBIDDEN: dict[str, set[str]] = {
    "avisd": DEVICE_LIBS,
    "hal": {"avisd", "controller"},
    "controller": {"avisd", "hal", "asyncio", "logging", "time", "structlog"} | DEVICE_LIBS,
}


def modules(package: str) -> list[Path]:
    return sorted((ROOT / package).rglob("*.py"))


def imported_roots(path: Path) -> set[str]:
    tree = ast.parse(path.read_text(encoding="utf-8"), filename=str(path))
    roots: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            roots.update(alias.name.split(".")[0] for alias in node.names)
        elif isinstance(node, ast.ImportFrom) and node.module and node.level == 0:
            roots.add(node.module.split(".")[0])
        elif (
            isinstance(node, ast.Call)
            and getattr(node.func, "attr", getattr(node.func, "id", "")) in ("import_module", "__import__")
            and node.args
            and isinstance(node.args[0], ast.Constant)
            and isinstance(node.args[0].value, str)
        ):
            roots.add(node.args[0].value.split(".")[0])
    return roots


CASES = [(pkg, path) for pkg in FORBIDDEN for path in modules(pkg)]


@pytest.mark.parametrize(("package", "path"), CASES, ids=[str(p.relative_to(ROOT)) for _, p in CASES])
def test_import_direction(package: str, path: Path) -> None:
    bad = imported_roots(path) & FORBIDDEN[package]
    assert not bad, f"{path.relative_to(ROOT)} imports {sorted(bad)}"


def test_the_scanner_sees_every_form_of_import(tmp_path: Path) -> None:
    # A scanner that finds nothing would pass every case above: prove it finds what is there.
    src = tmp_path / "m.py"
    src.write_text(
        "import os.path\nfrom serial import Serial\nfrom . import sibling\n"
        "def f():\n    import gpiozero\n    importlib.import_module('mujoco.viewer')\n"
    )
    assert imported_roots(src) == {"os", "serial", "gpiozero", "mujoco"}


AVISD_MODULES = [
    ".".join(p.relative_to(ROOT).with_suffix("").parts) for p in modules("avisd") if p.name != "__main__.py"
]


@pytest.mark.parametrize("name", AVISD_MODULES)
def test_every_avisd_module_imports(name: str) -> None:
    importlib.import_module(name)
