"""Saving a map whose survey does not fit (issue 19): refused with 422 naming the rows unless
forced, and the version records who forced it and what; one solver for the CLI, the API and
the editor (`maps.survey`), which says "row 1 or row 2" where the culprit cannot be known."""

from __future__ import annotations

import csv
import io
import pathlib
import re

import pytest

from maps.cli import main as labfleet_map
from maps.io import default_building_path, load_building
from tests.factories import login, user_headers

# Floor 2 of the sample map is a chain 2101 -> 2102 -> ... (row k is measurement k). Two
# more measurements 2101 -> 2103 close loops over rows 1 and 2, which now lie in series
# through landmark 2102: when row 1 is 0.3 m off, rows 1 and 2 miss alike.
CLOSING = [{"from_id": 2101, "to_id": 2103, "dx": 3.0, "dy": 0.0}] * 2
PAIR = "row 1 or row 2 (2101 -> 2102 or 2102 -> 2103)"


def versions(client, headers) -> list[dict]:
    return client.get("/api/v1/map/versions", headers=headers).json()


def bad_building(client, headers) -> dict:
    building = client.get("/api/v1/map", headers=headers).json()["building"]
    floor = building["floors"][0]
    floor["measurements"] += CLOSING
    floor["measurements"][0]["dx"] += 0.3
    return building


@pytest.fixture
def editor(client) -> dict[str, str]:
    return user_headers(client, "map_editor", "erika")


def test_a_survey_that_does_not_fit_is_422_naming_both_rows_and_saves_nothing(
    client, editor
) -> None:
    response = client.put(
        "/api/v1/map", json={"building": bad_building(client, editor)}, headers=editor
    )
    assert response.status_code == 422, response.text
    [problem] = response.json()["detail"]["problems"]
    assert problem["override"] is True and problem["element"] == "floor 2 / measurement 1"
    assert problem["message"].startswith(PAIR)
    assert "landmark 2102 is fixed by these 2 offsets only (one loop)" in problem["message"]
    assert [v["version"] for v in versions(client, editor)] == [1]


def test_force_saves_it_and_the_version_records_who_and_what(client, editor) -> None:
    building = bad_building(client, editor)
    response = client.put(
        "/api/v1/map",
        params={"force": "true"},
        json={"building": building, "note": "as measured"},
        headers=editor,
    )
    assert response.status_code == 201, response.text
    saved = response.json()
    assert saved["forced_by"] == "erika" and saved["created_by"] == "erika"
    [override] = saved["overrides"]
    assert override.startswith(f"floor 2 / measurement 1: {PAIR}")
    listed = versions(client, editor)[0]
    assert (listed["version"], listed["forced_by"], listed["overrides"]) == (2, "erika", [override])
    # A version saved without problems records none.
    assert (
        versions(client, editor)[1]["forced_by"] is None
        and versions(client, editor)[1]["overrides"] == []
    )


def test_force_does_not_save_a_map_that_cannot_work(client, editor) -> None:
    building = bad_building(client, editor)
    floor = building["floors"][0]
    floor["landmarks"].append(dict(floor["landmarks"][0]))  # landmark ID used twice
    response = client.put(
        "/api/v1/map", params={"force": "true"}, json={"building": building}, headers=editor
    )
    assert response.status_code == 422
    problems = response.json()["detail"]["problems"]
    assert any("used" in p["message"] and "override" not in p for p in problems)
    assert [v["version"] for v in versions(client, editor)] == [1]


def test_element_routes_and_sheet_apply_need_force_too(client, editor) -> None:
    measurements = bad_building(client, editor)["floors"][0]["measurements"]
    url = "/api/v1/map/floors/2/measurements"
    refused = client.put(url, json=measurements, headers=editor)
    assert refused.status_code == 422 and refused.json()["detail"]["problems"][0]["override"]
    forced = client.put(url, params={"force": "true"}, json=measurements, headers=editor)
    assert forced.status_code == 201, forced.text
    assert forced.json()["forced_by"] == "erika"


def _sheet(measurements: list[dict]) -> bytes:
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(["floor", "from", "to", "dx", "dy", "orientation"])
    for m in measurements:
        writer.writerow([2, m["from_id"], m["to_id"], m["dx"], m["dy"], ""])
    return out.getvalue().encode()


def test_the_cli_the_sheet_preview_and_the_editors_survey_agree(
    client, editor, tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    measurements = bad_building(client, editor)["floors"][0]["measurements"]
    sheet = tmp_path / "floor2.csv"
    sheet.write_bytes(_sheet(measurements))

    # The editor's call (as the map editor types): rows of its table, 1, 2, ...
    typed = client.post(
        "/api/v1/map/survey", json={"floor": 2, "measurements": measurements}, headers=editor
    )
    assert typed.status_code == 200, typed.text
    typed = typed.json()
    previewed = client.post(
        "/api/v1/map/sheet",
        files={"file": ("floor2.csv", sheet.read_bytes(), "text/csv")},
        headers=editor,
    ).json()["floors"]["2"]

    out = tmp_path / "surveyed.yaml"
    assert (
        labfleet_map(
            ["map", "survey", str(sheet), "--map", str(default_building_path()), "--out", str(out)]
        )
        == 1
    )
    printed = capsys.readouterr().out
    cli_floor = load_building(out).floors[0]
    cli_positions = {lm.id: (lm.x, lm.y) for lm in cli_floor.landmarks}
    cli_flags = {
        int(row): kind.lower()
        for row, kind in re.findall(
            r"row (\d+): \d+ -> \d+ residual [\d.]+ cm  (OUTLIER|SUSPECT)", printed
        )
    }

    for survey in (typed, previewed):
        assert survey["origin_id"] == 2101 == cli_floor.origin_landmark
        positions = {int(k): tuple(v) for k, v in survey["positions"].items()}
        assert positions.keys() == cli_positions.keys()
        assert all(positions[k] == pytest.approx(cli_positions[k], abs=1e-9) for k in positions)
        flags = {r["row"]: r["flag"] for r in survey["residuals"] if r["flag"]}
        assert flags == cli_flags == {1: "outlier", 2: "suspect"}
        assert [r["message"] for r in survey["residuals"] if r["flag"]] == [
            survey["problems"][0]
        ] * 2
    assert typed["problems"] == previewed["problems"]
    assert typed["problems"][0].startswith(PAIR)
    assert f"check: {PAIR}" in printed
    assert positions[2102] == pytest.approx((1.5, 0.0))  # from row 2; row 1 is left out


def test_the_editors_draft_origin_and_row_numbers_are_used(client, editor) -> None:
    response = client.post(
        "/api/v1/map/survey",
        json={
            "floor": 2,
            "measurements": [{"from_id": 2101, "to_id": 2102, "dx": 1.0, "dy": 0.0}],
            "rows": [7],
            "origin_landmark": 2102,
            "landmarks": [{"id": 2102, "x": 5.0, "y": 1.0, "orientation": 0.0, "height": 2.4}],
        },
        headers=editor,
    )
    body = response.json()
    assert body["origin_id"] == 2102 and body["positions"] == {
        "2101": [4.0, 1.0],
        "2102": [5.0, 1.0],
    }
    assert body["residuals"][0]["row"] == 7
    mismatch = client.post(
        "/api/v1/map/survey",
        json={"floor": 2, "measurements": [CLOSING[0]], "rows": [1, 2]},
        headers=editor,
    )
    assert (
        mismatch.status_code == 422
        and mismatch.json()["detail"]["problems"][0]["element"] == "rows"
    )
    assert login(client)  # the server is still up
