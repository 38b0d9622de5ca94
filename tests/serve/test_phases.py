"""Phases: a development phase scored on the dev copy's ground truth and a final one on the eval split's,
each with its own board and limits, configured in <challenge>/phases.toml."""

from __future__ import annotations

import dataclasses

import httpx
import numpy as np
from conftest_serve import Server, add_team, bench, make_ground_truth, noisy_submission, upload

PHASES = """
[[phase]]
name = "development"
ground_truth = "../dev_gt.npz"
daily_submissions = 2

[[phase]]
name = "final"
ground_truth = "../gt.npz"
daily_submissions = 5
open = {final_open}
"""


def _dev_copy(root):
    """A development ground truth of other scenes, and a submission made on it."""
    from benchmark.formats import save_ground_truth, save_submission

    gt = make_ground_truth(seed=1)
    gt = dataclasses.replace(gt, scene_id=np.char.add("dev-", gt.scene_id.astype(str)))
    save_ground_truth(gt, root / "dev_gt.npz")
    save_submission(noisy_submission(gt, 0.3, seed=7, metadata={"method": "dev try"}), root / "subs" / "dev.npz")


def test_each_phase_scores_on_its_own_ground_truth_with_its_own_board_and_limits(challenge):
    from benchmark.io import file_sha256

    _dev_copy(challenge)
    (challenge / "challenge" / "phases.toml").write_text(PHASES.format(final_open="true"))
    token = add_team(challenge, "alpha")
    server = Server(challenge).start()
    try:
        dev = upload(server, token, challenge / "subs" / "dev.npz")  # the current phase: the first open one
        final = httpx.post(server.url + "/api/submissions?phase=final", headers={"Authorization": f"Bearer {token}"},
                           files={"file": ("s0.npz", (challenge / "subs" / "s0.npz").read_bytes())}, timeout=60)
        wrong_phase = upload(server, token, challenge / "subs" / "s1.npz")  # eval keys sent to development
        second_dev = upload(server, token, challenge / "subs" / "dev.npz", name="again.npz")
        over = upload(server, token, challenge / "subs" / "dev.npz", name="third.npz")
        unknown = httpx.post(server.url + "/api/submissions?phase=nope", headers={"Authorization": f"Bearer {token}"},
                             files={"file": ("s0.npz", b"x")}, timeout=30)
        server.wait_scored(token, 4)
        boards = {p: httpx.get(server.url + "/api/leaderboard" + q, timeout=30).json()
                  for p, q in (("development", ""), ("final", "?phase=final"))}
        pages = {p: httpx.get(server.url + f"/phases/{p}", timeout=30) for p in ("development", "final", "nope")}
        health = httpx.get(server.url + "/health", timeout=10).json()
    finally:
        server.stop()
    assert (dev.status_code, dev.json()["phase"]) == (202, "development")
    assert (final.status_code, final.json()["phase"]) == (202, "final")
    assert wrong_phase.status_code == 422 and wrong_phase.json()["phase"] == "development"
    assert second_dev.status_code == 202
    assert over.status_code == 429 and "phase 'development'" in over.json()["error"]
    assert unknown.status_code == 404 and "no phase 'nope'" in unknown.json()["error"]
    assert boards["development"]["ground_truth"]["sha256"] == file_sha256(challenge / "dev_gt.npz")
    assert boards["final"]["ground_truth"]["sha256"] == file_sha256(challenge / "gt.npz")
    assert [e["name"] for e in boards["development"]["entries"]] == ["alpha / dev try"]
    assert [e["name"] for e in boards["final"]["entries"]] == ["alpha / noise 0.1"]
    assert "alpha / dev try" in pages["development"].text and "alpha / noise 0.1" in pages["final"].text
    assert 'href="/phases/final"' in pages["development"].text and pages["nope"].status_code == 404
    assert [(p["name"], p["current"]) for p in health["phases"]] == [("development", True), ("final", False)]


def test_a_closed_phase_takes_no_submission_and_keeps_its_board(challenge):
    _dev_copy(challenge)
    phases = challenge / "challenge" / "phases.toml"
    phases.write_text(PHASES.format(final_open="true"))
    token = add_team(challenge, "alpha")
    server = Server(challenge).start()
    try:
        assert httpx.post(server.url + "/api/submissions?phase=final", headers={"Authorization": f"Bearer {token}"},
                          files={"file": ("s0.npz", (challenge / "subs" / "s0.npz").read_bytes())},
                          timeout=60).status_code == 202
        server.wait_scored(token, 1)
    finally:
        server.stop()
    phases.write_text(PHASES.format(final_open="false"))
    server = Server(challenge).start()
    try:
        closed = httpx.post(server.url + "/api/submissions?phase=final", headers={"Authorization": f"Bearer {token}"},
                            files={"file": ("s2.npz", (challenge / "subs" / "s2.npz").read_bytes())}, timeout=60)
        board = httpx.get(server.url + "/phases/final", timeout=30).text
    finally:
        server.stop()
    assert closed.status_code == 403 and "phase 'final' is closed" in closed.json()["error"]
    assert "This phase is closed" in board and "alpha / noise 0.1" in board


def test_a_bad_phases_file_is_one_clear_line(challenge):
    phases = challenge / "challenge" / "phases.toml"
    cases = {"[[phase]]\nname = 'Final Phase'\nground_truth = 'gt.npz'\n": "name must be",
             "[[phase]]\nname = 'final'\n": "ground_truth must be a file path",
             "[[phase]]\nname = 'a'\nground_truth = 'x.npz'\n[[phase]]\nname = 'a'\nground_truth = 'x.npz'\n":
                 "names phase 'a' more than once",
             "[[phase]]\nname = 'a'\nground_truth = 'x.npz'\ndaily = 3\n": "unknown keys ['daily']",
             "[[phase]\n": "not valid TOML",
             "[[phase]]\nname = 'a'\nground_truth = 'missing.npz'\n": "missing.npz of phase 'a' does not exist"}
    for text, expected in cases.items():
        phases.write_text(text)
        out = bench("serve", str(challenge / "challenge"), "--port", "1", cwd=challenge)
        lines = out.stderr.strip().splitlines()
        assert out.returncode == 2 and len(lines) == 1 and expected in lines[0], (text, out.stderr)
        assert "Traceback" not in out.stderr
    both = bench("serve", str(challenge / "challenge"), "-g", str(challenge / "gt.npz"), cwd=challenge)
    assert both.returncode == 2 and "not both" in both.stderr
