"""The web app in German: chosen from the browser's language, switchable, remembered, with
dates in the user's locale; no text the app translates is left in English."""

from __future__ import annotations

import re
from collections.abc import Iterator
from pathlib import Path

import pytest
from playwright.sync_api import Browser, Page, expect

from labfleet_cli.stack import Stack
from tests.browser.conftest import screenshot

pytestmark = pytest.mark.browser

GERMAN = Path(__file__).resolve().parents[2] / "frontend" / "src" / "locales" / "de.ts"


def english_texts_with_german() -> set[str]:
    """The English keys of the German dictionary whose German differs (placeholder-free)."""
    pairs = re.findall(r'^\s*"?([^":\n]+?)"?: "([^"]*)",$', GERMAN.read_text(), re.M)
    return {en for en, de in pairs if en != de and "{" not in en}


@pytest.fixture(scope="module")
def stack(tmp_path_factory: pytest.TempPathFactory) -> Iterator[Stack]:
    with Stack(tmp_path_factory.mktemp("german") / "run") as running:
        running.start_server()
        yield running


@pytest.fixture
def german_page(browser: Browser) -> Iterator[Page]:
    context = browser.new_context(viewport={"width": 1280, "height": 800}, locale="de-DE")
    yield context.new_page()
    context.close()


# Names that happen to be English words: the logged-in admin's username (top bar, users table).
USER_DATA = frozenset({"admin"})


def english_left(page: Page) -> list[str]:
    """Visible text nodes (and labels) that are an English key of the dictionary."""
    shown: list[str] = page.evaluate(
        """() => {
          const out = [];
          const app = document.getElementById("app");
          const walk = document.createTreeWalker(app, NodeFilter.SHOW_TEXT);
          for (let n = walk.nextNode(); n; n = walk.nextNode()) {
            const el = n.parentElement;
            const text = n.textContent.trim();
            if (el && el.offsetParent !== null && text) out.push(text);
          }
          for (const el of document.querySelectorAll("#app [aria-label], #app [placeholder]"))
            out.push(el.getAttribute("aria-label") || el.getAttribute("placeholder"));
          return out;
        }"""
    )
    english = english_texts_with_german()
    return sorted({s for s in shown if s in english and s not in USER_DATA})


def test_a_german_browser_gets_the_app_in_german(stack: Stack, german_page: Page) -> None:
    page = german_page
    page.goto(stack.base_url + "/")
    expect(page.locator("html")).to_have_attribute("lang", "de")
    page.get_by_label("Benutzername").fill("admin")
    page.get_by_label("Passwort").fill(stack.admin_password)
    page.get_by_role("button", name="Anmelden").click()
    expect(page.get_by_role("button", name="Abmelden")).to_be_visible()
    nav = page.get_by_role("navigation", name="Hauptmenü")
    for word in ("Aufträge", "Roboter", "Live-Ansicht", "Meldungen", "Karteneditor", "Verwaltung"):
        expect(nav.get_by_role("link", name=word)).to_be_visible()
    expect(page.get_by_test_id("whoami")).to_contain_text("(Administrator)")

    expect(page.get_by_role("button", name="Auftrag senden")).to_be_visible()  # the jobs page
    expect(page.get_by_label("Quelle")).to_be_visible()
    assert english_left(page) == []
    screenshot(page, "jobs-de")

    page.goto(stack.base_url + "/#/admin")
    expect(page.get_by_role("heading", name="API-Schlüssel")).to_be_visible()
    expect(page.get_by_role("button", name="Benutzer anlegen")).to_be_visible()
    # The admin's own row: created today, so the time reads as German time (two-digit hours).
    expect(page.locator("table").first).to_contain_text(re.compile(r"\d{2}:\d{2}:\d{2}"))
    assert english_left(page) == []
    screenshot(page, "admin-de")

    page.goto(stack.base_url + "/#/alerts")
    expect(page.get_by_role("heading", name="Meldungsverlauf")).to_be_visible()
    expect(page.get_by_label("Schweregrad")).to_be_visible()
    assert english_left(page) == []
    screenshot(page, "alert-history-de")

    page.goto(stack.base_url + "/#/live")
    expect(page.get_by_role("heading", name="Grundriss")).to_be_visible()
    assert english_left(page) == []

    page.goto(stack.base_url + "/#/robots")
    expect(page.get_by_role("heading", name="Flotte")).to_be_visible()
    assert english_left(page) == []

    page.goto(stack.base_url + "/#/elevators")
    expect(page.get_by_role("heading", name="Aufzug E1")).to_be_visible()
    assert english_left(page) == []

    page.goto(stack.base_url + "/#/map")
    expect(page.get_by_role("button", name="Karte speichern")).to_be_visible()
    expect(page.get_by_role("tab", name=re.compile("^Messungen"))).to_be_visible()
    expect(page.get_by_test_id("survey-summary")).to_contain_text("Ursprung 2101")  # solved
    assert english_left(page) == []
    screenshot(page, "map-editor-de")


def test_the_language_switch_is_remembered(stack: Stack, german_page: Page) -> None:
    page = german_page
    page.goto(stack.base_url + "/")
    expect(page.get_by_role("button", name="Anmelden")).to_be_visible()
    page.get_by_label("Sprache").select_option("en")
    expect(page.get_by_role("button", name="Log in")).to_be_visible()
    expect(page.locator("html")).to_have_attribute("lang", "en")
    page.reload()
    expect(page.get_by_role("button", name="Log in")).to_be_visible()
    page.get_by_label("Language").select_option("de")
    expect(page.get_by_role("button", name="Anmelden")).to_be_visible()
