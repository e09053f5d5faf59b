"""Stage actor pools on a host with several GPUs: Ray gives each actor its own GPU (or share of one),
so a tracking actor per GPU packs its motions onto that GPU alone. The GPUs here are Ray resources of
a local cluster node (no CUDA needed); what is checked is where the runner's actors land."""

from __future__ import annotations

import os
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
