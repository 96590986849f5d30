"""The [controller] section: tunable IAMNC constants that are not weights (weights: controller/data/).

Rules:
- Frozen dataclass; every field has a default and metadata {"doc","unit","min","max","choices"} that
  the generic loader in `avisd/config.py` enforces and the reference config.toml is generated from.
- Units are in the names; "ticks" are control ticks (the paper's 30 Hz loop).
- `validate()` only does cross-field checks and raises ValueError("key: message").
- The MoSe rule table is a fixed structure (one row per OM 2..5, one [min, max] window per filtered
  IR0/IR1/IR2 and one on the bend-angle neuron) whose thresholds are data here; a raw 0 ("nothing detected")
  enters the filter as `mose_none_mm` (the sensor's range), so a window [mose_none_mm, mose_none_mm] means
  "must see nothing" and [0, mose_none_mm] means "don't care". Rows are tested in the order OM 2, 3, 4, 5;
  the first that matches wins (so OM 3's +45 cue beats OM 5 where both could match). A row must hold for
  mose_persist_ticks and MoSe switches only in double support. Two extra MoSe neurons, both documented at
  their fields: a slow-down neuron (filtered IR0 < mose_near_mm: LoCo's SP = sp_near, shorter steps, so a
  stance falls inside every window) and an OM 5 arm latch (OM 5 matched nearer than mose_backoff_mm: armed
  at once, double support or not; LoCo backs off at SP = -sp_near until IR0 has read mose_backoff_mm for the
  persistence time, then OM 5 starts in double support); with mose_arm_om4 an OM 4 rule that held outside
  double support arms OM 4 the same way, LoCo stopping (SP = 0) instead (mose_arm_om2 does the same for OM
  2). The defaults are fitted in the MuJoCo world (issue 5); refit them from recordings of the real robot
  (`avisd calibrate`) before trusting OM 2..5 there.
- Geometry defaults match the simulated robot (hal/sim); replace them with CAD values for the real robot.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any


# Same convention as hal.settings.setting_meta; the controller may not import hal, so it keeps its own.
def _m(doc: str, unit: str = "", **limits: Any) -> dict[str, Any]:
    return {"doc": doc, "unit": unit, **limits}


def _win(doc: str, default: float) -> Any:
    return field(default=default, metadata=_m(doc, "mm", min=0.0, max=400.0))


def _bend(doc: str, default: float) -> Any:
    return field(default=default, metadata=_m(doc, "deg", min=0.0, max=180.0))


@dataclass(frozen=True)
class ControllerSettings:
    """Constants of MoSe, LoCo (SPN, CPG, VRN, AN, IK, MN) and the TraCo input filters."""

    # --- MoSe (paper III-A; neural.md 4 and 6.14)
    mose_ir_lp_gain: float = field(
        default=0.1, metadata=_m("low-pass gain of IR0..IR2: lp += gain*(raw - lp)", min=0.001, max=1.0)
    )
    mose_none_mm: float = field(
        default=400.0,
        metadata=_m("value a raw 0 ('nothing detected') takes before filtering", "mm", min=1.0, max=2000.0),
    )
    # An isolated raw 0 among readings is a dropout, not "nothing": at gain 0.1 one 0 lifts a 30 mm reading
    # by 37 mm and it stays above the old value + 2 mm for ~25 ticks, longer than the 15-tick persistence,
    # so a +45 bevel's IR2 could read like a flange's (issue 7: exp1-plus45 seed 0 trial 5 with the fitted
    # windows). The filter holds its value over up to this many zeros in a row; more mean nothing is there.
    mose_dropout_hold_ticks: int = field(
        default=2,
        metadata=_m("raw 0s in a row on IR0..IR2 the MoSe filter holds over", "ticks", min=0, max=30),
    )
    mose_persist_ticks: int = field(
        default=15, metadata=_m("ticks a rule must hold before MoSe leaves OM 1", "ticks", min=1, max=600)
    )
    mose_refractory_ticks: int = field(
        default=90,
        metadata=_m(
            "ticks after a SISN released MoSe during which it stays in OM 1", "ticks", min=0, max=3000
        ),
    )
    # OM 2: SISN0, 90..135 deg (IR1 and IR2 cues)
    # IR0 within 20..60 mm and IR1 within 28..120 mm: SISN0 starts ~10 cm before the wall (its IR0-triggered
    # slide back then sets the distance); with IR1 alone (IR1 sees a wall from ~0.35 m) the robot stopped
    # beyond the wall reach. A wall reads IR1 ~ 1.41 x IR0 (28..85 mm here); a flange close ahead reads
    # IR1 below IR0 (seen in the daemon run: IR0 43, IR1 17 mm), which the IR1 floor keeps out; the IR0
    # floor keeps out a flange's rim seen from very near (with OM 5 moved nearer, OM 2 fired on a flange
    # without it). exp1-plus90 behaves the same with floor 0 or 20. IR1 ceiling 100 (was 120): a +60 bevel
    # reads IR1 116..119 mm at IR0 ~29 mm once LoCo stands at its corner, and fired OM 2 (SISN0, the wall
    # sequence); a +90 wall reads IR1 ~80 at the OM 2 trigger (IR0 ~57) and IR1 < ~105 while IR0 < 75.
    om2_ir0_min_mm: float = _win("OM 2 rule: filtered IR0 lower bound", 20.0)
    om2_ir0_max_mm: float = _win("OM 2 rule: filtered IR0 upper bound", 60.0)
    om2_ir1_min_mm: float = _win("OM 2 rule: filtered IR1 lower bound", 28.0)
    om2_ir1_max_mm: float = _win("OM 2 rule: filtered IR1 upper bound", 100.0)
    om2_ir2_min_mm: float = _win("OM 2 rule: filtered IR2 lower bound", 0.0)
    om2_ir2_max_mm: float = _win("OM 2 rule: filtered IR2 upper bound", 400.0)
    # OM 3: SISN1, 0..90 deg (IR0 and IR2 cues). Sim sweep (front foot placed, noise-free): approaching a
    # +45 bevel, IR2 drops below its 31.9 mm pipe reading once IR0 < ~55 mm (the down ray meets the rising
    # pipe); approaching a flange IR2 stays at 31.9 mm until IR0 < ~21 mm. IR1 sees neither. So OM 3 is
    # "IR2 below 30.5 mm while IR0 sees something within 75 mm"; no IR0 lower bound, because the front
    # swing lifts IR2 and resets MoSe's persistence, and LoCo may stop a stride nearer (SISN1 slides back).
    # No IR1 floor (was 105, and 380 = "IR1 sees nothing" before that): a steep bevel is in IR1's range
    # (+60 116..170 mm, +75 ~100 mm while IR2 drops below 30.5); the bend-angle neuron's window (below)
    # keeps a +90 wall out instead.
    om3_ir0_min_mm: float = _win("OM 3 rule: filtered IR0 lower bound", 0.0)
    om3_ir0_max_mm: float = _win("OM 3 rule: filtered IR0 upper bound", 75.0)
    om3_ir1_min_mm: float = _win("OM 3 rule: filtered IR1 lower bound", 0.0)
    om3_ir1_max_mm: float = _win("OM 3 rule: filtered IR1 upper bound", 400.0)
    om3_ir2_min_mm: float = _win("OM 3 rule: filtered IR2 lower bound", 0.0)
    om3_ir2_max_mm: float = _win("OM 3 rule: filtered IR2 upper bound", 30.5)
    # OM 4: SISN2, -90..0 deg (IR2 cue: the pipe falls away under the down sensor)
    om4_ir0_min_mm: float = _win("OM 4 rule: filtered IR0 lower bound", 380.0)
    om4_ir0_max_mm: float = _win("OM 4 rule: filtered IR0 upper bound", 400.0)
    om4_ir1_min_mm: float = _win("OM 4 rule: filtered IR1 lower bound", 380.0)
    om4_ir1_max_mm: float = _win("OM 4 rule: filtered IR1 upper bound", 400.0)
    # IR2 >= 70 mm (was 90): a -45 elbow's crown curves away gradually (IR2 32 mm on the straight, 65 mm
    # where the arc starts, 92 mm 15 mm later); at 90 LoCo had already stepped the front foot onto the arc,
    # where it cannot seat, and never reached the double support MoSe needs (stuck). Not lower: an IR
    # dropout (raw 0 = nothing = 400 mm) lifts the filtered IR2 to ~70 for a tick, and at 50 two dropouts
    # kept it above the window for the 15 persistence ticks on a straight pipe (OM 4 fired there).
    om4_ir2_min_mm: float = _win("OM 4 rule: filtered IR2 lower bound", 70.0)
    om4_ir2_max_mm: float = _win("OM 4 rule: filtered IR2 upper bound", 400.0)
    # OM 5: SISN3, obstacle/flange (something close ahead, nothing above, the pipe still under the down ray).
    # A +45 bevel and a flange read the same until IR0 ~55 mm: then a bevel's IR2 drops below the 31.9 mm
    # pipe reading (the down ray meets the rising pipe; OM 3, tested first, takes it), while a flange's IR2
    # stays up until IR0 ~21 mm (its face then cuts the down ray). So the OM 5 rule is IR0 21..40 mm with
    # IR2 30.5..90 mm (40, not 55: a bevel's IR2 is below 30.5 clearly only from IR0 ~45 on). That window is
    # narrower than a crawl step (58 mm), so LoCo slows down near an obstacle (sp_near, mose_near_mm: 15 mm
    # steps) and a stance always falls into it. SISN3's crossing needs the flange face 45..130 mm ahead
    # (sisn3.toml), so a matched OM 5 rule only ARMS OM 5: MoSe then has LoCo crawl backwards (SP =
    # -sp_near) and switches to OM 5 in the first double support with IR0 >= mose_backoff_mm.
    om5_ir0_min_mm: float = _win("OM 5 rule: filtered IR0 lower bound", 21.0)
    om5_ir0_max_mm: float = _win("OM 5 rule: filtered IR0 upper bound", 40.0)
    om5_ir1_min_mm: float = _win("OM 5 rule: filtered IR1 lower bound", 380.0)
    om5_ir1_max_mm: float = _win("OM 5 rule: filtered IR1 upper bound", 400.0)
    om5_ir2_min_mm: float = _win("OM 5 rule: filtered IR2 lower bound", 30.5)
    om5_ir2_max_mm: float = _win("OM 5 rule: filtered IR2 upper bound", 90.0)
    # Bend-angle neuron (DEV, issue 5): IR0 (forward) and IR1 (45 deg up, mose_ir1_above_ir0_mm higher on
    # the module) hit the surface ahead at two points; the slope of the line through them, in the front
    # sole's frame, is the bend's angle when both rays meet the new pipe: mose.bend_deg =
    # atan2(dz + r1 sin 45, r1 cos 45 - r0) in degrees, 0 when either ray sees nothing (IR1 never meets a
    # bevel below 45 deg). Sim, at the OM triggers: +60 reads 60, +70 70, +75 75, +80 80, +90 90 (+-1).
    # Its window per OM splits SISN0 from SISN1 where the IR boxes alone could not: a +70/+75 bevel reads
    # IR1 <= 100 mm at IR0 40..48 mm, inside OM 2's box, as a +80..+90 wall does a little farther out.
    # The split is at 79.5 deg, not the paper's 90, where the two sequences measured best (10 trials each):
    # SISN1 crosses +76 9/10 and +78 7..8/10 but collides in its reach from +79 on; SISN0 crosses +79 5/10,
    # +80..+90 10/10, and +76..+78 0..1/10 (its hind foot comes down into the corner). At 77.5 deg +77 and
    # +78 crossed 2/10 and 1/10.
    # The low bend-angle neuron (mose.bend_low_deg) is the same slope through IR0's and IR2's points (IR2
    # looks 45 deg down from mose_ir2_below_ir0_mm lower): atan2(dz2 + r2 cos 45, r0 - r2 cos 45). It reads
    # the bend only while IR2 meets the new pipe; LoCo's pipe model uses it (terrain_prime_*, below).
    mose_ir1_above_ir0_mm: float = field(
        default=10.0,
        metadata=_m("height of IR1's origin above IR0's on the obstacle module", "mm", min=-100.0, max=100.0),
    )
    mose_ir2_below_ir0_mm: float = field(
        default=10.0,
        metadata=_m("depth of IR2's origin below IR0's on the obstacle module", "mm", min=-100.0, max=100.0),
    )
    mose_ir0_height_mm: float = field(
        default=35.0, metadata=_m("height of IR0's origin above the front sole", "mm", min=0.0, max=200.0)
    )
    mose_ir0_ahead_m: float = field(
        default=0.07,
        metadata=_m("IR0's origin ahead of the front sole's centre, along the sole", "m", min=0.0, max=0.3),
    )
    om2_bend_min_deg: float = _bend("OM 2 rule: bend-angle neuron lower bound", 79.5)
    om2_bend_max_deg: float = _bend("OM 2 rule: bend-angle neuron upper bound", 180.0)
    om3_bend_min_deg: float = _bend("OM 3 rule: bend-angle neuron lower bound", 0.0)
    om3_bend_max_deg: float = _bend("OM 3 rule: bend-angle neuron upper bound", 79.5)
    om4_bend_min_deg: float = _bend("OM 4 rule: bend-angle neuron lower bound", 0.0)
    om4_bend_max_deg: float = _bend("OM 4 rule: bend-angle neuron upper bound", 180.0)
    om5_bend_min_deg: float = _bend("OM 5 rule: bend-angle neuron lower bound", 0.0)
    om5_bend_max_deg: float = _bend("OM 5 rule: bend-angle neuron upper bound", 180.0)

    # --- SPN (neural.md 6.2)
    sp_crawl: float = field(
        default=0.15, metadata=_m("speed command SP in OM 1 (paper: 0.15 ~ 1 cm/s)", min=0.0, max=0.3)
    )
    # Slow-down neuron (DEV, issue 5): while the filtered IR0 sees a surface nearer than mose_near_mm, MoSe
    # gives LoCo the speed command sp_near instead of sp_crawl (stride 58 -> 15 mm), so the robot stops
    # at least once inside every MoSe window (OM 5's is 19 mm wide) before it reaches the obstacle.
    sp_near: float = field(
        default=0.04,
        metadata=_m("SP in OM 1 while an obstacle is near (0.04: 15 mm steps)", min=0.0, max=0.3),
    )
    mose_backoff_mm: float = field(
        default=75.0,
        metadata=_m(
            "OM 5 armed: LoCo crawls backwards until the filtered IR0 reaches this, then OM 5 starts"
            " (0 = start OM 5 where its rule matched)",
            "mm",
            min=0.0,
            max=400.0,
        ),
    )
    # OM 4 arm latch (DEV, issue 5): the OM 4 rule can hold only while a foot swings (the double-support
    # windows are short), and the next step then put the front foot onto a -45 elbow's falling arc, where a
    # flat sole cannot seat: no double support ever came, stuck with both feet unattached (exp2-pipeline,
    # seed 0 trial 0). Armed, LoCo's speed command is 0 (the stride shrinks to the home spacing, the swinging
    # foot is put down) and OM 4 starts in the first double support.
    mose_arm_om4: bool = field(
        default=True,
        metadata=_m("OM 4 rule held outside double support: stop LoCo and start OM 4 in the next one"),
    )
    # The same latch for OM 2 (issue 5, session 3): approaching a +135 wedge, the front foot's swing moves
    # the obstacle module, so the filtered IR1 left the OM 2 window between the double supports after the
    # rule had held for 24 ticks mid-swing (exp1-plus135 seed 0 trial 5); LoCo crawled on into the wedge,
    # where IR1 reads below the window's floor, jammed M2/M4 at stall and pried the front foot 4.1 mm off
    # the pipe while the hind swung (a tick with no foot attached, then M2 Overload). Armed, LoCo stops.
    mose_arm_om2: bool = field(
        default=True,
        metadata=_m("OM 2 rule held outside double support: stop LoCo and start OM 2 in the next one"),
    )
    mose_near_mm: float = field(
        default=110.0,
        metadata=_m("filtered IR0 below which LoCo crawls at sp_near (0 = never)", "mm", min=0.0, max=400.0),
    )
    spn_speed_gain: float = field(
        default=0.05,
        metadata=_m(
            "low-pass gain of the speed command (ramp, so OM switches do not jump)", min=0.001, max=1.0
        ),
    )
    spn_roll_gain: float = field(default=0.2, metadata=_m("low-pass gain of IMU roll", min=0.001, max=1.0))
    # 0.008 rad (was 0.0175): with a 1 degree dead band the AN let the robot sit 1.5..4 degrees off the crown
    # on the 45-degree incline of exp2-pipeline (after SISN1's crossing), and SISN2's 180-degree turns there
    # doubled that into a hind foot landed yawed 2..3 degrees, which rocks on the pipe on three pads and
    # peeled off in the second turn (issue 5). 0.003 held the crown closer but its crab steps left the feet
    # yawed ~1 degree (SISN1 then landed the front foot on three pads; 2 of 10 fell after it, seed 1); with
    # 0.008 exp2-pipeline crosses the flange, +45, -45 and the elbow 19/20 (seeds 0, 1). The AN runs in
    # OM 1 only, from 0 after MoSe's refractory time (controller/core.py).
    spn_roll_deadband_rad: float = field(
        default=0.008, metadata=_m("roll dead-band of the SPN roll neuron", "rad", min=0.0, max=0.2)
    )

    # --- CPG (SO(2), neural.md 2.1 and 6.1)
    cpg_alpha: float = field(
        default=1.01, metadata=_m("SO(2) gain alpha (1.01: near-sine, amplitude ~0.2)", min=1.001, max=1.2)
    )
    cpg_period_ticks: float = field(
        default=150.0,
        metadata=_m(
            "CPG period; phi = 2*pi/period (150 ticks = 5 s at 30 Hz)", "ticks", min=20.0, max=2000.0
        ),
    )

    # --- stride, magnets, lift (neural.md 6.4, 6.5, 6.6)
    stride_gain_m: float = field(
        default=0.19,
        metadata=_m(
            "feet distance change per unit VRN output (0.19 m: ~1 cm/s at SP 0.15)", "m", min=0.0, max=1.0
        ),
    )
    em_overlap: float = field(
        default=0.2,
        metadata=_m("both feet hold while |normalised CPG o2| < this (switch windows)", min=0.02, max=0.9),
    )
    lift_m: float = field(
        default=0.012, metadata=_m("peak lift of the free foot during its swing", "m", min=0.0, max=0.08)
    )

    touchdown_rate_m: float = field(
        default=0.0005,
        metadata=_m("touch-down neuron: press-down per tick while waiting for steel", "m", min=0.0, max=0.01),
    )
    # 15 mm, not 30: in nominal runs the press never engages (0 mm on flange, -45, +90, straight), and on a
    # 100-degree overhang a hind foot that landed without IND1 was pressed 20 mm, which pried the holding
    # front foot off (bend-100 copy of exp1-plus90, seed 2 trial 1: a fall; at 15 mm it waits, held, stuck).
    touchdown_max_m: float = field(
        default=0.015, metadata=_m("touch-down neuron limit", "m", min=0.0, max=0.1)
    )
    touchdown_decay: float = field(
        default=0.9, metadata=_m("touch-down neuron decay per tick once the foot holds", min=0.0, max=1.0)
    )
    # --- Terrain adoption (issue 5, gentle bends; controller/terrain.py, core._terrain_wait/_terrain_track).
    # On a bend MoSe does not classify (a 10 deg bevel) the front foot lands on a pipe pitched against the
    # hind: toe first, IND0 never came and M2 pushed to Overload (exp1-plus45 with bend_deg 10: 0 of 3).
    # Only after a touch-down wait: the waiting foot is tipped about its own sole by its toe/heel IRs
    # (IR3/IR4 front, IR5/IR6 hind); a stuck one (touching at toe and heel, or its press blocked) is not
    # pressed and steps again; once it holds the gait waits for it to lie flat; the next seated pose (FK of
    # the present joints) is fitted to one bend between the feet, which later swings follow. Runs without a
    # wait never use any of this (a straight pipe's pose differs from the command by at most 3.2 mm and
    # 0.01 rad, seed 0, 60 s; fitting in every double support lost shipped trials).
    # Primed (DEV, issue 5, session 10): in double support with the model empty, when the filtered IR2 reads
    # at most terrain_prime_ir2_max_mm (it meets the new pipe, a flat pipe reads ~33) and the low bend-angle
    # neuron (mose.bend_low_deg, the slope through IR0's and IR2's points) reads terrain_prime_min_deg..
    # max_deg, the model takes that bend where the line through IR2's point meets the sole plane, if the
    # front sole's centre is still at least terrain_prime_front_clear_m before it. The landings then step
    # clear of the bend (terrain_clear_m), as after a fit. Why: at +15 the front foot landed bridging the
    # corner (IND0 off) and the press overloaded M2 (2/10), and from +20 MoSe started SISN1, whose reach is
    # pitched for 45 deg (0/10). The sim reads +15 as 14.5..15.6 and the bend within ~1 cm. A primed bend
    # ahead of both feet is not refitted (their seated pose is a straight pipe's), and MoSe fires no rule
    # while the model is primed or the low neuron sees such a bend (else +30 started SISN1 first, 0/10).
    # Below 7.5 deg the corner from the pair is too uncertain (~16 mm per degree at 5 deg); above 36 SISN1
    # runs (+38 6/10; priming up to 37 crossed it 5/10, up to 39 0-1/10). Up to 34 (before the steep
    # clearance, terrain_clear_steep_m) +35 went to SISN1, 0/10.
    # The prime waits for terrain_prime_persist_ticks readings in a row outside MoSe's refractory time, with
    # IR2 <= 30 mm. With neither guard, exp2-pipeline's SISN3 left the front foot nose-down past the flange,
    # IR2 read 28, and the false prime overloaded M2 (0/4 got past it; with the guards 4/4 reach the +135,
    # at 28 and at 30). On a +33 bend IR2 reads 29..30 until MoSe fires: a 28 mm gate crossed it 1/10,
    # 30 mm 14/20, and 20/20 with terrain_pitch_max_rad 0.7.
    # Measured (avisd sim exp1-plus45 --bend-deg D --trials 10 --seed S --json, seeds 0 and 1; before =
    # 18ab754): +10 10/10 and 9/10 (7/10), +12 10/10, +15 9/10 and 8/10 (2/10; 10/10 on seeds 2, 3),
    # +20 and +25 10/10 on each seed (0/3), +30 9/10 and 10/10 (0/3), +33 10/10 and 10/10, +34 7/10 and
    # 4/10 and +35 0/10 (the primed crawl or SISN1 overloads), +36 1/10, +38 6/10 and +40 10/10 (SISN1);
    # +5, -5, -10, +60, +80, straight and the shipped exp1 scenarios unchanged.
    terrain_pitch_rate_rad: float = field(
        default=0.004,
        metadata=_m(
            "sole tip per tick while a landing foot waits, at full toe/heel IR difference",
            "rad",
            min=0.0,
            max=0.05,
        ),
    )
    terrain_ir_full_mm: float = field(
        default=10.0,
        metadata=_m("toe/heel IR difference that tips at the full rate", "mm", min=1.0, max=100.0),
    )
    terrain_ir_deadband_mm: float = field(
        default=3.0,
        metadata=_m(
            "toe/heel IR difference below which a waiting foot is not tipped", "mm", min=0.0, max=50.0
        ),
    )
    terrain_dz_deadband_m: float = field(
        default=0.005,
        metadata=_m("height mismatch in double support that is not adopted", "m", min=0.0, max=0.05),
    )
    terrain_pitch_deadband_rad: float = field(
        default=0.03,
        metadata=_m("pitch mismatch in double support that is not adopted", "rad", min=0.0, max=0.5),
    )
    terrain_ir_lp_gain: float = field(
        default=0.3, metadata=_m("low-pass gain of a waiting foot's toe and heel IRs", min=0.01, max=1.0)
    )
    terrain_flat_mm: float = field(
        default=3.0,
        metadata=_m(
            "a held foot whose filtered toe and heel IRs agree within this lies flat", "mm", min=0.0, max=50.0
        ),
    )
    terrain_flat_ticks: int = field(
        default=90,
        metadata=_m(
            "longest a held foot is tipped toward flat before the CPG goes on", "ticks", min=0, max=3000
        ),
    )
    terrain_touch_mm: float = field(
        default=7.0,
        metadata=_m(
            "a waiting foot whose filtered toe and heel IRs both read this or less touches",
            "mm",
            min=0.0,
            max=50.0,
        ),
    )
    loco_overhang_gain: float = field(
        default=0.1,
        metadata=_m(
            "low-pass gain of the overhang neurons on the stance ankle's current (M1 while only the hind "
            "foot holds, M4 while only the front does)",
            min=0.0,
            max=1.0,
        ),
    )
    loco_overhang_swing_min: float = field(
        default=0.6,
        metadata=_m(
            "the overhang neurons read only while the normalised CPG output is at least this far from 0 (the "
            "middle of a swing)",
            min=0.0,
            max=1.0,
        ),
    )
    loco_overhang_clear_mm: float = field(
        default=10.0,
        metadata=_m(
            "... and while the swinging foot's nearer toe/heel IR, low-passed, reads at least this (clear)",
            "mm",
            min=0.0,
            max=100.0,
        ),
    )
    loco_overhang_m1_on_a: float = field(
        default=1.0,
        metadata=_m(
            "LoCo is overhung (seat press, fold) once the hind overhang neuron (M1's current while only the "
            "hind foot holds) reads above this (vertical +0.4 A, a 15 deg overhang +1.1, 45 deg +2.3)",
            "A",
            min=-10.0,
            max=10.0,
        ),
    )
    loco_overhang_m4_on_a: float = field(
        default=1.0,
        metadata=_m(
            "... or the front one (M4's current while only the front foot holds) above this (vertical "
            "-0.4 A, 15 deg +0.4, 45 deg +1.6; a +35 deg concave corner between the feet up to +0.63)",
            "A",
            min=-10.0,
            max=10.0,
        ),
    )
    loco_overhang_m1_off_a: float = field(
        default=0.6,
        metadata=_m(
            "overhung, LoCo stays so until the hind neuron reads below this ...", "A", min=-10.0, max=10.0
        ),
    )
    loco_overhang_m4_off_a: float = field(
        default=-0.2,
        metadata=_m("... and the front one below this", "A", min=-10.0, max=10.0),
    )
    loco_overhang_fold_m: float = field(
        default=0.10,
        metadata=_m(
            "overhung (loco_overhang_*), LoCo takes this off the CPG's feet spacing (0 = off)",
            "m",
            min=0.0,
            max=0.2,
        ),
    )
    loco_overhang_fold_rate_m: float = field(
        default=0.004,
        metadata=_m("how fast the overhang fold moves, per tick of single support", "m", min=0.0, max=0.01),
    )
    terrain_seat_m: float = field(
        default=0.0015,
        metadata=_m(
            "a landed foot on steel is pressed on until its measured height stays this far off the command "
            "(it bears on the pipe; 0 = off)",
            "m",
            min=0.0,
            max=0.01,
        ),
    )
    terrain_seat_max_m: float = field(
        default=0.008,
        metadata=_m("the seat press stops once the touch-down press reaches this", "m", min=0.0, max=0.05),
    )
    terrain_block_m: float = field(
        default=0.004,
        metadata=_m(
            "a pressed foot whose measured height stays this far off the command is blocked",
            "m",
            min=0.0,
            max=0.05,
        ),
    )
    terrain_bridge_ticks: int = field(
        default=15,
        metadata=_m(
            "ticks a waiting foot is stuck without steel before it steps again",
            "ticks",
            min=1,
            max=300,
        ),
    )
    terrain_restep_ticks: int = field(
        default=30, metadata=_m("duration of that step", "ticks", min=1, max=300)
    )
    terrain_restep_m: float = field(
        default=0.03, metadata=_m("how far that step carries the foot forward", "m", min=0.0, max=0.1)
    )
    terrain_restep_lift_m: float = field(
        default=0.01, metadata=_m("how far that step lifts the foot", "m", min=0.0, max=0.05)
    )
    terrain_prime_min_deg: float = field(
        default=7.5,
        metadata=_m("the low bend neuron primes LoCo's pipe model from this bend", "deg", min=0.0, max=90.0),
    )
    terrain_prime_max_deg: float = field(
        default=36.0,
        metadata=_m("the low bend neuron primes LoCo's pipe model up to this bend", "deg", min=0.0, max=90.0),
    )
    terrain_prime_ir2_max_mm: float = field(
        default=30.0,
        metadata=_m(
            "filtered IR2 at most this (it meets the new pipe) for a prime", "mm", min=0.0, max=400.0
        ),
    )
    terrain_prime_persist_ticks: int = field(
        default=10,
        metadata=_m(
            "ticks in a row the low bend neuron must read a bend before a prime", "ticks", min=1, max=600
        ),
    )
    terrain_prime_front_clear_m: float = field(
        default=0.045,
        metadata=_m(
            "a prime needs the front sole centre at least this far before the bend", "m", min=0.0, max=0.2
        ),
    )
    # The clearance shrinks on shallow bends (DEV, issue 5, session 15): a sole centre nearer than 45 mm puts
    # the toe pads past the corner, but on a +10 pipe 5 mm past is 0.9 mm up. The fixed 45 mm left a window
    # (IR2 at most 30 mm, i.e. its ray past the corner, and the centre 45..80 mm before it) narrower than a
    # step at +10: the prime never came (the stance before read IR2 31..32, the next one stood 48 mm
    # before the corner, estimated 32), the bend was crawled as straight and a front release sprang the
    # chain (ticks with no foot attached, 4 of 20 trials on seeds 0, 1). With terrain_prime_toe_rise_mm the
    # front sole may stand as near as terrain_prime_front_clear_m - rise / tan(bend): 31 mm at +10, 36 at
    # +15, 38 at +20, 41 at +30. Measured (avisd sim exp1-plus45 --bend-deg D --trials 10 --seed S --json):
    # +10 seeds 0..3 40/40 with no tick without a foot attached (before: 5 trials with such ticks), +15
    # seeds 0..2 30/30 (27/30, 3), +8 and +12 (seed 0) 10/10 (2 and 1); +5, +20, +25, +33 10/10 and +30,
    # +34, +35, +36 as before (seed 0); exp1-flange 10/10; exp2-pipeline's first four conditions as before.
    # The IR2 gate stays: the flat pipe reads 31.9 mm, and in front of a flange, with IR0 at 100..250 mm,
    # the low neuron would read 23..8 deg from it (by the geometry).
    terrain_prime_toe_rise_mm: float = field(
        default=2.5,
        metadata=_m(
            "a prime may leave the front toe pads this high up a shallow bend (0: the clearance alone)",
            "mm",
            min=0.0,
            max=20.0,
        ),
    )
    # The front swing clears a concave bend (DEV, issue 5, session 16). A primed front foot standing 5..6 cm
    # before the corner lifted flat, and the end of its cap (6 cm from the sole centre, 1.5 cm past the toe
    # pads) ran into the rising pipe: M2 stalled at 4.4 A, the toe dragged instead of lifting and the pull
    # pried the hind sole 4 mm off (+33 seed 1, 5 of 10 trials with ticks without a foot attached; recorded
    # trial 1). While the front foot swings, its pose over the bend now follows terrain.swing_point: within
    # terrain_swing_reach_m of the corner its pitch blends to the new pipe's and its centre rises until toe
    # and heel clear both segments. The hind swing keeps `point`: the same blend for it left M1 on its
    # limit while the hind crossed, and pried the front foot off (+30 seed 1, 4 of 10 trials); a longer
    # blend for it (0.10, 0.15 m) lost +33 seed 0 trials (8/10, 7/10). Measured (avisd sim exp1-plus45
    # --bend-deg D --trials 10 --seed S --json), crossed and trials with ticks without a foot attached, before
    # -> after: +33 s1 10/10, 5 -> 10/10, 0; +30 s1 10/10, 1 -> 10/10, 0; +30 s0 9/10 -> 10/10; +34 s0 and s1
    # 9/10, 3/10 (4) -> 7/10 (1), 7/10 (2); +35 s1 6/10 (5) -> 7/10 (3); +35 s0 4/10 -> 6/10; +36 s0 3/10 ->
    # 4/10; +33 s0 10/10 -> 9/10 (1: the hind's crossing, M1 on its limit). +5 to +25 (seeds 0, 1), +37, +38,
    # +60, exp1-plus45, exp1-plus90, exp1-flange: 10/10 each with none, as before.
    terrain_swing_reach_m: float = field(
        default=0.065,
        metadata=_m(
            "a front foot swinging over a concave bend keeps this far (its cap's end, from the sole centre)"
            " clear of both pipes (0: off)",
            "m",
            min=0.0,
            max=0.2,
        ),
    )
    terrain_dx_max_m: float = field(
        default=0.06,
        metadata=_m("largest spacing offset new steps and moved landings may take", "m", min=0.0, max=0.2),
    )
    terrain_fit_slack_m: float = field(
        default=0.02,
        metadata=_m(
            "a bend fit may put the feet this much farther from the CPG's spacing than terrain_dx_max_m",
            "m",
            min=0.0,
            max=0.1,
        ),
    )
    terrain_dz_max_m: float = field(
        default=0.05,
        metadata=_m(
            "largest height offset of the front sole a tip or a straight fit may take", "m", min=0.0, max=0.2
        ),
    )
    terrain_min_pitch_rad: float = field(
        default=0.05,
        metadata=_m(
            "seated feet pitched against each other by less than this are on a straight pipe",
            "rad",
            min=0.0,
            max=0.5,
        ),
    )
    terrain_clear_m: float = field(
        default=0.06,
        metadata=_m(
            "a foot lands at least this far (sole centre) from a bend; its pads are 0.045 m off centre",
            "m",
            min=0.0,
            max=0.2,
        ),
    )
    # Steeper bends keep the landings farther clear (DEV, issue 5, session 11): from +35 the primed crawl's
    # feet seated 6 cm from the corner overloaded M2 (+35 0..1/10); 8 cm everywhere crossed +35 11/20 and
    # +36 3/10 (seeds 0-1 / 0) but cost +30 and +33 1 and 3 of 10, so the clearance grows with the bend
    # from 33 to 35 deg. Measured (seeds 0-1): +30 19/20, +33 19/20 (20/20 before), +34 15/20 (11/20; one
    # failure rolls off the crown), +35 11/20 (0/10; one rolls off), +36 3/10 (seed 0; 1/10), +37 4/10
    # (SISN1); +5..+25, -10, flange, +-45, +90, straight and exp2 (seed 0) the same.
    terrain_clear_steep_m: float = field(
        default=0.08,
        metadata=_m(
            "a landing's clearance from a bend at terrain_clear_steep_full_deg and up", "m", min=0.0, max=0.2
        ),
    )
    terrain_clear_steep_from_deg: float = field(
        default=33.0,
        metadata=_m("bend from which the clearance rises above terrain_clear_m", "deg", min=0.0, max=90.0),
    )
    terrain_clear_steep_full_deg: float = field(
        default=35.0,
        metadata=_m("bend from which the clearance is terrain_clear_steep_m", "deg", min=0.0, max=90.0),
    )
    terrain_dx_rate_m: float = field(
        default=0.002,
        metadata=_m("spacing offset change per tick while a foot swings", "m", min=0.0, max=0.02),
    )
    # 0.18 m, not 0.22: on a +34 bend the hind foot's landing past the corner was refused for a spacing under
    # 0.22 and moved before it, where the step needs M1 past -1.4 and M2 stalls (seeds 0 and 2: 6/20 -> 11/20;
    # 0.15 gave the same runs as 0.18). +15 over seeds 0..3 38/40 -> 37/40; every other measured bend, the
    # shipped scenarios, straight and exp2 the same.
    terrain_spacing_min_m: float = field(
        default=0.18, metadata=_m("smallest feet spacing a moved landing may take", "m", min=0.1, max=0.45)
    )
    terrain_spacing_max_m: float = field(
        default=0.4, metadata=_m("largest feet spacing a moved landing may take", "m", min=0.1, max=0.47)
    )
    # 0.7 rad (40 deg), not 0.6: a +33 bend needs the front sole pitched past 0.6 against the hind in the
    # crossing (0.6: 14/20, 0.7: 20/20, seeds 0-1); flange, +-45, +90, +5..+30, -5, -10, +60, +80, straight
    # and exp2-pipeline measured the same (trial JSON: same outcomes, times and COT).
    # Steeper bends may stretch the feet farther apart (DEV, issue 5, session 16). Straddling a +33..+36
    # concave corner (hind foot on the old pipe, front on the new one), the nearer the hind stands to the
    # corner the farther the front must be past it for M1 and M4 to stay off their -1.4 rad limits: with
    # the hind 8 cm before a +33 corner, M1 keeps 0.1 rad only with the front 32 cm past it, a spacing of
    # 0.40 (IK of the seated pose). With the spacing offset capped at +-6 cm and the spacing at 0.40 the
    # front got no farther than 25 cm, the hind no nearer than 14 cm, and the hind's crossing from there
    # (recorded, +33 seed 2 trial 3, +33 seed 0 trial 7) left M1 on its limit; its landing, held back by
    # the same cap, fell short of the clearance onto the corner, and the front foot was pried off;
    # the front's first step past the corner left M4 on its limit for the hind's next swing (+34 seed 0
    # trial 1, M2 overload). Both limits now grow with the bend, as the clearance does (from
    # terrain_clear_steep_from_deg to terrain_clear_steep_full_deg), to terrain_dx_max_steep_m and
    # terrain_spacing_max_steep_m: 0.07 / 0.415 m at +34, 0.08 / 0.43 m from +35. For every bend at once
    # they cost +30 seed 1 and +33 seed 1 4 and 3 of 10 (a front landed too far to seat, or M2 overloads).
    # Measured (avisd sim exp1-plus45 --bend-deg D --trials 10 --seed S --json), crossed and trials with ticks
    # without a foot attached, the swing clearance alone -> with the steep limits: +33 seeds 0..3 36/40, 3
    # -> 40/40, 0; +34 seeds 0..2 21/30, 5 -> 29/30, 0; +35 seeds 0..1 13/20, 4 -> 20/20, 0; +36 seed 0
    # 4/10 -> 7/10 (seeds 0..2 22/30, 2); +30 seeds 0..2 29/30, 1, the same. +5..+25, +37..+40, +60, -5,
    # -10, exp1-plus45, -minus45, -plus90, the elbow and the incline's bevel: the same.
    # Tried and not kept (session 16): landings moved to the nearest arc whose seated pose keeps M1, M2, M4
    # 0.05 rad inside their limits (within +-6 cm there was none where it mattered: the same runs); the
    # hind's pitch blended toward the new pipe over its crossing (terrain.swing_point for the hind foot):
    # M1 stayed off its limit, but +33..+35 lost 1..2 trials each (a landing short of the clearance,
    # tilted, did not seat).
    terrain_dx_max_steep_m: float = field(
        default=0.08,
        metadata=_m(
            "largest spacing offset on a concave bend at terrain_clear_steep_full_deg and up",
            "m",
            min=0.0,
            max=0.15,
        ),
    )
    terrain_spacing_max_steep_m: float = field(
        default=0.43,
        metadata=_m(
            "largest feet spacing a moved landing may take on a concave bend at terrain_clear_steep_full_deg"
            " and up",
            "m",
            min=0.1,
            max=0.47,
        ),
    )
    terrain_pitch_max_rad: float = field(
        default=0.7,
        metadata=_m("largest adopted pitch of the front sole against the hind", "rad", min=0.0, max=1.2),
    )

    # --- AN (roll adaptation, neural.md 6.7; sign calibrated in hal/sim: + roll = right side down)
    # DEVIATION from "M3 = a" (6.7): the AN neuron drives a crab step through the yaw joints M0/M5, and the
    # M3 term is off by default. Why (measured in hal/sim, straight pipe, 10 deg off the crown): M3 turns the
    # free foot about the link2 axis, which runs ABOVE the sole, so the foot lands shifted one way and tilted
    # the other and cannot seat; every M3 law tried (gain +-1/2/4 x roll, during the swing only or always)
    # tipped the robot off within 2..7 s. Yawing the body about the held foot moves the free foot sideways
    # with no tilt; 1.5 mm per step brings +-10 deg back under 5 deg in 38..78 s (10 of 10 trials).
    an_leak: float = field(default=0.995, metadata=_m("leak of the AN integrator neuron", min=0.0, max=1.0))
    an_gain: float = field(
        # 0.001 (was 0.0005) with the narrow dead band, so a 1-degree roll still steers (above); 0.002
        # crabbed too hard on stances a SISN had just placed (exp2-pipeline seed 0: 2 of 10 fell after
        # SISN1; none at 0.001)
        default=0.001,
        metadata=_m(
            "AN integration gain per tick on filtered roll (+: step toward the crown)", min=-1.0, max=1.0
        ),
    )
    an_limit_rad: float = field(
        default=0.005,
        metadata=_m(
            "AN output limit = largest crab yaw on M0/M5 per CPG cycle (0.005 rad: 1.5 mm sideways per step;"
            " in the sim 0.006 already tips 1 of 10 trials off a 10 deg start)",
            "rad",
            min=0.0,
            max=0.5,
        ),
    )
    # Roll hold (issue 5, session 25): as a step lands, with the filtered roll at least this far off the crown
    # and no smaller than at the same foot's last landing (the AN crab is not bringing it back), LoCo lets
    # neither foot go: the CPG waits in that double support, both feet on, and the robot holds where it
    # stands (hold is the safe state). Recorded, exp2-pipeline seed 4 trial 4: after SISN1 the robot crawled
    # up the 45 deg incline 0.06..0.09 rad off the crown for 70 s with the AN crab saturated, the hind
    # landings reading 0.062, 0.071, 0.077, ... 0.089 rad; a hind foot then landed on the two pads of its low
    # side at 0.10 rad, and the front release rolled the robot off the pipe. From a 10 deg roll on a level
    # pipe the crab does bring it back, 0.012..0.018 rad less at each landing (test_controller_sim.py): no
    # hold. In double support every other OM 1 tick of exp2-pipeline (seeds 0..4) and of the shipped exp1
    # scenarios (seed 0) stayed within 0.050 rad. 0 = off.
    loco_roll_hold_rad: float = field(
        default=0.075,
        metadata=_m(
            "LoCo holds both feet from a landing this far off the crown, not nearer than the last (0 = off)",
            "rad",
            min=0.0,
            max=0.5,
        ),
    )
    loco_roll_resume_rad: float = field(
        default=0.05,
        metadata=_m("LoCo's roll hold ends once the filtered roll reads under this", "rad", min=0.0, max=0.5),
    )
    # During the hold the closed chain loads M3 sideways (the robot leans off the crown): with M3 held at its
    # goal its position integral wound the current up to 2.3 A and Overload within 10 s (recorded, the trial
    # above). So M0, M3 and M5 yield to a current above this, at loco_relief_rate_rad per tick.
    loco_roll_hold_current_a: float = field(
        default=1.0,
        metadata=_m("during LoCo's roll hold M0, M3 and M5 yield above this current", "A", min=0.0, max=10.0),
    )
    m3_gain: float = field(
        default=0.0,
        metadata=_m("proportional M3 balance term per rad of filtered roll (0 = off)", min=-10.0, max=10.0),
    )
    m3_limit_rad: float = field(default=0.35, metadata=_m("M3 balance term limit", "rad", min=0.0, max=1.0))

    # --- IK geometry (matches hal/sim defaults; neural.md 5 and 6.15)
    link1_m: float = field(default=0.24, metadata=_m("M1 axis to M2 axis", "m", min=0.05, max=0.5))
    link2_m: float = field(default=0.24, metadata=_m("M2 axis to M4 axis", "m", min=0.05, max=0.5))
    ankle_m: float = field(default=0.09, metadata=_m("sole to M1/M4 pitch axis", "m", min=0.0, max=0.2))
    # Joint-frame angle at which each pitch link is geometrically straight (neural.md 6.6: with these the
    # published home (-0.9, 1.54, -0.85) is a symmetric pose with both soles parallel).
    m1_offset_rad: float = field(
        default=-0.025,
        metadata=_m("M1 angle at which link1 is along the hind sole", "rad", min=-1.0, max=1.0),
    )
    m2_offset_rad: float = field(
        default=-0.21, metadata=_m("M2 angle at which link2 is along link1", "rad", min=-1.0, max=1.0)
    )
    m4_offset_rad: float = field(
        default=0.025,
        metadata=_m("M4 angle at which the front sole is along link2", "rad", min=-1.0, max=1.0),
    )

    # --- MN start-up blend
    start_blend_ticks: int = field(
        default=60,
        metadata=_m("ticks to blend from the adopted pose into the LoCo posture", "ticks", min=1, max=3000),
    )
    # After a transition the blend leaves M3 where the transition's last (adopted, measured) pose had it, up
    # to this far from home: that twist is how the pipe seated the two feet relative to each other, and the
    # first step then lands the free foot seated the same way. Untwisting it during the first step swung the
    # hind foot 5 mm across the crown of a vertical pipe, where it seated on its edge and peeled at the next
    # front release (exp1-plus90 seed 0 trial 9: M3 0.0077 rad; 0.0001..0.011 in that scenario's trials).
    # Kept until the next transition. 0 = blend M3 to home as at start-up (the start-up pose is never kept).
    loco_keep_twist_max_rad: float = field(
        default=0.05,
        metadata=_m(
            "after a transition LoCo keeps M3's offset from home in its last pose, up to this (0 = off)",
            "rad",
            min=0.0,
            max=0.35,
        ),
    )

    # --- LoCo current relief (DEV, issue 5, session 13): a proprioceptive reflex on the pitch joints. In
    # double support (both feet hold) the chain is closed, so a posture that does not fit the pipe the feet
    # sit on leaves M1, M2 or M4 straining against the two magnets; when the CPG then released a foot the
    # chain sprang and knocked the other foot off its seat (+5 deg: every one of 10 trials had ticks with
    # no foot attached, M2 at 4.4 A before the front release). While both feet hold and a pitch joint's
    # present current exceeds loco_relief_current_a, its goal steps loco_relief_rate_rad per tick against
    # the current (up to loco_relief_max_rad); in single support the offset decays by loco_relief_decay per
    # tick. Measured (avisd sim exp1-plus45 --bend-deg 5 --trials 10 --seed 0 --json): no trial with a
    # no-foot tick (10 of 10 before); at 3.0 A and 0.002 rad/tick, 2 of 10. loco_relief_rate_rad = 0: off.
    loco_relief_current_a: float = field(
        default=2.5,
        metadata=_m(
            "in double support a pitch joint above this current eases its goal", "A", min=0.0, max=10.0
        ),
    )
    loco_relief_rate_rad: float = field(
        default=0.004,
        metadata=_m(
            "how far per tick that goal steps against the current (0 = off)", "rad", min=0.0, max=0.05
        ),
    )
    loco_relief_max_rad: float = field(
        default=0.12, metadata=_m("the largest offset the relief builds up", "rad", min=0.0, max=0.5)
    )
    loco_relief_decay: float = field(
        default=0.9,
        metadata=_m("per-tick factor on the offset in single support", min=0.0, max=1.0),
    )

    # --- SISN compliance (DEV 8b, issue 5, session 19): a state's `comply = [...]` joints yield to their
    # measured current while it runs and both feet hold: the joint's AU3 memory steps sisn_comply_rate_rad
    # per tick against a present current above sisn_comply_current_a. SISN4's rolled seat (s8) uses it on M3
    # and M4, so the magnet's pull can seat the front sole on all four pads (sisn4.toml's header has the
    # numbers).
    sisn_comply_current_a: float = field(
        default=0.3,
        metadata=_m("a complying joint yields above this present current", "A", min=0.0, max=10.0),
    )
    sisn_comply_rate_rad: float = field(
        default=0.001,
        metadata=_m("how far per tick a complying joint's command steps (0 = off)", "rad", min=0.0, max=0.05),
    )

    # --- IPN input filters (neural.md 6.10)
    ipn_deriv_gain: float = field(
        default=0.3, metadata=_m("low-pass gain of IR3/IR4 before the sign(d/dt) inputs", min=0.01, max=1.0)
    )
    ipn_deriv_deadband_mm: float = field(
        default=0.3, metadata=_m("|d ir/dt| per tick below this counts as sign 0", "mm", min=0.0, max=50.0)
    )

    def validate(self) -> None:
        for om in (2, 3, 4, 5):
            for s in (0, 1, 2):
                lo = getattr(self, f"om{om}_ir{s}_min_mm")
                hi = getattr(self, f"om{om}_ir{s}_max_mm")
                if lo > hi:
                    raise ValueError(
                        f"om{om}_ir{s}_min_mm: must not exceed om{om}_ir{s}_max_mm ({hi}), got {lo}"
                    )
            lo, hi = getattr(self, f"om{om}_bend_min_deg"), getattr(self, f"om{om}_bend_max_deg")
            if lo > hi:
                raise ValueError(f"om{om}_bend_min_deg: must not exceed om{om}_bend_max_deg ({hi}), got {lo}")
        if self.link1_m + self.link2_m <= 0.0:
            raise ValueError("link2_m: links must have positive length")
        for steep, flat in (
            ("terrain_dx_max_steep_m", "terrain_dx_max_m"),
            ("terrain_spacing_max_steep_m", "terrain_spacing_max_m"),
        ):
            if getattr(self, steep) < getattr(self, flat):
                raise ValueError(
                    f"{steep}: must not be below {flat} ({getattr(self, flat)}), got {getattr(self, steep)}"
                )

        if self.loco_roll_hold_rad > 0.0 and self.loco_roll_resume_rad >= self.loco_roll_hold_rad:
            raise ValueError(
                f"loco_roll_resume_rad: must be below loco_roll_hold_rad ({self.loco_roll_hold_rad}),"
                f" got {self.loco_roll_resume_rad}"
            )

    def mose_bend_windows(self) -> tuple[tuple[float, float], ...]:
        """The bend-angle neuron's (lo, hi) window per OM 2..5, degrees."""
        g = self.__getattribute__
        return tuple((g(f"om{k}_bend_min_deg"), g(f"om{k}_bend_max_deg")) for k in (2, 3, 4, 5))

    def mose_windows(self) -> tuple[tuple[tuple[float, float], ...], ...]:
        """The rule table as ((lo, hi) for IR0, IR1, IR2) per OM 2..5."""
        return tuple(
            tuple(
                (getattr(self, f"om{om}_ir{s}_min_mm"), getattr(self, f"om{om}_ir{s}_max_mm"))
                for s in (0, 1, 2)
            )
            for om in (2, 3, 4, 5)
        )


def field_names() -> tuple[str, ...]:
    return tuple(f.name for f in fields(ControllerSettings))
