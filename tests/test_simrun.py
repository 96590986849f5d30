"""The `avisd sim` runner: transitions from the trace, the JSON schema, exit codes; one short real sim run."""

from __future__ import annotations

import importlib.util
import json
from collections.abc import Callable
from typing import Any

import pytest

from avisd.cli import main
from avisd.config import Config
from avisd.simrun import SimOptions, TransitionTracker, format_summary, run_trials, sim_config
from hal.ports import Hal
from tests.conftest import run
from tests.fakes import FakeController, make_fake_hal

HAS_SIM = importlib.util.find_spec("mujoco") is not None

TRIAL_KEYS = {
    "seed",
    "success",
    "outcome",
    "reason",
    "sim_time_s",
    "distance_mm",
    "min_attached_feet",
    "interlock_refusals",
    "transitions",
}


class FakeWorld:
    """Ground truth that reaches the goal after `goal_s` of clock time."""

    def __init__(self, clock: Callable[[], float], goal_s: float, outcome: str = "reached_goal") -> None:
        self.clock = clock
        self.t0_s = clock()
        self.goal_s = goal_s
        self.result = outcome

    @property
    def sim_time_s(self) -> float:
        return self.clock() - self.t0_s

    def distance_mm(self) -> float:
        return 10.0 * self.sim_time_s

    def feet_attached(self) -> tuple[bool, bool]:
        return (True, True)

    def check_outcome(self) -> tuple[str, str] | None:
        if self.sim_time_s >= self.goal_s:
            return (self.result, f"scripted {self.result}")
        return None


def fake_builder(goal_s: float, outcome: str = "reached_goal") -> Any:
    def build(config: Config, clock: Callable[[], float], scenario: Any, seed: int, trial: int) -> Hal:
        hal = make_fake_hal(clock).as_hal()
        hal.world = FakeWorld(clock, goal_s, outcome)
        return hal

    return build


def test_transition_is_om_leaving_1_and_coming_back() -> None:
    tr = TransitionTracker()
    for t, om in [(0.0, 1), (1.0, 1), (2.0, 5), (3.0, 5), (4.0, 1), (5.0, 1)]:
        tr.add(t, om, True)
    assert tr.finish(6.0) == [{"kind": "obstacle", "om": 5, "start_s": 2.0, "end_s": 4.0, "success": True}]


def test_om_changes_within_a_transition_stay_one_transition() -> None:
    tr = TransitionTracker()
    for t, om in [(0.0, 1), (1.0, 3), (2.0, 5), (3.0, 1)]:
        tr.add(t, om, True)
    assert [(x["om"], x["start_s"], x["end_s"]) for x in tr.finish(4.0)] == [(3, 1.0, 3.0)]


def test_transition_open_at_the_end_is_a_failure() -> None:
    tr = TransitionTracker()
    tr.add(0.0, 1, True)
    tr.add(1.0, 2, True)
    assert tr.finish(9.0) == [
        {"kind": "bend_90_to_135", "om": 2, "start_s": 1.0, "end_s": 9.0, "success": False}
    ]


def test_transition_ending_with_a_foot_detached_is_a_failure() -> None:
    tr = TransitionTracker()
    tr.add(0.0, 4, True)
    tr.add(1.0, 1, False)
    assert tr.finish(2.0)[0]["success"] is False


def test_runner_result_has_the_issue_3_schema() -> None:
    opts = SimOptions(scenario=None, scenario_name="fake", trials=2, seed=7)
    result = run(
        run_trials(
            sim_config(Config()), opts, controller=FakeController(offset_rad=0.0), build_hal=fake_builder(1.0)
        )
    )
    assert set(result) == {"scenario", "success_rate", "wall_time_s", "trials"}
    assert result["scenario"] == "fake"
    assert result["success_rate"] == 1.0
    assert [t["trial"] for t in result["trials"]] == [0, 1]
    for t in result["trials"]:
        assert set(t) >= TRIAL_KEYS
        assert t["seed"] == 7
        assert t["outcome"] == "reached_goal"
        assert t["sim_time_s"] == pytest.approx(1.0, abs=0.05)
        assert t["min_attached_feet"] == 2
    json.dumps(result)  # JSON-serialisable as is


