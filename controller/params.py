"""Load and validate the IAMNC weights (controller/data/*.toml) into immutable, precomputed arrays.

Files: joints.toml, ipn.toml, aun.toml (AU modes, units, wiring, the SHARED W_D / W_E^rs defaults),
sisn.toml (the SISN constants) and sisn0.toml .. sisn4.toml, one self-contained file per SISN (om, doc,
neurons, its states, and [W_D] / [W_E_rs] overrides of the shared defaults for that SISN only).

Rules:
- The only I/O of the controller: the shipped data files, read through importlib.resources (or an explicit
  directory, for tests). Every problem raises WeightsError("FILE: key.path: message") naming the entry.
- Unknown keys are errors (a typo never silently drops a connection).
- Everything `step` needs per tick (index arrays, stacked weight matrices, trace names) is built here once.
"""

from __future__ import annotations

import math
import tomllib
from dataclasses import dataclass, field
from importlib import resources
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from controller.au import ACTIVATIONS, MODE_KEYS, AUMode, AUParams, stack_modes
from controller.loco import cpg_amplitude, cpg_weights, fk, ik
from controller.settings import ControllerSettings

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

JOINTS: tuple[str, ...] = ("M0", "M1", "M2", "M3", "M4", "M5")
EM_UNITS: tuple[str, ...] = ("em_front", "em_hind")
AU2_UNITS: tuple[str, ...] = JOINTS + EM_UNITS
IPN_INPUTS: tuple[str, ...] = (
    "ir0",
    "ir1",
    "ir2",
    "ir3",
    "ir4",
    "ir5",
    "ir6",
    "ind0",
    "ind1",
    "dir3",
    "dir4",
)
N_IPN = 6
SISN_NEURONS: tuple[int, ...] = (30, 28, 32, 24, 66)  # paper III-C2; SISN4 is DEV 8 (sisn4.toml), not in it
N_PAPER_SISN = 4  # SISN0..3 are the paper's
PAPER_ACTIONS = 18  # AU0 / AU1 units in the paper (III-C3: layers of 18, 18, 8, 8, 8)
# Feedback slots the AU inputs fb0/fb1 index (built per tick in core.py in this order).
FB_SLOTS: tuple[str, ...] = ("zero", "ir3", "ir4", "ir5", "ir6", *(f"mn.{j}" for j in JOINTS), "enable")
N_SISN = len(SISN_NEURONS)  # sisn0.toml .. sisn4.toml
N_SISN_SEL = N_SISN + 1  # W_D / W_E^rs variants: one per SISN, plus index N_SISN when no SISN runs


class WeightsError(ValueError):
    """A problem in a weight file; the message names the file and the key."""


@dataclass(frozen=True)
class SISNParams:
    n_states: int  # 57 state neurons in all (and as many output neurons)
    offsets: tuple[int, ...]  # first state of SISN k in the flat state vector
    counts: tuple[int, ...]  # states per SISN
    om: tuple[int, ...]  # OM that enables SISN k
    # DEV 8: SISN k may replace another SISN of its OM (replaces[k] >= 0, -1 for none) when the bend-angle
    # neuron reads at least replace_bend_min_deg[k] as MoSe enables that OM (sisn4.toml: SISN0's +135).
    replaces: tuple[int, ...]
    replace_bend_min_deg: tuple[float, ...]
    trig_idx: IntArray  # index into src = [outputs, ipn (6), enable (one per SISN)]
    lam: FloatArray
    wait: FloatArray  # 1.0 where the motion-wait inhibition applies
    adopt: FloatArray  # 1.0 where the state, on turning on, sets AU3's motor memory to the measured pose
    # DEV 8b: (n_states, 6), 1.0 where the state yields that joint to its measured current (comply = [...])
    comply: FloatArray
    not_wait: FloatArray  # 1 - wait
    alpha: FloatArray
    prev_idx: IntArray
    next_idx: IntArray
    # DEV 8c: states marked branch_only (sisn4.toml s16..s30) run only while a branch with
    # runs_branch_only_states runs; otherwise the chain passes over them: the bypass ring links the state
    # before each run of them to the state after it (trigger, forward excitation and inhibition), and
    # branch_only keeps them off.
    branch_only: FloatArray
    bypass_trig_idx: IntArray
    bypass_prev_idx: IntArray
    bypass_next_idx: IntArray
    idle_idx: tuple[int, ...]  # flat index of each SISN's idle (last) state
    release_idx: tuple[tuple[int, int], ...]  # flat indices of each SISN's last two states (OM reset)
    owner: IntArray  # SISN of each flat state
    beta: float
    eta: float
    gamma: float
    zeta: float
    enable_scale: float
    state_names: tuple[str, ...]  # "sisn0.s12: lower the front foot, align by IR contact search"
    actions: tuple[tuple[int, ...], ...]  # AU0 units driven by each flat state (W_B rows)


# One branch's conditions and variant (AUNParams.branches).
BranchCond = tuple[float, float, int, int, float, int, float, FloatArray, float, int]


@dataclass(frozen=True)
class AUNParams:
    units: AUParams  # every unit, layers concatenated (layer_sizes: 18, 18, 8, 8, 8 in the paper)
    layer_start: tuple[int, ...]
    action_names: tuple[str, ...]
    fb0_idx: IntArray  # into FB_SLOTS
    fb1_idx: IntArray
    w_in: (
        FloatArray  # (N_SISN_SEL, 2u, states + 2u), u units: rows 0..u-1 = ai of every unit, u.. = AU2 enable
    )
    w_rs: FloatArray  # (N_SISN_SEL, 6, actions): W_E^rs, rad/tick per AU0 action and joint
    en_inhibit: float
    au2_motor: slice  # flat unit indices of AU2 M0..M5
    au3_motor: slice
    au3_em: slice
    au4: slice
    modes: dict[str, AUMode]
    # Optional sensed branches of a SISN (sisnK.toml [branch], or [[branch]] for several): branches[k] lists
    # (ir1_minus_ir0_max_mm, bend_min_deg, variant, at_state, seated_bend_max_deg, front_wait_min_ticks,
    # roll_min_rad (a seated branch's seated_roll_min_rad), seated joint bounds (3, 6), seated_roll_max_rad,
    # under_branch) in the file's order;
    # SISN k runs with the W_D / W_E^rs variant w_in_branch[variant] / w_rs_branch[variant] of the first
    # whose conditions hold on the tick MoSe enables it (filtered IR1 - IR0 at most the bound, bend-angle
    # neuron at least the minimum, the front foot's present landing waited at least that many ticks for
    # IND0 steel: State.front_wait, the SPN's filtered roll at least roll_min_rad), else with its own
    # tables. A seated branch (at_state >= 0, the flat index of a state neuron; -1 for the others) is not
    # chosen then but on the tick that state turns on, when the pitch between the soles the measured joints
    # give (loco.fk, deg: the bend two seated feet span) is at most seated_bend_max_deg (inf: not asked),
    # each joint's present current and position lie within the joint bounds' rows (current_max_a,
    # joint_min_rad, joint_max_rad; +-inf: not asked), the SPN's filtered roll is within
    # [seated_roll_min_rad, seated_roll_max_rad] (-+inf: not asked), and, if under_branch (1-based; 0: any)
    # names a sensed branch, that branch runs; of several seated branches that hold, the last listed runs.
    # A branch may take its keyframes from an earlier one (keyframes_of), so one set can be chosen by either
    # of two conditions.
    branches: tuple[tuple[BranchCond, ...], ...] = ((),) * N_SISN
    # Per SISN and branch: hands_back_overhung (DEV 8c): when MoSe releases the SISN with that branch running,
    # LoCo starts overhung and folded (the branch has put the robot under an overhang; core.py).
    branch_overhung: tuple[tuple[bool, ...], ...] = ((),) * N_SISN
    # ... and runs_branch_only_states (DEV 8c): the SISN's branch_only states run (SISNParams.branch_only).
    branch_runs: tuple[tuple[bool, ...], ...] = ((),) * N_SISN
    # Per branch variant: the SISN's adopt flags (SISNParams.adopt) plus the states the branch's adopt_pose
    # list names, so a branch may drop a press's preload where its own keyframes need it.
    adopt_branch: FloatArray = field(default_factory=lambda: np.zeros((0, 0)))
    w_in_branch: FloatArray = field(default_factory=lambda: np.zeros((0, 0, 0)))
    w_rs_branch: FloatArray = field(default_factory=lambda: np.zeros((0, 6, PAPER_ACTIONS)))
    # Per branch variant: the joints' upper limits while it runs (joints.toml's, but where the branch's
    # opens_joint_max_rad opens one: sisn0.toml DEV 7o, M0 yawed past 0 in the leaning wall's reach).
    joint_max_branch: FloatArray = field(default_factory=lambda: np.zeros((0, 6)))
    # Per SISN (sel, as w_in): added to the units' bias while it runs (sisnK.toml reflex_modes: an
    # exteroceptive unit's band ae in that SISN); zeros for LoCo and where no SISN names one.
    reflex_bias: FloatArray = field(default_factory=lambda: np.zeros((N_SISN_SEL, 0)))


