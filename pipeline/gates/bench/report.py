"""The gate benchmark's figures from its clips' outcomes: per gate and end to end, the confusion matrix, the
recall of every defect and family, and the false-reject rate of good clips."""

from __future__ import annotations

from collections import Counter
from dataclasses import asdict
from typing import Any

from pipeline.gates.bench.run import GATES, ClipOutcome
from pipeline.generation.defects import DEFECTS


def _confusion(outcomes: list[ClipOutcome], rejected) -> dict[str, int]:
    c = Counter()
    for o in outcomes:
        bad, no = o.defect is not None, rejected(o)
        c["true_reject" if bad and no else "false_accept" if bad else "false_reject" if no else "true_accept"] += 1
    return {k: c[k] for k in ("true_reject", "false_accept", "false_reject", "true_accept")}


def _recall(outcomes: list[ClipOutcome], rejected, key) -> dict[str, float]:
    groups: dict[str, list[bool]] = {}
    for o in outcomes:
        if o.defect is not None:
            groups.setdefault(key(o), []).append(bool(rejected(o)))
    return {k: sum(v) / len(v) for k, v in sorted(groups.items())}


def summarise(outcomes: list[ClipOutcome]) -> dict[str, Any]:
    """The JSON of ``unimo gates bench``."""
    skipped = [o for o in outcomes if o.skipped]
    outcomes = [o for o in outcomes if not o.skipped]
    good = [o for o in outcomes if o.defect is None]
    bad = [o for o in outcomes if o.defect is not None]

    def end_to_end(o: ClipOutcome) -> bool:
        return o.first_rejection is not None

    per_gate = {}
    for gate in GATES:
        judged = [o for o in outcomes if gate in o.decisions]
        judged_good = [o for o in judged if o.defect is None]

        def by_gate(o: ClipOutcome, gate: str = gate) -> bool:
            return not o.decisions[gate]["passed"]

        per_gate[gate] = {
            "judged": len(judged),
            "confusion": _confusion(judged, by_gate),
            "recall_by_defect": _recall(judged, by_gate, lambda o: o.defect),
            "false_reject_rate": sum(map(by_gate, judged_good)) / max(1, len(judged_good)),
        }
    caught_where = {
        d: dict(Counter(o.first_rejection or "accepted" for o in bad if o.defect == d)) for d in sorted(DEFECTS)
    }
    return {
        "clips": len(outcomes),
        "skipped": [{"index": o.index, "defect": o.defect, "why": o.skipped} for o in skipped],
        "good": len(good),
        "defective": len(bad),
        "false_accept_rate": sum(not end_to_end(o) for o in bad) / max(1, len(bad)),
        "false_reject_rate": sum(map(end_to_end, good)) / max(1, len(good)),
        "recall_by_family": _recall(outcomes, end_to_end, lambda o: o.family),
        "recall_by_defect": _recall(outcomes, end_to_end, lambda o: o.defect),
        "confusion": _confusion(outcomes, end_to_end),
        "caught_by": caught_where,
        "good_rejected_by": dict(Counter(o.first_rejection for o in good if o.first_rejection)),
        "per_gate": per_gate,
        "seconds_per_clip": sum(o.seconds for o in outcomes) / max(1, len(outcomes)),
        "clips_detail": [dict(asdict(o), first_rejection=o.first_rejection) for o in outcomes],
    }


def table(summary: dict[str, Any]) -> str:
    """The benchmark's table: per defect, its expected gate, the end-to-end recall and where it was caught."""
    lines = [f"{'defect':16s} {'family':8s} {'expected gate':15s} {'recall':>6s}  caught by (first rejection)"]
    for d, recall in summary["recall_by_defect"].items():
        where = ", ".join(f"{g} {n}" for g, n in sorted(summary["caught_by"][d].items(), key=lambda x: -x[1]))
        lines.append(f"{d:16s} {DEFECTS[d].family:8s} {DEFECTS[d].caught_by:15s} {100 * recall:5.1f}%  {where}")
    rejected_good = ", ".join(f"{g} {n}" for g, n in summary["good_rejected_by"].items()) or "none"
    lines += [
        "",
        f"{summary['clips']} clips ({summary['defective']} defective, {summary['good']} good), "
        f"{summary['seconds_per_clip']:.1f} s a clip, {len(summary['skipped'])} skipped (no candidate prompt fits)",
        f"end to end: false accept {100 * summary['false_accept_rate']:.1f}%, false reject "
        f"{100 * summary['false_reject_rate']:.1f}% (good clips rejected by: {rejected_good})",
        "per family: " + ", ".join(f"{f} {100 * r:.0f}%" for f, r in summary["recall_by_family"].items()),
        "",
        f"{'gate':15s} {'judged':>6s} {'false reject':>12s}  recall by defect (where it rejects any)",
    ]
    for gate, g in summary["per_gate"].items():
        caught = ", ".join(f"{d} {100 * r:.0f}%" for d, r in g["recall_by_defect"].items() if r > 0)
        lines.append(f"{gate:15s} {g['judged']:6d} {100 * g['false_reject_rate']:11.1f}%  {caught or '-'}")
    return "\n".join(lines)
