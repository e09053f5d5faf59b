"""The tracking gate's verdict: a motion is accepted when its policy performs it.

Evaluated over ``episodes`` episodes from frame 0, with friction and mass randomised and observation noise
on (no pushes): an episode succeeds when it reaches the end without a termination and every error stays
within its limit; the motion passes when at least ``min_success_share`` of its episodes succeed.

| error | what                                              | absolute limit (default)                 |
|-------|---------------------------------------------------|------------------------------------------|
| MPJPE | mean joint error                                  | 8°                                       |
| MBPE  | mean body position error, bodies re-anchored      | 80 mm                                    |
| MRPE  | mean global root position error                   | 8 cm + 10 cm per metre the root travels  |
| MROE  | mean global root orientation error (heading too)  | 10°                                      |
| peaks | worst frame: joints / root position / orientation | 30° / 30 cm / 30°                        |

Absolute limits alone cannot tell doing from not doing: a robot that stands still through a mild motion
errs little. So every error is also held to standing still's on the same clip (PD about the default pose):
beyond a floor — the error every clip has, as a simulated robot never sits exactly on a kinematic
reference (contacts, sag) — the policy must remove at least ``1 - max_share_of_standing`` of what standing
still leaves, limit = floor + share · (standing − floor). A clip on which standing still stays within
every floor barely moves and is judged on the absolute limits. Defaults: bench/tracking_criteria.py.

Before any of this, the reference itself must be something the robot can do (``FeasibilityLimits``,
``pipeline.tracking.feasibility``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

from pydantic import ConfigDict

ERRORS = ("mpjpe_deg", "mbpe_mm", "mrpe_cm", "mroe_deg")
PEAKS = ("peak_joint_deg", "peak_root_cm", "peak_ori_deg")
LABELS = {
    "mpjpe_deg": ("MPJPE", "°"), "mbpe_mm": ("MBPE", " mm"), "mrpe_cm": ("MRPE", " cm"), "mroe_deg": ("MROE", "°"),
    "peak_joint_deg": ("peak joint error", "°"), "peak_root_cm": ("peak root error", " cm"),
    "peak_ori_deg": ("peak orientation error", "°"),
}  # fmt: skip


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
    ballistic_tolerance_m_s2: float = 3.0  # a flight's mean vertical acceleration may differ from -g by this


@dataclass(frozen=True)
class StandingFloors:
    """Errors every clip has (measured: standing still through a standing clip, bench/tracking_criteria.py,
    with room for randomised friction and mass); the relative limits start above them."""

    __pydantic_config__ = ConfigDict(extra="forbid")

    mpjpe_deg: float = 2.0
    mbpe_mm: float = 20.0
    mrpe_cm: float = 3.0
    mroe_deg: float = 3.0
    peak_joint_deg: float = 3.0
    peak_root_cm: float = 5.0
    peak_ori_deg: float = 4.0


@dataclass(frozen=True)
class TrackingCriteria:
    __pydantic_config__ = ConfigDict(extra="forbid")

    episodes: int = 16
    min_success_share: float = 0.9
    max_mpjpe_deg: float = 8.0
    max_mbpe_mm: float = 80.0
    max_mrpe_cm: float = 8.0
    max_mrpe_cm_per_m: float = 10.0  # allowance per metre the reference root travels
    max_mroe_deg: float = 10.0
    max_peak_joint_deg: float = 30.0
    max_peak_root_cm: float = 30.0
    max_peak_ori_deg: float = 30.0
    max_share_of_standing: float = 0.5
    standing_floors: StandingFloors = field(default_factory=StandingFloors)

    def __post_init__(self) -> None:
        if self.episodes < 1 or not 0 < self.min_success_share <= 1 or not 0 < self.max_share_of_standing <= 1:
            raise ValueError("episodes ≥ 1, min_success_share and max_share_of_standing in (0, 1]")

    def limits(self, path_m: float, standing: dict[str, float] | None) -> dict[str, float]:
        """Each error's limit on a clip whose root travels ``path_m``, given standing still's errors."""
        limits = {
            "mpjpe_deg": self.max_mpjpe_deg,
            "mbpe_mm": self.max_mbpe_mm,
            "mrpe_cm": self.max_mrpe_cm + self.max_mrpe_cm_per_m * path_m,
            "mroe_deg": self.max_mroe_deg,
            "peak_joint_deg": self.max_peak_joint_deg,
            "peak_root_cm": self.max_peak_root_cm,
            "peak_ori_deg": self.max_peak_ori_deg,
        }
        for name in (*ERRORS, *PEAKS) if standing else ():
            floor = getattr(self.standing_floors, name)
            if standing[name] > floor:
                limits[name] = min(limits[name], floor + self.max_share_of_standing * (standing[name] - floor))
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
        else:
            label, unit = LABELS[worst]
            over = sum(1 for e, ok in zip(episodes, completed, strict=True) if ok and e[worst] > limits[worst])
            reason = (
                f"{label} {_median([e[worst] for e in episodes]):.1f}{unit} > {limits[worst]:.1f}{unit} "
                f"({ratios[worst]:.1f}× the limit; over it in {over} of {n} episodes)"
            )
        reason += f"; {sum(within)} of {n} episodes within every limit, {criteria.min_success_share:.0%} needed"
    return Verdict(accepted, success, sum(completed) / n, worst, ratios[worst], limits, reason)


def _median(values: list[float]) -> float:
    ordered = sorted(values)
    mid = len(ordered) // 2
    return ordered[mid] if len(ordered) % 2 else 0.5 * (ordered[mid - 1] + ordered[mid])
