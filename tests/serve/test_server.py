"""The server as a team and an attacker see it: over HTTP, against ``bench serve`` running on 127.0.0.1."""

from __future__ import annotations

import base64
import html
import io
import json
import re
import zipfile

import httpx
import numpy as np
from conftest_serve import Server, add_team, auth, bench, upload

from benchmark.leaderboard.columns import COLUMNS
from benchmark.report.display import SUBSET_LABELS


def _stored_files(root):
    state = root / "challenge" / "server"
    files = [p for p in (state / "files").rglob("*") if p.is_file()] if (state / "files").is_dir() else []
    tmp = list((state / "tmp").iterdir()) if (state / "tmp").is_dir() else []
    return files, tmp


def _cells(record):
    """sha256 -> subset -> column -> (value, low, high), and the ranked order of each subset's table."""
    sha = {e["entry_id"]: e["sha256"] for e in record["entries"]}
    cells = {}
    for subset, table in record["tables"].items():
        for row in table["rows"]:
            cells.setdefault(sha[row["entry_id"]], {})[subset] = (row["rank"], row["cells"], row["versus_leader"])
    return cells


def test_teams_submit_and_the_board_is_bench_leaderboards(challenge):
    tokens = {name: add_team(challenge, name, cli=True) for name in ("alpha", "beta")}
    server = Server(challenge, "--workers", "2").start()
    try:
        answers = [upload(server, tokens["alpha"], challenge / "subs" / "s0.npz"),
                   upload(server, tokens["alpha"], challenge / "subs" / "s2.npz"),
                   upload(server, tokens["beta"], challenge / "subs" / "s1.npz")]
        assert [a.status_code for a in answers] == [202, 202, 202], [a.text for a in answers]
        assert all(a.json()["status"] == "queued" for a in answers)
        server.wait_scored(tokens["alpha"], 2)
        server.wait_scored(tokens["beta"], 1)
        record = httpx.get(server.url + "/api/leaderboard", timeout=30).json()
        page = httpx.get(server.url + "/", timeout=30)
        health = httpx.get(server.url + "/health", timeout=10).json()
    finally:
        server.stop()
    assert [e["entry_id"] for e in record["entries"]] == ["alpha", "beta"]  # alpha's best is s0 (noise 0.1)
    assert health["submissions"] == {"scored": 3} and health["workers"] == 2
    assert page.status_code == 200 and "alpha / noise 0.1" in page.text and "noise 2.5" not in page.text
    best = challenge / "best"
    best.mkdir()
    for name in ("s0.npz", "s1.npz"):
        (best / name).write_bytes((challenge / "subs" / name).read_bytes())
    out = bench("leaderboard", str(best), "-g", str(challenge / "gt.npz"), "--n-resamples", "50", "--out",
                str(challenge / "lb"), "--cache-dir", str(challenge / "challenge" / "server" / "cache"), cwd=challenge)
    assert out.returncode == 0, out.stderr
    local = json.loads((challenge / "lb" / "leaderboard.json").read_text())
    assert _cells(record) == _cells(local)
    assert record["ground_truth"]["sha256"] == local["ground_truth"]["sha256"]


def test_no_valid_token_no_upload_and_nothing_stored(challenge):
    token = add_team(challenge, "alpha")
    revoked = add_team(challenge, "gone")
    revoke = bench("serve", "admin", "revoke", str(challenge / "challenge"), "gone", cwd=challenge)
    assert revoke.returncode == 0 and "revoked" in revoke.stdout, revoke.stderr
    server = Server(challenge).start()
    sub = challenge / "subs" / "s0.npz"
    try:
        missing = upload(server, None, sub)
        wrong = upload(server, token[:-3] + "xyz", sub)
        garbage = upload(server, "not-a-token", sub)
        gone = upload(server, revoked, sub)
        form = httpx.post(server.url + "/submit", data={"token": "1.wrong"}, timeout=30,
                          files={"file": ("s0.npz", sub.read_bytes())})
        listing = httpx.get(server.url + "/api/submissions", headers=auth(token), timeout=10).json()
    finally:
        server.stop()
    assert [r.status_code for r in (missing, wrong, garbage, gone, form)] == [401, 401, 401, 403, 401]
    assert "revoked" in gone.json()["error"]
    assert listing["submissions"] == []
    assert _stored_files(challenge) == ([], [])


