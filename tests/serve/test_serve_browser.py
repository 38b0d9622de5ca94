"""The upload form in headless chromium, through to the board (found and skipped as the report's browser test)."""

from __future__ import annotations

import time

import pytest
from conftest_serve import Server, add_team
from test_browser import _driver

PAGE_WAIT_S = 60  # a form post or a link is a navigation: the next page is awaited, not assumed


def _element(driver, element_id: str):
    """The element ``element_id`` of the page the browser is on once it has loaded (waits for the navigation)."""
    from selenium.webdriver.common.by import By
    from selenium.webdriver.support import expected_conditions
    from selenium.webdriver.support.ui import WebDriverWait

    return WebDriverWait(driver, PAGE_WAIT_S).until(expected_conditions.presence_of_element_located((By.ID, element_id)))


@pytest.mark.browser
def test_a_team_uploads_through_the_form_and_finds_itself_on_the_board(challenge):
    from selenium.webdriver.common.by import By

    driver = _driver()  # skips before the server starts when chromium is missing
    token = add_team(challenge, "<b>form team</b>")
    server = Server(challenge).start()
    try:
        driver.get(server.url + "/submit")
        driver.find_element(By.ID, "token").send_keys(token)
        driver.find_element(By.ID, "file").send_keys(str(challenge / "subs" / "s1.npz"))
        driver.find_element(By.ID, "send").click()
        assert "accepted" in _element(driver, "message").text
        _element(driver, "submission-link").click()  # the form's cookie identifies the team
        deadline = time.monotonic() + 180
        while _element(driver, "status").text != "scored" and time.monotonic() < deadline:
            time.sleep(0.5)
            driver.refresh()
        assert driver.find_element(By.ID, "status").text == "scored"
        assert driver.find_element(By.ID, "team").text == "<b>form team</b>"
        driver.get(server.url + "/")
        names = [e.text for e in driver.find_elements(By.CSS_SELECTOR, "table[data-subset=full] td.name")]
        assert names == ["<b>form team</b> / noise 0.6"]
        assert not driver.find_elements(By.CSS_SELECTOR, "td.name b")  # shown as text, never as markup
    finally:
        driver.quit()
        server.stop()
