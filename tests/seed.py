"""Seed the record through the real transition functions (no Ray): a batch part-way through the gates."""

from __future__ import annotations

import numpy as np

from services import records
from services.lifecycle import validate_pipeline
from services.records import PromptIn

GATE_PIPELINE = validate_pipeline(["generating", "semantic_gate", "geometric_gate", "tracking"])


def seed_batch(db, artifacts, n: int = 20, seed: int = 0, name: str = "seeded") -> int:
    """n motions: some rejected at each gate with realistic metrics, the rest accepted."""
    rng = np.random.default_rng(seed)
    with db.session() as s:
        batch, _ = records.create_batch(
            s, [PromptIn(f"sit and wave {i}", {"instruction": f"Sit {i}"}) for i in range(n)], {"stages": {}}, name=name
        )
        batch_id = batch.id
    with db.session() as s:
        records.start_pending(s, GATE_PIPELINE, limit=n)
    for stage in GATE_PIPELINE:
        with db.session() as s:
            runs = records.claim_runs(s, "seed", n, 60)
        for run in runs:
            key = f"m{run.motion_id:08d}/{stage}/1/" + ("video.mp4" if stage == "generating" else "out.json")
            artifacts.put_bytes(key, b"\x00" * 16)
            metrics, passed, reason = {}, True, None
            if stage == "semantic_gate":
                sim = float(np.clip(rng.normal(0.9, 0.05), 0, 1))
                metrics, passed = {"similarity": sim}, sim >= 0.85
                reason = None if passed else f"similarity {sim:.2f} < 0.85"
            elif stage == "geometric_gate":
                mean, mx = float(rng.gamma(2, 5)), float(rng.gamma(4, 15))
                metrics, passed = {"reprojection_mean_px": mean, "reprojection_max_px": mx}, mean < 20 and mx < 100
                reason = None if passed else f"reprojection mean {mean:.1f} px, max {mx:.1f} px"
            elif stage == "tracking":
                path = str(rng.choice(["zero_shot", "fine_tune", "scratch", "infeasible"], p=[0.3, 0.3, 0.3, 0.1]))
                if path == "infeasible":  # refused by the pre-check: no policy ran
                    metrics, passed = {"stop": "infeasible", "path": path}, False
                    reason = "infeasible: a joint moves at 42 rad/s"
                else:
                    metrics = {"mpjpe_deg": float(rng.gamma(3, 1.2)), "mbpe_mm": float(rng.gamma(4, 10)), "path": path}
                    passed = path == "zero_shot" or rng.random() > 0.2
                    reason = None if passed else "not tracked within budget: worst-second MRPE 31.0 cm"
            with db.session() as s:
                records.record_success(
                    s,
                    GATE_PIPELINE,
                    run.id,
                    "seed",
                    passed,
                    {"video" if stage == "generating" else "report": key},
                    metrics,
                    reason,
                    "seed-worker",
                )
    return batch_id