def test_runner_reports_a_failed_outcome() -> None:
    opts = SimOptions(scenario=None, scenario_name="fake", trials=1)
    result = run(
        run_trials(
            sim_config(Config()),
            opts,
            controller=FakeController(offset_rad=0.0),
            build_hal=fake_builder(0.5, "fell"),
        )
    )
    assert result["success_rate"] == 0.0
    assert result["trials"][0]["outcome"] == "fell"
    assert not result["trials"][0]["success"]


@pytest.mark.parametrize("holds", [True, False])
def test_a_stuck_trial_says_when_loco_held_both_feet_rolled_off_the_crown(holds: bool) -> None:
    hold = {"loco.roll_hold": 1.0 if holds else 0.0, "loco.spn.roll": 0.081}
    ctl = FakeController(offset_rad=0.0, extra_trace=hold, extra_from_step=4)
    opts = SimOptions(scenario=None, scenario_name="fake", trials=1)
    result = run(run_trials(sim_config(Config()), opts, controller=ctl, build_hal=fake_builder(0.5, "stuck")))
    trial = result["trials"][0]
    assert trial["outcome"] == "stuck"
    said = "LoCo holds both feet since 0.1 s, rolled +0.081 rad off the crown"
    assert (said in trial["failure"]) is holds
    assert trial["failure"].startswith("stuck while crawling: scripted stuck")


def test_runner_ends_a_trial_on_fault() -> None:
    opts = SimOptions(scenario=None, scenario_name="fake", trials=1)
    result = run(
        run_trials(
            sim_config(Config()), opts, controller=FakeController(raise_at=3), build_hal=fake_builder(100.0)
        )
    )
    trial = result["trials"][0]
    assert trial["outcome"] == "fault"
    assert "scripted controller failure" in trial["reason"]
    assert trial["sim_time_s"] < 1.0


@pytest.mark.skipif(not HAS_SIM, reason="needs the sim extra (mujoco)")
def test_sim_json_prints_exactly_one_object(capsys: pytest.CaptureFixture[str]) -> None:
    code = main(["sim", "straight", "--json", "--max-sim-s", "1.0"])
    out = capsys.readouterr().out
    result = json.loads(out)  # one object, nothing else on stdout
    assert out.count("\n") == 1
    assert result["scenario"] == "straight"
    assert result["trials"][0]["outcome"] == "time_limit"
    assert result["trials"][0]["min_attached_feet"] >= 1
    assert code == 1  # not every trial reached the goal


