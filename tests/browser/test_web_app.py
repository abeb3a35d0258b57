"""The web app against the real stack: jobs, roles, live view, map editor, sheet imports.

One stack (server, simulator, one agent) is shared by the tests of this module; the tests
run in file order and each leaves the robot idle on its charger.
"""

from __future__ import annotations

import re
import urllib.request
from collections.abc import Iterator
from pathlib import Path

import openpyxl
import pytest
from playwright.sync_api import Page, expect

from labfleet_cli.stack import Stack
from tests.browser.conftest import login, screenshot
from tests.integration.conftest import job_done, robots_ready

pytestmark = pytest.mark.browser

SOURCE, DESTINATION = "st_sample_prep", "st_centrifuge"
USERS = {
    "olga": ("operator", "operator-password-1"),
    "vera": ("viewer", "viewer-password-1"),
    "mara": ("map_editor", "map-editor-password-1"),
}
JOB_TIMEOUT_MS = 90_000


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with Stack(tmp_path_factory.mktemp("web") / "run") as running:
        running.start_fleet(["1A"], speed=25)
        for name, (role, password) in USERS.items():
            running.api("POST", "/users", {"username": name, "password": password, "role": role})
        running.wait_for(lambda: robots_ready(running, ["1A"]), timeout=60)
        yield running


def log_in_as(page: Page, stack: Stack, username: str, route: str) -> None:
    password = USERS[username][1] if username in USERS else None
    login(page, stack, username, password)
    expect(page.get_by_role("button", name="Log out")).to_be_visible()
    page.goto(f"{stack.base_url}/#/{route}")
    expect(page.locator("[data-testid=connection][data-state=open]")).to_be_attached()


def wait_idle(stack: Stack, job_id: int) -> dict:
    job = stack.wait_for(lambda: job_done(stack, job_id), timeout=90)
    stack.wait_for(lambda: robots_ready(stack, ["1A"]), timeout=60)
    return job


def test_operator_submits_job_and_watches_it_complete(stack: Stack, page: Page) -> None:
    log_in_as(page, stack, "olga", "jobs")
    page.evaluate("window.__notReloaded = true")
    page.get_by_label("Source").select_option(SOURCE)
    page.get_by_label("Destination").select_option(DESTINATION)
    page.get_by_label("Note").fill("plate 17 to the centrifuge")
    page.get_by_role("button", name="Submit job").click()

    result = page.get_by_test_id("submit-result")
    expect(result).to_have_text(re.compile(r"Job \d+ submitted\."))
    job_id = int(re.search(r"\d+", result.inner_text()).group())  # type: ignore[union-attr]
    row = page.locator(f"tr[data-job-id='{job_id}']")
    expect(row).to_be_visible()
    floors = row.get_by_test_id("job-floors")
    expect(floors).to_have_attribute("data-source-floor", "2")
    expect(floors).to_have_attribute("data-destination-floor", "2")
    # The row follows the job through the events stream, without a reload.
    expect(row).to_have_attribute("data-status", re.compile("assigned|running"), timeout=30_000)
    page.get_by_role("button", name=f"Show job {job_id}").click()
    expect(page.get_by_test_id("job-timeline")).to_be_visible()
    # Until it is delivered, the job says when it is expected (the server's ETA).
    if stack.api("GET", f"/jobs/{job_id}")["eta_delivery"] is not None:
        expect(row.get_by_test_id("job-eta")).to_contain_text(re.compile(r"ETA \d"))
        expect(page.get_by_test_id("job-eta-delivery")).to_contain_text(re.compile(r"\d{2}:\d{2}"))
    screenshot(page, "jobs")
    terminal = re.compile("completed|failed|cancelled")
    expect(row).to_have_attribute("data-status", terminal, timeout=JOB_TIMEOUT_MS)
    job = stack.api("GET", f"/jobs/{job_id}")
    assert job["status"] == "completed", job.get("reason")
    expect(row).to_have_attribute("data-status", "completed")
    expect(page.get_by_test_id("timeline-status")).to_have_text("completed")
    # Escape closes the timeline and gives the focus back to the job's button.
    page.keyboard.press("Escape")
    expect(page.get_by_test_id("job-timeline")).to_have_count(0)
    expect(page.get_by_role("button", name=f"Show job {job_id}")).to_be_focused()
    assert page.evaluate("window.__notReloaded === true"), "the page was reloaded"
    wait_idle(stack, job_id)


