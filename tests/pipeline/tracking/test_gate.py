"""The tracking gate rejects what it exists to reject and passes what it should:

- references no robot can perform are rejected before training, each with its defect in words;
- choreographed clips and the mocap (evaluation only) pass that pre-check;
- standing still through a clip that moves is not tracking it;
- training stops per motion when it is accepted, when its errors plateau, or at the budget, and a run
  resumes across calls;
- the exported policy, replayed in plain MuJoCo (our Go2 and Menagerie's), performs as the gate measured.
"""

from __future__ import annotations

from dataclasses import replace

import pytest
import torch

from pipeline.generation.choreography import Choreographer
from pipeline.generation.defects import infeasible_set
from pipeline.motion import Motion
from pipeline.motion.formats.ai4animation import read_ai4animation
from pipeline.prompts.proposal import parse_prompt
from pipeline.tracking.config import EnvConfig, TrainConfig
from pipeline.tracking.criteria import TrackingCriteria, judge
from pipeline.tracking.env import TrackingEnv
from pipeline.tracking.evaluate import evaluate
from pipeline.tracking.feasibility import check_reference
from pipeline.tracking.sim2sim import judge_replay, replay
from pipeline.tracking.trainer import TrackingTrainer, standing_errors

FEASIBLE_PROMPTS = ["sit down", "jump", "trot in place", "walk forward", "turn around", "wave your left paw", "rear up"]


@pytest.fixture(scope="module")
def choreographer(go2):
    return Choreographer(go2)


def clip(choreographer, text: str, seconds: float | None = None) -> Motion:
    motion = replace(choreographer(parse_prompt(text), seed=0).motion, name=text)
    return motion if seconds is None else replace(motion, states=motion.states[: round(seconds * motion.fps)])


def test_every_infeasible_reference_is_rejected_before_training_with_its_defect(go2, choreographer):
    reasons = {m.name: check_reference(go2, m).reason for m in infeasible_set(go2, clip(choreographer, "wave"))}
    assert "skating" in reasons["skating"] and "slides" in reasons["skating"]
    assert "does not fall freely" in reasons["hovering"]
    assert "jump" in reasons["high_jump"] and "at most 40 cm" in reasons["high_jump"]
    assert "rad/s" in reasons["too_fast"] and "beyond its motor's" in reasons["too_fast"]
    assert "into the floor" in reasons["through_floor"]
    assert "the robot through itself" in reasons["self_collision"]


@pytest.mark.parametrize(("lift_m", "hovers"), [(0.04, False), (0.09, True)])
def test_a_flight_is_judged_only_where_every_foot_is_clearly_off_the_floor(go2, standing, lift_m, hovers):
    """The whole robot held up for 0.6 s: at 4 cm its feet are where extracted planted feet read (noise, not a
    flight: FeasibilityLimits.flight_clearance_m), at 9 cm it hovers."""
    states = standing.states.copy()
    states[10:40, 2] += lift_m
    decision = check_reference(go2, replace(standing, states=states))
    assert decision.passed is not hovers, decision.reason
    assert ("does not fall freely" in decision.reason) is hovers
    assert decision.scores["flight_clearance_m"] == pytest.approx(lift_m, abs=1e-3)


@pytest.mark.parametrize("text", FEASIBLE_PROMPTS)
def test_choreographed_clips_are_feasible(go2, choreographer, text):
    decision = check_reference(go2, clip(choreographer, text))
    assert decision.passed, decision.reason


def test_the_mocap_clips_are_feasible(go2, mocap_files):
    """Real dogs' motion retargeted to the Go2 (evaluation only): fast gaits and turns the robot can do."""
    for path in mocap_files:
        decision = check_reference(go2, read_ai4animation(path))
        assert decision.passed, (path.name, decision.reason)


def test_standing_still_is_rejected_on_clips_that_move_and_accepted_on_a_standing_one(go2, choreographer, standing):
    criteria = TrackingCriteria()
    motions = [
        standing,
        clip(choreographer, "sit down"),
        clip(choreographer, "walk forward"),
        clip(choreographer, "jump"),
    ]
    env_config = EnvConfig(envs_per_motion=1)
    paths = TrackingEnv(go2, motions, env_config.deterministic(), "cpu").ref.path_length
    for motion, still, path in zip(motions, standing_errors(go2, motions, env_config, "cpu"), paths, strict=True):
        verdict = judge([dict(still, completed=1.0)], criteria, path, still)
        assert verdict.accepted == (motion is standing), (motion.name, verdict.reason)


