"""The measurement sheet over REST: preview, apply as a new version, export, survey preview."""

from __future__ import annotations

import csv
import io

import openpyxl
import pytest

from tests.factories import login, user_headers

HEADER = ["floor", "from", "to", "dx", "dy", "orientation"]


def csv_bytes(rows: list[list[object]]) -> bytes:
    out = io.StringIO()
    writer = csv.writer(out)
    writer.writerow(HEADER)
    writer.writerows(rows)
    return out.getvalue().encode()


def xlsx_bytes(rows: list[list[object]]) -> bytes:
    book = openpyxl.Workbook()
    sheet = book.active
    sheet.append(HEADER)
    for row in rows:
        sheet.append(row)
    out = io.BytesIO()
    book.save(out)
    return out.getvalue()


def grid_rows(floor: int = 2, first_id: int = 2201, bad: int | None = None) -> list[list[object]]:
    """A 3 x 3 grid of landmarks 1 m apart, every neighbour measured (12 rows, 4 loops)."""
    rows: list[list[object]] = []
    for r in range(3):
        for c in range(3):
            here = first_id + 3 * r + c
            if c < 2:
                rows.append([floor, here, here + 1, 1.0, 0.0, ""])
            if r < 2:
                rows.append([floor, here, here + 3, 0.0, 1.0, ""])
    if bad is not None:
        rows[bad][3] = float(rows[bad][3]) + 0.3  # type: ignore[arg-type]
    return rows


def versions(client, headers) -> list[int]:
    return [v["version"] for v in client.get("/api/v1/map/versions", headers=headers).json()]


def post_sheet(client, headers, name: str, content: bytes, **params: str):
    return client.post(
        "/api/v1/map/sheet",
        params=params,
        files={"file": (name, content, "application/octet-stream")},
        headers=headers,
    )


@pytest.fixture
def editor(client) -> dict[str, str]:
    return user_headers(client, "map_editor")


def test_csv_preview_returns_positions_and_saves_nothing(client, editor) -> None:
    sheet = csv_bytes([[2, 2101, 2102, 1.5, 0.0, 90], [2, 2102, 2103, 1.5, 0.25, ""]])
    response = post_sheet(client, editor, "survey.csv", sheet)
    assert response.status_code == 200, response.text
    floor = response.json()["floors"]["2"]
    assert floor["origin_id"] == 2101
    assert floor["positions"] == {"2101": [0.0, 0.0], "2102": [1.5, 0.0], "2103": [3.0, 0.25]}
    assert [(r["from_id"], r["to_id"], r["outlier"], r["row"]) for r in floor["residuals"]] == [
        (2101, 2102, False, 1),  # the first row under the header is row 1, as in the editor
        (2102, 2103, False, 2),
    ]
    assert floor["measurements"][0]["orientation"] == 90
    assert response.json()["version"] is None
    assert versions(client, editor) == [1]


def test_xlsx_with_one_bad_row_is_422_naming_that_row_and_saves_nothing(client, editor) -> None:
    rows = grid_rows()
    rows[2][3] = "1,0 m"  # row 3 (the third under the header): dx is not a number
    response = post_sheet(client, editor, "survey.xlsx", xlsx_bytes(rows), apply="true")
    assert response.status_code == 422, response.text
    problems = response.json()["detail"]["problems"]
    assert [(p["row"], p["column"]) for p in problems] == [(3, "dx")]
    assert "1,0 m" in problems[0]["message"] and problems[0]["element"] == "row 3, column dx"
    assert versions(client, editor) == [1]


def test_xlsx_is_recognised_by_content_without_a_file_name_suffix(client, editor) -> None:
    response = post_sheet(client, editor, "upload", xlsx_bytes(grid_rows()))
    assert response.status_code == 200, response.text
    positions = response.json()["floors"]["2"]["positions"]
    assert positions["2209"] == pytest.approx([2.0, 2.0])


def test_outlier_is_flagged_in_preview_and_refused_on_apply(client, editor) -> None:
    # Row 4: 2202 -> 2205 off by 0.3 m, an edge of two loops: the culprit is known.
    sheet = csv_bytes(grid_rows(bad=3))
    preview = post_sheet(client, editor, "grid.csv", sheet).json()["floors"]["2"]
    flagged = [(r["row"], r["from_id"], r["to_id"]) for r in preview["residuals"] if r["outlier"]]
    assert flagged == [(4, 2202, 2205)]
    assert [r["row"] for r in preview["residuals"] if r["suspect"]] == [4]
    assert preview["positions"]["2205"] == pytest.approx([1.0, 1.0])

    response = post_sheet(client, editor, "grid.csv", sheet, apply="true")
    assert response.status_code == 422
    problems = response.json()["detail"]["problems"]
    assert [p["row"] for p in problems] == [4] and "does not fit" in problems[0]["message"]
    assert problems[0]["message"].startswith("row 4 (2202 -> 2205)") and problems[0]["override"]
    assert versions(client, editor) == [1]