def test_viewer_sees_no_submit_and_forged_submit_is_refused(stack: Stack, page: Page) -> None:
    page.goto(stack.base_url + "/")
    expect(page.get_by_label("Username")).to_be_visible()
    screenshot(page, "login")
    log_in_as(page, stack, "vera", "jobs")
    expect(page.get_by_role("heading", name="Jobs", exact=True)).to_be_visible()
    expect(page.get_by_test_id("jobs-table")).to_be_visible()
    expect(page.get_by_role("button", name="Submit job")).to_have_count(0)
    expect(page.get_by_label("Source")).to_have_count(0)

    status = page.evaluate(
        """async ([source, destination]) => {
            const token = JSON.parse(sessionStorage.getItem("labfleet.session")).token;
            const res = await fetch("/api/v1/jobs", {
                method: "POST",
                headers: {"Content-Type": "application/json", Authorization: `Bearer ${token}`},
                body: JSON.stringify({source, destination}),
            });
            return res.status;
        }""",
        [SOURCE, DESTINATION],
    )
    assert status == 403
    assert not [j for j in stack.api("GET", "/jobs") if j.get("created_by") == "vera"]


def test_robots_and_admin_pages(stack: Stack, page: Page) -> None:
    log_in_as(page, stack, "admin", "robots")
    row = page.locator("tr[data-robot-id='1A']")
    expect(row).to_have_attribute("data-connected", "true")
    expect(row).to_have_attribute("data-status", "idle")
    expect(row.get_by_test_id("robot-lease")).to_have_attribute("data-lease", "")
    elevator = page.locator("[data-testid=elevators-table] tr[data-elevator-id='E1']")
    expect(elevator).to_have_attribute("data-holder", "")
    expect(elevator).to_have_attribute("data-queue", "")
    page.get_by_role("button", name="Show robot 1A").click()
    expect(page.get_by_test_id("robot-detail")).to_be_visible()
    screenshot(page, "robots")
    page.keyboard.press("Escape")
    expect(page.get_by_test_id("robot-detail")).to_have_count(0)
    page.get_by_test_id("nav-admin").click()
    expect(page.get_by_role("heading", name="Admin", exact=True)).to_be_visible()
    expect(page.get_by_role("cell", name="olga", exact=True)).to_be_visible()
    screenshot(page, "admin")
    # Escape answers a confirm question with "keep": nothing is deleted.
    delete = page.get_by_role("button", name="Delete user olga")
    delete.click()
    expect(page.get_by_role("button", name="Confirm delete")).to_be_focused()
    page.keyboard.press("Escape")
    expect(page.get_by_role("button", name="Confirm delete")).to_have_count(0)
    expect(delete).to_be_focused()
    assert any(u["username"] == "olga" for u in stack.api("GET", "/users"))


def test_live_view_shows_robot_nodes_moving(stack: Stack, page: Page) -> None:
    log_in_as(page, stack, "olga", "live")
    marker = page.locator("svg[data-testid=floor-plan] g.plan-robot[data-robot-id='1A']")
    expect(marker).to_be_visible()
    x0 = float(marker.get_attribute("data-x") or "nan")
    y0 = float(marker.get_attribute("data-y") or "nan")

    job = stack.api("POST", "/jobs", {"source": SOURCE, "destination": DESTINATION})
    # Moved by more than half a metre: not localization noise.
    page.wait_for_function(
        """([x0, y0]) => {
            const g = document.querySelector("g.plan-robot[data-robot-id='1A']");
            if (!g) return false;
            const dx = Number(g.dataset.x) - x0, dy = Number(g.dataset.y) - y0;
            return Math.hypot(dx, dy) > 0.5;
        }""",
        arg=[x0, y0],
        timeout=60_000,
    )
    viser = page.frame_locator("[data-testid=viser-frame]")
    expect(viser.locator("#root, canvas").first).to_be_attached(timeout=30_000)
    expect(viser.locator("canvas").first).to_be_attached(timeout=30_000)
    screenshot(page, "live")
    assert wait_idle(stack, job["id"])["status"] == "completed"


def _landmark(stack: Stack, floor: int, landmark_id: int) -> dict:
    building = stack.api("GET", "/map")["building"]
    f = next(f for f in building["floors"] if f["number"] == floor)
    return next(lm for lm in f["landmarks"] if lm["id"] == landmark_id)