@pytest.mark.slow
def test_training_stops_each_motion_by_its_own_rule(go2, choreographer, standing):
    """The standing clip is accepted twice in a row and stops; walking forward, which an untrained policy
    cannot track, stops as plateaued when (on this tiny budget) its errors stop falling; the budget ends the
    rest with the last verdict's reason."""
    walk = clip(choreographer, "walk forward", seconds=2.0)
    plateau = TrainConfig(max_iterations=3, eval_interval=1, plateau_evaluations=1, plateau_min_gain=0.9)
    accepted, plateaued = TrackingTrainer(go2, [standing, walk], EnvConfig(envs_per_motion=4), plateau).train()
    assert accepted.accepted and accepted.stop == "accepted" and accepted.iterations == 1
    assert [c["accepted"] for c in accepted.curve] == [True, True]
    assert not plateaued.accepted and plateaued.stop == "plateaued"
    assert plateaued.reason.startswith("errors plateaued: worst-second MRPE"), plateaued.reason
    metrics = accepted.metrics()
    assert metrics["accepted"] and metrics["stop"] == "accepted" and metrics["iterations"] == 1

    (budget,) = TrackingTrainer(go2, [walk], EnvConfig(envs_per_motion=4), TrainConfig(max_iterations=1)).train()
    assert budget.stop == "budget" and budget.reason.startswith("not tracked within budget: worst-second MRPE")


@pytest.mark.slow
def test_a_run_resumes_from_its_checkpoint_in_a_later_call(go2, choreographer, tmp_path):
    walk = clip(choreographer, "walk forward", seconds=2.0)  # not tracked in one iteration: still learning
    state = tmp_path / "state.pt"
    first = TrackingTrainer(go2, [walk], EnvConfig(envs_per_motion=4), TrainConfig(max_iterations=1))
    (before,) = first.train(checkpoint=state)
    assert state.exists() and before.iterations == 1 and before.stop == "budget"
    weights = {k: v.clone() for k, v in first.runners[0].alg.actor.state_dict().items()}

    again = TrackingTrainer(go2, [walk], EnvConfig(envs_per_motion=4), TrainConfig(max_iterations=1))
    (same,) = again.train(checkpoint=state)  # nothing left to do: the saved policy and record come back
    assert same.iterations == 1 and same.curve == before.curve and same.stop == before.stop
    for k, v in again.runners[0].alg.actor.state_dict().items():
        torch.testing.assert_close(v, weights[k], atol=2e-3, rtol=2e-3)  # kept as float16

    later = TrackingTrainer(go2, [walk], EnvConfig(envs_per_motion=4), TrainConfig(max_iterations=2, eval_interval=1))
    (after,) = later.train(checkpoint=state)
    assert after.iterations == 2 and len(after.mean_reward) == 2  # one more iteration in this call
    assert [c["iteration"] for c in after.curve] == [0, 1, 2]  # the earlier calls' evaluations are kept


def test_a_checkpoint_of_other_motions_is_refused(go2, choreographer, standing, tmp_path):
    state = tmp_path / "state.pt"
    TrackingTrainer(go2, [standing], EnvConfig(envs_per_motion=2), TrainConfig(max_iterations=1)).train(
        checkpoint=state
    )
    two = TrackingTrainer(go2, [standing, standing], EnvConfig(envs_per_motion=2), TrainConfig(max_iterations=2))
    with pytest.raises(ValueError, match="state of 1 motions, not 2"):
        two.train(checkpoint=state)


@pytest.mark.slow
def test_the_exported_policy_replayed_in_plain_mujoco_performs_as_the_gate_measured(
    go2, menagerie_go2, choreographer, standing, tmp_path
):
    """The ONNX and its json alone, PD computed outside the simulator, on our Go2 and on Menagerie's: the
    errors are the gate's deterministic evaluation's, and the replay judge accepts it (the trainer accepts
    nothing whose export does not pass it)."""
    sit = clip(choreographer, "sit down")
    once = TrainConfig(max_iterations=1, success_streak=1)
    trainer = TrackingTrainer(go2, [standing, sit], EnvConfig(envs_per_motion=4), once, log_dir=tmp_path)
    still, result = trainer.train()
    assert still.accepted and still.sim2sim["sim2sim_fell"] == 0.0  # the trainer replayed what it exported
    (gate,) = evaluate(TrackingEnv(go2, [sit], EnvConfig().deterministic(), "cpu"), trainer.policies()[1:])
    for robot in (go2, menagerie_go2):
        replayed = replay(result.checkpoint.parent, robot, sit)
        assert not replayed.fell and replayed.steps == sit.num_frames - 1
        assert replayed.mpjpe_deg == pytest.approx(gate.mpjpe_deg, abs=0.3)
        assert replayed.mbpe_mm == pytest.approx(gate.mbpe_mm, abs=3.0)
        assert replayed.mrpe_cm == pytest.approx(gate.mrpe_cm, abs=0.5)
        assert replayed.mroe_deg == pytest.approx(gate.mroe_deg, abs=0.5)
        assert judge_replay(replayed, TrackingCriteria(), result.path_m).passed
    strict = TrackingCriteria(max_mpjpe_deg=0.5)
    decision = judge_replay(replay(result.checkpoint.parent, go2, sit), strict, result.path_m)
    assert not decision.passed and decision.reason.startswith("the exported policy, replayed in MuJoCo: MPJPE")
