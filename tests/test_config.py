"""The config loader: defaults, the generated reference, and one-line errors that name their key."""

from __future__ import annotations

from pathlib import Path

import pytest

from avisd import config
from avisd.cli import main
from avisd.config import Config, ConfigError, load, loads

REPO = Path(__file__).resolve().parent.parent


def error_of(text: str) -> str:
    with pytest.raises(ConfigError) as info:
        loads(text, "c.toml")
    return str(info.value)


def test_empty_file_gives_the_defaults() -> None:
    assert loads("", "c.toml") == Config()


def test_repo_config_toml_is_the_generated_reference() -> None:
    current = (REPO / "config.toml").read_text(encoding="utf-8") == config.reference_toml()
    assert current, "config.toml is out of date: regenerate it with `avisd config reference > config.toml`"


def test_repo_config_toml_loads_cleanly_to_the_defaults() -> None:
    assert load(REPO / "config.toml") == Config()


def test_reference_documents_every_key_with_its_default() -> None:
    ref = config.reference_toml()
    assert "# tick period (30 Hz) [unit s; range 0.002..1.0; default 0.03333333333333333]" in ref
    assert "socket_mode = 0o660" in ref


def test_defaults_toml_round_trips() -> None:
    assert loads(config.defaults_toml(), "c.toml") == Config()


def test_partial_joint_table_keeps_that_joints_published_limits() -> None:
    cfg = loads("[joints.M2]\nzero_offset_rad = 0.1\n", "c.toml")
    assert cfg.joints["M2"].max_rad == 2.25
    assert cfg.joints["M2"].zero_offset_rad == 0.1


def test_unknown_key_suggests_the_close_one() -> None:
    assert error_of("[loop]\nperiod = 0.02\n") == "c.toml: loop.period: unknown key; did you mean 'period_s'?"


def test_unknown_section_is_named() -> None:
    assert error_of("[lopo]\n").startswith("c.toml: lopo: unknown key; did you mean 'loop'?")


def test_unknown_joint_is_named() -> None:
    assert error_of("[joints.M6]\nid = 7\n").startswith("c.toml: joints.M6: unknown key")


def test_bool_is_not_an_int() -> None:
    assert (
        error_of("[joints.M1]\nid = true\n") == "c.toml: joints.M1.id: expected an integer, got boolean true"
    )


def test_int_is_accepted_for_a_float() -> None:
    cfg = loads("[loop]\ntick_stats_interval_s = 5\n", "c.toml")
    assert cfg.loop.tick_stats_interval_s == 5.0
    assert isinstance(cfg.loop.tick_stats_interval_s, float)


def test_float_is_not_an_int() -> None:
    assert "expected an integer, got 2.5" in error_of("[joints.M1]\nid = 2.5\n")


def test_string_is_not_a_number() -> None:
    assert error_of('[loop]\nperiod_s = "fast"\n') == "c.toml: loop.period_s: expected a number, got 'fast'"


def test_nan_is_refused() -> None:
    assert "loop.period_s: expected a number, got nan" in error_of("[loop]\nperiod_s = nan\n")


def test_out_of_range_names_key_and_range() -> None:
    assert error_of("[joints.M2]\nid = 300\n") == "c.toml: joints.M2.id: must be in 0..252, got 300"


def test_bad_choice_names_choices_and_suggests() -> None:
    msg = error_of('[hal]\nkind = "simm"\n')
    assert msg.startswith('c.toml: hal.kind: expected one of "real", "sim", "emulated", got \'simm\'')
    assert "did you mean 'sim'" in msg


def test_duplicate_servo_id_across_joints() -> None:
    msg = error_of("[joints.M3]\nid = 2\n")
    assert msg == "c.toml: joints.M3.id: duplicate servo id 2, already used by joints.M1.id"


def test_duplicate_magnet_pin() -> None:
    assert (
        error_of("[magnets]\nhind_pin = 17\n")
        == "c.toml: magnets.hind_pin: duplicate pin 17, already front_pin"
    )


def test_cross_field_check_names_the_key() -> None:
    assert error_of("[joints.M1]\nmin_rad = 1.0\n").startswith(
        "c.toml: joints.M1.min_rad: must be below max_rad"
    )


def test_section_that_is_not_a_table() -> None:
    assert error_of("loop = 3\n") == "c.toml: loop: expected a table, got 3"


def test_toml_syntax_error_gives_the_line() -> None:
    msg = error_of("[loop]\nperiod_s = \n")
    assert msg.startswith("c.toml: TOML syntax error:") and "line 2" in msg


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(ConfigError) as info:
        load(tmp_path / "nope.toml")
    assert str(info.value) == f"{tmp_path / 'nope.toml'}: no such file"


def test_octal_socket_mode_is_accepted() -> None:
    assert loads("[control]\nsocket_mode = 0o600\n", "c.toml").control.socket_mode == 0o600


def test_config_check_exit_2_with_one_line_and_no_traceback(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[dynamixel]\nbaud = 9600\n")
    assert main(["config", "check", str(bad)]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1
    assert err.startswith(f"{bad}: dynamixel.baud: expected one of 57600,")
    assert "Traceback" not in err


def test_config_check_ok(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    good = tmp_path / "good.toml"
    good.write_text('[hal]\nkind = "sim"\n')
    assert main(["config", "check", str(good)]) == 0


def test_config_init_writes_defaults_that_load(tmp_path: Path) -> None:
    path = tmp_path / "new.toml"
    assert main(["config", "init", str(path)]) == 0
    assert load(path) == Config()


def test_config_init_refuses_to_overwrite(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    path = tmp_path / "mine.toml"
    path.write_text("# mine\n")
    assert main(["config", "init", str(path)]) == 2
    assert path.read_text() == "# mine\n"
    assert "refusing to overwrite" in capsys.readouterr().err


def test_config_reference_prints_the_reference(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["config", "reference"]) == 0
    assert capsys.readouterr().out == config.reference_toml()


def test_run_with_a_bad_config_exits_2_naming_the_key(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    bad = tmp_path / "bad.toml"
    bad.write_text("[interlock]\nmax_step_rad = -1.0\n")
    assert main(["run", "--config", str(bad)]) == 2
    assert capsys.readouterr().err == f"{bad}: interlock.max_step_rad: must be in 0.001..1.0, got -1.0\n"


def test_run_with_a_missing_config_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["run", "--config", str(tmp_path / "none.toml")]) == 2
    assert capsys.readouterr().err.endswith("none.toml: no such file\n")


def test_a_key_holding_a_newline_is_quoted_so_the_error_stays_one_line() -> None:
    msg = error_of('[loop]\n"a\\nb" = 1\n')
    assert "\n" not in msg
    assert msg.startswith('c.toml: loop."a\\nb": unknown key')