def _save_map(page: Page, stack: Stack, note: str, before: set[int]) -> int:
    """Save the editor's map with `note`; the new version, checked to be stored as mara's."""
    page.get_by_label("Version note").fill(note)
    page.get_by_role("button", name="Save map").click()
    saved = page.get_by_test_id("save-result")
    expect(saved).to_have_text(re.compile(r"Saved map version \d+\."))
    version = int(re.search(r"\d+", saved.inner_text()).group())  # type: ignore[union-attr]

    versions = {v["version"]: v for v in stack.api("GET", "/map/versions")}
    assert version not in before and version in versions
    assert versions[version]["created_by"] == "mara"
    return version


def test_map_editor_enters_five_measurements_and_saves(stack: Stack, page: Page) -> None:
    before = {v["version"] for v in stack.api("GET", "/map/versions")}
    origin = _landmark(stack, 2, 2101)
    log_in_as(page, stack, "mara", "map")
    expect(page.get_by_label("Floor", exact=True)).to_be_visible()
    page.get_by_label("Floor", exact=True).select_option("2")
    rows = page.locator("[data-testid=measurements-table] tbody tr")
    expect(rows.first).to_be_visible()
    n = rows.count()

    # A chain of five new landmarks off the origin landmark 2101.
    chain = [(2101, 2901, 0.4, 0.3), (2901, 2902, 0.5, 0.0), (2902, 2903, 0.5, -0.1)]
    chain += [(2903, 2904, 0.0, 0.6), (2904, 2905, -0.25, 0.35)]
    x, y = origin["x"], origin["y"]
    expected = {}
    for k, (a, b, dx, dy) in enumerate(chain):
        r = n + k + 1
        page.get_by_role("button", name="Add measurement").click()
        expect(rows).to_have_count(r)
        page.get_by_label(f"From ID, row {r}", exact=True).fill(str(a))
        page.get_by_label(f"To ID, row {r}", exact=True).fill(str(b))
        page.get_by_label(f"dX, row {r}", exact=True).fill(str(dx))
        page.get_by_label(f"dY, row {r}", exact=True).fill(str(dy))
        x, y = x + dx, y + dy
        expected[b] = (x, y)

    positions = page.get_by_test_id("computed-positions")
    for landmark_id, (ex, ey) in expected.items():
        tr = positions.locator(f"tr[data-landmark-id='{landmark_id}']")
        expect(tr.get_by_test_id("pos-x")).to_have_text(f"{ex:.3f}")
        expect(tr.get_by_test_id("pos-y")).to_have_text(f"{ey:.3f}")
    for r in range(n + 1, n + 6):
        measured = page.locator(f"[data-testid=measurements-table] tr[data-row='{r}']")
        expect(measured).to_have_attribute("data-bad", "false")

    version = _save_map(page, stack, "five landmarks surveyed in the browser", before)
    assert _landmark(stack, 2, 2905)["x"] == pytest.approx(expected[2905][0], abs=1e-3)
    stack.wait_for(
        lambda: all(r["map_version"] == version for r in stack.api("GET", "/robots")), timeout=30
    )
    expect(
        page.locator("[data-testid=robot-map-versions] tr[data-robot-id='1A']")
    ).to_have_attribute("data-map-version", str(version))
    listed = page.locator(f"[data-testid=versions-table] tr[data-version='{version}']")
    expect(listed).to_be_visible()
    page.evaluate("window.scrollTo(0, 0)")
    screenshot(page, "map-editor")


def test_xlsx_import_with_bad_row_shows_row_number(
    stack: Stack, page: Page, tmp_path: Path
) -> None:
    sheet = tmp_path / "survey.xlsx"
    book = openpyxl.Workbook()
    ws = book.active
    ws.append(["floor", "from", "to", "dx", "dy", "orientation"])
    ws.append([2, 2101, 2102, 1.5, 0.0, 0])
    ws.append([2, 2102, 2103, 1.5, 0.0, 90])
    ws.append([2, 2103, 2104, "one and a half", 0.0, 180])  # row 3: the table's row 3
    ws.append([2, 2104, 2105, 1.5, 0.0, -90])
    book.save(sheet)
    before = [v["version"] for v in stack.api("GET", "/map/versions")]

    log_in_as(page, stack, "mara", "map")
    page.get_by_label("Sheet file (CSV or XLSX)").set_input_files(str(sheet))
    page.get_by_role("button", name="Import", exact=True).click()

    problem = page.locator("[data-testid=import-problems] li[data-row='3']")
    expect(problem).to_be_visible()
    expect(problem).to_contain_text("Row 3")
    expect(problem).to_contain_text("dx")
    expect(page.locator("[data-testid=import-problems] li")).to_have_count(1)
    expect(page.get_by_test_id("import-result")).to_contain_text("Nothing was changed")
    expect(page.get_by_test_id("map-base-version")).not_to_contain_text("unsaved changes")
    assert [v["version"] for v in stack.api("GET", "/map/versions")] == before