@dataclass(frozen=True)
class LoCoParams:
    cpg_w11: float
    cpg_w12: float
    cpg_amp: float
    d0_m: float  # feet distance at the home posture (LoCo neutral)
    offsets: tuple[float, float, float]
    home: tuple[float, ...]


@dataclass(frozen=True)
class Params:
    settings: ControllerSettings
    joint_home: FloatArray
    joint_min: FloatArray
    joint_max: FloatArray
    ipn_w: FloatArray  # (6, 11) W_fb^ipn
    ipn_nu: FloatArray  # (6,)
    ipn_scale: float
    ipn_docs: tuple[str, ...]
    sisn: SISNParams
    aun: AUNParams
    loco: LoCoParams
    mose_rules: tuple[tuple[tuple[float, float], ...], ...]  # ((lo, hi) x IR0..IR2) per OM 2..5
    mose_bend_rules: tuple[tuple[float, float], ...]  # (lo, hi) of the bend-angle neuron per OM 2..5, deg
    sisn_local_n: tuple[float, ...]  # the paper's neuron index (2i) of each flat state
    aun_w_in: FloatArray  # = aun.w_in (flat access for the tick)
    aun_w_rs: FloatArray
    aun_en_base: FloatArray  # (60,) 1 where a unit needs no enable (all but AU2 M0..M5)
    aun_gain_base: FloatArray  # (60,) ones; AU3 M0..M5 entries are replaced by rs each tick
    trace_names: tuple[str, ...]
    n_trace: int


# ----------------------------------------------------------------------------------------------- helpers


class _File:
    def __init__(self, name: str, data: dict[str, Any]) -> None:
        self.name = name
        self.data = data

    def err(self, key: str, msg: str) -> WeightsError:
        return WeightsError(f"{self.name}: {key}: {msg}")

    def table(self, tbl: Any, key: str) -> dict[str, Any]:
        if not isinstance(tbl, dict):
            raise self.err(key, f"must be a table, got {type(tbl).__name__}")
        return tbl

    def get(self, tbl: dict[str, Any], key: str, path: str) -> Any:
        if key not in tbl:
            raise self.err(f"{path}.{key}" if path else key, "missing")
        return tbl[key]

    def num(self, v: Any, key: str, lo: float = -math.inf, hi: float = math.inf) -> float:
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(float(v)):
            raise self.err(key, f"must be a finite number, got {v!r}")
        if not lo <= float(v) <= hi:
            raise self.err(key, f"must be within [{lo}, {hi}], got {v}")
        return float(v)

    def flag(self, tbl: dict[str, Any], key: str, path: str, default: bool = False) -> bool:
        """An optional true/false entry `key` of `tbl` (at `path`), `default` when absent."""
        v = tbl.get(key, default)
        if not isinstance(v, bool):
            raise self.err(f"{path}.{key}", f"must be true or false, got {v!r}")
        return v

    def no_extra(self, tbl: dict[str, Any], allowed: tuple[str, ...] | set[str], path: str) -> None:
        for k in tbl:
            if k not in allowed:
                raise self.err(
                    f"{path}.{k}" if path else k, f"unknown key (expected one of {sorted(allowed)})"
                )


def _read(name: str, data_dir: Path | None) -> _File:
    try:
        if data_dir is None:
            text = resources.files("controller").joinpath("data", name).read_text(encoding="utf-8")
        else:
            text = (data_dir / name).read_text(encoding="utf-8")
    except FileNotFoundError as exc:
        raise WeightsError(f"{name}: file missing") from exc
    try:
        return _File(name, tomllib.loads(text))
    except tomllib.TOMLDecodeError as exc:
        raise WeightsError(f"{name}: {exc}") from exc


# ----------------------------------------------------------------------------------------------- sections


def _joints(f: _File) -> tuple[FloatArray, FloatArray, FloatArray]:
    f.no_extra(f.data, JOINTS, "")
    home, lo, hi = [], [], []
    for j in JOINTS:
        t = f.table(f.get(f.data, j, ""), j)
        f.no_extra(t, ("home", "min", "max"), j)
        h = f.num(f.get(t, "home", j), f"{j}.home", -math.pi, math.pi)
        a = f.num(f.get(t, "min", j), f"{j}.min", -math.pi, math.pi)
        b = f.num(f.get(t, "max", j), f"{j}.max", -math.pi, math.pi)
        if not a < b:
            raise f.err(f"{j}.min", f"must be below max ({b}), got {a}")
        if not a <= h <= b:
            raise f.err(f"{j}.home", f"must be within [{a}, {b}], got {h}")
        home.append(h)
        lo.append(a)
        hi.append(b)
    return np.array(home), np.array(lo), np.array(hi)


def _ipn(f: _File) -> tuple[FloatArray, FloatArray, float, tuple[str, ...]]:
    names = tuple(f"ipn{j}" for j in range(N_IPN))
    f.no_extra(f.data, ("output_scale", *names), "")
    scale = f.num(f.get(f.data, "output_scale", ""), "output_scale", 0.0, 100.0)
    w = np.zeros((N_IPN, len(IPN_INPUTS)))
    nu = np.zeros(N_IPN)
    docs = []
    for j, n in enumerate(names):
        t = f.table(f.get(f.data, n, ""), n)
        f.no_extra(t, ("doc", "weights", "nu"), n)
        docs.append(str(t.get("doc", "")))
        nu[j] = f.num(f.get(t, "nu", n), f"{n}.nu")
        ws = f.table(f.get(t, "weights", n), f"{n}.weights")
        for k, v in ws.items():
            if k not in IPN_INPUTS:
                raise f.err(f"{n}.weights.{k}", f"unknown input (expected one of {list(IPN_INPUTS)})")
            w[j, IPN_INPUTS.index(k)] = f.num(v, f"{n}.weights.{k}", -1000.0, 1000.0)
    return w, nu, scale, tuple(docs)


