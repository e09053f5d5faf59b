"""The gate benchmark: a labelled corpus of every defect and good clips, each judged by every real gate.

- the corpus has the asked number of clips of each defect and good ones, each defect on a prompt it applies to;
- a clip is filmed with its defect and judged by every gate, whatever the gates before it said;
- the figures count what the gates decided: false accepts are defective clips no gate rejected.
"""

from __future__ import annotations

from dataclasses import replace

import pytest

from pipeline.alignment.gate import AlignmentSettings
from pipeline.alignment.weights import DEFAULT_RECOGNISER
from pipeline.extraction.extract import ExtractionSettings
from pipeline.extraction.fitting import FitSettings
from pipeline.extraction.weights import DEFAULT_CHECKPOINT
from pipeline.gates.bench.corpus import CorpusClip, composition, plan_corpus
from pipeline.gates.bench.report import summarise, table
from pipeline.gates.bench.run import GATES, BenchStages, GateBench
from pipeline.gates.geometric import Plausibility
from pipeline.gates.screening import ScreeningSettings
from pipeline.gates.thresholds import GateThresholds
from pipeline.generation.defects import DEFECTS, PROMPT_DEFECTS, defect_rng, defective_program
from pipeline.generation.settings import GenerationSettings
from pipeline.prompts.proposal import parse_prompt


def test_the_corpus_has_every_defect_as_often_and_each_on_a_prompt_it_applies_to():
    assert composition(340) == (15, 85)  # ≥ 15 clips of each of the 17 defects, three quarters defective
    clips = plan_corpus(per_defect=2, good=3, seed=5)
    assert sorted(c.defect or "" for c in clips) == sorted(["", "", ""] + [d for d in DEFECTS for _ in range(2)])
    assert [c.index for c in clips] == list(range(len(clips))) and len({c.seed for c in clips}) == len(clips)
    for c in clips:
        if c.defect in PROMPT_DEFECTS:
            assert all(defective_program(c.defect, p.program(), defect_rng(c.seed)) for p in c.candidates)
    assert plan_corpus(per_defect=2, good=3, seed=5) == clips  # same seed, same corpus


@pytest.fixture(scope="module")
def judged(go2):
    """Three clips judged as a quick batch would judge them: a good one, a flickering one, a hovering one."""
    stages = BenchStages(
        generating=GenerationSettings(resolution_scale=0.5),
        screening=ScreeningSettings(),
        extracting=ExtractionSettings(fit=FitSettings(iterations=12, contact_iterations=8)),  # the quick preset's
        geometric_gate=Plausibility(),
        alignment_gate=AlignmentSettings(),
        gates=GateThresholds(),
    )
    bench = GateBench(go2, stages, DEFAULT_CHECKPOINT, DEFAULT_RECOGNISER)
    prompt = parse_prompt("nod twice")
    defects = [None, "flicker", "hovering"]
    return [bench.run(CorpusClip(i, 10 + i, (prompt,), defect)) for i, defect in enumerate(defects)]


def test_every_gate_judges_every_clip_and_the_defects_are_caught_where_they_should_be(judged):
    good, flicker, hovering = judged
    for outcome in judged:
        assert set(outcome.decisions) == set(GATES) - {"generating"}, outcome.decisions
    assert good.first_rejection is None, good.decisions
    assert not flicker.decisions["screening"]["passed"]
    assert not hovering.decisions["tracking"]["passed"]
    assert "does not fall freely" in hovering.decisions["tracking"]["reason"]
    assert hovering.decisions["tracking"]["scores"]["flight_s"] > 0.5  # the scores it was decided on, for calibration


def test_the_figures_count_the_gates_decisions(judged):
    summary = summarise(judged)
    assert (summary["clips"], summary["good"], summary["defective"]) == (3, 1, 2)
    assert summary["false_reject_rate"] == 0.0 and summary["false_accept_rate"] == 0.0
    assert summary["per_gate"]["screening"]["recall_by_defect"]["flicker"] == 1.0
    assert summary["caught_by"]["hovering"] == {judged[2].first_rejection: 1}
    missed = replace(judged[1], decisions={g: {"passed": True, "reason": ""} for g in judged[1].decisions})
    assert summarise([judged[0], missed])["false_accept_rate"] == 1.0
    assert "flicker" in table(summary) and "false accept 0.0%" in table(summary)
