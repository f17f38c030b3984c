"""The studies panel in headless Chromium: start a study, watch it to the end, the heatmap drawn, a run opened in the viewer."""

from __future__ import annotations


import pytest

from tests.e2e.test_page import _image_stats, base_url, browser  # noqa: F401 (fixtures: a real uvicorn, Chromium)

pytestmark = pytest.mark.browser


def test_a_study_watched_to_the_end_with_its_heatmap(base_url, browser, tmp_path):  # noqa: F811
    page = browser.new_page(bypass_csp=True, viewport={"width": 1400, "height": 1600})
    problems: list[str] = []
    page.on("pageerror", lambda e: problems.append(f"page error: {e}"))
    page.on("response", lambda r: problems.append(f"{r.status} {r.url}") if r.status >= 400 else None)
    # The 3D view is test_page's to check; here it would only compete for the CPU (swiftshader WebGL in
    # the page's own renderer), so its iframe loads nothing. Opening a run is checked through the page's state.
    page.route("**/viser/**", lambda route: route.abort())
    page.goto(base_url + "/")
    page.wait_for_selector("#studies[data-ready='1']")
    for box in page.query_selector_all("#study-parts input"):
        box.set_checked(box.get_attribute("value") in ("semicircle", "ramp"))
    page.fill("#study-sdd", "2,4")
    page.fill("#study-dx", "5,10")
    assert page.text_content("#study-size") == "16 runs"  # 2 parts x 2 x 2 x both algorithms
    page.click("#study-start")
    page.wait_for_selector("#study-state[data-state='done']", timeout=240_000)
    assert page.text_content("#study-progress-text").startswith("16 / 16 runs")
    page.wait_for_selector("#study-heatmap[data-state='done']", state="visible", timeout=60_000)
    width = page.eval_on_selector("#study-heatmap", "img => img.naturalWidth")
    assert width > 300
    best = page.query_selector_all("#study-best tbody tr")
    assert len(best) == 2
    semi = next(r for r in best if "semicircle" in r.text_content().lower())
    assert semi.query_selector_all("td")[2].text_content() == "5.00"  # DX 5 mm is best on the semicircle
    shot = page.locator("#studies").screenshot(path=str(tmp_path / "studies.png"))
    spread, colours = _image_stats(page.locator("#study-heatmap").screenshot())
    assert spread > 20 and colours > 50, "the heatmap image is blank"
    assert shot

    # a run of the study opens in the viewer as a teaching session with its parameters
    page.click("#study-rows-box summary")
    page.click("#study-rows tbody tr[data-run='3']")
    page.wait_for_function("document.getElementById('session-id').textContent.trim().length > 4", timeout=30_000)
    page.wait_for_selector("#state[data-state='done']", timeout=120_000)
    assert not problems, problems
    page.close()
