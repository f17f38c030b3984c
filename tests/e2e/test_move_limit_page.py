"""The move limit in headless Chromium: its field built from /api/meta, a tiny limit stops the run, and the
partial result is said in words with the knots it kept, ready to be saved as a program."""

from __future__ import annotations

import httpx
import pytest

from tests.e2e.test_page import base_url, browser  # noqa: F401  (pytest fixtures)
from tests.e2e.test_upload_page import open_page, pages  # noqa: F401  (pages: a fixture)

pytestmark = pytest.mark.browser


def test_a_tiny_move_limit_gives_a_partial_run_said_in_words(base_url, browser, pages):
    problems: list[str] = []
    page = open_page(base_url, browser, problems, pages, viewer=False)
    limit = httpx.get(f"{base_url}/api/meta").json()["ranges"]["path.max_moves"]
    field = page.locator("#max_moves")
    assert field.input_value() == ""  # empty = automatic
    assert (field.get_attribute("min"), field.get_attribute("max")) == (f"{limit['min']:g}", f"{limit['max']:g}")
    field.fill("30")
    page.fill("#speed", "0")
    page.click("#btn-start")
    page.wait_for_selector("#state[data-state='failed']", timeout=90_000)
    page.wait_for_selector("#result-partial:not([hidden])", timeout=30_000)
    sid = page.evaluate("window.contourTeach.current()")
    d = httpx.get(f"{base_url}/api/sessions/{sid}").json()
    assert d["partial"] is True and d["max_moves"] == 30 and 0 < len(d["knots"]) < 36
    words = page.inner_text("#result-partial")
    assert f"{len(d['knots'])} knots kept" in words and "max_moves" in words and "save" in words
    assert "limit of 30 moves" in page.inner_text("#max-moves-used")
    assert page.inner_text("#knot-count") == str(len(d["knots"]))
    save = page.locator("#prog-save-btn")
    page.wait_for_function("!document.querySelector('#prog-save-btn').disabled", timeout=20_000)
    assert "partial" in page.inner_text("#prog-save-for")
    save.click()
    page.wait_for_selector("#prog-message:not([hidden])", timeout=20_000)
    saved = [p for p in httpx.get(f"{base_url}/api/programs").json()["items"] if p["knot_count"] == len(d["knots"])]
    assert saved, "the partial run was saved as a program"
    assert not problems, problems
