"""The committed reference entries still score what docs/training.md and docs/reference_scores.json say.

The evaluation split of the default benchmark is simulated again here (a couple of minutes on two
cores), so a change to the simulator, the ground-truth writer or the scorer that moves a documented
figure fails this test instead of passing silently.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from benchmark.data import ground_truth_for
from benchmark_scripts import load_script

ROOT = Path(__file__).resolve().parents[1]
RECORD = ROOT / "docs" / "reference_scores.json"


reference = load_script("reference_scores")  # the functions that write the record check it here
differences, markdown_table = reference.differences, reference.markdown_table
read_reference, reference_record = reference.read_reference, reference.reference_record


@pytest.fixture(scope="module")
def default_eval_ground_truth(tmp_path_factory):
    pytest.importorskip("sumo", reason="simulating the evaluation split needs eclipse-sumo")
    from benchmark.world.generate import generate_split

    root = generate_split("default", tmp_path_factory.mktemp("default-eval"), "evaluation", seed=0, workers=2)
    return ground_truth_for(root, "eval", cache=False)


def test_every_committed_entry_is_recorded_and_the_docs_show_the_record():
    record = read_reference(RECORD)
    assert sorted(record["entries"]) == sorted(p.name for p in (ROOT / "submissions").glob("*.npz"))
    table = markdown_table(record["entries"], {k: v["label"] for k, v in record["entries"].items()})
    assert table in (ROOT / "docs" / "training.md").read_text(encoding="utf-8")


def test_committed_entries_score_the_recorded_figures(default_eval_ground_truth):
    record = read_reference(RECORD)
    files = {name: ROOT / "submissions" / name for name in record["entries"]}
    found = reference_record(default_eval_ground_truth, files, lambda name, _: record["entries"][name]["label"])
    assert differences(record, json.loads(json.dumps(found))) == []
