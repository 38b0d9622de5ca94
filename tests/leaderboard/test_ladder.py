"""The shift-severity ladder: reading ladder.json, scoring every entry on every level, the report section."""

from __future__ import annotations

import json
import os
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from lb_constructed import make_ground_truth, noisy_submission

from benchmark.data import write_dataset_split
from benchmark.data.ground_truth import ground_truth_for
from synthetic_scenes import random_scene
from benchmark.errors import BenchmarkError, InvalidInputError
from benchmark.formats import save_submission
from benchmark.leaderboard import LeaderboardConfig
from benchmark.leaderboard.columns import HEADLINE_COLUMNS
from benchmark.leaderboard.ladder import score_ladder
from benchmark.world.ladder import read_ladder
from benchmark.report.ladder import ladder_figure, ladder_section, ladder_table, render_ladder_csv, render_ladder_json

ROOT = Path(__file__).resolve().parents[2]
LEVELS = [(0, "none", "Moscow districts at other times"), (1, "mild", "new districts, same city"),
          (2, "severe", "another city at night")]
NOISE_M = {"good": 0.3, "poor": 0.8}  # base noise of each entry; level L multiplies it by 1 + 2 L


def write_ladder(root: Path, levels=LEVELS, scenes: bool = False) -> list[str]:
    """``root/ladder/ladder.json`` and a folder per level (empty, or with scenes); returns the folders."""
    folders = [f"{level}-{name}" for level, name, _ in levels]
    doc = {"schema_version": 1, "levels": [{"level": level, "name": name, "folder": folder, "description": text}
                                           for (level, name, text), folder in zip(levels, folders, strict=True)]}
    for i, folder in enumerate(folders):
        if scenes:
            rng = np.random.default_rng(i)
            write_dataset_split(root / "ladder" / folder, "evaluation",
                                [random_scene(rng, f"l{i}-s{j}", n_vehicles=3, n_pedestrians=0, n_lanes=3,
                                              n_crosswalks=0, n_roads=1) for j in range(8)])
        else:
            (root / "ladder" / folder).mkdir(parents=True)
    (root / "ladder" / "ladder.json").write_text(json.dumps(doc))
    return folders


def write_submissions(folder: Path, truths: dict, noise_m: dict[str, float] = NOISE_M) -> None:
    """One submission per entry and level, noisier on each more severe level."""
    for level, (level_folder, gt) in enumerate(truths.items()):
        (folder / level_folder).mkdir(parents=True, exist_ok=True)
        for j, (entry, noise) in enumerate(noise_m.items()):
            save_submission(noisy_submission(gt, noise * (1 + 2 * level), seed=10 * level + j,
                                             metadata={"team": entry.upper()}), folder / level_folder / f"{entry}.npz")


@pytest.fixture
def ladder_files(tmp_path: Path):
    """A three-level ladder without scenes, its ground truths and the submissions of two entries."""
    folders = write_ladder(tmp_path / "dataset")
    truths = {folder: make_ground_truth(seed=i) for i, folder in enumerate(folders)}
    write_submissions(tmp_path / "ladder-submissions", truths)
    return read_ladder(tmp_path / "dataset"), tmp_path / "ladder-submissions", truths


@pytest.fixture
def scored(ladder_files):
    ladder, submissions, truths = ladder_files
    return score_ladder(ladder, submissions, config=LeaderboardConfig(n_resamples=40, seed=1), ground_truths=truths,
                        cache_dir=None)


def test_read_ladder_sorts_levels_and_resolves_folders(tmp_path):
    write_ladder(tmp_path, levels=[LEVELS[2], LEVELS[0], LEVELS[1]])
    ladder = read_ladder(tmp_path)
    assert [lv.level for lv in ladder.levels] == [0, 1, 2]
    assert ladder.levels[2].path == tmp_path / "ladder" / "2-severe" and ladder.levels[2].name == "severe"
    assert read_ladder(tmp_path / "ladder") == ladder  # the ladder folder itself is accepted too


def test_every_metric_grows_with_severity_for_every_entry(scored):
    assert [e.entry_id for e in scored.entries] == ["good", "poor"]  # the leaderboard's order on level 0
    assert [e.name for e in scored.entries] == ["GOOD", "POOR"]
    for column in HEADLINE_COLUMNS:
        table = ladder_table(scored, column.key)
        assert list(table.columns) == [0, 1, 2] and list(table.index) == ["good", "poor"]
        assert (np.diff(table.to_numpy(), axis=1) > 0).all(), (column.key, table)
        assert (table.loc["good"] < table.loc["poor"]).all(), column.key