def _modes(f: _File) -> dict[str, AUMode]:
    modes_t = f.table(f.get(f.data, "modes", ""), "modes")
    out = {}
    for name, t in modes_t.items():
        path = f"modes.{name}"
        t = f.table(t, path)
        f.no_extra(t, ("f", *MODE_KEYS), path)
        fn = f.get(t, "f", path)
        if fn not in ACTIVATIONS:
            raise f.err(f"{path}.f", f"must be one of {list(ACTIVATIONS)}, got {fn!r}")
        vals = {k: f.num(f.get(t, k, path), f"{path}.{k}") for k in MODE_KEYS}
        out[name] = AUMode(f=fn, **vals)
    for need in ("forward", "exteroceptive_reflex", "proprioceptive_reflex", "integration", "latch", "gate"):
        if need not in out:
            raise f.err(f"modes.{need}", "missing")
    return out


@dataclass(frozen=True)
class _Target:
    """One W_D entry: value = (tg,) or (pos, neg) for an adaptive unit, or None ("off")."""

    value: tuple[float, ...] | None
    file: _File
    key: str


def _wd_table(
    f: _File,
    tbl: dict[str, Any],
    path: str,
    actions: tuple[str, ...],
    adaptive: dict[int, str],
    allow_off: bool,
) -> dict[tuple[str, str], _Target]:
    """W_D entries of one file: {(action, unit): target}; joint limits are checked by the caller."""
    out: dict[tuple[str, str], _Target] = {}
    for a, entries in tbl.items():
        if a not in actions:
            raise f.err(f"{path}.{a}", f"unknown action (aun.toml [au0] units: {list(actions)})")
        j = actions.index(a)
        for unit, v in f.table(entries, f"{path}.{a}").items():
            key = f"{path}.{a}.{unit}"
            if unit not in AU2_UNITS:
                raise f.err(key, f"unknown target unit (expected one of {list(AU2_UNITS)})")
            if isinstance(v, list):
                raise f.err(key, "per-SISN values live in sisn0.toml .. sisn4.toml [W_D], not in a list")
            if v == "off":
                if not allow_off:
                    raise f.err(key, '"off" belongs in a sisnK.toml [W_D] override (no shared default)')
                out[(a, unit)] = _Target(None, f, key)
            elif unit in EM_UNITS:
                out[(a, unit)] = _Target((f.num(v, key, -1.0, 1.0),), f, key)
            elif isinstance(v, dict):
                if j not in adaptive:
                    raise f.err(
                        key, "{pos, neg} targets need an exteroceptive reflex unit (au1.exteroceptive)"
                    )
                f.no_extra(v, ("pos", "neg"), key)
                tp = f.num(f.get(v, "pos", key), f"{key}.pos")
                tn = f.num(f.get(v, "neg", key), f"{key}.neg")
                out[(a, unit)] = _Target((tp, tn), f, key)
            else:
                out[(a, unit)] = _Target((f.num(v, key),), f, key)
    return out


def _rs_table(
    f: _File, tbl: dict[str, Any], path: str, actions: tuple[str, ...]
) -> dict[tuple[str, str], tuple[Any, _File, str]]:
    """W_E^rs entries of one file: {(action, joint): (rate, file, key)}; the range is checked on use."""
    out: dict[tuple[str, str], tuple[Any, _File, str]] = {}
    for a, entries in tbl.items():
        if a not in actions:
            raise f.err(f"{path}.{a}", "unknown action")
        for unit, v in f.table(entries, f"{path}.{a}").items():
            key = f"{path}.{a}.{unit}"
            if unit not in JOINTS:  # every joint, M3 too since DEV 8 (SISN4)
                raise f.err(key, f"unknown joint (expected one of {list(JOINTS)})")
            if isinstance(v, list):
                raise f.err(key, "per-SISN values live in sisn0.toml .. sisn4.toml [W_E_rs], not in a list")
            f.num(v, key, 0.0, 0.2)
            out[(a, unit)] = (v, f, key)
    return out


