"""The general Adaptation Unit in each of its configured functions (paper Figs. 6-8, Tab S4)."""

from __future__ import annotations

import numpy as np
import pytest

from controller import load_params
from controller.au import AUMode, au_update, stack_modes


@pytest.fixture(scope="module")
def modes() -> dict[str, AUMode]:
    return load_params().aun.modes


def one(mode: AUMode, fb0: float, ai: float, fb1: float, au=(0.0, 0.0), gain: float = 1.0, bias: float = 0.0):
    p = stack_modes([mode])
    out = au_update(
        p,
        np.array([[au[0]], [au[1]]]),
        np.array([fb0]),
        np.array([ai]),
        np.array([fb1]),
        ai_gain=gain,
        bias=bias,
    )
    return float(out[0, 0]), float(out[1, 0])


def test_forward_unit_passes_its_input_to_the_positive_neuron(modes):
    for x in (0.0, 0.3, 1.0, -0.7):
        assert one(modes["forward"], 5.0, x, -3.0) == pytest.approx((x, 0.0))


def test_exteroceptive_reflex_fires_positive_when_ir3_exceeds_ir4_by_more_than_5mm(modes):
    assert one(modes["exteroceptive_reflex"], 60.0, 1.0, 50.0) == (1.0, 0.0)


def test_exteroceptive_reflex_fires_negative_when_ir4_exceeds_ir3_by_more_than_5mm(modes):
    assert one(modes["exteroceptive_reflex"], 50.0, 1.0, 60.0) == (0.0, 1.0)


def test_exteroceptive_reflex_is_silent_within_5mm(modes):
    assert one(modes["exteroceptive_reflex"], 54.0, 1.0, 50.0) == (0.0, 0.0)
    assert one(modes["exteroceptive_reflex"], 50.0, 1.0, 54.0) == (0.0, 0.0)


def test_the_hind_feet_reflex_fires_beyond_3mm_and_is_silent_within(modes):
    m = modes["hind_exteroceptive_reflex"]
    assert one(m, 54.0, 1.0, 50.0) == (1.0, 0.0)  # 4 mm: silent in the published unit (above)
    assert one(m, 50.0, 1.0, 54.0) == (0.0, 1.0)
    assert one(m, 52.5, 1.0, 50.0) == (0.0, 0.0)
    assert one(m, 300.0, 0.0, 10.0) == (0.0, 0.0)


def test_exteroceptive_reflex_is_silent_without_its_action(modes):
    assert one(modes["exteroceptive_reflex"], 300.0, 0.0, 10.0) == (0.0, 0.0)


def test_proprioceptive_reflex_and_integrator_drive_a_joint_to_target_within_ae(modes):
    # AU2 (reflex on mn[t-1]) feeding AU3 (integration, rs = 0.01 rad/tick), closed through mn = au3+.
    mn, target = -0.9, 0.8
    for _ in range(400):
        ext, flex = one(modes["proprioceptive_reflex"], mn, target, mn)
        mn, _ = one(modes["integration"], 0.0, ext - flex, 0.0, au=(mn, 0.0), gain=0.01)
    assert abs(mn - target) <= 0.1


def test_proprioceptive_reflex_switches_between_extensor_and_flexor(modes):
    assert one(modes["proprioceptive_reflex"], 0.0, 0.8, 0.0) == (1.0, 0.0)
    assert one(modes["proprioceptive_reflex"], 1.5, 0.8, 1.5) == (0.0, 1.0)


def test_integrator_holds_its_value_without_input(modes):
    v = (0.42, 0.0)
    for _ in range(100):
        v = one(modes["integration"], 0.0, 0.0, 0.0, au=v, gain=0.03)
    assert v == pytest.approx((0.42, 0.0))


def test_latch_sets_on_hold_clears_on_detach_and_keeps_otherwise(modes):
    em = one(modes["latch"], 0.0, 1.0, 0.0, au=(0.0, 0.0))[0]
    assert em == 1.0
    assert one(modes["latch"], 0.0, 0.0, 0.0, au=(em, 0.0))[0] == 1.0
    assert one(modes["latch"], 0.0, -1.0, 0.0, au=(em, 0.0))[0] == 0.0


def test_gate_passes_sign_split_when_enabled(modes):
    assert one(modes["gate"], 1.0, 0.7, 1.0) == pytest.approx((0.7, 0.0))
    assert one(modes["gate"], 1.0, -1.4, 1.0) == pytest.approx((0.0, 1.4))


def test_gate_blocks_when_disabled(modes):
    for x in (-3.14, -0.5, 0.0, 0.9, 3.14):
        assert one(modes["gate"], 0.0, x, 0.0) == (0.0, 0.0)