@pytest.mark.skipif(not HAS_SIM, reason="needs the sim extra (mujoco)")
def test_sim_unknown_scenario_is_one_line_exit_2(capsys: pytest.CaptureFixture[str]) -> None:
    assert main(["sim", "no-such-pipe", "--json"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "no-such-pipe" in err


@pytest.mark.skipif(not HAS_SIM, reason="needs the sim extra (mujoco)")
def test_sim_bend_deg_runs_the_scenario_with_its_bevel_turned(capsys: pytest.CaptureFixture[str]) -> None:
    main(["sim", "exp1-plus90", "--bend-deg", "95", "--json", "--max-sim-s", "0.5"])
    assert json.loads(capsys.readouterr().out)["scenario"] == "exp1-plus90-bend+95"


@pytest.mark.skipif(not HAS_SIM, reason="needs the sim extra (mujoco)")
@pytest.mark.parametrize(
    ("scenario", "bend", "says"),
    [("exp2-pipeline", "95", "exactly one bend"), ("exp1-plus90", "200", "-150..150")],
)
def test_sim_bend_deg_that_cannot_apply_is_one_line_exit_2(
    capsys: pytest.CaptureFixture[str], scenario: str, bend: str, says: str
) -> None:
    assert main(["sim", scenario, "--bend-deg", bend, "--json"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and says in err


class FakeDevices:
    """What hal.emulated puts in Hal.world: the emulators, with the sim world behind them."""

    def __init__(self, world: FakeWorld) -> None:
        self.world = world
        self.stopped = False

    def stop(self) -> None:
        self.stopped = True


def test_runner_judges_on_the_world_behind_emulated_devices_and_stops_them() -> None:
    made: list[FakeDevices] = []

    def build(config: Config, clock: Callable[[], float], scenario: Any, seed: int, trial: int) -> Hal:
        hal = make_fake_hal(clock).as_hal()
        made.append(FakeDevices(FakeWorld(clock, 0.5)))
        hal.world = made[-1]
        return hal

    opts = SimOptions(scenario=None, scenario_name="fake", trials=1)
    result = run(
        run_trials(sim_config(Config()), opts, controller=FakeController(offset_rad=0.0), build_hal=build)
    )
    assert result["trials"][0]["outcome"] == "reached_goal"
    assert made[0].stopped


def test_logging_follows_stderr_when_it_is_replaced(monkeypatch: pytest.MonkeyPatch) -> None:
    # `avisd sim` configures structlog (process-global) for stderr; a stream captured then closed (pytest's
    # capsys, a closed pipe) must never be written to afterwards.
    import io
    import sys

    import structlog

    from avisd import logs

    first, second = io.StringIO(), io.StringIO()
    monkeypatch.setattr(sys, "stderr", first)
    logs.configure("info", "json", stream=sys.stderr)
    first.close()
    monkeypatch.setattr(sys, "stderr", second)
    try:
        structlog.get_logger("t").info("after_capture")
    finally:
        structlog.reset_defaults()
    assert "after_capture" in second.getvalue()


def test_transition_reports_distance_energy_and_cot_when_given() -> None:
    tr = TransitionTracker()
    tr.add(0.0, 1, True, distance_mm=100.0, energy_j=10.0)
    tr.add(1.0, 5, True, distance_mm=100.0, energy_j=10.0, state="sisn3.s0")
    tr.add(2.0, 5, True, distance_mm=300.0, energy_j=54.15, state="sisn3.s8")
    tr.add(3.0, 1, True, distance_mm=600.0, energy_j=98.3)
    (t,) = tr.finish(4.0)
    assert (t["duration_s"], t["distance_mm"], t["energy_j"]) == (2.0, 500.0, 88.3)
    assert t["last_state"] == "sisn3.s8"
    assert t["cot"] == round(88.3 / (4.5 * 9.81 * 0.5), 2)


def test_a_failed_trial_names_the_state_it_failed_in() -> None:
    from avisd.simrun import failure_reason

    trs = [{"kind": "obstacle", "om": 5, "start_s": 1.0, "success": False, "last_state": "sisn3.s12"}]
    assert failure_reason("fell", "x", trs, {5}).startswith("peeled off in state sisn3.s12")
    assert failure_reason("fell", "x", trs, {4}).startswith("misclassified: OM 5")
    assert failure_reason("reached_goal", "x", [], {5}) is None


def _feed(events, samples):
    """samples: (t_s, attached, front_xyz_mm, hind_xyz_mm, body_contacts, state)."""
    for t_s, att, front_mm, hind_mm, hits, state in samples:
        pos = [[v / 1000.0 for v in front_mm], [v / 1000.0 for v in hind_mm]]
        events.add(t_s, att, pos, hits, state)


def test_an_attached_foot_that_moves_12_mm_is_a_slip_and_a_5_mm_creep_is_not() -> None:
    from avisd.simrun import ContactEvents

    ev = ContactEvents()
    both, origin = (True, True), (0.0, 0.0, 0.0)
    _feed(ev, [(0.0, both, origin, origin, (), None), (0.1, both, (5.0, 0.0, 0.0), origin, (), None)])
    assert ev.slips == [] and ev.max_slip_mm == [5.0, 0.0]
    moved = [(12.5, 0.0, 0.0), (9.0, 16.0, 0.0)]
    _feed(ev, [(0.2, both, moved[0], origin, (), "sisn0.s18"), (0.3, both, moved[1], origin, (), "s")])
    assert [(e["foot"], e["slip_mm"], e["state"], e["start_s"]) for e in ev.slips] == [
        ("front", 18.4, "sisn0.s18", 0.2)
    ]


def test_a_foot_that_detaches_is_measured_again_from_where_it_next_attaches() -> None:
    from avisd.simrun import ContactEvents

    ev = ContactEvents()
    o = (0.0, 0.0, 0.0)
    far = (0.0, 0.0, 300.0)  # the hind foot stepped 0.3 m while detached
    _feed(ev, [(0.0, (True, True), o, o, (), None), (0.1, (True, False), o, far, (), None)])
    _feed(ev, [(0.2, (True, True), o, far, (), None), (0.3, (True, True), o, (0.0, 0.0, 303.0), (), None)])
    assert ev.slips == [] and ev.max_slip_mm == [0.0, 3.0]


def test_touching_ticks_in_a_row_are_one_collision_and_a_gap_starts_another() -> None:
    from avisd.simrun import ContactEvents

    ev = ContactEvents()
    o, both = (0.0, 0.0, 0.0), (True, True)
    hits = [("link2_geom",), ("link2_geom", "apex_housing"), (), ("front_housing",)]
    _feed(ev, [(0.1 * i, both, o, o, h, "sisn0.s6") for i, h in enumerate(hits)])
    assert [(c["start_s"], c["end_s"], c["geoms"]) for c in ev.collisions] == [
        (0.0, 0.1, ["apex_housing", "link2_geom"]),
        (0.3, 0.3, ["front_housing"]),
    ]


def test_a_failure_is_led_by_the_collision_that_lasted_into_its_last_two_seconds() -> None:
    from avisd.simrun import ContactEvents, failure_reason

    trs = [{"kind": "bend_90_to_135", "om": 2, "start_s": 1.0, "success": False, "last_state": "sisn0.s6"}]
    o, both = (0.0, 0.0, 0.0), (True, True)
    ev = ContactEvents()
    _feed(ev, [(0.0, both, o, o, ("apex_housing",), None), (0.1, both, o, o, (), None)])  # long before
    _feed(ev, [(9.0, both, o, o, ("front_housing",), "sisn0.s6"), (9.5, both, o, o, ("front_housing",), "s")])
    fault = failure_reason("fault", "servo M2: overload", trs, {2}, ev, 10.0)
    assert fault == (
        "collided: front_housing against the pipe in state sisn0.s6; "
        "then fault in state sisn0.s6 of the bend_90_to_135 transition: servo M2: overload"
    )
    assert failure_reason("fault", "x", trs, {2}, ev, 20.0) == failure_reason("fault", "x", trs, {2})


def test_what_the_body_hits_after_the_last_foot_let_go_is_not_a_cause_of_the_fall() -> None:
    from avisd.simrun import ContactEvents, failure_reason

    trs = [{"kind": "bend_90_to_135", "om": 2, "start_s": 1.0, "success": False, "last_state": "sisn0.s20"}]
    o = (0.0, 0.0, 0.0)
    ev = ContactEvents()
    let_go = (False, False)
    _feed(ev, [(5.0, (True, False), o, o, (), "sisn0.s20"), (5.1, let_go, o, o, ("link1_geom",), "s")])
    assert failure_reason("fell", "gone", trs, {2}, ev, 5.6).startswith("peeled off in state sisn0.s20")


class DetachingWorld(FakeWorld):
    """Both feet off the pipe from 0.3 s to 0.5 s of a 1 s trial."""

    def feet_attached(self) -> tuple[bool, bool]:
        off = 0.3 <= self.sim_time_s < 0.5
        return (not off, not off)


def test_a_trial_counts_its_no_foot_ticks_and_says_when_the_first_was() -> None:
    def build(config: Config, clock: Callable[[], float], scenario: Any, seed: int, trial: int) -> Hal:
        hal = make_fake_hal(clock).as_hal()
        hal.world = DetachingWorld(clock, 1.0)
        return hal

    opts = SimOptions(scenario=None, scenario_name="fake", trials=1)
    config = sim_config(Config())
    result = run(run_trials(config, opts, controller=FakeController(offset_rad=0.0), build_hal=build))
    (t,) = result["trials"]
    assert t["min_attached_feet"] == 0
    assert t["no_foot_ticks"] == pytest.approx(0.2 / config.loop.period_s, abs=1)
    assert t["first_no_foot"]["t_s"] == pytest.approx(0.3, abs=1.5 * config.loop.period_s)
    assert "no foot attached on" in format_summary(result)
    fake = FakeController(offset_rad=0.0)
    nominal = run(run_trials(config, opts, controller=fake, build_hal=fake_builder(1.0)))
    assert nominal["trials"][0]["no_foot_ticks"] == 0 and nominal["trials"][0]["first_no_foot"] is None
    assert "no foot attached on" not in format_summary(nominal)