def test_intervals_hold_the_estimate_and_are_recorded_with_the_seed(scored):
    for score in scored.scores:
        assert score.n == 320 and score.n_scenes == 80
        for key, cell in score.cells.items():
            assert cell.low < cell.value < cell.high, (score.entry_id, score.level, key, cell)
    doc = json.loads(render_ladder_json(scored))
    assert doc["schema_version"] == 1 and doc["config"]["seed"] == 1 and doc["config"]["n_resamples"] == 40
    assert [lv["name"] for lv in doc["levels"]] == ["none", "mild", "severe"]
    assert len(doc["scores"]) == 6 and doc["scores"][0]["cells"]["min_ade"]["low"] > 0


def test_same_seed_same_intervals(ladder_files, scored):
    ladder, submissions, truths = ladder_files
    again = score_ladder(ladder, submissions, config=LeaderboardConfig(n_resamples=40, seed=1), ground_truths=truths,
                        cache_dir=None)
    assert [s.cells for s in again.scores] == [s.cells for s in scored.scores]


def test_bad_ladder_json_lists_every_problem_at_once(tmp_path):
    (tmp_path / "ladder" / "0-none").mkdir(parents=True)
    levels = [{"level": 0, "name": "none", "folder": "0-none", "description": "d"},
              {"level": 0, "name": "again", "folder": "0-none", "description": "d"},
              {"level": 1, "name": "mild", "description": "d"},
              {"level": "2", "name": "severe", "folder": "2-severe", "description": "d"},
              {"level": 3, "name": "up", "folder": "../up", "description": "d"}]
    (tmp_path / "ladder" / "ladder.json").write_text(json.dumps({"schema_version": 2, "levels": levels}))
    with pytest.raises(InvalidInputError) as caught:
        read_ladder(tmp_path)
    first, *lines = str(caught.value).splitlines()
    assert first.endswith("ladder.json: 7 problem(s) (schema_version: 1, missing_key: 1, bad_type: 1, "
                          "missing_folder: 1, bad_folder: 1, duplicate_level: 1, duplicate_folder: 1)")
    expected = ["schema_version must be 1; got 2", "levels[2] lacks key(s) 'folder'",
                "levels[3].level must be int; got '2'",
                f"levels[3]: level folder {tmp_path / 'ladder' / '2-severe'} does not exist",
                "levels[4].folder must be a folder name", "level 0 appears 2 times", "folder '0-none' appears 2 times"]
    assert len(lines) == len(expected)  # one line per problem
    for line, text in zip(lines, expected, strict=True):
        assert text in line


@pytest.mark.parametrize(("content", "match"), [
    (None, "no shift-severity ladder in .*: .*ladder.json does not exist"),
    ("{levels: []", "ladder.json is not valid JSON: Expecting property name enclosed in double quotes at line 1, "
                    "column 2"),
    ("[1, 2]", "must hold a JSON object with schema_version and levels; got list"),
])
def test_unreadable_ladder_is_one_line(tmp_path, content, match):
    if content is not None:
        (tmp_path / "ladder").mkdir()
        (tmp_path / "ladder" / "ladder.json").write_text(content)
    with pytest.raises(BenchmarkError, match=match) as caught:
        read_ladder(tmp_path)
    assert "\n" not in str(caught.value)


def test_missing_entry_level_files_are_each_named(ladder_files):
    ladder, submissions, truths = ladder_files
    (submissions / "1-mild" / "good.npz").unlink()
    (submissions / "2-severe" / "poor.npz").unlink()
    (submissions / "3-extra").mkdir()
    with pytest.raises(InvalidInputError) as caught:
        score_ladder(ladder, submissions, config=LeaderboardConfig(n_resamples=10), ground_truths=truths,
                     cache_dir=None)
    lines = str(caught.value).splitlines()
    assert len(lines) == 4 and "3 problem(s)" in lines[0]
    assert any(f"entry 'good' has no submission on level 1 ('mild'): expected {submissions / '1-mild' / 'good'}.npz"
               in line for line in lines)
    assert any("entry 'poor' has no submission on level 2 ('severe')" in line for line in lines)
    assert any(f"{submissions / '3-extra'} is not a level folder" in line for line in lines)


