"""Weight files: the shipped data loads; a wrong entry is named by file and key."""

from __future__ import annotations

import shutil
from importlib import resources
from pathlib import Path

import pytest

from controller import WeightsError, load_params
from controller.settings import ControllerSettings


@pytest.fixture
def data(tmp_path: Path) -> Path:
    src = resources.files("controller").joinpath("data")
    for name in ("joints.toml", "ipn.toml", "sisn.toml", "aun.toml", *(f"sisn{k}.toml" for k in range(5))):
        shutil.copy(str(src.joinpath(name)), tmp_path / name)
    return tmp_path


def edit(path: Path, old: str, new: str) -> None:
    text = path.read_text()
    assert old in text
    path.write_text(text.replace(old, new, 1))


def test_shipped_weights_load_with_the_papers_sizes():
    p = load_params()
    assert p.sisn.counts == (15, 14, 16, 12, 33)  # the paper's SISN0..3, and SISN4 (DEV 8, 8c)
    assert p.sisn.om == (2, 3, 4, 5, 2) and p.sisn.replaces == (-1, -1, -1, -1, 0)
    # The paper's 60 units (18, 18, 8, 8, 8), and AU0 / AU1 one unit more for each of SISN4's 10 DEV actions.
    assert p.aun.units.n == 60 + 2 * 10
    assert p.ipn_w.shape == (6, 11)


def test_unknown_action_in_a_sisn_state_is_named(data):
    edit(
        data / "sisn0.toml",
        '"hind_hold", "front_detach", "dragging"',
        '"hind_hold", "front_detach", "draging"',
    )
    with pytest.raises(WeightsError, match=r"sisn0\.toml: s0\.actions: unknown action 'draging'"):
        load_params(data_dir=data)


def test_target_outside_the_joint_limits_is_named(data):
    edit(data / "sisn0.toml", "set_home = { M1 = -0.645,", "set_home = { M1 = -1.900,")
    with pytest.raises(WeightsError, match=r"sisn0\.toml: W_D\.set_home\.M1: must be within"):
        load_params(data_dir=data)


def test_target_without_a_rate_is_named(data):
    edit(
        data / "sisn0.toml",
        "reverse_rear_foot = { M2 = 0.0012 }",
        "reverse_rear_foot = { }",
    )
    with pytest.raises(WeightsError, match=r"sisn0\.toml: W_E_rs\.reverse_rear_foot\.M2: missing"):
        load_params(data_dir=data)


def test_unknown_ipn_input_is_named(data):
    edit(data / "ipn.toml", "weights = { ir1 = -1.0 }", "weights = { ir9 = -1.0 }")
    with pytest.raises(WeightsError, match=r"ipn\.toml: ipn0\.weights\.ir9: unknown input"):
        load_params(data_dir=data)


def test_wrong_neuron_count_is_named(data):
    edit(data / "sisn0.toml", "neurons = 30", "neurons = 28")
    with pytest.raises(WeightsError, match=r"sisn0\.toml: neurons: the paper's SISN0 has 30"):
        load_params(data_dir=data)


def test_unknown_key_is_rejected(data):
    edit(data / "joints.toml", "home = 1.54", "home = 1.54\nhome_deg = 88.0")
    with pytest.raises(WeightsError, match=r"joints\.toml: M2\.home_deg: unknown key"):
        load_params(data_dir=data)


def test_bad_trigger_is_named(data):
    edit(data / "sisn0.toml", 'trigger = "ipn3"', 'trigger = "ipn7"')
    with pytest.raises(WeightsError, match=r"sisn0\.toml: s2\.trigger"):
        load_params(data_dir=data)


def test_mode_with_an_unknown_activation_is_named(data):
    edit(data / "aun.toml", 'f = "relu"', 'f = "softplus"')
    with pytest.raises(WeightsError, match=r"aun\.toml: modes\.gate\.f: must be one of"):
        load_params(data_dir=data)


def test_settings_rule_window_inverted_is_named():
    with pytest.raises(ValueError, match="om5_ir0_min_mm"):
        load_params(ControllerSettings(om5_ir0_min_mm=300.0, om5_ir0_max_mm=100.0))


