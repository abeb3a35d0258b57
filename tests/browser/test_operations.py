"""Operators' commands on the Robots page and the elevator panel (issue 19: "what lab staff
expect"), in Chromium against the real stack (server, simulator, one agent).

The server asks the simulated car's controller for its floor and door; the tests run in
file order, each leaving the robot idle on its charger.
"""

from __future__ import annotations

import re
from collections.abc import Iterator

import pytest
from playwright.sync_api import Page, expect

from labfleet_cli.stack import Stack
from tests.browser.conftest import login, screenshot
from tests.integration.conftest import robots_ready

pytestmark = pytest.mark.browser

OPERATOR = ("olga", "operator-password-1")
UP = {"source": "st_sample_prep", "destination": "st_plate_reader"}  # floor 2 -> 3


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with Stack(tmp_path_factory.mktemp("ops") / "run") as running:
        running.start_sim(["1A"], speed=25)
        running.watch_sim_controllers()
        running.start_server()
        running.start_agent("1A")
        name, password = OPERATOR
        running.api("POST", "/users", {"username": name, "password": password, "role": "operator"})
        running.wait_for(lambda: robots_ready(running, ["1A"]), timeout=60)
        yield running


def open_page(page: Page, stack: Stack, route: str, user: tuple[str, str] | None = None) -> None:
    login(page, stack, *(user or ("admin", stack.admin_password)))
    expect(page.get_by_role("button", name="Log out")).to_be_visible()
    page.goto(f"{stack.base_url}/#/{route}")
    expect(page.locator("[data-testid=connection][data-state=open]")).to_be_attached()


def test_an_operator_pauses_resumes_and_takes_a_robot_out_of_service(
    stack: Stack, page: Page
) -> None:
    open_page(page, stack, "robots", OPERATOR)
    row = page.locator("tr[data-robot-id='1A']")
    row.get_by_role("button", name="Show robot 1A").click()
    detail = page.get_by_test_id("robot-detail")
    detail.get_by_role("button", name="Pause").click()
    expect(row.get_by_test_id("robot-set-by-operator")).to_have_text("paused")
    assert stack.api("GET", "/robots/1A")["paused"] is True
    # Paused, it is not sent anywhere.
    expect(detail.get_by_role("button", name="Send to charger")).to_be_disabled()
    detail.get_by_role("button", name="Resume").click()
    expect(row.get_by_test_id("robot-set-by-operator")).to_have_count(0)
    assert stack.api("GET", "/robots/1A")["paused"] is False
    detail.get_by_role("button", name="Send to charger").click()
    expect(detail.get_by_test_id("robot-command-result")).to_have_text(
        "Robot 1A drives to its charger."
    )
    take = detail.get_by_role("button", name="Take out of service")
    expect(take).to_be_disabled()  # a reason first
    detail.get_by_label("Reason for taking robot 1A out of service").fill("gripper repair")
    take.click()
    expect(row.get_by_test_id("robot-set-by-operator")).to_contain_text(
        "out of service: gripper repair (by olga"
    )
    expect(detail.get_by_test_id("robot-operator-state")).to_contain_text("gripper repair")
    robot = stack.api("GET", "/robots/1A")
    assert (robot["out_of_service"], robot["service_reason"]) == (True, "gripper repair")
    screenshot(page, "robot-commands")
    detail.get_by_role("button", name="Back in service").click()
    expect(row.get_by_test_id("robot-set-by-operator")).to_have_count(0)
    assert stack.api("GET", "/robots/1A")["out_of_service"] is False
    stack.wait_for(lambda: robots_ready(stack, ["1A"]), timeout=60)


def test_the_elevator_panel_shows_the_car_and_an_admin_takes_it_out_of_service(
    stack: Stack, page: Page
) -> None:
    open_page(page, stack, "elevators")
    car = page.locator("[data-testid=elevator-card][data-elevator-id=E1]")
    expect(car).to_have_attribute("data-controller", "ok", timeout=15_000)
    expect(car.get_by_test_id("car-floor")).to_have_text(re.compile(r"^[23]$"))
    expect(car.get_by_test_id("car-door")).to_have_text(re.compile(r"^(open|closed)"))
    expect(car.get_by_test_id("car-holder")).to_have_text("free")
    car.get_by_label("Reason for taking elevator E1 out of service").fill("door sensor repair")
    car.get_by_role("button", name="Take out of service").click()
    expect(car.get_by_test_id("elevator-E1-service-state")).to_contain_text(
        "out of service: door sensor repair (by admin"
    )
    job = stack.api("POST", "/jobs", UP)
    expect(car.get_by_test_id("car-held-jobs")).to_have_text(f"job {job['id']}")
    screenshot(page, "elevators")
    page.get_by_test_id("nav-jobs").click()
    row = page.locator(f"tr[data-job-id='{job['id']}']")
    expect(row.get_by_test_id("job-waiting-for")).to_have_text(
        "waiting: elevator E1 is out of service: door sensor repair"
    )
    expect(row).to_have_attribute("data-status", "queued")
    page.get_by_test_id("nav-elevators").click()
    car.get_by_role("button", name="Back in service").click()
    expect(car.get_by_test_id("elevator-E1-service-state")).to_have_text("in service")
    page.get_by_test_id("nav-jobs").click()
    expect(row).not_to_have_attribute("data-status", "queued", timeout=30_000)
    expect(row.get_by_test_id("job-waiting-for")).to_have_count(0)


def test_a_viewer_sees_the_panel_without_its_controls(stack: Stack, page: Page) -> None:
    stack.api("POST", "/users", {"username": "vera", "password": "viewer-password-1"})
    open_page(page, stack, "elevators", ("vera", "viewer-password-1"))
    car = page.locator("[data-testid=elevator-card][data-elevator-id=E1]")
    expect(car.get_by_test_id("car-controller")).to_contain_text("answers")
    expect(car.get_by_role("button", name="Take out of service")).to_have_count(0)
