"""The report in a real browser: headless Debian chromium driven by selenium and chromedriver."""

from __future__ import annotations

import os
import shutil
import tempfile
from pathlib import Path

import pytest

from benchmark.leaderboard import LeaderboardConfig, leaderboard
from benchmark.report.writers import write_report

CHROMIUM = "/usr/bin/chromium"
CHROMEDRIVER = "/usr/bin/chromedriver"
FLAGS = ("--headless", "--no-sandbox", "--disable-gpu", "--disable-quic", "--no-first-run",
         "--disable-background-networking", "--disable-component-update", "--disable-sync",
         "--window-size=1400,2400")


def _find(path: str) -> str | None:
    return path if Path(path).exists() else shutil.which(Path(path).name)


def _driver():
    chromium, chromedriver = _find(CHROMIUM), _find(CHROMEDRIVER)
    missing = [p for p, found in ((CHROMIUM, chromium), (CHROMEDRIVER, chromedriver)) if found is None]
    try:
        from selenium import webdriver
        from selenium.webdriver.chrome.service import Service
    except ImportError:
        missing.append("selenium")
    if missing:
        message = f"browser test needs {', '.join(missing)}"
        if os.environ.get("CI") == "true":
            pytest.fail(message + " (CI=true: not skipped)")
        pytest.skip(message)
    options = webdriver.ChromeOptions()
    options.binary_location = chromium
    for flag in FLAGS:
        options.add_argument(flag)
    options.add_argument(f"--user-data-dir={tempfile.mkdtemp(prefix='chromium-')}")
    options.set_capability("goog:loggingPrefs", {"browser": "ALL"})
    # an explicit driver path: selenium-manager never runs (and never downloads anything)
    return webdriver.Chrome(service=Service(chromedriver), options=options)


@pytest.mark.browser
def test_report_loads_sorts_and_escapes_in_chromium(benchmark_files, tmp_path):
    from selenium.webdriver.common.by import By

    gt_path, folder = benchmark_files({
        "a.npz": (0.1, {"team": "<script>alert(1)</script>", "method": "noise 0.1"}),
        "b.npz": (0.6, {"team": "team b", "method": "noise 0.6"}),
        "c.npz": (2.5, {"team": "team c", "method": "noise 2.5"}),
    })
    board = leaderboard([folder], ground_truth=gt_path, config=LeaderboardConfig(n_resamples=50), cache_dir=None)
    page = write_report(board, tmp_path / "report")["html"]
    driver = _driver()
    try:
        driver.get(page.resolve().as_uri())
        table = driver.find_element(By.CSS_SELECTOR, 'table[data-subset="full"]')

        def entries() -> list[str]:
            return [r.get_attribute("data-entry") for r in table.find_elements(By.CSS_SELECTOR, "tbody tr")]

        assert entries() == ["a.npz", "b.npz", "c.npz"]
        first_name = table.find_element(By.CSS_SELECTOR, "tbody tr td.text").text
        assert first_name == "<script>alert(1)</script> / noise 0.1"  # shown as text, not run
        headers = table.find_elements(By.CSS_SELECTOR, "thead th")
        rank_auc = next(h for h in headers if h.text.startswith("R-AUC cNLL"))
        rank_auc.click()  # ascending: already the order
        assert entries() == ["a.npz", "b.npz", "c.npz"]
        rank_auc.click()  # descending
        assert entries() == ["c.npz", "b.npz", "a.npz"]
        assert rank_auc.get_attribute("aria-sort") == "descending"
        next(h for h in headers if h.text.startswith("entry")).click()
        assert entries() == ["a.npz", "b.npz", "c.npz"]  # "<script>..." < "team b" < "team c"
        images = driver.find_elements(By.TAG_NAME, "img")
        assert images and all(driver.execute_script("return arguments[0].naturalWidth", i) > 0 for i in images)
        driver.save_screenshot(str(tmp_path / "report.png"))
        log = driver.get_log("browser")
        assert not [e for e in log if e["level"] in ("SEVERE", "WARNING")], log
        assert driver.execute_script("return performance.getEntriesByType('resource').length") == 0
    finally:
        driver.quit()
    assert (tmp_path / "report.png").stat().st_size > 10_000
