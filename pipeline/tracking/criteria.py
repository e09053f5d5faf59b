"""The tracking gate's verdict: a motion is accepted when its policy performs it.

Evaluated over ``episodes`` episodes from frame 0, with friction and mass randomised and observation noise
on (no pushes): an episode succeeds when it reaches the end without a termination and every error stays
within its limit; the motion passes when at least ``min_success_share`` of its episodes succeed.

| error | what                                                 | absolute limit (default)                 |
|-------|------------------------------------------------------|------------------------------------------|
| MPJPE | mean joint error                                     | 8°                                       |
| MBPE  | mean body position error, bodies re-anchored         | 80 mm                                    |
| MFPE  | mean foot position error, feet re-anchored           | 60 mm                                    |
| MRPE  | mean global root position error                      | 8 cm + 10 cm per metre the root travels  |
| MROE  | mean global root orientation error (heading too)     | 10°                                      |
| peaks | worst frame: joints / root position / orientation    | 30° / 30 cm / 30°                        |

Absolute limits alone cannot tell doing from not doing: a robot that stands still through a mild motion
errs little, and a clip's action may be one second of five. So each error's worst second (its largest mean
over any second of the episode) is also held to standing still's on the same clip (PD about the default
pose, the whole clip): at most ``max_share_of_standing`` of it, or at most its ``tracked`` level, what our
trained policies reach in their worst second (bench/README.md), which counts as tracking whatever standing
still scores. Calibration: bench/tracking_criteria.py; standing still fails on every clip that moves more
than trained policies err.

Before any of this, the reference itself must be something the robot can do (``FeasibilityLimits``,
``pipeline.tracking.feasibility``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pydantic import ConfigDict

ERRORS = ("mpjpe_deg", "mbpe_mm", "mfpe_mm", "mrpe_cm", "mroe_deg")
WORST_SECOND = {name: f"worst_second_{name}" for name in ERRORS}  # an error's largest mean over 1 s of the clip
PEAKS = ("peak_joint_deg", "peak_root_cm", "peak_ori_deg")
LABELS = {
    "mpjpe_deg": ("MPJPE", "°"), "mbpe_mm": ("MBPE", " mm"), "mfpe_mm": ("MFPE", " mm"), "mrpe_cm": ("MRPE", " cm"),
    "mroe_deg": ("MROE", "°"),
    "peak_joint_deg": ("peak joint error", "°"), "peak_root_cm": ("peak root error", " cm"),
    "peak_ori_deg": ("peak orientation error", "°"),
}  # fmt: skip
LABELS |= {WORST_SECOND[k]: (f"worst-second {LABELS[k][0]}", LABELS[k][1]) for k in ERRORS}


@dataclass(frozen=True)
class FeasibilityLimits:
    """What a reference may ask of the robot before any policy is trained (``pipeline.tracking.feasibility``)."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    joint_speed_margin: float = 1.0  # share of the motors' speed limit a reference may use
    contact_height_m: float = 0.02  # a foot this close to its standing height is on the floor
    floor_penetration_m: float = 0.03  # deeper under its standing height: through the floor
    skate_speed_m_s: float = 0.3  # a foot on the floor moving faster than this is sliding ...
    skate_max_m: float = 0.25  # ... and one that slides further than this in one go skates
    min_flight_s: float = 0.1  # all feet off the floor this long is a flight phase
    # ... judged only where its lowest foot rises this high above standing: an extracted planted foot reads up to
    # 4 cm high (99th percentile; 6 cm at the 99.9th), so lower "flights" are the extraction's noise, not evidence
    # that the robot left the floor (calibration seed 5: good clips' false flights 3.1-4.1 cm, hovering 9-17 cm;
    # bench/README.md, "A flight the extraction can see").
    flight_clearance_m: float = 0.06
    ballistic_tolerance_m_s2: float = 3.0  # a flight's mean vertical acceleration may differ from -g by this
    # Two of the robot's own collision geoms overlapping deeper than this for self_contact_s: legs through each
    # other or the body. Choreographed behaviours overlap 0 cm, the mocap clips at most 1.3 cm for an instant
    # (left_turn0: a foot brushing a shank); the shanks' capsules cannot overlap much deeper than 4 cm.
    self_penetration_m: float = 0.015
    self_contact_s: float = 0.1