def test_csv_import_saves_a_new_version_with_its_measurements(
    stack: Stack, page: Page, tmp_path: Path
) -> None:
    # The current sheet (every floor), plus one new landmark measured off the origin 2101.
    request = urllib.request.Request(stack.base_url + "/api/v1/map/sheet?format=csv")
    request.add_header("Authorization", f"Bearer {stack.admin_token()}")
    with urllib.request.urlopen(request, timeout=30) as response:
        text = response.read().decode("utf-8-sig")
    lines = [line for line in text.splitlines() if line.strip()]
    header = lines[0].split(",")
    assert {"floor", "from", "to", "dx", "dy"} <= set(header), header
    new_row = {"floor": "2", "from": "2101", "to": "2950", "dx": "0.3", "dy": "-0.2"}
    lines.append(",".join(new_row.get(column, "") for column in header))
    sheet = tmp_path / "survey.csv"
    sheet.write_text("\n".join(lines) + "\n", encoding="utf-8")
    col = {name: k for k, name in enumerate(header)}
    expected: dict[int, set[tuple[int, int, float, float]]] = {}
    for line in lines[1:]:
        cells = line.split(",")
        expected.setdefault(int(cells[col["floor"]]), set()).add(
            (
                int(cells[col["from"]]),
                int(cells[col["to"]]),
                float(cells[col["dx"]]),
                float(cells[col["dy"]]),
            )
        )
    before = {v["version"] for v in stack.api("GET", "/map/versions")}
    origin = _landmark(stack, 2, 2101)

    log_in_as(page, stack, "mara", "map")
    page.get_by_label("Sheet file (CSV or XLSX)").set_input_files(str(sheet))
    page.get_by_role("button", name="Import", exact=True).click()
    expect(page.get_by_test_id("import-result")).to_contain_text("Review, then Save map")
    expect(page.locator("[data-testid=import-problems] li")).to_have_count(0)
    expect(page.get_by_test_id("map-base-version")).to_contain_text("unsaved changes")
    page.get_by_label("Floor", exact=True).select_option("2")
    added = page.locator("[data-testid=computed-positions] tr[data-landmark-id='2950']")
    expect(added.get_by_test_id("pos-x")).to_have_text(f"{origin['x'] + 0.3:.3f}")

    version = _save_map(page, stack, "survey sheet imported in the browser", before)
    building = stack.api("GET", f"/map/versions/{version}")["building"]
    stored = {
        f["number"]: {(m["from_id"], m["to_id"], m["dx"], m["dy"]) for m in f["measurements"]}
        for f in building["floors"]
        if f["measurements"]
    }
    assert stored == expected
    lm = _landmark(stack, 2, 2950)
    assert (lm["x"], lm["y"]) == pytest.approx((origin["x"] + 0.3, origin["y"] - 0.2), abs=1e-3)
    stack.wait_for(
        lambda: all(r["map_version"] == version for r in stack.api("GET", "/robots")), timeout=30
    )


def test_saving_an_unchanged_map_makes_no_version(stack: Stack, page: Page) -> None:
    before = [v["version"] for v in stack.api("GET", "/map/versions")]
    log_in_as(page, stack, "mara", "map")
    expect(page.get_by_label("Floor", exact=True)).to_be_visible()
    page.get_by_label("Version note").fill("nothing changed")
    page.get_by_role("button", name="Save map").click()
    expect(page.get_by_test_id("save-result")).to_have_text(
        f"No changes: map version {max(before)} is still current."
    )
    assert [v["version"] for v in stack.api("GET", "/map/versions")] == before