def test_a_non_identity_forwarding_matrix_is_named(data):
    edit(data / "aun.toml", 'W_F = "identity"', 'W_F = "diagonal10"')
    with pytest.raises(WeightsError, match=r"aun\.toml: au4\.W_F: must be"):
        load_params(data_dir=data)


def test_two_actions_driving_one_joint_in_a_state_are_named(data):
    edit(data / "sisn1.toml", 'find_pipe_reverse_foot = { M1 = "off", ', "find_pipe_reverse_foot = { ")
    with pytest.raises(
        WeightsError, match=r"sisn1\.toml: s16\.actions: find_pipe_reverse_foot and align_reverse_rear_foot"
    ):
        load_params(data_dir=data)


def test_a_per_sisn_override_replaces_the_shared_target_in_that_sisn_only(data):
    edit(data / "sisn3.toml", "\n[W_D]\n", "\n[W_D]\nfind_pipe = { M1 = -0.5 }\n")
    shipped = load_params()
    p = load_params(data_dir=data)
    changed = (p.aun_w_in != shipped.aun_w_in).any(axis=(1, 2))
    assert changed.tolist() == [False, False, False, True, False, False]


def test_a_per_sisn_rate_without_a_target_is_named(data):
    edit(data / "sisn2.toml", "\n[W_E_rs]\n", "\n[W_E_rs]\nhind_hold = { M0 = 0.01 }\n")
    with pytest.raises(WeightsError, match=r"sisn2\.toml: W_E_rs\.hind_hold\.M0: a rate without a target"):
        load_params(data_dir=data)


def test_a_per_sisn_list_in_the_shared_file_points_to_the_sisn_files(data):
    edit(
        data / "aun.toml",
        "reverse_rear_foot = { M0 = -3.14 }",
        "reverse_rear_foot = { M0 = [-3.14, 0, 0, 0] }",
    )
    with pytest.raises(WeightsError, match=r"aun\.toml: W_D\.reverse_rear_foot\.M0: per-SISN values live in"):
        load_params(data_dir=data)


def test_an_unknown_reflex_mode_for_a_joint_is_named(data):
    edit(data / "aun.toml", 'M0 = "yaw_reflex"', 'M0 = "yaw_reflexx"')
    with pytest.raises(WeightsError, match=r"aun\.toml: au2\.reflex_modes\.M0: unknown mode"):
        load_params(data_dir=data)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        (
            '= "hind_exteroceptive_reflex" }',
            '= "hind_exteroceptive_reflexx" }',
            r"align_reverse_rear_foot: unknown mode",
        ),
        (
            "{ align_reverse_rear_foot = ",
            "{ turn_around = ",
            r"turn_around: not an exteroceptive reflex unit",
        ),
        ('= "hind_exteroceptive_reflex" }', '= "forward" }', r"align_reverse_rear_foot: .* only in beta"),
    ],
    ids=["unknown-mode", "not-a-reflex-unit", "more-than-the-band"],
)
def test_a_wrong_reflex_mode_of_a_sisn_is_named(data, old, new, message):
    edit(data / "sisn1.toml", old, new)
    with pytest.raises(WeightsError, match=r"sisn1\.toml: reflex_modes\." + message):
        load_params(data_dir=data)


def test_sisn1_runs_the_hind_foot_reflex_on_the_finer_band_and_everything_else_the_published_one():
    p = load_params()
    s1 = p.aun.layer_start[1]
    j_front = s1 + p.aun.action_names.index("align_front_foot")
    j_hind = s1 + p.aun.action_names.index("align_reverse_rear_foot")
    beta = p.aun.units.beta[0]
    assert beta[j_front] == beta[j_hind] == -405.0  # en 400 + ae 5 mm (Tab S4)
    band = beta[j_hind] + p.aun.reflex_bias[:, j_hind]  # per sel: SISN0..4, LoCo
    # ae 3 mm in SISN1 (DEV 7k) and in SISN4 (its overhang branch's hind landings, DEV 8c)
    assert band.tolist() == [-405.0, -403.0, -405.0, -405.0, -403.0, -405.0]
    front = beta[j_front] + p.aun.reflex_bias[:, j_front]
    assert front.tolist() == [-405.0, -405.0, -405.0, -405.0, -403.0, -405.0]  # and the rolled seat's (DEV 8)