@dataclass(frozen=True)
class TrackedLevels:
    """Worst-second errors that count as tracking the clip, whatever standing still scores on it. Trained
    policies (bench/README.md, H200) reach 3.1–4.8°, 10–21 mm, 12–41 mm (mocap feet; choreographed: 12–17),
    1.1–7 cm and 1.5–5.1° in their worst second; standing still's on a clip above these levels is motion the
    gate can see. The paper's whole-clip means are 3.4°, 40.6 mm, 3.8 cm, 2.7°."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    mpjpe_deg: float = 4.0
    mbpe_mm: float = 20.0
    mfpe_mm: float = 20.0
    mrpe_cm: float = 3.0
    mroe_deg: float = 3.0


@dataclass(frozen=True)
class TrackingCriteria:
    __pydantic_config__ = ConfigDict(extra="forbid")

    episodes: int = 16
    min_success_share: float = 0.9
    max_mpjpe_deg: float = 8.0
    max_mbpe_mm: float = 80.0
    max_mfpe_mm: float = 60.0
    max_mrpe_cm: float = 8.0
    max_mrpe_cm_per_m: float = 10.0  # allowance per metre the reference root travels
    max_mroe_deg: float = 10.0
    max_peak_joint_deg: float = 30.0
    max_peak_root_cm: float = 30.0
    max_peak_ori_deg: float = 30.0
    max_share_of_standing: float = 0.5
    tracked: TrackedLevels = field(default_factory=TrackedLevels)

    def __post_init__(self) -> None:
        if self.episodes < 1 or not 0 < self.min_success_share <= 1 or not 0 < self.max_share_of_standing <= 1:
            raise ValueError("episodes ≥ 1, min_success_share and max_share_of_standing in (0, 1]")

    def limits(self, path_m: float, standing: dict[str, float] | None) -> dict[str, float]:
        """Each error's limit on a clip whose root travels ``path_m``: the means' and peaks' absolute ones and,
        given standing still's errors on the clip, the worst seconds' relative ones."""
        limits = {
            "mpjpe_deg": self.max_mpjpe_deg,
            "mbpe_mm": self.max_mbpe_mm,
            "mfpe_mm": self.max_mfpe_mm,
            "mrpe_cm": self.max_mrpe_cm + self.max_mrpe_cm_per_m * path_m,
            "mroe_deg": self.max_mroe_deg,
            "peak_joint_deg": self.max_peak_joint_deg,
            "peak_root_cm": self.max_peak_root_cm,
            "peak_ori_deg": self.max_peak_ori_deg,
        }
        for name in ERRORS if standing else ():
            limits[WORST_SECOND[name]] = max(
                getattr(self.tracked, name), self.max_share_of_standing * standing[WORST_SECOND[name]]
            )
        return limits


@dataclass(frozen=True)
class Verdict:
    accepted: bool
    success_share: float  # episodes that completed within every limit
    completed_share: float  # episodes that reached the end without a termination
    worst: str  # the error furthest over (or nearest to) its limit
    worst_ratio: float  # that error's median over episodes / its limit (≤ 1 within the limit)
    limits: dict[str, float]
    reason: str  # for a rejection: which criterion failed, by how much


def judge(
    episodes: list[dict[str, float]],
    criteria: TrackingCriteria,
    path_m: float,
    standing: dict[str, float] | None,
) -> Verdict:
    """``episodes``: per episode its errors (ERRORS, PEAKS) and ``completed`` (1.0: no termination)."""
    limits = criteria.limits(path_m, standing)
    n = len(episodes)
    completed = [e["completed"] >= 1.0 for e in episodes]
    within = [ok and all(e[k] <= limits[k] for k in limits) for e, ok in zip(episodes, completed, strict=True)]
    ratios = {k: _median([e[k] for e in episodes]) / limits[k] for k in limits}
    worst = max(ratios, key=ratios.__getitem__)
    success = sum(within) / n
    accepted = success >= criteria.min_success_share
    reason = ""
    if not accepted:
        falls = n - sum(completed)
        if falls > n * (1 - criteria.min_success_share):
            reason = f"terminated (fell or lost the reference) in {falls} of {n} episodes"
        else:  # the criterion that fails most completed episodes (ties: the one furthest over)
            kept = [e for e, ok in zip(episodes, completed, strict=True) if ok]
            over = {k: sum(e[k] > limits[k] for e in kept) for k in limits}
            name = max(limits, key=lambda k: (over[k], ratios[k]))
            (label, unit), values = LABELS[name], [e[name] for e in episodes]
            reason = (
                f"{label} over {limits[name]:.1f}{unit} in {over[name]} of {n} episodes "
                f"(median {_median(values):.1f}{unit}, worst {max(values):.1f}{unit})"
            )
        reason += f"; {sum(within)} of {n} episodes within every limit, {criteria.min_success_share:.0%} needed"
    return Verdict(accepted, success, sum(completed) / n, worst, ratios[worst], limits, reason)


def _median(values: list[float]) -> float:
    ordered = sorted(values)
    mid = len(ordered) // 2
    return ordered[mid] if len(ordered) % 2 else 0.5 * (ordered[mid - 1] + ordered[mid])
