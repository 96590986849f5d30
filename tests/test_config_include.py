"""Config `include`: included files merge first, the including file wins, errors name the right file."""

from __future__ import annotations

from pathlib import Path

import pytest

from avisd.cli import main
from avisd.config import Config, ConfigError, load


def write(path: Path, text: str) -> Path:
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(text, encoding="utf-8")
    return path


def error_of(path: Path) -> str:
    with pytest.raises(ConfigError) as info:
        load(path)
    return str(info.value)


def test_included_keys_apply(tmp_path: Path) -> None:
    write(tmp_path / "mose.toml", "[controller]\nom5_ir0_min_mm = 12.0\n")
    cfg = load(write(tmp_path / "config.toml", 'include = ["mose.toml"]\n'))
    assert cfg.controller.om5_ir0_min_mm == 12.0


def test_including_files_own_keys_win(tmp_path: Path) -> None:
    write(tmp_path / "mose.toml", "[controller]\nom5_ir0_min_mm = 12.0\n")
    cfg = load(
        write(tmp_path / "config.toml", 'include = ["mose.toml"]\n[controller]\nom5_ir0_min_mm = 7.0\n')
    )
    assert cfg.controller.om5_ir0_min_mm == 7.0


def test_merge_is_per_key_within_a_table(tmp_path: Path) -> None:
    write(tmp_path / "a.toml", "[loop]\nperiod_s = 0.05\ntick_stats_interval_s = 3.0\n")
    cfg = load(write(tmp_path / "config.toml", 'include = ["a.toml"]\n[loop]\ntick_stats_interval_s = 5.0\n'))
    assert (cfg.loop.period_s, cfg.loop.tick_stats_interval_s) == (0.05, 5.0)


def test_later_include_wins_over_earlier(tmp_path: Path) -> None:
    write(tmp_path / "a.toml", "[loop]\nperiod_s = 0.05\n")
    write(tmp_path / "b.toml", "[loop]\nperiod_s = 0.02\n")
    cfg = load(write(tmp_path / "config.toml", 'include = ["a.toml", "b.toml"]\n'))
    assert cfg.loop.period_s == 0.02


def test_paths_are_relative_to_the_including_file(tmp_path: Path) -> None:
    write(tmp_path / "etc" / "cal" / "inner.toml", "[loop]\nperiod_s = 0.05\n")
    write(tmp_path / "etc" / "cal" / "mose.toml", 'include = ["inner.toml"]\n')
    cfg = load(write(tmp_path / "etc" / "config.toml", 'include = ["cal/mose.toml"]\n'))
    assert cfg.loop.period_s == 0.05


def test_error_in_included_file_names_that_file_and_key(tmp_path: Path) -> None:
    bad = write(tmp_path / "mose.toml", '[controller]\nom5_ir0_min_mm = "x"\n')
    msg = error_of(write(tmp_path / "config.toml", 'include = ["mose.toml"]\n'))
    assert msg == f"{bad}: controller.om5_ir0_min_mm: expected a number, got 'x'"


def test_unknown_key_in_included_file_names_that_file(tmp_path: Path) -> None:
    bad = write(tmp_path / "mose.toml", "[controller]\nom5_ir0_mim_mm = 1.0\n")
    msg = error_of(write(tmp_path / "config.toml", 'include = ["mose.toml"]\n'))
    assert msg.startswith(f"{bad}: controller.om5_ir0_mim_mm: unknown key; did you mean 'om5_ir0_min_mm'?")


def test_error_in_own_key_names_the_including_file(tmp_path: Path) -> None:
    write(tmp_path / "mose.toml", "[controller]\nom5_ir0_min_mm = 12.0\n")
    top = write(tmp_path / "config.toml", 'include = ["mose.toml"]\n[loop]\nperiod_s = 9.0\n')
    assert error_of(top).startswith(f"{top}: loop.period_s: must be in")


def test_syntax_error_in_included_file_names_that_file(tmp_path: Path) -> None:
    bad = write(tmp_path / "mose.toml", "[controller\n")
    msg = error_of(write(tmp_path / "config.toml", 'include = ["mose.toml"]\n'))
    assert msg.startswith(f"{bad}: TOML syntax error")


def test_missing_included_file_is_one_line(tmp_path: Path) -> None:
    top = write(tmp_path / "config.toml", 'include = ["nope.toml"]\n')
    msg = error_of(top)
    assert msg == f"{top}: include[0]: {tmp_path / 'nope.toml'}: no such file"
    assert "\n" not in msg


def test_include_cycle_is_one_line(tmp_path: Path) -> None:
    write(tmp_path / "a.toml", 'include = ["b.toml"]\n')
    write(tmp_path / "b.toml", 'include = ["a.toml"]\n')
    msg = error_of(tmp_path / "a.toml")
    assert "include cycle:" in msg and "\n" not in msg
    assert msg.startswith(f"{tmp_path / 'b.toml'}: include[0]:")


def test_self_include_is_a_cycle(tmp_path: Path) -> None:
    top = write(tmp_path / "config.toml", 'include = ["config.toml"]\n')
    assert "include cycle:" in error_of(top)


def test_include_must_be_an_array_of_paths(tmp_path: Path) -> None:
    top = write(tmp_path / "config.toml", "include = [1]\n")
    assert error_of(top) == f"{top}: include[0]: expected a file path, got 1"


def test_empty_include_is_the_defaults(tmp_path: Path) -> None:
    assert load(write(tmp_path / "config.toml", "include = []\n")) == Config()


def test_config_check_exits_2_on_a_missing_include(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    top = write(tmp_path / "config.toml", 'include = ["nope.toml"]\n')
    assert main(["config", "check", str(top)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no such file" in err