def test_an_outlier_on_a_corner_names_both_suspects(client, editor) -> None:
    # Row 5: 2203 -> 2206 off by 0.3 m. Corner 2203 is fixed by two offsets, both in
    # one loop only: they miss by the same amount and either may be the wrong one.
    sheet = csv_bytes(grid_rows(bad=4))
    preview = post_sheet(client, editor, "grid.csv", sheet).json()["floors"]["2"]
    suspects = [(r["row"], r["from_id"], r["to_id"]) for r in preview["residuals"] if r["suspect"]]
    assert suspects == [(3, 2202, 2203), (5, 2203, 2206)]
    assert len([r for r in preview["residuals"] if r["outlier"]]) == 1
    assert preview["positions"]["2206"] == pytest.approx([2.0, 1.0])  # off the corner: sure

    response = post_sheet(client, editor, "grid.csv", sheet, apply="true")
    assert response.status_code == 422
    [problem] = response.json()["detail"]["problems"]
    assert problem["message"].startswith("row 3 or row 5 (2202 -> 2203 or 2203 -> 2206)")
    assert "landmark 2203 is fixed by these 2 offsets only" in problem["message"]
    assert "cannot tell which" in problem["message"]
    assert versions(client, editor) == [1]


def test_apply_saves_measurements_and_positions_as_a_new_version(client, editor) -> None:
    exported = client.get("/api/v1/map/sheet", params={"format": "csv"}, headers=editor)
    table = list(csv.reader(io.StringIO(exported.text)))
    assert table[1][:3] == ["2", "2101", "2102"]
    table[1][3] = "1.55"  # re-measured: 2102 is 5 cm further from 2101
    out = io.StringIO()
    csv.writer(out).writerows(table)

    response = post_sheet(
        client, editor, "resurvey.csv", out.getvalue().encode(), apply="true", note="re-measured"
    )
    assert response.status_code == 201, response.text
    assert response.json()["version"] == 2
    assert response.json()["floors"]["2"]["positions"]["2103"] == pytest.approx([3.05, 0.0])
    current = client.get("/api/v1/map", headers=editor).json()
    assert (current["version"], current["created_by"], current["note"]) == (
        2,
        "map_editor-user",
        "re-measured",
    )
    floor = current["building"]["floors"][0]
    landmarks = {lm["id"]: lm for lm in floor["landmarks"]}
    assert (landmarks[2102]["x"], landmarks[2102]["orientation"]) == (1.55, 90.0)
    assert floor["measurements"][0]["dx"] == 1.55
    assert versions(client, editor) == [2, 1]


def test_apply_to_a_floor_the_map_lacks_is_422_and_saves_nothing(client, editor) -> None:
    sheet = csv_bytes([[2, 2101, 2102, 1.5, 0, ""], [7, 7101, 7102, 1.0, 0, ""]])
    response = post_sheet(client, editor, "survey.csv", sheet, apply="true")
    assert response.status_code == 422
    problems = response.json()["detail"]["problems"]
    assert [(p["row"], p["column"]) for p in problems] == [(2, "floor")]
    assert versions(client, editor) == [1]


def test_apply_that_fails_validation_is_422_and_saves_nothing(client, editor) -> None:
    # Landmark 3101 belongs to floor 3; measuring it on floor 2 uses its ID twice.
    sheet = csv_bytes([[2, 2101, 3101, 1.0, 0, ""]])
    response = post_sheet(client, editor, "survey.csv", sheet, apply="true")
    assert response.status_code == 422
    problems = response.json()["detail"]["problems"]
    assert any("3101" in p["element"] and "also used" in p["message"] for p in problems)
    assert versions(client, editor) == [1]


def test_sheet_without_header_columns_is_422_on_the_header_row(client, editor) -> None:
    response = post_sheet(client, editor, "x.csv", b"floor,from,to\n2,2101,2102\n")
    assert response.status_code == 422
    problems = response.json()["detail"]["problems"]
    assert {(p["row"], p["column"]) for p in problems} == {(0, "dx"), (0, "dy"), (0, "orientation")}
    assert problems[0]["element"].startswith("header row, column")


