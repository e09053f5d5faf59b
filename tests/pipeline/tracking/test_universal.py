"""The universal tracker:

- its corpus is feasible choreography over the vocabulary, fast gaits included, the same whatever the workers;
- one policy acts in every world, each episode draws its motion, more often the ones that fail;
- the policy sees a window of the reference's future;
- training resumes across calls and exports the gate's weights; the built-in weights are the recipe's;
- the gate takes the universal policy as it is where it already tracks a motion (zero-shot), fine-tunes it
  elsewhere, and refuses an env it was not trained for.
"""

from __future__ import annotations

import json
import pickle
from dataclasses import asdict, replace
from pathlib import Path

import pytest
import torch

from pipeline import rotations as rot
from pipeline.generation.choreography import Choreographer
from pipeline.prompts.proposal import parse_prompt
from pipeline.tracking import config
from pipeline.tracking.config import EnvConfig, PPOConfig, TrackingSettings, TrainConfig
from pipeline.tracking.corpus import GAITS, Corpus, CorpusSettings, make_corpus
from pipeline.tracking.env import TrackingEnv, future_term
from pipeline.tracking.feasibility import check_reference
from pipeline.tracking.sampling import AdaptiveSampler
from pipeline.tracking.trainer import TrackingTrainer
from pipeline.tracking.universal import UniversalSettings, UniversalTrainer
from pipeline.tracking.universal_weights import UniversalWeights

STATE = Path(__file__).parents[3] / "bench" / "gpu_state" / "universal_state.pt"  # the built-in run's, to resume
TINY = UniversalSettings(
    corpus=CorpusSettings(programs=3, seed=0),
    held_out=CorpusSettings(programs=1, seed=9),
    worlds=8,
    iterations=2,
    eval_interval=1,
)


@pytest.fixture(scope="module")
def corpus(go2):
    return make_corpus(go2, CorpusSettings(programs=6, seed=3, gait_share=0.5))


def test_the_corpus_is_feasible_choreography_with_fast_gaits(go2, corpus):
    assert len(corpus.motions) + sum(corpus.refused.values()) == 6
    assert corpus.motions and all(check_reference(go2, m).passed for m in corpus.motions)
    gaits = [m for m in corpus.motions if m.meta["gait"]]
    assert gaits and all(c["name"] in GAITS and c["tempo"] == "quickly" for m in gaits for c in m.meta["calls"])
    assert all(m.name.startswith("program ") for m in corpus.motions)


def test_a_corpus_with_runs_has_feasible_runs_beside_the_programs(go2):
    with_runs = make_corpus(go2, CorpusSettings(programs=6, seed=3, run_share=0.5))
    runs = [m for m in with_runs.motions if "run" in m.meta]
    assert runs and len(runs) < len(with_runs.motions)
    assert all(check_reference(go2, m).passed and m.name.startswith("program ") for m in runs)


@pytest.mark.slow
def test_the_corpus_does_not_depend_on_the_workers(go2, corpus):
    again = make_corpus(go2, CorpusSettings(programs=6, seed=3, gait_share=0.5), workers=2)
    assert [m.name for m in again.motions] == [m.name for m in corpus.motions]
    assert all((a.states == b.states).all() for a, b in zip(again.motions, corpus.motions, strict=True))


def test_a_cached_corpus_is_read_back_and_another_recipe_is_made_afresh(go2, corpus, tmp_path):
    settings = CorpusSettings(programs=6, seed=3, gait_share=0.5)
    made = make_corpus(go2, settings, cache=tmp_path)
    (cached,) = tmp_path.glob("corpus-*.pkl")
    assert [m.name for m in made.motions] == [m.name for m in corpus.motions]
    again = make_corpus(go2, settings, cache=tmp_path)
    assert all((a.states == b.states).all() for a, b in zip(again.motions, made.motions, strict=True))
    cached.write_bytes(pickle.dumps(Corpus(made.motions[:1])))  # what is read back is the file, not a new corpus
    assert [m.name for m in make_corpus(go2, settings, cache=tmp_path).motions] == [made.motions[0].name]
    make_corpus(go2, CorpusSettings(programs=1, seed=4), cache=tmp_path)
    assert len(list(tmp_path.glob("corpus-*.pkl"))) == 2 and cached.exists()