def _huge_declared(path):
    """A small .npz whose trajectories header declares a billion-request array."""
    buffer = io.BytesIO()
    np.lib.format.write_array_header_2_0(buffer, {"descr": "<f4", "fortran_order": False,
                                                  "shape": (10**9, 25, 25, 2)})
    with zipfile.ZipFile(path, "w") as archive:
        archive.writestr("trajectories.npy", buffer.getvalue() + bytes(64))
        for name in ("scene_id", "track_id", "weights", "uncertainty"):
            member = io.BytesIO()
            np.save(member, np.zeros(3, dtype="<U4" if name == "scene_id" else np.float32))
            archive.writestr(f"{name}.npy", member.getvalue())


def test_bad_files_are_rejected_at_once_with_every_reason_and_not_kept(challenge):
    from benchmark.formats import shifts_pb2

    token = add_team(challenge, "alpha")
    good = (challenge / "subs" / "s0.npz").read_bytes()
    bad = challenge / "bad"
    bad.mkdir()
    (bad / "empty.npz").write_bytes(b"")
    (bad / "truncated.npz").write_bytes(good[: len(good) // 2])
    (bad / "scene.pb").write_bytes(shifts_pb2.Scene(id="x" * 40).SerializeToString())
    _huge_declared(bad / "huge.npz")
    server = Server(challenge).start()
    try:
        answers = {p.name: upload(server, token, p) for p in sorted(bad.iterdir())}
        traversal = upload(server, token, challenge / "subs" / "s1.npz", name="../../../etc/s1.npz")
        wrong_type = upload(server, token, challenge / "subs" / "s1.npz", name="s1.exe")
        rows = server.wait_scored(token, 1)
    finally:
        server.stop()
    for name, answer in answers.items():
        body = answer.json()
        assert answer.status_code == 422 and body["status"] == "rejected", (name, answer.text)
        assert body["reasons"] and name in body["reasons"][0], (name, body)
        assert not any(str(challenge) in r for r in body["reasons"]), body  # the server's paths never shown
    assert any("declares" in r for r in answers["huge.npz"].json()["reasons"])
    assert "empty" in answers["empty.npz"].json()["reasons"][0]
    assert traversal.status_code == 202 and wrong_type.status_code == 415
    assert [r["file_name"] for r in rows if r["status"] != "rejected"] == ["s1.npz"]
    files, tmp = _stored_files(challenge)
    assert [f.name for f in files] == [f"{traversal.json()['sha256']}.npz"] and tmp == []


def test_an_oversized_body_is_refused_while_it_is_read(challenge):
    token = add_team(challenge, "alpha")
    server = Server(challenge, "--max-upload-mb", "0.05").start()
    try:
        declared = upload(server, token, challenge / "subs" / "s0.npz")  # 210 kB, its length given

        def chunks():
            body = (b"--b\r\nContent-Disposition: form-data; name=\"file\"; filename=\"s.npz\"\r\n\r\n"
                    + bytes(300_000) + b"\r\n--b--\r\n")
            for i in range(0, len(body), 16_384):
                yield body[i:i + 16_384]

        streamed = httpx.post(server.url + "/api/submissions", content=chunks(), timeout=30,
                              headers={**auth(token), "Content-Type": "multipart/form-data; boundary=b"})
    finally:
        server.stop()
    assert declared.status_code == 413 and "larger than" in declared.json()["error"]
    assert streamed.status_code == 413
    assert _stored_files(challenge) == ([], [])


def test_names_and_metadata_are_escaped_everywhere(challenge):
    from benchmark.formats import load_submission, save_submission
    import dataclasses

    script = "<script>alert(1)</script>"
    token = add_team(challenge, script)
    sub = load_submission(challenge / "subs" / "s0.npz")
    save_submission(dataclasses.replace(sub, metadata={"method": script, "team": script}), challenge / "x.npz")
    server = Server(challenge).start()
    try:
        sent = upload(server, token, challenge / "x.npz", name=f"{script}.npz")
        server.wait_scored(token, 1)
        pages = [httpx.get(server.url + "/", timeout=30),
                 httpx.get(server.url + sent.json()["url"], headers=auth(token), timeout=30)]
    finally:
        server.stop()
    for page in pages:
        assert page.status_code == 200 and script not in page.text
        assert "&lt;script&gt;alert(1)&lt;/script&gt;" in page.text
        assert "default-src 'none'" in page.headers["content-security-policy"]


def test_a_team_sees_only_its_own_submissions_and_the_daily_limit_answers_429(challenge):
    alpha, beta = add_team(challenge, "alpha"), add_team(challenge, "beta")
    server = Server(challenge, "--daily-submissions", "2").start()
    try:
        first = upload(server, alpha, challenge / "subs" / "s0.npz").json()
        assert upload(server, alpha, challenge / "subs" / "s1.npz").status_code == 202
        third = upload(server, alpha, challenge / "subs" / "s2.npz")
        theirs = [httpx.get(server.url + path, headers=auth(beta), timeout=10)
                  for path in (first["url"], f"/api/submissions/{first['id']}")]
        anonymous = httpx.get(server.url + first["url"], timeout=10)
        own = httpx.get(server.url + f"/api/submissions/{first['id']}", headers=auth(alpha), timeout=10)
        beta_list = httpx.get(server.url + "/api/submissions", headers=auth(beta), timeout=10).json()
        probes = [httpx.get(server.url + p, timeout=10).status_code
                  for p in ("/gt.npz", "/challenge/server/serve.sqlite", "/server/files", "/../gt.npz", "/static")]
    finally:
        server.stop()
    assert third.status_code == 429 and "resets at" in third.json()["error"]
    assert int(third.headers["retry-after"]) > 0
    assert [t.status_code for t in theirs] == [404, 404] and anonymous.status_code == 401
    assert own.status_code == 200 and own.json()["file_name"] == "s0.npz"
    assert beta_list["submissions"] == []
    assert set(probes) == {404}


def test_a_team_selects_which_scored_submission_the_board_shows(challenge):
    alpha, beta = add_team(challenge, "alpha"), add_team(challenge, "beta")
    server = Server(challenge).start()
    try:
        best, worse = (upload(server, alpha, challenge / "subs" / name).json() for name in ("s0.npz", "s2.npz"))
        theirs = upload(server, beta, challenge / "subs" / "s1.npz").json()
        rejected = upload(server, alpha, _empty(challenge)).json()
        server.wait_scored(alpha, 3)
        server.wait_scored(beta, 1)

        def shown():
            record = httpx.get(server.url + "/api/leaderboard", timeout=30).json()
            return {e["entry_id"]: e["name"] for e in record["entries"]}

        by_default = shown()
        select = httpx.post(server.url + f"/api/submissions/{worse['id']}/select", headers=auth(alpha), timeout=10)
        selected = shown()
        page = httpx.get(server.url + worse["url"], headers=auth(alpha), timeout=30).text
        refused = [httpx.post(server.url + f"/api/submissions/{i}/select", headers=auth(alpha), timeout=10)
                   for i in (theirs["id"], rejected["id"])]
        anonymous = httpx.post(server.url + f"/api/submissions/{best['id']}/select", timeout=10)
        listing = httpx.get(server.url + "/api/submissions", headers=auth(alpha), timeout=10).json()
        cookies = {"bench_token": alpha}
        form = httpx.post(server.url + f"/submissions/{worse['id']}/select", data={"show": "best"}, cookies=cookies,
                          timeout=10)
        after_form = shown()
    finally:
        server.stop()
    assert by_default == {"alpha": "alpha / noise 0.1", "beta": "beta / noise 0.6"}
    assert select.status_code == 200 and select.json()["selected"] == {"main": worse["id"]}
    assert selected == {"alpha": "alpha / noise 2.5", "beta": "beta / noise 0.6"}
    assert 'id="show-best"' in page and "shown on the board (selected)" in page
    plots = re.findall(r'<img class="retention" src="data:image/png;base64,([^"]+)" alt="([^"]+)"', page)
    assert [alt for _, alt in plots] == ["cNLL retention, " + label for label in SUBSET_LABELS.values()]
    assert all(base64.b64decode(data).startswith(b"\x89PNG") for data, _ in plots)
    assert all(page.count(f"<th>{html.escape(c.label)}</th>") == len(SUBSET_LABELS) for c in COLUMNS)  # every metric
    assert [r.status_code for r in refused] == [404, 409] and "only a scored submission" in refused[1].json()["error"]
    assert anonymous.status_code == 401
    assert listing["selected"] == {"main": worse["id"]}  # per phase
    assert [r["selected"] for r in listing["submissions"]].count(True) == 1
    assert form.status_code == 303 and after_form == by_default


def _empty(root):
    (root / "empty.npz").write_bytes(b"")
    return root / "empty.npz"