def test_cancel_says_at_once_that_the_plate_goes_back(stack: Stack, page: Page) -> None:
    # Upstairs: the plate is on board for the whole ride, long enough to cancel.
    job = stack.api("POST", "/jobs", {"source": SOURCE, "destination": "st_archive"})
    stack.wait_for(
        lambda: (
            stack.api("GET", f"/jobs/{job['id']}")["phase"]
            in ("to_destination", "elevator_entry", "elevator_ride")
        ),
        timeout=90,
    )
    log_in_as(page, stack, "olga", "jobs")
    row = page.locator(f"tr[data-job-id='{job['id']}']")
    row.get_by_role("button", name=f"Cancel job {job['id']}").click()
    row.get_by_role("button", name="Confirm cancel").click()
    # At once, before the robot has done anything: what happens now, and no second cancel.
    expect(row.get_by_test_id("job-cancelling")).to_have_text(
        re.compile(r"cancelling — returning the plate to .+")
    )
    expect(row.get_by_role("button", name=f"Cancel job {job['id']}")).to_have_count(0)
    expect(row.get_by_test_id("job-phase")).not_to_contain_text("_")  # words, not codes
    row.get_by_role("button", name=f"Show job {job['id']}").click()
    timeline = page.get_by_test_id("job-timeline")
    expect(timeline.get_by_test_id("timeline-status")).to_contain_text("(cancelling)")
    expect(timeline.locator("li[data-kind=cancel_requested]")).to_be_visible()
    expect(timeline).to_contain_text("returning the plate to", timeout=60_000)
    assert wait_idle(stack, job["id"])["status"] == "cancelled"


def test_leaving_the_editor_with_unsaved_edits_asks_first(stack: Stack, page: Page) -> None:
    log_in_as(page, stack, "mara", "map")
    rows = page.locator("[data-testid=measurements-table] tbody tr")
    expect(rows.first).to_be_visible()
    n = rows.count()
    page.get_by_role("button", name="Add measurement").click()
    expect(rows).to_have_count(n + 1)
    expect(page.get_by_test_id("map-base-version")).to_contain_text("unsaved changes")

    asked: list[str] = []

    def answer(accept: bool):
        def on_dialog(dialog) -> None:
            asked.append(dialog.message)
            dialog.accept() if accept else dialog.dismiss()

        return on_dialog

    page.once("dialog", answer(False))
    page.get_by_test_id("nav-jobs").click()
    expect(page.get_by_role("heading", name="Map editor")).to_be_visible()  # stayed
    expect(rows).to_have_count(n + 1)  # and the edit is still there
    assert asked and "unsaved changes" in asked[0]
    assert page.url.endswith("#/map")

    page.once("dialog", answer(True))
    page.get_by_test_id("nav-jobs").click()
    expect(page.get_by_role("heading", name="Jobs list")).to_be_visible()
    assert len(asked) == 2

    # With nothing unsaved, leaving asks nothing.
    page.get_by_test_id("nav-map").click()
    expect(rows.first).to_be_visible()
    page.get_by_test_id("nav-jobs").click()
    expect(page.get_by_role("heading", name="Jobs list")).to_be_visible()
    assert len(asked) == 2

    # Closing the tab with unsaved edits: the browser asks (beforeunload).
    page.get_by_test_id("nav-map").click()
    page.get_by_role("button", name="Add measurement").click()
    expect(page.get_by_test_id("map-base-version")).to_contain_text("unsaved changes")
    kinds: list[str] = []
    page.once("dialog", lambda dialog: (kinds.append(dialog.type), dialog.dismiss()))
    page.close(run_before_unload=True)
    expect(page.get_by_role("heading", name="Map editor")).to_be_visible()  # still open
    assert kinds == ["beforeunload"]


def test_a_page_load_asks_for_each_thing_once_and_finds_everything(
    stack: Stack, page: Page
) -> None:
    asked: list[str] = []
    missing: list[str] = []
    page.on("request", lambda request: asked.append(request.url.split("?")[0]))
    page.on("response", lambda response: response.status == 404 and missing.append(response.url))
    log_in_as(page, stack, "olga", "jobs")
    expect(page.get_by_test_id("jobs-table")).to_be_visible()
    page.wait_for_timeout(1500)  # the first snapshot has come and gone
    for path in ("/api/v1/map", "/api/v1/stations"):
        assert asked.count(stack.base_url + path) == 1, (path, asked)
    assert missing == []  # the favicon too
    icon = page.locator("link[rel=icon]").get_attribute("href")
    assert stack.base_url + icon in asked