def test_motions_that_fail_are_drawn_more_often():
    sampler = AdaptiveSampler(torch.tensor([100, 100, 50]), 25, uniform_share=0.1, decay=1.0)
    assert torch.allclose(sampler.motion_probabilities(), torch.full((3,), 1 / 3))
    failed = torch.tensor([True, False, False, False])
    sampler.record(torch.tensor([2, 0, 1, 1]), torch.tensor([10, 10, 10, 60]), failed)
    p = sampler.motion_probabilities()
    assert p[2] == pytest.approx(0.1 / 3 + 0.9) and p[0] == pytest.approx(0.1 / 3)
    drawn = sampler.sample_motions(2000, torch.Generator().manual_seed(0))
    assert (drawn == 2).float().mean() > 0.85


def test_one_policy_acts_in_every_world_and_each_episode_draws_its_motion(go2, corpus):
    env = TrackingEnv(go2, corpus.motions, EnvConfig(), worlds=64)
    assert env.num_envs == 64 and env.slices == [slice(0, 64)]
    before = env.motion_of.clone()
    assert len(set(before.tolist())) > 1 and int(before.max()) < len(corpus.motions)
    env.reset_all()
    assert not torch.equal(env.motion_of, before)  # new episodes, new draws
    # An episode's start is within its own motion.
    assert (env.frame < env.ref.length[env.motion_of]).all()


def test_the_policy_sees_the_reference_ahead(go2, corpus):
    env = TrackingEnv(go2, corpus.motions[:1], EnvConfig(envs_per_motion=2).deterministic(2))
    sizes = env.observation_sizes()
    assert [k for k in sizes if k.startswith("reference_ahead")] == [future_term(k) for k in (5, 10, 25)]
    obs, at, parts = env.get_observations()["policy"], 0, {}
    for name, size in sizes.items():
        parts[name] = obs[:, at : at + size]
        at += size
    ref = env.ref
    ahead = parts[future_term(25)]
    assert torch.allclose(ahead[:, :12], ref.joint_pos[25].expand(2, -1))
    # The anchor 25 steps ahead, seen from the robot's anchor now (reset onto frame 0 of the reference).
    a = go2.anchor_index
    expected = rot.rotate_inverse(ref.body_quat[0, a], ref.body_pos[25, a] - ref.body_pos[0, a])
    assert torch.allclose(ahead[:, 12:15], expected.expand(2, -1), atol=1e-3)


def test_a_run_resumes_and_exports_the_gates_weights(go2, tmp_path):
    corpus = make_corpus(go2, TINY.corpus).motions
    held = make_corpus(go2, TINY.held_out).motions
    state = tmp_path / "state.pt"
    first = UniversalTrainer(go2, corpus, held, replace(TINY, iterations=1))
    curve = first.train(time_budget_s=0.0, checkpoint=state)  # a call spent before it began still trains a chunk
    assert [p["iteration"] for p in curve] == [0, 1] and state.exists()
    assert set(curve[-1]) >= {"accepted_share", "mpjpe_deg", "mrpe_cm", "motions"}

    with pytest.raises(ValueError, match="another recipe"):
        UniversalTrainer(go2, corpus, held, TINY).train(checkpoint=state)  # iterations differ: another run

    later = UniversalTrainer(go2, corpus, held, replace(TINY, iterations=1))
    later.train(checkpoint=state)
    assert later.iteration == 1 and later.curve == curve  # nothing left to do; the record came back

    weights = UniversalWeights.load(first.export(tmp_path / "universal.pt"))
    assert weights.recipe["trained"]["iterations"] == 1 and weights.recipe["corpus"]["programs"] == 3
    assert all(v.dtype == torch.float16 for v in weights.actor.values() if v.is_floating_point())
    assert weights.observation == first.env.observation_sizes()