def test_a_submission_for_another_level_is_reported_with_its_file(ladder_files):
    ladder, submissions, truths = ladder_files
    wrong = noisy_submission(truths["2-severe"], 0.3, seed=0)
    save_submission(replace(wrong, scene_id=np.char.add("x-", wrong.scene_id)), submissions / "2-severe" / "good.npz")
    with pytest.raises(InvalidInputError, match=r"2-severe/good\.npz: .*") as caught:
        score_ladder(ladder, submissions, config=LeaderboardConfig(n_resamples=10), ground_truths=truths,
                     cache_dir=None)
    assert "poor.npz" not in str(caught.value)


def test_figure_and_section_show_every_level_and_entry(scored):
    png = ladder_figure(scored, "r_auc_cnll")
    assert png.startswith(b"\x89PNG") and len(png) > 5000
    section = ladder_section(scored)
    assert section.startswith('<h2 id="ladder">Shift-severity ladder</h2>')
    assert section.count("data:image/png;base64,") == len(HEADLINE_COLUMNS)
    assert "another city at night" in section and section.count('<tr data-entry="good">') == len(HEADLINE_COLUMNS)
    rows = render_ladder_csv(scored).splitlines()
    assert len(rows) == 1 + 6 and rows[0].startswith("entry_id,name,level,level_name,folder,n_requests")


def bench(*args: str, cwd: Path) -> subprocess.CompletedProcess:
    env = {**os.environ, "COLUMNS": "320", "PYTHONPATH": os.pathsep.join([str(ROOT), os.environ.get("PYTHONPATH", "")])}
    return subprocess.run([sys.executable, "-m", "benchmark", *args], cwd=cwd, env=env, capture_output=True,
                          text=True, timeout=300)


def test_report_with_ladder_from_scenes(benchmark_files, tmp_path):
    gt_path, folder = benchmark_files({"a.npz": (0.2, {}), "b.npz": (1.0, {})})
    dataset = tmp_path / "world"
    folders = write_ladder(dataset, levels=LEVELS[:2], scenes=True)
    truths = {f: ground_truth_for(dataset / "ladder" / f, "evaluation", workers=1) for f in folders}
    write_submissions(tmp_path / "ladder-subs", truths)
    common = ("report", str(folder), "-g", str(gt_path), "--n-resamples", "20", "--no-cache")
    out = bench(*common, "--out", str(tmp_path / "rep"), "--ladder", str(dataset), "--ladder-submissions",
                str(tmp_path / "ladder-subs"), cwd=tmp_path)
    assert out.returncode == 0, out.stderr
    page = (tmp_path / "rep" / "index.html").read_text()
    assert '<h2 id="ladder">Shift-severity ladder</h2>' in page and 'alt="R-AUC cNLL by shift severity"' in page
    assert "new districts, same city" in page
    written = json.loads((tmp_path / "rep" / "ladder.json").read_text())
    assert [s["n"] for s in written["scores"]] == [t.n for t in truths.values()] * 2
    assert (tmp_path / "rep" / "ladder.csv").is_file()

    (dataset / "ladder" / "ladder.json").write_text('{"schema_version": 1, "levels": [}')
    bad = bench(*common, "--out", str(tmp_path / "bad"), "--ladder", str(dataset), "--ladder-submissions",
                str(tmp_path / "ladder-subs"), cwd=tmp_path)
    assert bad.returncode == 2
    assert bad.stderr.strip() == (f"error: {dataset / 'ladder' / 'ladder.json'} is not valid JSON: Expecting value at "
                                  "line 1, column 34")  # one line, no traceback
    assert not (tmp_path / "bad").exists()  # nothing written

    alone = bench(*common, "--out", str(tmp_path / "bad"), "--ladder", str(dataset), cwd=tmp_path)
    assert alone.returncode == 2 and alone.stderr.strip().startswith("error: --ladder needs --ladder-submissions too")


def test_report_without_ladder_is_unchanged(benchmark_files, scored):
    from benchmark.leaderboard import LeaderboardConfig, leaderboard
    from benchmark.report.html import render_html

    gt_path, folder = benchmark_files({"a.npz": (0.2, {})})
    board = leaderboard([folder], ground_truth=gt_path, config=LeaderboardConfig(n_resamples=20), cache_dir=None)
    plain, with_ladder = render_html(board), render_html(board, ladder=scored)
    assert "Shift-severity ladder" not in plain and "Shift-severity ladder" in with_ladder
    assert with_ladder.replace(ladder_section(scored) + "\n", "") == plain
