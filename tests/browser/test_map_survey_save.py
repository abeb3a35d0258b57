"""The map editor and the server's survey (issue 19, defects 1 and 2, item 3).

Floor 2 of the sample map is a chain 2101 -> 2102 -> ...; two more measurements 2101 -> 2103
close loops over rows 1 and 2, which lie in series through landmark 2102. Typing row 1 0.3 m
off, the table shows the server's flags ("row 1 or row 2": the culprit cannot be known);
Save map asks first, naming the problem, and saves only after "Save anyway", recording who
confirmed it. A sheet's rows are numbered as the table numbers them.
"""

from __future__ import annotations

import csv
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Page, expect

from labfleet_cli.stack import Stack
from tests.browser.conftest import login, screenshot

pytestmark = pytest.mark.browser
CLOSING = [{"from_id": 2101, "to_id": 2103, "dx": 3.0, "dy": 0.0}] * 2
PAIR = "row 1 or row 2 (2101 -> 2102 or 2102 -> 2103)"


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with Stack(tmp_path_factory.mktemp("survey-save") / "run") as running:
        running.start_server()
        yield running


def floor_2(stack: Stack) -> dict:
    return next(f for f in stack.api("GET", "/map")["building"]["floors"] if f["number"] == 2)


def versions(stack: Stack) -> list[int]:
    return [v["version"] for v in stack.api("GET", "/map/versions")]


def open_floor_2(page: Page, stack: Stack) -> None:
    login(page, stack)
    page.goto(f"{stack.base_url}/#/map")
    page.get_by_label("Floor", exact=True).select_option("2")
    expect(page.locator("[data-testid=measurements-table] tr[data-row='1']")).to_be_visible()


def row(page: Page, n: int):
    return page.locator(f"[data-testid=measurements-table] tr[data-row='{n}']")


def test_a_flagged_survey_is_saved_only_after_a_confirmation_naming_it(
    stack: Stack, page: Page
) -> None:
    measurements = floor_2(stack)["measurements"]
    if measurements[-1] != CLOSING[-1]:
        stack.api("PUT", "/map/floors/2/measurements", measurements + CLOSING)
    before = versions(stack)
    open_floor_2(page, stack)
    expect(row(page, 1)).to_have_attribute("data-flag", "")  # the survey fits

    page.get_by_label("dX, row 1", exact=True).fill("1.8")  # 0.3 m off
    # The flags are the server's: row 1 left out, row 2 as likely, one message naming both.
    expect(row(page, 1)).to_have_attribute("data-flag", "outlier")
    expect(row(page, 2)).to_have_attribute("data-flag", "suspect")
    for n in (1, 2):
        expect(row(page, n).get_by_test_id("survey-flag")).to_contain_text(PAIR)
        expect(row(page, n).get_by_test_id("survey-flag")).to_contain_text("cannot tell which")
    expect(row(page, 3)).to_have_attribute("data-bad", "false")
    expect(page.get_by_test_id("survey-summary")).to_contain_text("2 flagged measurements")

    page.get_by_role("button", name="Save map").click()
    ask = page.get_by_role("alertdialog")
    expect(ask).to_contain_text("Save the map with 1 problem(s)?")
    expect(ask).to_contain_text(f"floor 2 / measurement 1 {PAIR}")
    expect(ask.get_by_role("button", name="Save anyway")).to_be_focused()
    screenshot(page, "map-save-confirm")
    assert versions(stack) == before  # asking saved nothing

    ask.get_by_role("button", name="Keep editing").click()
    expect(page.get_by_role("alertdialog")).to_have_count(0)
    expect(page.get_by_test_id("save-result")).to_contain_text("Not saved")
    assert versions(stack) == before

    page.get_by_label("Version note").fill("row 1 as measured")
    page.get_by_role("button", name="Save map").click()
    page.get_by_role("alertdialog").get_by_role("button", name="Save anyway").click()
    expect(page.get_by_test_id("save-result")).to_have_text(
        f"Saved map version {max(before) + 1} past 1 problem(s), as you confirmed."
    )
    saved = stack.api("GET", "/map/versions")[0]
    assert (saved["version"], saved["forced_by"], saved["note"]) == (
        max(before) + 1,
        "admin",
        "row 1 as measured",
    )
    assert saved["overrides"][0].startswith(f"floor 2 / measurement 1: {PAIR}")
    assert floor_2(stack)["measurements"][0]["dx"] == pytest.approx(1.8)
    listed = page.locator(f"[data-testid=versions-table] tr[data-version='{saved['version']}']")
    expect(listed.get_by_test_id("version-overrides")).to_contain_text("confirmed by admin")


def test_a_sheets_rows_are_numbered_as_the_table_numbers_them(
    stack: Stack, page: Page, tmp_path: Path
) -> None:
    measurements = [m for m in floor_2(stack)["measurements"] if m not in CLOSING] + CLOSING
    measurements[0] = {**measurements[0], "dx": 1.8}
    sheet = tmp_path / "floor2.csv"
    with sheet.open("w", newline="") as out:
        writer = csv.writer(out)
        writer.writerow(["floor", "from", "to", "dx", "dy", "orientation"])
        for m in measurements:
            writer.writerow([2, m["from_id"], m["to_id"], m["dx"], m["dy"], ""])
    open_floor_2(page, stack)
    page.get_by_label("Sheet file (CSV or XLSX)").set_input_files(str(sheet))
    page.get_by_role("button", name="Import", exact=True).click()
    # The import names rows 1 and 2 (the first two under the header); the table flags its
    # rows 1 and 2, which hold those two measurements.
    expect(page.get_by_test_id("import-result")).to_contain_text(f"floor 2: {PAIR}")
    expect(row(page, 1)).to_have_attribute("data-flag", "outlier")
    expect(row(page, 2)).to_have_attribute("data-flag", "suspect")
    expect(page.get_by_label("dX, row 1", exact=True)).to_have_value("1.8")
    expect(page.get_by_label("To ID, row 2", exact=True)).to_have_value("2103")
