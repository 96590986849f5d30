"""The general Adaptation Unit (paper eqs. 1 and 2), vectorised over any number of units.

Rules:
- ONE update function for every AU in every layer; a unit's function (forward, exteroceptive reflex,
  proprioceptive reflex, integration, latch, gate) is only its parameters (`AUMode`, from aun.toml).
- Activities are arrays shaped (2, n): row 0 = au+ neurons, row 1 = au- neurons.
- Pure: returns new arrays, never writes into its arguments.

    au_j[t+1] = f( alpha*au_j[t] + W*[fb0, ai, fb1]^T + beta ),
    W = [[w_fb0_pos, w_ai_pos, w_fb], [w_fb, w_ai_neg, w_fb1_neg]]
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

ACTIVATIONS: tuple[str, ...] = ("identity", "step", "relu")
MODE_KEYS: tuple[str, ...] = ("w_ai_pos", "w_ai_neg", "w_fb0_pos", "w_fb1_neg", "w_fb", "alpha", "beta")

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class AUMode:
    """One AU configuration: activation f and the seven parameters of Tab S4."""

    f: str
    w_ai_pos: float
    w_ai_neg: float
    w_fb0_pos: float
    w_fb1_neg: float
    w_fb: float
    alpha: float
    beta: float


@dataclass(frozen=True)
class AUParams:
    """Per-neuron parameters of n units, each (2, n); built once by `stack_modes`."""

    w_ai: FloatArray  # row+: w_ai_pos, row-: w_ai_neg
    w_fb0: FloatArray  # row+: w_fb0_pos, row-: w_fb
    w_fb1: FloatArray  # row+: w_fb, row-: w_fb1_neg
    alpha: FloatArray
    beta: FloatArray
    m_identity: FloatArray  # 1.0 where f = identity
    m_step: FloatArray
    m_relu: FloatArray

    @property
    def n(self) -> int:
        return int(self.w_ai.shape[1])


def stack_modes(modes: Sequence[AUMode]) -> AUParams:
    """The parameter arrays of a row of units, one mode per unit."""

    def rows(pos: str, neg: str) -> FloatArray:
        return np.array(
            [[getattr(m, pos) for m in modes], [getattr(m, neg) for m in modes]], dtype=np.float64
        )

    def mask(name: str) -> FloatArray:
        v = np.array([1.0 if m.f == name else 0.0 for m in modes], dtype=np.float64)
        return np.vstack([v, v])

    alpha = np.array([[m.alpha for m in modes]] * 2, dtype=np.float64)
    beta = np.array([[m.beta for m in modes]] * 2, dtype=np.float64)
    return AUParams(
        w_ai=rows("w_ai_pos", "w_ai_neg"),
        w_fb0=rows("w_fb0_pos", "w_fb"),
        w_fb1=rows("w_fb", "w_fb1_neg"),
        alpha=alpha,
        beta=beta,
        m_identity=mask("identity"),
        m_step=mask("step"),
        m_relu=mask("relu"),
    )


def au_update(
    p: AUParams,
    au: FloatArray,
    fb0: FloatArray,
    ai: FloatArray,
    fb1: FloatArray,
    *,
    ai_gain: FloatArray | float = 1.0,
    bias: FloatArray | float = 0.0,
) -> FloatArray:
    """One tick of eq. 1 for every unit: returns au[t+1], shape (2, n).

    fb0, ai, fb1: the unit inputs at t, shape (n,). ai_gain scales w_ai per unit (the integration unit's
    rs = W_E^rs au0); bias is added to beta per unit (the AU2 enable inhibition).
    """
    x = p.alpha * au + p.w_fb0 * fb0 + p.w_ai * (ai * ai_gain) + p.w_fb1 * fb1 + p.beta + bias
    return x * p.m_identity + (x > 0.0) * p.m_step + np.maximum(x, 0.0) * p.m_relu
