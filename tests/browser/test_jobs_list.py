"""The jobs list among 125 jobs: pages down to job 1, filters and search on the server, and
"Export CSV" of the filtered list (issue 19, item 5: jobs 1-10 could not be reached).

A server with no robots: every job stays where the test puts it.
"""

from __future__ import annotations

import csv
import io
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Page, expect

from labfleet_cli.stack import Stack
from tests.browser.conftest import login, screenshot

pytestmark = pytest.mark.browser

JOBS = 125


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with Stack(tmp_path_factory.mktemp("jobs") / "run") as running:
        running.start_server()
        for n in range(1, JOBS + 1):
            destination = "st_plate_reader" if n % 5 == 0 else "st_centrifuge"
            note = "serum batch" if n % 10 == 3 else ""
            running.api(
                "POST",
                "/jobs",
                {
                    "source": "st_sample_prep",
                    "destination": destination,
                    "external_ref": f"LIMS-{n:04d}",
                    "note": note,
                },
            )
        for job_id in (7, 8, 120):
            running.api("POST", f"/jobs/{job_id}/cancel")
        yield running


def test_pages_reach_the_first_job_and_back(stack: Stack, page: Page) -> None:
    login(page, stack)
    page.goto(f"{stack.base_url}/#/jobs")
    table = page.get_by_test_id("jobs-table")
    expect(table.locator("tr[data-job-id='125']")).to_be_visible()
    expect(table.locator("tbody tr[data-job-id]")).to_have_count(50)
    expect(page.get_by_test_id("jobs-newer")).to_be_disabled()
    older = page.get_by_test_id("jobs-older")
    older.click()
    expect(page.get_by_test_id("jobs-page")).to_have_text("Page 2 · jobs 75–26")
    older.click()
    expect(table.locator("tr[data-job-id='1']")).to_be_visible()
    expect(table.locator("tbody tr[data-job-id]")).to_have_count(25)
    expect(older).to_be_disabled()
    page.get_by_test_id("jobs-newer").click()
    expect(table.locator("tr[data-job-id='75']")).to_be_visible()


def test_filters_and_search_narrow_the_list_on_the_server(stack: Stack, page: Page) -> None:
    login(page, stack)
    page.goto(f"{stack.base_url}/#/jobs")
    table = page.get_by_test_id("jobs-table")
    rows = table.locator("tbody tr[data-job-id]")
    expect(rows).to_have_count(50)
    page.get_by_label("Status", exact=True).select_option("cancelled")
    expect(rows).to_have_count(3)
    # Job 7 lies on the third page of the whole list: the filter found it on the server.
    expect(table.locator("tr[data-job-id='7']")).to_be_visible()
    page.get_by_label("Status", exact=True).select_option("all")
    page.get_by_label("Station", exact=True).select_option("st_plate_reader")
    expect(rows).to_have_count(25)
    page.get_by_label("Search", exact=True).fill("serum")
    # Notes "serum batch" on 3, 13, ..., 123; to the plate reader every 5th: none is both.
    expect(page.get_by_text("No jobs match these filters.")).to_be_visible()
    page.get_by_label("Station", exact=True).select_option("")
    expect(rows).to_have_count(13)
    page.get_by_label("Search", exact=True).fill("lims-0042")
    expect(rows).to_have_count(1)
    expect(table.locator("tr[data-job-id='42']")).to_be_visible()
    page.get_by_role("button", name="Clear filters").click()
    expect(rows).to_have_count(50)
    page.get_by_label("External ref", exact=True).fill("LIMS-0003")
    page.get_by_label("External ref", exact=True).press("Tab")
    expect(rows).to_have_count(1)
    page.get_by_label("Submitted by", exact=True).fill("nobody")
    page.get_by_label("Submitted by", exact=True).press("Tab")
    expect(rows).to_have_count(0)
    page.get_by_label("Submitted by", exact=True).fill("admin")
    page.get_by_label("Submitted by", exact=True).press("Tab")
    expect(rows).to_have_count(1)
    page.get_by_role("button", name="Clear filters").click()
    # A date range that ends before today holds none of them.
    page.get_by_label("To", exact=True).fill("2020-01-31")
    expect(rows).to_have_count(0)
    page.get_by_label("From", exact=True).fill("2020-01-01")
    page.get_by_label("To", exact=True).fill("2099-12-31")
    expect(rows).to_have_count(50)


def test_export_csv_holds_the_filtered_list(stack: Stack, page: Page, tmp_path: Path) -> None:
    login(page, stack)
    page.goto(f"{stack.base_url}/#/jobs")
    rows = page.get_by_test_id("jobs-table").locator("tbody tr[data-job-id]")
    expect(rows).to_have_count(50)
    page.get_by_label("Search", exact=True).fill("serum")
    expect(rows).to_have_count(13)
    screenshot(page, "jobs-list")
    with page.expect_download() as download_info:
        page.get_by_test_id("jobs-export").click()
    download = download_info.value
    assert download.suggested_filename.startswith("jobs-") and download.suggested_filename.endswith(
        ".csv"
    )
    saved = tmp_path / "jobs.csv"
    download.save_as(saved)
    exported = list(csv.DictReader(io.StringIO(saved.read_text(encoding="utf-8"))))
    assert [int(r["id"]) for r in exported] == [n for n in range(JOBS, 0, -1) if n % 10 == 3]
    assert {r["note"] for r in exported} == {"serum batch"}
    assert exported[-1]["external_ref"] == "LIMS-0003"
