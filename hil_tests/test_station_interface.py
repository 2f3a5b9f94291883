"""The station interface in a real browser (Playwright driving the Debian chromium, no browser download) against
``tiptrack station serve`` on the emulated station, with short sequences:

* a run of self_check, table_check driven from the browser: the serial typed (as a scanner does, with Enter),
  started, the label prompt answered by clicking, the progress followed, the verdict seen, the report opened; a
  second page sees the same live state; the record names who answered;
* the engineer (loopback: every role) changes the sequence to self_check, imu_noise on the station page; an abort
  clicked during imu_noise ends the run ABORTED through the runner's teardown, every device safe.

Each page is checked for console errors; the start, live, prompt, verdict and dashboard pages are written to
docs/figures/station-*.png (1366 x 768). Off loopback (credentials, roles, markup):
hil_tests/test_station_interface_access.py; the rules in detail, without a browser: rig/tests/test_station_web.py.
"""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import pytest

from tiptrack_testing.station_browser import VIEWPORT, StationServer, chromium_browser, watched
from tiptrack_testing.station_browser import screenshot as shot

pytestmark = pytest.mark.module_cost(25)
PHASES = "self_check,table_check"  # about 7 s of wall time; imu_noise (the abort's) about 10 s more
RUN_TIMEOUT_MS = 120_000


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    with chromium_browser() as chromium:
        yield chromium


@pytest.fixture(scope="module")
def loopback(tmp_path_factory) -> Iterator[tuple[StationServer, Path]]:
    out = tmp_path_factory.mktemp("station")
    server = StationServer(out, "--phases", PHASES, "--operator-name", "pat")  # starts while the browser does
    yield server, out
    server.stop()


def test_a_short_run_driven_from_the_browser_passes_and_a_second_page_follows_it(loopback, browser):
    server, out = loopback
    server.wait_listening()
    context = browser.new_context(viewport=VIEWPORT)
    page, errors = watched(context)
    page.goto(server.url + "/")
    assert page.locator("#serial").evaluate("e => e === document.activeElement")  # a scanner types straight in
    page.keyboard.type("TT-000011")
    shot(page, "start")
    page.keyboard.press("Enter")
    page.wait_for_url("**/run")
    second, second_errors = watched(context)
    second.goto(server.url + "/run")
    prompt = page.locator("#prompt .prompt[data-action=scan_serial]")
    prompt.wait_for(timeout=RUN_TIMEOUT_MS)
    second.locator("#prompt .prompt[data-action=scan_serial]").wait_for(timeout=10_000)  # the same prompt on both
    page.locator("#answer").fill("TT-000011")
    shot(page, "prompt")
    page.locator("#answer-submit").click()
    page.locator("tr[data-phase=self_check][data-state=PASS]").wait_for(timeout=RUN_TIMEOUT_MS)
    assert page.locator("#prompt .prompt").count() == 0  # answered: gone from the page
    page.locator("#verdict .verdict[data-outcome]").wait_for(timeout=RUN_TIMEOUT_MS)
    assert page.locator("#verdict .big").inner_text() == "PASS"
    assert page.locator("tr[data-phase=table_check][data-state=PASS] .pct").inner_text() == "100 %"
    limited = page.locator(".measurements tr.m-pass", has_text="table_check").first  # judged against its limit
    assert limited.locator("td").nth(4).inner_text().strip() != ""  # its high limit, from the limits file
    second.locator("#verdict .verdict[data-outcome=PASS]").wait_for(timeout=10_000)
    assert second.locator("tr[data-phase=table_check][data-state=PASS]").count() == 1
    assert second.locator(".measurements tr").count() == page.locator(".measurements tr").count()
    shot(page, "verdict")
    with context.expect_page() as opened:
        page.locator("#report-link").click()
    report = opened.value
    report.wait_for_load_state()
    assert "TT-000011" in report.content()
    # the report's first screen: the verdict and the judged figures against their limits
    verdict_box = report.locator(".verdict").bounding_box()
    first_figure = report.locator("table.key tr").nth(1).bounding_box()
    height = report.viewport_size["height"] if report.viewport_size else 768
    assert verdict_box is not None and verdict_box["y"] + verdict_box["height"] <= height
    assert first_figure is not None and first_figure["y"] + first_figure["height"] <= height
    # styled (the report's own inline styles are allowed through the interface's content policy)
    assert report.locator(".verdict .big").evaluate("e => getComputedStyle(e).backgroundColor") != "rgba(0, 0, 0, 0)"
    shot(report, "report")
    page.goto(server.url + "/history")
    assert page.locator("table.history td", has_text="TT-000011").count() == 1
    assert page.locator("#first-pass-yield").inner_text() == "100.0 %"
    shot(page, "dashboard")
    assert errors == [] and second_errors == []
    context.close()
    record = json.loads((out / "TT-000011" / "record.json").read_text())
    assert record["outcome"] == "PASS" and record["operator"] == "pat" and record["operator_kind"] == "web"
    [scan] = record["prompts"]
    assert (scan["action"], scan["outcome"], scan["answer"], scan["by"]) == ("scan_serial", "answered", "TT-000011",
                                                                               "pat")
    assert scan["asked"] <= scan["answered"]


def test_an_abort_clicked_in_the_browser_ends_the_run_aborted_with_the_station_safe(loopback, browser):
    server, out = loopback
    server.wait_listening()
    context = browser.new_context(viewport=VIEWPORT)
    page, errors = watched(context)
    page.goto(server.url + "/station")
    page.locator("#phases").fill("self_check,imu_noise")
    page.locator("#sequence-submit").click()
    page.locator(".hint", has_text="Now: self_check, imu_noise (changed by pat)").wait_for()
    page.goto(server.url + "/")
    page.locator("#serial").fill("TT-000012")
    page.locator("#start").click()
    page.wait_for_url("**/run")
    page.locator("#answer").fill("TT-000012", timeout=RUN_TIMEOUT_MS)
    page.keyboard.press("Enter")
    page.locator("tr[data-phase=imu_noise][data-state=RUNNING]").wait_for(timeout=RUN_TIMEOUT_MS)
    page.wait_for_function("() => { const p = document.querySelector('tr[data-phase=imu_noise] progress');"
                           " return p && p.value > 0.1; }", timeout=RUN_TIMEOUT_MS)
    assert page.locator(".measurements tr.m-pass").count() >= 1  # self_check's, as it ended
    shot(page, "live")
    page.locator("#abort").click()
    page.locator("#verdict .verdict[data-outcome]").wait_for(timeout=RUN_TIMEOUT_MS)
    assert page.locator("#verdict .big").inner_text() == "ABORTED"
    assert "pat at the station interface" in page.locator("#verdict .reason").inner_text()
    assert page.locator("tr[data-phase=imu_noise][data-state=ABORTED]").count() == 1
    assert errors == []
    context.close()
    record = json.loads((out / "TT-000012" / "record.json").read_text())
    assert record["outcome"] == "ABORTED"
    assert record["reason"] == "aborted by pat at the station interface during phase imu_noise"
    teardown = record["station"]["teardown"]
    assert teardown and all(step["ok"] for step in teardown)  # every device put safe
    assert not list(out.rglob("*.broken.json"))  # the station is not latched broken
