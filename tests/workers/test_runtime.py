"""Stage actor pools on a host with several GPUs: Ray gives each actor its own GPU (or share of one),
so a tracking actor per GPU packs its motions onto that GPU alone. The GPUs here are Ray resources of
a local cluster node (no CUDA needed); what is checked is where the runner's actors land."""

from __future__ import annotations

import os
import subprocess
import sys
from collections import Counter

import pytest

from pipeline.prompts.proposal import Proposal
from workers.contract import NoSettings, StageContext, StageResult, StageSpec


class ReportsItsGPU:
    """A stage that tells which GPUs Ray gave its actor (a test double for the tracking stage)."""

    def __call__(self, ctx: StageContext) -> StageResult:
        import ray

        gpus = ",".join(str(int(g)) for g in ray.get_gpu_ids())
        return StageResult(metrics={"gpus": gpus, "visible": os.environ.get("CUDA_VISIBLE_DEVICES", "")})


def _context(i: int) -> StageContext:
    return StageContext(i, 1, "tracking", 1, Proposal.written("p"), NoSettings(), {}, "file:///tmp", f"m{i}/tracking/1")


@pytest.mark.parametrize(("num_gpus", "actors", "per_gpu"), [(1.0, 4, 1), (0.75, 4, 1), (0.5, 8, 2)])
def test_a_gpu_stage_pool_spreads_its_actors_over_the_hosts_gpus(num_gpus, actors, per_gpu):
    import ray
    from ray.cluster_utils import Cluster

    from workers.runtime import StageRunner

    if ray.is_initialized():
        ray.shutdown()  # the session's local instance makes way for a 4-GPU node
    cluster = Cluster(initialize_head=True, head_node_args={"num_cpus": 2, "num_gpus": 4, "include_dashboard": False})
    ray.init(address=cluster.address, runtime_env={"env_vars": {"PYTHONPATH": os.getcwd()}}, log_to_driver=False)
    runner = StageRunner([StageSpec("tracking", ReportsItsGPU, num_cpus=0, num_gpus=num_gpus, actors=actors)])
    try:
        results = ray.get([runner.submit(_context(i)) for i in range(2 * actors)])  # round robin: 2 tries each
        by_actor = {r.worker: r.metrics for r in results}
        assert len(by_actor) == actors
        # Each actor holds one GPU, seen as its only CUDA device; every GPU carries per_gpu actors.
        assert all(m["gpus"] == m["visible"] and "," not in m["gpus"] for m in by_actor.values())
        assert Counter(m["gpus"] for m in by_actor.values()) == {str(g): per_gpu for g in range(4)}
    finally:
        runner.shutdown()
        ray.shutdown()
        cluster.shutdown()


OWNER = """
import sys
from pathlib import Path
import ray
from workers import runtime
runtime.connect(num_cpus=1, token_path=Path(sys.argv[1]))
print(ray.get_runtime_context().gcs_address, flush=True)
print(ray.get(ray.remote(lambda: "ran").remote()), flush=True)
sys.stdin.readline()  # until the test is done
ray.shutdown()
"""
INTRUDER = """
import sys, ray
ray.init(address=sys.argv[1], log_to_driver=False)
print("INTRUDER RAN", ray.get(ray.remote(lambda: 1).remote()))
"""


@pytest.mark.slow
def test_the_embedded_ray_runs_nothing_for_a_caller_without_its_token(tmp_path):
    """Ray listens on every interface (2.61 cannot bind loopback): the embedded instance requires its token."""
    import subprocess
    import sys

    env = {k: v for k, v in os.environ.items() if not k.startswith("RAY_")} | {"PYTHONPATH": os.getcwd()}
    token = tmp_path / "ray_auth_token"
    owner = subprocess.Popen(
        [sys.executable, "-c", OWNER, str(token)], env=env, text=True,
        stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.DEVNULL,
    )  # fmt: skip
    try:
        address, ran = owner.stdout.readline().strip(), owner.stdout.readline().strip()
        assert ran == "ran" and address
        assert oct(token.stat().st_mode & 0o777) == "0o600"
        for guess in ({}, {"RAY_AUTH_MODE": "token", "RAY_AUTH_TOKEN": "0" * 64}):  # no token, a wrong one
            intruder = subprocess.run(
                [sys.executable, "-c", INTRUDER, address], env=env | guess | {"HOME": str(tmp_path)},
                capture_output=True, text=True, timeout=120,
            )  # fmt: skip
            assert intruder.returncode != 0 and "INTRUDER RAN" not in intruder.stdout
            assert "AuthenticationError" in intruder.stderr
    finally:
        owner.communicate("\n", timeout=60)  # the owner shuts its Ray down


def test_a_worker_loads_the_contract_and_our_motion_format_without_the_ml_stack():
    """Every Ray worker imports the stage contract and the runtime; torch, MuJoCo and Warp load only where a
    stage uses them, so starting a worker for a light stage costs under a second, not the seconds they take."""
    code = (
        "import sys, workers.runtime, workers.contract, pipeline.motion.formats.native;"
        "print(sorted({'torch', 'mujoco', 'warp'} & set(sys.modules)))"
    )
    done = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, cwd=os.getcwd())
    assert done.returncode == 0, done.stderr
    assert done.stdout.strip() == "[]"
