"""The shipped unit and udev rules: the CI lint passes, and the safety-relevant settings are what we say."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parent.parent
UNIT = ROOT / "systemd" / "avisd.service"
RULES = ROOT / "systemd" / "99-avisd.rules"
LINT = ROOT / ".ci" / "systemd-lint"

needs_systemd_analyze = pytest.mark.skipif(
    shutil.which("systemd-analyze") is None, reason="systemd-analyze not installed (Debian package systemd)"
)


def unit_settings() -> dict[str, list[str]]:
    """Key -> every value it is given in the unit (comments and section headers skipped)."""
    out: dict[str, list[str]] = {}
    for raw in UNIT.read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith(("#", ";", "[")):
            continue
        key, _, value = line.partition("=")
        out.setdefault(key.strip(), []).append(value.strip())
    return out


def run_lint(unit: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(["bash", str(LINT), str(unit)], capture_output=True, text=True, timeout=120)


# ---------------------------------------------------------------- the unit's content


def test_unit_is_type_notify() -> None:
    assert unit_settings()["Type"] == ["notify"]


def test_unit_has_no_watchdog() -> None:
    assert "WatchdogSec" not in unit_settings()


def test_unit_runs_the_venv_daemon_with_the_etc_config() -> None:
    assert unit_settings()["ExecStart"] == ["/opt/avisd/venv/bin/avisd run --config /etc/avisd/config.toml"]


def test_unit_stops_with_sigterm_first_and_a_bounded_timeout() -> None:
    s = unit_settings()
    assert s["KillMode"] == ["mixed"]
    assert s["TimeoutStopSec"] == ["10s"]
    assert s["Restart"] == ["on-failure"]


def test_unit_allows_only_the_serial_and_gpio_devices() -> None:
    s = unit_settings()
    assert s["DevicePolicy"] == ["closed"]
    assert sorted(s["DeviceAllow"]) == ["char-gpiochip rw", "char-ttyACM rw", "char-ttyUSB rw"]
    assert "PrivateDevices" not in s  # it would hide /dev/ttyUSB* and /dev/gpiochip*


def test_unit_runs_as_avisd_with_dialout_and_gpio() -> None:
    s = unit_settings()
    assert (s["User"], s["Group"]) == (["avisd"], ["avisd"])
    assert s["SupplementaryGroups"] == ["dialout gpio"]
    assert s["RuntimeDirectory"] == ["avisd"]
    assert s["RuntimeDirectoryMode"] == ["0750"]


def test_unit_allows_only_unix_sockets_and_no_ip() -> None:
    s = unit_settings()
    assert s["RestrictAddressFamilies"] == ["AF_UNIX"]
    assert s["IPAddressDeny"] == ["any"]


def test_filtered_syscalls_fail_with_eperm_instead_of_killing_the_process() -> None:
    # A SIGSYS kill is a process death, which releases the magnet GPIO lines.
    assert unit_settings()["SystemCallErrorNumber"] == ["EPERM"]


def test_realtime_restriction_matches_the_scheduling_policy() -> None:
    s = unit_settings()
    policy = s.get("CPUSchedulingPolicy", ["other"])[0]
    if s.get("RestrictRealtime") == ["yes"]:
        assert policy not in ("fifo", "rr")


# ---------------------------------------------------------------- the lint


@needs_systemd_analyze
def test_ci_lint_passes_and_reports_an_exposure_of_at_most_2() -> None:
    result = run_lint(UNIT)
    assert result.returncode == 0, result.stdout + result.stderr
    match = re.search(r"security exposure ([0-9.]+)", result.stdout)
    assert match is not None, result.stdout
    assert float(match.group(1)) <= 2.0


@needs_systemd_analyze
def test_verify_of_the_shipped_unit_prints_nothing_on_stderr(tmp_path: Path) -> None:
    # The same check as the lint, done here directly: ExecStart pointed at an interpreter that exists.
    copy = tmp_path / "avisd.service"
    text = UNIT.read_text()
    copy.write_text(
        re.sub(r"^ExecStart=\S+", f"ExecStart={shutil.which('python3') or '/bin/sh'}", text, flags=re.M)
    )
    result = subprocess.run(
        ["systemd-analyze", "verify", "--man=no", str(copy)], capture_output=True, text=True, timeout=60
    )
    assert result.returncode == 0
    assert result.stderr == ""


@needs_systemd_analyze
def test_lint_fails_on_a_misspelt_key(tmp_path: Path) -> None:
    bad = tmp_path / "avisd.service"
    bad.write_text(UNIT.read_text().replace("ProtectSystem=strict", "ProtectSytem=strict"))
    result = run_lint(bad)
    assert result.returncode != 0
    assert "ProtectSytem" in result.stderr


@needs_systemd_analyze
def test_lint_fails_when_a_watchdog_is_added(tmp_path: Path) -> None:
    bad = tmp_path / "avisd.service"
    bad.write_text(UNIT.read_text().replace("[Service]\n", "[Service]\nWatchdogSec=2s\n"))
    result = run_lint(bad)
    assert result.returncode != 0
    assert "WatchdogSec" in result.stderr


@needs_systemd_analyze
def test_lint_fails_when_hardening_is_removed(tmp_path: Path) -> None:
    bad = tmp_path / "avisd.service"
    weak = [
        line
        for line in UNIT.read_text().splitlines()
        if not re.match(r"(Protect|Private|Restrict|SystemCall|Capability|NoNewPrivileges)", line)
    ]
    bad.write_text("\n".join(weak) + "\n")
    result = run_lint(bad)
    assert result.returncode != 0
    assert "above 2.0" in result.stderr


# ---------------------------------------------------------------- udev rules

_RULE_TOKEN = re.compile(r'\s*([A-Z_]+(?:\{[^}]+\})?)\s*(==|!=|\+=|-=|:=|=)\s*"([^"]*)"\s*(?:,|$)')
_MATCH_KEYS = {"ACTION", "SUBSYSTEM", "KERNEL", "DRIVER", "DRIVERS", "ATTRS", "ENV", "ATTR", "SUBSYSTEMS"}


def rules() -> list[list[tuple[str, str, str]]]:
    parsed = []
    for raw in RULES.read_text().splitlines():
        line = raw.strip()
        if not line or line.startswith("#"):
            continue
        tokens = []
        pos = 0
        while pos < len(line):
            m = _RULE_TOKEN.match(line, pos)
            assert m is not None, f"unparsable udev rule at column {pos}: {line}"
            tokens.append((m.group(1), m.group(2), m.group(3)))
            pos = m.end()
        parsed.append(tokens)
    return parsed


def test_udev_rules_parse_and_every_rule_matches_before_it_assigns() -> None:
    for rule in rules():
        assert any(op in ("==", "!=") for _, op, _ in rule)
        assert any(op in ("=", "+=", ":=") for _, op, _ in rule)
        for key, op, _ in rule:
            if op in ("==", "!="):
                assert key.split("{")[0] in _MATCH_KEYS, key


def test_udev_rules_name_both_devices_with_dialout_0660() -> None:
    symlinks = {}
    for rule in rules():
        d = {k: v for k, _, v in rule}
        if "SYMLINK" in d:
            symlinks[d["SYMLINK"]] = d
    assert set(symlinks) == {"avis-dxl", "avis-sensors"}
    for d in symlinks.values():
        assert (d["GROUP"], d["MODE"]) == ("dialout", "0660")
        assert "ATTRS{serial}" in d  # by-id attributes, never by enumeration order


def test_udev_rules_set_the_u2d2_latency_timer_to_1_ms() -> None:
    latency = [{k: v for k, _, v in r} for r in rules() if any(k == "ATTR{latency_timer}" for k, _, _ in r)]
    assert len(latency) == 1
    assert latency[0]["ATTR{latency_timer}"] == "1"
    assert latency[0]["DRIVER"] == "ftdi_sio"
    assert (latency[0]["ATTRS{idVendor}"], latency[0]["ATTRS{idProduct}"]) == ("0403", "6014")


def test_udev_placeholders_are_explained_in_the_file() -> None:
    text = RULES.read_text()
    placeholders = set(re.findall(r"CHANGE_ME_[A-Z0-9_]+", text))
    assert placeholders >= {"CHANGE_ME_U2D2_SERIAL", "CHANGE_ME_SENSORS_VID", "CHANGE_ME_SENSORS_PID"}
    assert "udevadm info --attribute-walk" in text