def _sisn(f: _File, files: list[_File], actions: tuple[str, ...]) -> SISNParams:
    """`f` = sisn.toml (constants), `files` = sisn0.toml .. sisn4.toml (one SISN each)."""
    f.no_extra(f.data, ("constants",), "")
    c = f.table(f.get(f.data, "constants", ""), "constants")
    ckeys = (
        "beta",
        "eta",
        "gamma",
        "zeta",
        "lambda_internal",
        "lambda_external",
        "alpha",
        "enable_scale",
    )
    f.no_extra(c, ckeys, "constants")
    cv = {k: f.num(f.get(c, k, "constants"), f"constants.{k}", 0.0, 1000.0) for k in ckeys}
    if not 0.0 < cv["alpha"] <= 1.0:
        raise f.err("constants.alpha", f"must be within (0, 1], got {cv['alpha']}")
    n_states = sum(n // 2 for n in SISN_NEURONS)
    trig, lam, wait, alpha, prev, nxt, owner, adopt = [], [], [], [], [], [], [], []
    bonly: list[float] = []
    b_trig: list[int] = []
    b_prev: list[int] = []
    b_next: list[int] = []
    comply: list[list[float]] = []
    offsets, counts, idle, release, snames, acts = [], [], [], [], [], []
    oms: list[int] = []
    replaces: list[int] = []
    rep_bend: list[float] = []
    base = 0
    for k, sf in enumerate(files):
        f = sf  # every message below names this SISN's own file
        n = f"sisn{k}"
        t = f.data
        om = int(f.num(f.get(t, "om", ""), "om", 2, 5))
        neurons = int(f.num(f.get(t, "neurons", ""), "neurons"))
        if neurons != SISN_NEURONS[k]:
            whose = "the paper's" if k < N_PAPER_SISN else "DEV 8's"
            raise f.err("neurons", f"{whose} SISN{k} has {SISN_NEURONS[k]} neurons, got {neurons}")
        m = neurons // 2
        allowed = {"om", "doc", "neurons", "W_D", "W_E_rs", "reflex_modes", "branch", "replaces"}
        allowed |= {"replace_bend_min_deg"} | {f"s{2 * i}" for i in range(m)}
        f.no_extra(t, allowed, "")
        rk = -1
        if "replaces" in t or "replace_bend_min_deg" in t:
            if "replaces" not in t or "replace_bend_min_deg" not in t:
                raise f.err("replaces", "needs both replaces (a SISN index) and replace_bend_min_deg")
            rk = int(f.num(t["replaces"], "replaces", 0, k - 1)) if k > 0 else -1
            if rk < 0 or t["replaces"] != rk:
                raise f.err("replaces", f"must be the index of an earlier SISN, got {t['replaces']!r}")
            if oms[rk] != om:
                raise f.err("replaces", f"SISN{rk} runs OM {oms[rk]}, this file's om is {om}")
            rep_bend.append(f.num(t["replace_bend_min_deg"], "replace_bend_min_deg", 0.0, 180.0))
        else:
            if om in oms:
                raise f.err("om", f"OM {om} already enables another SISN (or name it in replaces)")
            rep_bend.append(0.0)
        replaces.append(rk)
        offsets.append(base)
        counts.append(m)
        oms.append(om)
        for i in range(m):
            key = f"s{2 * i}"
            path = key
            s = f.table(f.get(t, key, ""), path)
            f.no_extra(
                s,
                (
                    "does",
                    "trigger",
                    "actions",
                    "alpha",
                    "wait_for_motion",
                    "adopt_pose",
                    "comply",
                    "branch_only",
                ),
                path,
            )
            does = str(f.get(s, "does", path))
            tr = f.get(s, "trigger", path)
            if tr == "internal":
                trig.append(base + (i - 1) % m)  # the previous state's output neuron
                lam.append(cv["lambda_internal"])
                default_wait = True
            elif tr == "enable":
                if i != 0:
                    raise f.err(f"{path}.trigger", "only s0 is enabled by MoSe")
                trig.append(n_states + N_IPN + k)
                lam.append(cv["lambda_external"])
                default_wait = False
            elif isinstance(tr, str) and tr.startswith("ipn") and tr[3:].isdigit() and int(tr[3:]) < N_IPN:
                trig.append(n_states + int(tr[3:]))
                lam.append(cv["lambda_external"])
                default_wait = False
            else:
                raise f.err(f"{path}.trigger", f"must be 'internal', 'enable' or 'ipn0'..'ipn5', got {tr!r}")
            if i == 0 and tr != "enable":
                raise f.err(f"{path}.trigger", "s0 must be triggered by 'enable'")
            wait.append(1.0 if f.flag(s, "wait_for_motion", path, default_wait) else 0.0)
            adopt.append(1.0 if f.flag(s, "adopt_pose", path) else 0.0)
            yl = s.get("comply", [])
            if not isinstance(yl, list) or any(j not in JOINTS for j in yl):
                raise f.err(
                    f"{path}.comply", f"must be a list of joint names out of {list(JOINTS)}, got {yl!r}"
                )
            comply.append([1.0 if j in yl else 0.0 for j in JOINTS])
            bo = f.flag(s, "branch_only", path)
            if bo and (tr != "internal" or i >= m - 2):
                raise f.err(
                    f"{path}.branch_only", "only an internally triggered state before the reset may be"
                )
            bonly.append(1.0 if bo else 0.0)
            alpha.append(f.num(s.get("alpha", cv["alpha"]), f"{path}.alpha", 1e-4, 1.0))
            al = f.get(s, "actions", path)
            if not isinstance(al, list):
                raise f.err(f"{path}.actions", "must be a list of AU0 action names")
            idx = []
            for a in al:
                if a not in actions:
                    raise f.err(f"{path}.actions", f"unknown action {a!r} (aun.toml [au0] units)")
                idx.append(actions.index(a))
            if i >= m - 2 and idx:
                raise f.err(f"{path}.actions", "the reset and idle states (last two) must have no actions")
            acts.append(tuple(idx))
            prev.append(base + (i - 1) % m)
            nxt.append(base + (i + 1) % m)
            owner.append(k)
            snames.append(f"{n}.{key}: {does}")
        # The bypass ring: each run of branch_only states is bridged from the state before it to the next.
        b_trig += trig[base : base + m]
        b_prev += prev[base : base + m]
        b_next += nxt[base : base + m]
        before = base  # the last state that runs (s0 never is branch_only)
        for g in range(base + 1, base + m):
            if bonly[g]:
                continue
            if before != g - 1:  # a run of branch_only states lies between
                b_prev[g] = before
                b_next[before] = g
                if trig[g] == g - 1:  # internal: triggered by the previous state's output neuron
                    b_trig[g] = before
            before = g
        idle.append(base + m - 1)
        release.append((base + m - 2, base + m - 1))
        base += m
    return SISNParams(
        n_states=n_states,
        offsets=tuple(offsets),
        counts=tuple(counts),
        om=tuple(oms),
        replaces=tuple(replaces),
        replace_bend_min_deg=tuple(rep_bend),
        trig_idx=np.array(trig, dtype=np.intp),
        lam=np.array(lam),
        wait=np.array(wait),
        not_wait=1.0 - np.array(wait),
        adopt=np.array(adopt),
        comply=np.array(comply, dtype=np.float64).reshape(len(comply), len(JOINTS)),
        alpha=np.array(alpha),
        prev_idx=np.array(prev, dtype=np.intp),
        next_idx=np.array(nxt, dtype=np.intp),
        branch_only=np.array(bonly),
        bypass_trig_idx=np.array(b_trig, dtype=np.intp),
        bypass_prev_idx=np.array(b_prev, dtype=np.intp),
        bypass_next_idx=np.array(b_next, dtype=np.intp),
        idle_idx=tuple(idle),
        release_idx=tuple(release),
        owner=np.array(owner, dtype=np.intp),
        beta=cv["beta"],
        eta=cv["eta"],
        gamma=cv["gamma"],
        zeta=cv["zeta"],
        enable_scale=cv["enable_scale"],
        state_names=tuple(snames),
        actions=tuple(acts),
    )


def _aun_actions(f: _File) -> tuple[str, ...]:
    """AU0's primitive actions: the paper's 18, then any DEV additions (aun.toml [au0] says why)."""
    au0 = f.table(f.get(f.data, "au0", ""), "au0")
    units = f.get(au0, "units", "au0")
    if not isinstance(units, list) or len(units) < PAPER_ACTIONS or len(set(units)) != len(units):
        raise f.err("au0.units", f"must be at least the paper's {PAPER_ACTIONS} distinct action names")
    return tuple(str(u) for u in units)


def layer_sizes(n_actions: int) -> tuple[int, ...]:
    """AU0..AU4 sizes: one AU0 and one AU1 unit per primitive action, then 8, 8, 8 (paper III-C3)."""
    return (n_actions, n_actions, 8, 8, 8)


# What a branch's keyframes_of copies from an earlier branch of its SISN: everything but the condition.
_BRANCH_KEYFRAMES = (
    "adopt_pose",
    "hands_back_overhung",
    "runs_branch_only_states",
    "opens_joint_max_rad",
    "W_D",
    "W_E_rs",
)
_BRANCH_TABLES = ("W_D", "W_E_rs", "opens_joint_max_rad")  # a keyframes_of branch may replace rows of these


def _earlier_branch(sf: _File, ref: Any, bi: int, key: str) -> int:
    """The index j of the earlier branch ("branch[j]", j < bi) that the value `ref` of `key` names."""
    names = [f"branch[{j}]" for j in range(bi)]
    if not isinstance(ref, str) or ref not in names:
        raise sf.err(key, f"must name an earlier branch of this SISN {names}, got {ref!r}")
    return names.index(ref)


def _opens_max(sf: _File, br: dict[str, Any], at: str, jmax: FloatArray) -> FloatArray:
    """The joints' upper limits while branch `br` runs: joints.toml's, opened where its opens_joint_max_rad
    names a joint (never closed: a value below the published limit is refused). The servo's own limit
    (hal's joints) must allow it; the interlock clips there."""
    out = jmax.copy()
    key = f"{at}.opens_joint_max_rad"
    for jn, v in sf.table(br.get("opens_joint_max_rad", {}), key).items():
        if jn not in JOINTS:
            raise sf.err(f"{key}.{jn}", f"unknown joint (expected one of {list(JOINTS)})")
        j = JOINTS.index(jn)
        out[j] = sf.num(v, f"{key}.{jn}", float(jmax[j]), 3.14)
    return out


def _under_branch(sf: _File, ref: Any, raw: list[Any], bi: int, at: str) -> int:
    """The 1-based number of the earlier sensed branch a seated branch's under_branch names: the seated
    branch holds only while that one runs (sisn0.toml DEV 7n: a yaw for the leaning wall's keyframes)."""
    j = _earlier_branch(sf, ref, bi, f"{at}.under_branch")
    if "at_state" in sf.table(raw[j], ref):
        raise sf.err(f"{at}.under_branch", f"{ref} is a seated branch; name a sensed one")
    return j + 1


def _keyframes_of(sf: _File, br: dict[str, Any], raw: list[Any], bi: int, at: str) -> dict[str, Any]:
    """The branch `br` with its keyframes and flags taken from the earlier branch its keyframes_of names,
    so that one set of keyframes can be chosen by more than one condition (the conditions of one branch
    must all hold). Rows `br` gives in its own W_D / W_E_rs replace that action's row of the named
    branch's, so a variant states only what it changes; the flags come from the named branch alone."""
    ref = br["keyframes_of"]
    j = _earlier_branch(sf, ref, bi, f"{at}.keyframes_of")
    own = [k for k in _BRANCH_KEYFRAMES if k in br and k not in _BRANCH_TABLES]
    if own:
        raise sf.err(f"{at}.{own[0]}", f"comes from {ref} (keyframes_of); set it there")
    src = sf.table(raw[j], ref)
    if "keyframes_of" in src:
        raise sf.err(f"{at}.keyframes_of", f"{ref} takes its own keyframes from another branch; name it")
    merged = {k: src[k] for k in _BRANCH_KEYFRAMES if k in src}
    for k in _BRANCH_TABLES:
        if k in br:
            merged[k] = {**sf.table(src.get(k, {}), f"{ref}.{k}"), **sf.table(br[k], f"{at}.{k}")}
    rest = {k: v for k, v in br.items() if k != "keyframes_of" and k not in _BRANCH_TABLES}
    return {**merged, **rest}


def _aun(
    f: _File,
    actions: tuple[str, ...],
    sisn: SISNParams,
    jmin: FloatArray,
    jmax: FloatArray,
    sisn_files: list[_File],
) -> AUNParams:
    f.no_extra(f.data, ("en_inhibit", "modes", "au0", "au1", "au2", "au3", "au4", "W_D", "W_E_rs"), "")
    modes = _modes(f)
    en_inhibit = f.num(f.get(f.data, "en_inhibit", ""), "en_inhibit", 0.0, 1e6)

    def mode(path: str, key: str) -> AUMode:
        t = f.table(f.get(f.data, path, ""), path)
        name = f.get(t, key, path)
        if name not in modes:
            raise f.err(f"{path}.{key}", f"unknown mode {name!r} (expected one of {sorted(modes)})")
        return modes[name]

    au0 = f.table(f.data["au0"], "au0")
    f.no_extra(au0, ("units", "mode"), "au0")
    au1 = f.table(f.get(f.data, "au1", ""), "au1")
    f.no_extra(au1, ("mode", "exteroceptive", "W_C"), "au1")
    for tbl_name, key in (("au1", "W_C"), ("au3", "W_E"), ("au4", "W_F")):
        if f.table(f.get(f.data, tbl_name, ""), tbl_name).get(key) != "identity":
            raise f.err(f"{tbl_name}.{key}", 'must be "identity" (Tab S5.x: one-to-one forwarding)')
    ext = f.table(f.get(au1, "exteroceptive", "au1"), "au1.exteroceptive")
    au2 = f.table(f.get(f.data, "au2", ""), "au2")
    f.no_extra(au2, ("units", "reflex_modes"), "au2")
    if f.get(au2, "units", "au2") != list(AU2_UNITS):
        raise f.err("au2.units", f"must be {list(AU2_UNITS)}")
    # Optional per-joint mode of the AU2 proprioceptive reflex units (default: proprioceptive_reflex).
    reflex = [modes["proprioceptive_reflex"]] * 6
    for jn, mname in f.table(au2.get("reflex_modes", {}), "au2.reflex_modes").items():
        key = f"au2.reflex_modes.{jn}"
        if jn not in JOINTS:
            raise f.err(key, f"unknown joint (expected one of {list(JOINTS)})")
        if mname not in modes:
            raise f.err(key, f"unknown mode {mname!r} (expected one of {sorted(modes)})")
        reflex[JOINTS.index(jn)] = modes[mname]
    f.no_extra(f.table(f.get(f.data, "au3", ""), "au3"), ("motor_mode", "em_mode", "W_E"), "au3")
    f.no_extra(f.table(f.get(f.data, "au4", ""), "au4"), ("mode", "W_F"), "au4")

    # Layer layout (the paper's 18 actions): AU0 0..17, AU1 18..35, AU2 36..43, AU3 44..51, AU4 52..59.
    na = len(actions)
    sizes = layer_sizes(na)
    starts = tuple(int(x) for x in np.cumsum((0, *sizes[:-1])))
    s0, s1, s2, s3, s4 = starts
    n_units = sum(sizes)
    unit_modes: list[AUMode] = [mode("au0", "mode")] * na + [mode("au1", "mode")] * na
    unit_modes += reflex + [modes["forward"]] * 2
    unit_modes += [mode("au3", "motor_mode")] * 6 + [mode("au3", "em_mode")] * 2
    unit_modes += [mode("au4", "mode")] * 8
    fb0 = np.zeros(n_units, dtype=np.intp)
    fb1 = np.zeros(n_units, dtype=np.intp)
    adaptive: dict[int, str] = {}
    for a, pair in ext.items():
        key = f"au1.exteroceptive.{a}"
        if a not in actions:
            raise f.err(key, f"unknown action {a!r}")
        if not isinstance(pair, list) or len(pair) != 2 or any(p not in FB_SLOTS[1:5] for p in pair):
            raise f.err(key, f"must be two of {list(FB_SLOTS[1:5])}, got {pair!r}")
        j = actions.index(a)
        unit_modes[s1 + j] = modes["exteroceptive_reflex"]
        fb0[s1 + j] = FB_SLOTS.index(pair[0])
        fb1[s1 + j] = FB_SLOTS.index(pair[1])
        adaptive[j] = a
    for k, jn in enumerate(JOINTS):
        fb0[s2 + k] = fb1[s2 + k] = FB_SLOTS.index(f"mn.{jn}")
    fb0[s4 : s4 + 8] = fb1[s4 : s4 + 8] = FB_SLOTS.index("enable")
    units = stack_modes(unit_modes)

    # z = [sisn states (57), au+ (60), au- (60)]
    nz = sisn.n_states + 2 * n_units
    pos0, neg0 = sisn.n_states, sisn.n_states + n_units
    base = np.zeros((n_units * 2, nz))
    for st, act_idx in enumerate(sisn.actions):  # W_B
        for ai in act_idx:
            base[s0 + ai, st] = 1.0
    for j in range(na):  # W_C = identity from au0+
        base[s1 + j, pos0 + s0 + j] = 1.0
    for k in range(8):  # W_E: au2+ -> +1, au2- -> -1 (motors); W_F identity from au3+
        base[s3 + k, pos0 + s2 + k] = 1.0
        if k < 6:
            base[s3 + k, neg0 + s2 + k] = -1.0
        base[s4 + k, pos0 + s3 + k] = 1.0
    w_in = np.repeat(base[None], N_SISN_SEL, axis=0)

    # W_D / W_E^rs: the shared defaults (aun.toml), overridden per SISN by sisnK.toml [W_D] / [W_E_rs].
    shared_wd = _wd_table(f, f.table(f.get(f.data, "W_D", ""), "W_D"), "W_D", actions, adaptive, False)
    shared_rs = _rs_table(f, f.table(f.get(f.data, "W_E_rs", ""), "W_E_rs"), "W_E_rs", actions)
    eff_wd: list[dict[tuple[str, str], _Target]] = []
    # Variants: one per SISN (sel = k), then one per sensed [branch] (sel = N_SISN_SEL, ...), whose W_D /
    # W_E_rs override that SISN's own tables on top (issue 5: SISN0's overhang keyframes).
    # ... and the variant's joint upper limits (joints.toml's, or as its branch's opens_joint_max_rad sets)
    _Wd = dict[tuple[str, str], _Target]
    _Tables = tuple[int, int, _File, _Wd, dict[Any, Any], dict[Any, Any], FloatArray]
    variants: list[_Tables] = []
    # (ir1 - ir0 max mm, bend min deg, at_state flat index or -1, seated bend max deg, front wait min ticks,
    # roll min rad, seated joint bounds: rows current max A, position min rad, position max rad, seated roll
    # max rad, under_branch: 1-based sensed branch or 0)
    branch_cond: list[list[tuple[float, float, int, float, int, float, FloatArray, float, int]]] = [
        [] for _ in range(N_SISN)
    ]
    branch_where: list[list[str]] = [[] for _ in range(N_SISN)]  # "branch" or "branch[i]", for messages
    branch_overhung: list[list[bool]] = [[] for _ in range(N_SISN)]  # hands_back_overhung per branch
    branch_runs: list[list[bool]] = [[] for _ in range(N_SISN)]  # runs_branch_only_states per branch
    adopt_branch: list[FloatArray] = []  # per branch variant, in variant order
    # Per SISN: an exteroceptive unit may run another mode while that SISN runs (sisnK.toml reflex_modes), as
    # an offset on the unit's bias; so the mode may differ from the unit's own only in beta (the band ae).
    reflex_bias = np.zeros((N_SISN_SEL, n_units))
    for kk, sf in enumerate(sisn_files):
        for a, mname in sf.table(sf.data.get("reflex_modes", {}), "reflex_modes").items():
            key = f"reflex_modes.{a}"
            if a not in ext:
                raise sf.err(
                    key, f"not an exteroceptive reflex unit (aun.toml au1.exteroceptive: {list(ext)})"
                )
            if mname not in modes:
                raise sf.err(key, f"unknown mode {mname!r} (aun.toml [modes]: {sorted(modes)})")
            u = s1 + actions.index(a)
            own, alt = unit_modes[u], modes[mname]
            if any(getattr(own, k) != getattr(alt, k) for k in ("f", *MODE_KEYS) if k != "beta"):
                raise sf.err(key, f"mode {mname!r} may differ from the unit's own mode only in beta")
            reflex_bias[kk, u] = alt.beta - own.beta
        own_wd = _wd_table(sf, sf.table(sf.data.get("W_D", {}), "W_D"), "W_D", actions, adaptive, True)
        own_rs = _rs_table(sf, sf.table(sf.data.get("W_E_rs", {}), "W_E_rs"), "W_E_rs", actions)
        variants.append((kk, kk, sf, {**shared_wd, **own_wd}, {**shared_rs, **own_rs}, own_rs, jmax))
        raw_br = sf.data.get("branch")
        if raw_br is None:
            continue
        listed = isinstance(raw_br, list)
        for bi, item in enumerate(raw_br if listed else [raw_br]):
            at = f"branch[{bi}]" if listed else "branch"
            br = sf.table(item, at)
            if "keyframes_of" in br:
                br = _keyframes_of(sf, br, raw_br if listed else [], bi, at)
            sensed_keys = ("ir1_minus_ir0_max_mm", "bend_min_deg", "front_wait_min_ticks", "roll_min_rad")
            seated_keys = (
                "seated_bend_max_deg",
                "current_max_a",
                "joint_min_rad",
                "joint_max_rad",
                "seated_roll_max_rad",
                "seated_roll_min_rad",
            )
            keys = ("doc", *sensed_keys, "at_state", *seated_keys, "under_branch")
            sf.no_extra(
                br,
                (*keys, *_BRANCH_KEYFRAMES, "keyframes_of"),
                at,
            )
            sensed = any(k in br for k in sensed_keys)
            seated = "at_state" in br or "under_branch" in br or any(k in br for k in seated_keys)
            if sensed == seated:
                raise sf.err(
                    at,
                    "needs its condition, one kind: ir1_minus_ir0_max_mm, bend_min_deg,"
                    " front_wait_min_ticks and/or roll_min_rad (chosen when MoSe enables the SISN), or"
                    " at_state with seated_bend_max_deg, current_max_a, joint_min_rad, joint_max_rad and/or"
                    " seated_roll_max_rad / seated_roll_min_rad (when that state starts)",
                )
            key = f"{at}.ir1_minus_ir0_max_mm"
            mx = sf.num(br.get("ir1_minus_ir0_max_mm", 400.0), key, -400.0, 400.0)
            bmin = sf.num(br.get("bend_min_deg", 0.0), f"{at}.bend_min_deg", 0.0, 180.0)
            wait_min = sf.num(br.get("front_wait_min_ticks", 0), f"{at}.front_wait_min_ticks", 0.0, 3000.0)
            if wait_min != int(wait_min):
                raise sf.err(f"{at}.front_wait_min_ticks", f"must be whole ticks, got {wait_min!r}")
            roll_min = -math.inf
            if "roll_min_rad" in br:
                roll_min = sf.num(br["roll_min_rad"], f"{at}.roll_min_rad", -0.5, 0.5)
            at_idx, smax = -1, math.inf
            when = np.array([[math.inf] * 6, [-math.inf] * 6, [math.inf] * 6])  # current max, joint min, max
            if seated:
                if "at_state" not in br or not any(k in br for k in seated_keys):
                    raise sf.err(
                        at,
                        "a seated branch needs at_state and one of seated_bend_max_deg, current_max_a,"
                        " joint_min_rad, joint_max_rad, seated_roll_max_rad, seated_roll_min_rad",
                    )
                st = br["at_state"]
                found = _state_index(sisn, kk, st) if isinstance(st, str) else None
                if found is None:
                    raise sf.err(f"{at}.at_state", f"no state {st!r} in this SISN (a name like 's18')")
                at_idx = found
                if "seated_bend_max_deg" in br:
                    smax = sf.num(br["seated_bend_max_deg"], f"{at}.seated_bend_max_deg", -180.0, 180.0)
                for row, (name, lo, hi) in enumerate(
                    (
                        ("current_max_a", -10.0, 10.0),
                        ("joint_min_rad", -3.2, 3.2),
                        ("joint_max_rad", -3.2, 3.2),
                    )
                ):
                    for jn, v in sf.table(br.get(name, {}), f"{at}.{name}").items():
                        if jn not in JOINTS:
                            raise sf.err(
                                f"{at}.{name}.{jn}", f"unknown joint (expected one of {list(JOINTS)})"
                            )
                        when[row, JOINTS.index(jn)] = sf.num(v, f"{at}.{name}.{jn}", lo, hi)
            roll_max, under = math.inf, 0
            if "seated_roll_max_rad" in br:
                roll_max = sf.num(br["seated_roll_max_rad"], f"{at}.seated_roll_max_rad", -0.5, 0.5)
            if "seated_roll_min_rad" in br:  # a seated branch has no sensed roll_min_rad: the field is free
                roll_min = sf.num(br["seated_roll_min_rad"], f"{at}.seated_roll_min_rad", -0.5, 0.5)
            if "under_branch" in br:
                under = _under_branch(sf, br["under_branch"], raw_br if listed else [], bi, at)
            branch_cond[kk].append((mx, bmin, at_idx, smax, int(wait_min), roll_min, when, roll_max, under))
            branch_overhung[kk].append(sf.flag(br, "hands_back_overhung", at))
            branch_runs[kk].append(sf.flag(br, "runs_branch_only_states", at))
            ad = sisn.adopt.copy()
            names = br.get("adopt_pose", [])
            if not isinstance(names, list) or not all(isinstance(n, str) for n in names):
                raise sf.err(f"{at}.adopt_pose", f"must be a list of state names like 's20', got {names!r}")
            for n in names:
                found = _state_index(sisn, kk, n)
                if found is None:
                    raise sf.err(f"{at}.adopt_pose", f"no state {n!r} in this SISN")
                ad[found] = 1.0
            adopt_branch.append(ad)
            branch_where[kk].append(at)
            b_tbl = sf.table(br.get("W_D", {}), f"{at}.W_D")
            b_wd = _wd_table(sf, b_tbl, f"{at}.W_D", actions, adaptive, True)
            b_rs = _rs_table(sf, sf.table(br.get("W_E_rs", {}), f"{at}.W_E_rs"), f"{at}.W_E_rs", actions)
            wd_b, rs_b = {**shared_wd, **own_wd, **b_wd}, {**shared_rs, **own_rs, **b_rs}
            variants.append((-1, kk, sf, wd_b, rs_b, {**own_rs, **b_rs}, _opens_max(sf, br, at, jmax)))
    n_sel = N_SISN_SEL + sum(1 for v in variants if v[0] < 0)
    w_in = np.concatenate((w_in, np.repeat(base[None], n_sel - N_SISN_SEL, axis=0)))
    w_rs = np.zeros((n_sel, 6, na))
    drives: list[dict[int, list[str]]] = [{} for _ in range(n_sel)]  # per variant: action -> joints it drives
    extra = N_SISN_SEL
    branch_sel: list[list[int]] = [[] for _ in range(N_SISN)]  # per SISN: each branch variant's sel, in order
    joint_max_branch: list[FloatArray] = []  # per branch variant, in variant order
    for sel_k, owner_k, sf, wd, rs, own_rs, jmax_v in variants:
        sel = sel_k
        if sel < 0:
            sel, extra = extra, extra + 1
            branch_sel[owner_k].append(sel)
            joint_max_branch.append(jmax_v)
        eff_wd.append(wd)
        for (a, unit), tgt in wd.items():
            j = actions.index(a)
            k = AU2_UNITS.index(unit)
            if tgt.value is None:  # "off" in this SISN: no target, but W_E^rs is its own matrix
                if (a, unit) in rs:  # (rs_k sums the rates of every active action on joint k)
                    rate, rfile, rkey = rs[(a, unit)]
                    w_rs[sel, JOINTS.index(unit), j] = rfile.num(rate, rkey, 0.0, 0.2)
                continue
            if unit in EM_UNITS:
                w_in[sel, s2 + k, pos0 + s1 + j] = tgt.value[0]
                continue
            # A target may lie up to the reflex's acceptance band ae (= -beta of its AU2 mode) beyond a joint
            # limit: the AU3 integrator is clipped to the limit (anti-windup), so the reflex then settles the
            # joint AT the limit; a target on the limit would stop it ae short of it (issue 5, sisn0.toml).
            ae = max(0.0, -float(reflex[k].beta))
            lo, hi = round(float(jmin[k]) - ae, 9), round(float(jmax_v[k]) + ae, 9)
            for x in tgt.value:
                tgt.file.num(x, tgt.key, lo, hi)
            w_in[sel, s2 + k, pos0 + s1 + j] = tgt.value[0]
            w_in[sel, n_units + s2 + k, pos0 + s1 + j] = 1.0
            if len(tgt.value) == 2:  # {pos, neg}
                w_in[sel, s2 + k, neg0 + s1 + j] = tgt.value[1]
                w_in[sel, n_units + s2 + k, neg0 + s1 + j] = 1.0
            drives[sel].setdefault(j, []).append(unit)
            if (a, unit) not in rs:
                hint = "" if tgt.file is sf else f" (or set it in {sf.name} [W_E_rs])"
                raise tgt.file.err(
                    f"W_E_rs.{a}.{unit}", f"missing: W_D.{a}.{unit} has a target but no rate{hint}"
                )
            rate, rfile, rkey = rs[(a, unit)]
            w_rs[sel, JOINTS.index(unit), j] = rfile.num(rate, rkey, 0.0, 0.2)
        for (a, unit), (_, rfile, rkey) in own_rs.items():
            if (a, unit) not in wd:
                raise rfile.err(rkey, f"a rate without a target in this SISN (W_D.{a}.{unit} missing)")
    for (a, unit), (_, rfile, rkey) in shared_rs.items():
        if not any((a, unit) in wd for wd in eff_wd):
            raise rfile.err(rkey, f"a rate without a target (W_D.{a}.{unit} missing)")
    # Within one state, no two actions may drive the same joint: W_D would add their targets.
    for st_i, act_idx in enumerate(sisn.actions):
        owner = int(sisn.owner[st_i])
        for vi, sel in enumerate((owner, *branch_sel[owner])):
            seen: dict[str, str] = {}
            for ai in act_idx:
                for unit in drives[sel].get(ai, []):
                    if unit in seen:
                        state = sisn.state_names[st_i].split(":")[0].split(".")[1]
                        fname = sisn_files[owner].name
                        where = "[W_D]" if vi == 0 else f"[{branch_where[owner][vi - 1]}.W_D]"
                        raise WeightsError(
                            f"{fname}: {state}.actions: {seen[unit]} and {actions[ai]} both drive {unit} "
                            f'(W_D adds their targets); set one of them "off" in {fname} {where}'
                        )
                    seen[unit] = actions[ai]
    w_in[N_SISN] = w_in[0]
    w_rs[N_SISN] = w_rs[0]
    # The branch variants live in their own arrays (w_in / w_rs keep one entry per SISN plus LoCo's).
    w_in, w_in_branch = w_in[:N_SISN_SEL], w_in[N_SISN_SEL:]
    w_rs, w_rs_branch = w_rs[:N_SISN_SEL], w_rs[N_SISN_SEL:]
    return AUNParams(
        units=units,
        layer_start=starts,
        action_names=actions,
        fb0_idx=fb0,
        fb1_idx=fb1,
        w_in=w_in,
        w_rs=w_rs,
        en_inhibit=en_inhibit,
        au2_motor=slice(s2, s2 + 6),
        au3_motor=slice(s3, s3 + 6),
        au3_em=slice(s3 + 6, s3 + 8),
        au4=slice(s4, s4 + 8),
        modes=modes,
        branches=tuple(
            tuple(
                (mx, bmin, sel - N_SISN_SEL, at_idx, smax, wait, roll_min, when, roll_max, under)
                for (mx, bmin, at_idx, smax, wait, roll_min, when, roll_max, under), sel in zip(
                    branch_cond[k], branch_sel[k], strict=True
                )
            )
            for k in range(N_SISN)
        ),
        branch_overhung=tuple(tuple(b) for b in branch_overhung),
        branch_runs=tuple(tuple(b) for b in branch_runs),
        adopt_branch=np.array(adopt_branch).reshape(len(adopt_branch), len(sisn.adopt)),
        w_in_branch=w_in_branch,
        w_rs_branch=w_rs_branch,
        joint_max_branch=np.array(joint_max_branch).reshape(len(joint_max_branch), 6),
        reflex_bias=reflex_bias,
    )


def _state_index(sisn: SISNParams, k: int, name: str) -> int | None:
    """The flat index of SISN k's state `name` ("s18"), or None if it has none."""
    return next((i for i, sn in enumerate(sisn.state_names) if sn.split(":")[0] == f"sisn{k}.{name}"), None)


def _trace_names(sisn: SISNParams, n_actions: int) -> tuple[str, ...]:
    names = ["mose.ir0_lp", "mose.ir1_lp", "mose.ir2_lp", "mose.bend_deg", "mose.bend_low_deg", "mose.om"]
    names += ["mose.branch"]  # the running SISN's [[branch]], 1-based (0: its own keyframes)
    names += ["mose.sisn"]  # the running SISN (0..4; -1: none, LoCo)
    names += ["mose.front_wait"]  # ticks the front foot's present landing waited for IND0 steel (State)
    names += ["loco.spn.speed", "loco.spn.roll", "loco.cpg.o1", "loco.cpg.o2", "loco.vrn.out", "loco.an.out"]
    names += ["loco.touchdown", "loco.terrain.theta_rad", "loco.terrain.a_hind_m", "loco.terrain.dx_m"]
    names += ["loco.terrain.dz_m", "loco.terrain.pitch_rad"]
    names += ["loco.relief.M1_rad", "loco.relief.M2_rad", "loco.relief.M4_rad"]
    names += ["loco.overhang.hind_a", "loco.overhang.front_a"]  # overhang neurons: M1 / M4 in single support
    names += ["loco.overhang.clear_mm"]  # the swinging foot's nearer toe/heel IR, low-passed over the swing
    names += ["loco.overhung"]  # latched from them: seat press and fold on (1) or off (0)
    names += ["loco.fold_m"]  # the overhang fold: what LoCo takes off the CPG's spacing under an overhang
    names += ["loco.roll_hold"]  # 1 while LoCo holds both feet, rolled loco_roll_hold_rad off the crown
    names += [f"ipn.n{j}" for j in range(N_IPN)]
    flat_names = []
    for k, (off, m) in enumerate(zip(sisn.offsets, sisn.counts, strict=True)):
        flat_names += [(f"sisn{k}.n{2 * i}", f"sisn{k}.n{2 * i + 1}") for i in range(m)]
        del off
    names += [s for s, _ in flat_names]  # state neurons (even), flat order
    names += [o for _, o in flat_names]  # output neurons (odd), flat order
    names += [f"sisn{k}.state" for k in range(N_SISN)]
    units = []
    for layer, n in enumerate(layer_sizes(n_actions)):
        units += [f"au{layer}.u{j}" for j in range(n)]
    names += [u + "+" for u in units] + [u + "-" for u in units]
    names += [f"mn.{j}" for j in JOINTS] + ["mn.em_front", "mn.em_hind"]
    return tuple(names)


def load_params(settings: ControllerSettings | None = None, *, data_dir: Path | None = None) -> Params:
    """Read and validate the shipped weights; `data_dir` replaces the package data (tests)."""
    s = settings if settings is not None else ControllerSettings()
    s.validate()
    home, jmin, jmax = _joints(_read("joints.toml", data_dir))
    ipn_w, ipn_nu, ipn_scale, ipn_docs = _ipn(_read("ipn.toml", data_dir))
    aun_f = _read("aun.toml", data_dir)
    actions = _aun_actions(aun_f)
    sisn_files = [_read(f"sisn{k}.toml", data_dir) for k in range(N_SISN)]
    sisn = _sisn(_read("sisn.toml", data_dir), sisn_files, actions)
    aun = _aun(aun_f, actions, sisn, jmin, jmax, sisn_files)
    w11, w12 = cpg_weights(s.cpg_alpha, s.cpg_period_ticks)
    off = (s.m1_offset_rad, s.m2_offset_rad, s.m4_offset_rad)
    x, z, pitch = fk(home[1], home[2], home[4], s.link1_m, s.link2_m, s.ankle_m, off)
    if abs(pitch) > 0.05 or abs(z) > 0.02:
        raise ValueError(
            "m2_offset_rad: the home posture must put the soles parallel and level "
            f"(pitch {pitch:.3f} rad, dz {z:.3f} m)"
        )
    # Round-trip once so a bad geometry fails at load, not mid-crawl.
    m1, m2, m4 = ik(x, 0.0, s.link1_m, s.link2_m, s.ankle_m, off)
    del m1, m2, m4
    loco = LoCoParams(
        cpg_w11=w11,
        cpg_w12=w12,
        cpg_amp=cpg_amplitude(s.cpg_alpha, s.cpg_period_ticks),
        d0_m=x,
        offsets=off,
        home=tuple(float(v) for v in home),
    )
    win = s.mose_windows()
    en_base = np.ones(aun.units.n)
    en_base[aun.au2_motor] = 0.0
    names = _trace_names(sisn, len(actions))
    return Params(
        settings=s,
        joint_home=home,
        joint_min=jmin,
        joint_max=jmax,
        ipn_w=ipn_w,
        ipn_nu=ipn_nu,
        ipn_scale=ipn_scale,
        ipn_docs=ipn_docs,
        sisn=sisn,
        aun=aun,
        loco=loco,
        mose_rules=win,
        mose_bend_rules=s.mose_bend_windows(),
        sisn_local_n=tuple(
            float(2 * i)
            for off, m in zip(sisn.offsets, sisn.counts, strict=True)
            for i in range(m)
            if off >= 0
        ),
        aun_w_in=aun.w_in,
        aun_w_rs=aun.w_rs,
        aun_en_base=en_base,
        aun_gain_base=np.ones(aun.units.n),
        trace_names=names,
        n_trace=len(names),
    )