def test_the_yaw_joints_use_the_fine_reflex_and_the_pitch_joints_the_published_one():
    p = load_params()
    beta = p.aun.units.beta[0, p.aun.au2_motor]
    assert beta.tolist() == [-0.02, -0.1, -0.1, -0.1, -0.1, -0.02]


def test_adopt_pose_must_be_a_boolean(data):
    edit(data / "sisn3.toml", 'does = "idle: wait for OM 5"', 'does = "idle: wait for OM 5"\nadopt_pose = 1')
    with pytest.raises(WeightsError, match=r"sisn3\.toml: s22\.adopt_pose: must be true or false"):
        load_params(data_dir=data)


def test_a_branchs_roll_condition_out_of_range_is_named(data):
    edit(data / "sisn4.toml", "roll_min_rad = 0.0001", "roll_min_rad = 2.0")
    with pytest.raises(WeightsError, match=r"sisn4\.toml: branch\[0\]\.roll_min_rad"):
        load_params(data_dir=data)


@pytest.mark.parametrize("value", ['"M3"', '["M6"]', "[3]"])
def test_comply_must_be_a_list_of_joint_names(data, value):
    edit(data / "sisn4.toml", 'comply = ["M3", "M4"]', f"comply = {value}")
    with pytest.raises(WeightsError, match=r"sisn4\.toml: s8\.comply: must be a list of joint names"):
        load_params(data_dir=data)


@pytest.mark.parametrize(
    ("old", "new", "message"),
    [
        ("replaces = 0 ", "replaces = 4 ", r"replaces: must be within \[0, 3\], got 4"),
        ("replaces = 0 ", "replaces = 0.5 ", r"replaces: must be the index of an earlier SISN, got 0.5"),
        ("replaces = 0 ", "replaces = 1 ", r"replaces: SISN1 runs OM 3, this file's om is 2"),
        ("replace_bend_min_deg = 104.5", "", r"replaces: needs both replaces"),
        ("replaces = 0 ", "", r"replaces: needs both replaces"),
    ],
    ids=["not-earlier", "not-an-index", "other-om", "no-bend", "no-replaces"],
)
def test_a_sisn_replacing_another_is_checked_naming_the_key(data, old, new, message):
    edit(data / "sisn4.toml", old, new)
    with pytest.raises(WeightsError, match=r"sisn4\.toml: " + message):
        load_params(data_dir=data)


def test_two_sisns_on_one_om_need_replaces(data):
    edit(data / "sisn4.toml", "replaces = 0 ", "# replaces = 0 ")
    edit(data / "sisn4.toml", "replace_bend_min_deg = 104.5", "# replace_bend_min_deg = 104.5")
    with pytest.raises(WeightsError, match=r"sisn4\.toml: om: OM 2 already enables another SISN"):
        load_params(data_dir=data)


def test_tracos_m3_targets_load_with_its_limits_and_a_rate():
    # DEV 8: SISN4 rolls the front link (M3 to -pi, turn_around) and unrolls it (cross_obstacle).
    p = load_params()
    s1, s2 = p.aun.layer_start[1], p.aun.layer_start[2]
    m3 = s2 + 3
    for action, target in (("turn_around", -3.238), ("cross_obstacle", 0.0675)):
        j = s1 + p.aun.action_names.index(action)
        col = p.sisn.n_states + j
        assert p.aun.w_in[4, m3, col] == pytest.approx(target)
        assert p.aun.w_rs[4, 3, j - s1] > 0.0
        assert p.aun.w_in[0, m3, col] == 0.0  # SISN0 never rolls


def test_an_m3_target_beyond_its_limit_is_named(data):
    edit(data / "sisn4.toml", "M3 = -3.238,", "M3 = -3.5,")
    with pytest.raises(WeightsError, match=r"sisn4\.toml: W_D\.turn_around\.M3"):
        load_params(data_dir=data)