def test_the_built_in_tracker_was_made_by_the_recipe_and_fits_the_gates_env(go2, standing):
    weights = UniversalWeights.load(config.UNIVERSAL_WEIGHTS)
    recipe = {k: v for k, v in weights.recipe.items() if k != "trained"}
    # The README's recipe is the code's defaults: a run resumed from its state goes on with the same settings.
    assert json.loads(json.dumps(recipe)) == json.loads(json.dumps(asdict(UniversalSettings())))
    trained = weights.recipe["trained"]
    assert 0 < trained["iterations"] <= recipe["iterations"] and trained["motions"] > 1000
    assert all(v.dtype == torch.float16 for v in weights.actor.values() if v.is_floating_point())
    weights.check_fits(TrackingEnv(go2, [standing], EnvConfig(envs_per_motion=2)), PPOConfig())
    # The committed training state is where that run stands, so the next GPU call resumes it (gpu_figures.sh).
    state = torch.load(STATE, map_location="cpu", weights_only=True)
    assert json.loads(json.dumps(state["recipe"])) == json.loads(json.dumps(recipe))
    assert state["iteration"] == trained["iterations"]


def test_the_gate_takes_the_universal_policy_zero_shot_or_fine_tunes_it(go2, standing, tmp_path):
    """Untrained universal weights (they follow the reference's joints) track standing still as they are, and
    cannot do a rear-up without training: that one is fine-tuned."""
    rear = replace(Choreographer(go2)(parse_prompt("rear up"), seed=0).motion, name="rear up")
    untrained = UniversalTrainer(go2, [standing], [standing], replace(TINY, iterations=1))
    weights = UniversalWeights.load(untrained.export(tmp_path / "universal.pt"))
    budget = TrainConfig(max_iterations=1, eval_interval=1)
    still, rearing = TrackingTrainer(go2, [standing, rear], EnvConfig(envs_per_motion=4), budget, init=weights).train()
    assert still.path == "zero_shot" and still.accepted and still.iterations == 0
    assert [c["iteration"] for c in still.curve] == [0, 0]  # the streak, before any training
    assert rearing.path == "fine_tune" and rearing.iterations == 1
    assert rearing.metrics()["path"] == "fine_tune"

    (scratch,) = TrackingTrainer(go2, [standing], EnvConfig(envs_per_motion=2), budget).train()
    assert scratch.path == "scratch"


def test_the_universal_weights_refuse_an_env_they_were_not_trained_for(go2, standing, tmp_path):
    weights = UniversalWeights.load(
        UniversalTrainer(go2, [standing], [standing], replace(TINY, iterations=1)).export(tmp_path / "u.pt")
    )
    other = EnvConfig(envs_per_motion=2, future_frames=(5,))
    with pytest.raises(ValueError, match=r"future_frames must be \(5, 10, 25\)"):
        TrackingTrainer(go2, [standing], other, TrainConfig(max_iterations=1), init=weights)
    wider = TrainConfig(max_iterations=1, ppo=PPOConfig(hidden_dims=(64,)))
    with pytest.raises(ValueError, match="networks are"):
        TrackingTrainer(go2, [standing], EnvConfig(envs_per_motion=2), wider, init=weights)


def test_a_batch_cannot_ask_for_universal_weights_this_checkout_lacks(monkeypatch, tmp_path):
    monkeypatch.setattr(config, "UNIVERSAL_WEIGHTS", tmp_path / "universal.pt")
    with pytest.raises(ValueError, match="weights are not in this checkout"):
        TrackingSettings(tracker="universal")
    assert TrackingSettings().starts_from == "scratch"  # the default starts from scratch without them


def test_by_default_policies_start_from_the_universal_tracker():
    """Measured: on an H100 it accepted 19 of 20 unseen programs in the minutes in which scratch accepted none; on
    the 2-core VM it judges the README's first run within its 5 minutes (bench/README.md)."""
    assert TrackingSettings().tracker == "auto" and TrackingSettings().starts_from == "universal"
    assert TrackingSettings(tracker="scratch").starts_from == "scratch"


def test_networks_the_universal_tracker_cannot_start_are_refused_when_asked_for_and_trained_from_scratch_by_default():
    wider = TrainConfig(ppo=PPOConfig(hidden_dims=(64,)))
    with pytest.raises(ValueError, match=r"networks are \(512, 256, 128\) with 1 expert.*use the tracker 'scratch'"):
        TrackingSettings(tracker="universal", train=wider)
    with pytest.raises(ValueError, match=r"reads the reference \(5, 10, 25\) steps ahead, not \(5,\)"):
        TrackingSettings(tracker="universal", env=EnvConfig(future_frames=(5,)))
    assert TrackingSettings(train=wider).starts_from == "scratch"