def test_broken_xlsx_is_422_naming_the_uploaded_file(client, editor) -> None:
    response = post_sheet(client, editor, "broken.xlsx", b"PK\x03\x04 not really a workbook")
    assert response.status_code == 422
    (problem,) = response.json()["detail"]["problems"]
    assert problem["row"] == 0 and "broken.xlsx" in problem["message"]
    assert "labfleet-sheet-" not in problem["message"]


def test_non_utf8_csv_is_422(client, editor) -> None:
    response = post_sheet(client, editor, "x.csv", csv_bytes([]) + b"2,\xff\xfe,1\n")
    assert response.status_code == 422
    assert "UTF-8" in response.json()["detail"]["problems"][0]["message"]


def test_sheet_over_5_mb_is_413(client, editor) -> None:
    big = csv_bytes([]) + b"\n" * (5 * 1024 * 1024)
    response = post_sheet(client, editor, "big.csv", big)
    assert response.status_code == 413
    assert "5 MB" in response.json()["detail"]["message"]


def test_export_xlsx_has_the_sheet_layout_and_reads_back(client) -> None:
    viewer = user_headers(client, "viewer")
    response = client.get("/api/v1/map/sheet", params={"format": "xlsx"}, headers=viewer)
    assert response.status_code == 200
    assert "labfleet-map-v1.xlsx" in response.headers["content-disposition"]
    book = openpyxl.load_workbook(io.BytesIO(response.content))
    table = [list(r) for r in book.worksheets[0].iter_rows(values_only=True)]
    assert table[0] == HEADER
    assert table[1] == [2, 2101, 2102, 1.5, 0, 90]
    assert len(table) == 1 + 24 + 17  # header + both floors' measurements
    editor = user_headers(client, "map_editor")
    again = post_sheet(client, editor, "export.xlsx", response.content)
    assert again.status_code == 200
    assert again.json()["floors"]["3"]["positions"]["3113"] == pytest.approx([23.0, 0.0])


def test_export_unknown_format_is_422(client) -> None:
    response = client.get("/api/v1/map/sheet", params={"format": "ods"}, headers=login(client))
    assert response.status_code == 422


def test_survey_preview_solves_loops_and_saves_nothing(client, editor) -> None:
    measurements = [
        {"from_id": f, "to_id": t, "dx": dx, "dy": dy}
        for _, f, t, dx, dy, _ in grid_rows(floor=3, first_id=3201, bad=3)
    ]
    response = client.post(
        "/api/v1/map/survey", json={"floor": 3, "measurements": measurements}, headers=editor
    )
    assert response.status_code == 200, response.text
    body = response.json()
    assert body["origin_id"] == 3201 and body["positions"]["3209"] == pytest.approx([2.0, 2.0])
    assert [(r["from_id"], r["to_id"]) for r in body["residuals"] if r["outlier"]] == [(3202, 3205)]
    assert versions(client, editor) == [1]


def test_survey_preview_keeps_the_origin_landmark_position(client, editor) -> None:
    response = client.post(
        "/api/v1/map/survey",
        json={
            "floor": 2,
            "origin_id": 2105,
            "measurements": [{"from_id": 2105, "to_id": 2199, "dx": 0.5, "dy": -1.0}],
        },
        headers=editor,
    )
    assert response.json()["positions"] == {"2105": [6.333, 0.0], "2199": [6.833, -1.0]}


def test_survey_preview_unknown_origin_is_422(client, editor) -> None:
    response = client.post(
        "/api/v1/map/survey",
        json={
            "floor": 2,
            "origin_id": 9,
            "measurements": [{"from_id": 2101, "to_id": 2102, "dx": 1, "dy": 0}],
        },
        headers=editor,
    )
    assert response.status_code == 422
    assert response.json()["detail"]["problems"][0]["element"] == "origin_id"


def test_operator_may_not_import_sheets_or_preview_surveys(client) -> None:
    operator = user_headers(client, "operator")
    sheet = csv_bytes([[2, 2101, 2102, 1.5, 0, ""]])
    assert post_sheet(client, operator, "s.csv", sheet).status_code == 403
    assert post_sheet(client, operator, "s.csv", sheet, apply="true").status_code == 403
    survey = client.post(
        "/api/v1/map/survey", json={"floor": 2, "measurements": []}, headers=operator
    )
    assert survey.status_code == 403
    assert versions(client, operator) == [1]
