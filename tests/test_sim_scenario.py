"""Scenario files: shipped ones place, typos are errors naming file and key, placement refuses overlap."""

from __future__ import annotations

import math
from pathlib import Path

import pytest

from hal.sim import ScenarioError, load_scenario, make_world, shipped_scenarios
from hal.sim.scenario import parse_scenario

SHIPPED = (
    "straight",
    "straight-vertical",
    "straight-overhang",
    "exp1-minus45",
    "exp1-flange",
    "exp1-plus45",
    "exp1-plus90",
    "exp1-plus135",
    "exp2-pipeline",
)


def test_every_required_scenario_is_shipped() -> None:
    assert set(SHIPPED) <= set(shipped_scenarios())


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenario_places_the_robot_attached_on_the_pipe(name: str) -> None:
    world = make_world(name, seed=1)
    assert world.feet_attached() == (True, True)
    assert world.feet_in_contact() == (True, True)
    assert world.pads_touching() == (0b1111, 0b1111)  # both soles seated flat on their four pads
    assert world.check_outcome() is None


# An unfolded crawl has its feet 0.31 m apart (the CPG's home spacing), and IR2 looks down ahead of the front
# sole; a goal too near the pipe's end is met only by a robot that steps off it. exp1-plus135 left 0.3 m
# until session 23, and its bend variants crawling unfolded under a 101-102 degree overhang read the pipe's
# end under the front foot as a drop (0/10 each). Experiment 2 leaves 0.49 m (its elbow's arc is shorter
# than the two legs) and LoCo reaches its goal there.
ROOM_PAST_GOAL_MM = 450.0


@pytest.mark.parametrize("name", SHIPPED)
def test_shipped_scenario_leaves_pipe_past_its_goal_for_the_front_foot_and_its_irs(name: str) -> None:
    sc = load_scenario(name)
    assert sc.length_mm - sc.goal_mm >= ROOM_PAST_GOAL_MM


def test_exp2_pipeline_is_seven_and_a_half_metres_with_the_papers_conditions() -> None:
    sc = load_scenario("exp2-pipeline")
    assert sum(seg.length_mm for seg in sc.segments) == pytest.approx(7500.0)
    assert [seg.bend_deg for seg in sc.segments[1:]] == [45.0, -45.0, -45.0, 135.0]
    assert [seg.joint for seg in sc.segments[1:]] == ["bevel", "bevel", "elbow", "bevel"]
    assert len(sc.flanges) == 1


def test_unknown_key_names_the_file_and_key_with_a_suggestion(tmp_path: Path) -> None:
    path = tmp_path / "typo.toml"
    path.write_text(
        "[[segment]]\nlength_mm = 1000.0\n[[segment]]\nlength_mm = 500.0\nbend_dge = 45.0\n"
        "[goal]\nat_mm = 900.0\n"
    )
    with pytest.raises(ScenarioError) as err:
        load_scenario(path)
    message = str(err.value)
    assert str(path) in message
    assert "segment[2].bend_dge" in message
    assert "bend_deg" in message


def test_unknown_top_level_table_is_an_error() -> None:
    with pytest.raises(ScenarioError, match="stat: unknown key"):
        parse_scenario(
            {"segment": [{"length_mm": 1000.0}], "stat": {"at_mm": 1.0}, "goal": {"at_mm": 500.0}}, "x.toml"
        )


def test_unknown_shipped_name_suggests_the_closest() -> None:
    with pytest.raises(ScenarioError, match="exp1-plus90"):
        load_scenario("exp1-plus09")


def test_a_first_pitch_past_vertical_puts_the_robot_under_the_pipe_and_past_180_is_an_error() -> None:
    world = make_world("straight-overhang", seed=0)
    assert world.feet_attached() == (True, True)
    feet_z = [float(world.data.body(b).xpos[2]) for b in ("front_foot", "hind_foot")]  # as feet_s_mm
    axis_z = [math.sin(math.radians(135.0)) * s / 1000.0 for s in world.feet_s_mm()]
    assert all(f < a for f, a in zip(feet_z, axis_z, strict=True))  # below the pipe's axis: its underside
    raw = {"segment": [{"length_mm": 1000.0, "pitch_deg": 181.0}], "goal": {"at_mm": 500.0}}
    with pytest.raises(ScenarioError, match=r"segment\[1\]\.pitch_deg: must be within \[-180.0, 180.0\]"):
        parse_scenario(raw, "o.toml")


def test_elbow_needs_a_radius() -> None:
    raw = {
        "segment": [{"length_mm": 1000.0}, {"length_mm": 1000.0, "bend_deg": -45.0, "joint": "elbow"}],
        "goal": {"at_mm": 500.0},
    }
    with pytest.raises(ScenarioError, match=r"segment\[2\]\.bend_radius_mm: missing"):
        parse_scenario(raw, "e.toml")


def test_elbow_centreline_is_shorter_than_the_corner_to_corner_length() -> None:
    raw = {
        "segment": [
            {"length_mm": 1000.0},
            {"length_mm": 1000.0, "bend_deg": -90.0, "joint": "elbow", "bend_radius_mm": 229.0},
        ],
        "goal": {"at_mm": 500.0},
    }
    sc = parse_scenario(raw, "e.toml")
    # 2 tangents of R replaced by a quarter arc of R (chords): 2000 - 2*229 + pi/2*229 = 1901.7 mm
    assert sc.length_mm == pytest.approx(2000 - 2 * 229 + 3.14159265 / 2 * 229, abs=1.0)


def test_placement_refuses_a_start_that_interpenetrates_the_pipe() -> None:
    # Hind foot 250 mm before a +90 corner: the front foot (308 mm ahead) would be inside the vertical pipe.
    raw = {
        "segment": [{"length_mm": 1000.0}, {"length_mm": 800.0, "bend_deg": 90.0}],
        "start": {"at_mm": 750.0},
        "goal": {"at_mm": 1500.0},
    }
    with pytest.raises(ScenarioError, match=r"start\.at_mm: .*interpenetrates"):
        make_world(parse_scenario(raw, "corner.toml"))


def test_placement_refuses_a_foot_off_the_pipe() -> None:
    raw = {"segment": [{"length_mm": 400.0}], "start": {"at_mm": 200.0}, "goal": {"at_mm": 300.0}}
    with pytest.raises(ScenarioError, match=r"start\.at_mm: .*not on the pipe"):
        make_world(parse_scenario(raw, "short.toml"))


def test_with_bend_turns_the_one_bevel_and_keeps_the_rest() -> None:
    from hal.sim import with_bend

    base = load_scenario("exp1-plus90")
    turned = with_bend(base, 95.0)
    assert turned.name == "exp1-plus90-bend+95"
    assert [seg.bend_deg for seg in turned.segments] == [0.0, 95.0]
    assert (turned.start_mm, turned.goal_mm, turned.randomize) == (
        base.start_mm,
        base.goal_mm,
        base.randomize,
    )
    with pytest.raises(ScenarioError, match="exactly one bend; exp2-pipeline has 4"):
        with_bend(load_scenario("exp2-pipeline"), 95.0)
    with pytest.raises(ScenarioError, match="straight has 0"):
        with_bend(load_scenario("straight"), 10.0)
