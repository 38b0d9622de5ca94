"""The shift-severity ladder: levels in order, fresh runs, added to a finished folder without touching it."""

from __future__ import annotations

import json
import shutil
from pathlib import Path

import pytest

from benchmark.world.generate import plan_runs
from benchmark.world.ladder import FRESH_DISTRICTS, LEVELS
from benchmark.world.presets import SPLITS, preset


def test_ladder_plan_is_fresh_and_ordered():
    p = preset("default")
    canonical = plan_runs(p, 0)
    ladder = [s for s in plan_runs(p, 0, ladder=True) if s.split not in SPLITS]
    assert {s.split for s in ladder} == {lv.split for lv in LEVELS}
    assert not {s.seed for s in ladder} & {s.seed for s in canonical}
    assert [lv.level for lv in LEVELS] == sorted(lv.level for lv in LEVELS) == list(range(len(LEVELS)))
    for s in ladder:
        lv = next(lv for lv in LEVELS if lv.split == s.split)
        if lv.moscow_districts:  # training districts at other times
            assert s.track == "Moscow" and s.district < p.moscow_districts
        else:  # districts no canonical split has
            assert s.district >= FRESH_DISTRICTS
    severe = next(lv for lv in LEVELS if lv.name == "severe")
    assert severe.cities == ("TelAviv-severe",)


@pytest.mark.slow
def test_ladder_is_added_to_a_finished_folder(tiny_root: Path, tmp_path: Path):
    pytest.importorskip("sumo", reason="the simulated benchmark needs eclipse-sumo")
    from benchmark.data.ground_truth import ground_truth_for
    from benchmark.formats import shifts_pb2 as pb
    from benchmark.world.generate import generate

    root = tmp_path / "bench"
    shutil.copytree(tiny_root, root)
    from benchmark.world.generate import LOCK_FILE

    before = {f: f.read_bytes() for f in sorted(root.rglob("*"))
              if f.is_file() and f.name not in ("manifest.json", LOCK_FILE)}
    generate("tiny", root, seed=0, workers=2, ladder=True)
    for f, data in before.items():
        assert f.read_bytes() == data, f
    listed = json.loads((root / "ladder" / "ladder.json").read_text())
    assert [lv["folder"] for lv in listed["levels"]] == [lv.folder for lv in LEVELS]
    manifest = json.loads((root / "manifest.json").read_text())
    for lv in LEVELS:
        level_root = root / "ladder" / lv.folder
        gt = ground_truth_for(level_root, "evaluation")
        assert gt.n == manifest["ladder"]["levels"][lv.folder]["requests"] > 0
    tracks = {pb.Track.Name(pb.Scene.FromString(f.read_bytes()).scene_tags.track)
              for f in (root / "ladder" / "3-severe").glob("evaluation_pb/*/*.pb")}
    assert tracks == {"TelAviv"}
    # asking again is a no-op
    stamp = (root / "manifest.json").stat().st_mtime_ns
    generate("tiny", root, seed=0, workers=2, ladder=True)
    assert (root / "manifest.json").stat().st_mtime_ns == stamp