def test_a_new_api_key_can_be_copied(stack: Stack, browser) -> None:
    context = browser.new_context(viewport={"width": 1280, "height": 800}, locale="en-US")
    context.grant_permissions(["clipboard-read", "clipboard-write"], origin=stack.base_url)
    page = context.new_page()
    try:
        log_in_as(page, stack, "admin", "admin")
        page.get_by_label("Key name").fill("copy test LIMS")
        page.get_by_role("button", name="Create key").click()
        key = page.get_by_test_id("api-key-value").inner_text()
        page.get_by_test_id("copy-api-key").click()
        expect(page.get_by_test_id("copy-api-key")).to_have_text("Copied")
        assert page.evaluate("navigator.clipboard.readText()") == key
    finally:
        context.close()


def test_an_admin_changes_a_users_role(stack: Stack, page: Page) -> None:
    ulla = {"username": "ulla", "password": "role-change-pass-7", "role": "viewer"}
    stack.api("POST", "/users", ulla)
    log_in_as(page, stack, "admin", "admin")
    page.get_by_label("Role of ulla").select_option("map_editor")
    expect(page.get_by_role("status").filter(has_text="ulla is now map editor")).to_be_visible()
    users = {u["username"]: u["role"] for u in stack.api("GET", "/users")}
    assert users["ulla"] == "map_editor"
    expect(page.get_by_label("Role of admin")).to_have_count(0)  # not one's own


def test_a_template_fills_the_form_and_repeat_last_resubmits(stack: Stack, page: Page) -> None:
    log_in_as(page, stack, "olga", "jobs")
    page.get_by_label("Source", exact=True).select_option(SOURCE)
    page.get_by_label("Destination", exact=True).select_option(DESTINATION)
    page.get_by_role("spinbutton", name="Priority").fill("7")
    page.get_by_role("button", name="Save as template").click()
    templates = page.get_by_test_id("job-templates")
    expect(templates).to_contain_text("priority 7")
    page.get_by_role("button", name="Submit job").click()
    expect(page.get_by_test_id("submit-result")).to_contain_text("submitted")
    first = int(page.get_by_test_id("submit-result").inner_text().split()[1])

    page.reload()  # kept in this browser
    expect(page.get_by_test_id("repeat-last")).to_contain_text("priority 7")
    page.get_by_test_id("repeat-last").click()
    expect(page.get_by_test_id("submit-result")).not_to_contain_text(f"Job {first} ")
    again = int(page.get_by_test_id("submit-result").inner_text().split()[1])
    repeated = stack.api("GET", f"/jobs/{again}")
    assert again != first
    assert (repeated["source"], repeated["destination"], repeated["priority"]) == (
        SOURCE,
        DESTINATION,
        7,
    )
    page.get_by_role("spinbutton", name="Priority").fill("1")
    # A template fills the form.
    templates.get_by_role("button", name=re.compile("^Sample prep.*priority 7$")).click()
    expect(page.get_by_role("spinbutton", name="Priority")).to_have_value("7")
    expect(page.get_by_label("Source", exact=True)).to_have_value(SOURCE)
    for job_id in (first, again):
        stack.wait_for(lambda j=job_id: job_done(stack, j), timeout=120)


def test_the_plan_shows_a_jobs_route_and_its_robots_trail(stack: Stack, page: Page) -> None:
    job = stack.api("POST", "/jobs", {"source": SOURCE, "destination": DESTINATION})
    log_in_as(page, stack, "olga", "live")
    page.get_by_label("Route of job").select_option(str(job["id"]))
    plan = page.locator("svg[data-testid=floor-plan]")
    route = plan.get_by_test_id("plan-route")
    expect(route.first).to_be_attached()
    planned = stack.api("GET", f"/jobs/{job['id']}/route")
    [leg] = [leg for leg in planned["legs"] if leg["kind"] == "drive" and leg["floor"] == 2]
    assert len(route.first.get_attribute("points").split()) == len(leg["points"])
    # The robot drives: its trail grows behind it.
    expect(plan.get_by_test_id("plan-trail")).to_be_attached(timeout=60_000)
    page.wait_for_function(
        """() => {
            const t = document.querySelector("[data-testid=plan-trail]");
            return t && t.getAttribute("points").split(" ").length >= 5;
        }""",
        timeout=60_000,
    )
    screenshot(page, "live-route")
    assert wait_idle(stack, job["id"])["status"] == "completed"
