"""The jobs list's search (`q`: id, external_ref, note) and its CSV export of the filtered
list: every page, newest first, streamed, with cells a spreadsheet would run as formulas
defused."""

from __future__ import annotations

import csv
import io

from tests.factories import login, user_headers

JOB = {"source": "st_sample_prep", "destination": "st_centrifuge"}


def submit(client, headers, **body) -> dict:
    answer = client.post("/api/v1/jobs", json={**JOB, **body}, headers=headers)
    assert answer.status_code == 201, answer.text
    return answer.json()


def ids(answer) -> list[int]:
    assert answer.status_code == 200, answer.text
    return [job["id"] for job in answer.json()]


def test_search_finds_jobs_by_id_ref_and_note_case_insensitively(client) -> None:
    headers = login(client)
    by_ref = submit(client, headers, external_ref="LIMS-Order-4711")
    by_note = submit(client, headers, note="Urgent: serum plate for Dr. Weiß")
    other = submit(client, headers, note="routine", external_ref="X-1")
    find = lambda q: ids(client.get("/api/v1/jobs", params={"q": q}, headers=headers))  # noqa: E731
    assert find("order-4711") == [by_ref["id"]]
    assert find("SERUM") == [by_note["id"]]
    assert find(str(other["id"])) == [other["id"]]
    assert find(f"#{other['id']}") == [other["id"]]
    assert find("nothing like it") == []
    # % and _ are text, not LIKE wildcards.
    assert find("%") == [] and find("_") == []
    # Search narrows the other filters, and pages with the cursor as they do.
    both = client.get("/api/v1/jobs", params={"q": "r", "limit": 1}, headers=headers)
    assert ids(both) == [other["id"]]
    cursor = both.headers["X-Next-Cursor"]
    after = client.get(
        "/api/v1/jobs", params={"q": "r", "limit": 1, "cursor": cursor}, headers=headers
    )
    assert ids(after) == [by_note["id"]]
    cancelled = client.get(
        "/api/v1/jobs", params={"q": "r", "status": "cancelled"}, headers=headers
    )
    assert ids(cancelled) == []


def test_search_too_long_or_bad_status_is_422_naming_the_parameter(client) -> None:
    headers = login(client)
    long = client.get("/api/v1/jobs", params={"q": "x" * 257}, headers=headers)
    assert long.status_code == 422 and long.json()["detail"][0]["loc"] == ["query", "q"]
    bad = client.get("/api/v1/jobs.csv", params={"status": "done"}, headers=headers)
    assert bad.status_code == 422 and "'done'" in bad.json()["detail"][0]["msg"]
    assert client.get("/api/v1/jobs.csv").status_code == 401


def test_csv_export_holds_every_filtered_job_and_defuses_formulas(client) -> None:
    headers = login(client)
    viewer = user_headers(client, "viewer")  # reading the list is every role's
    evil = submit(client, headers, note='=HYPERLINK("http://evil","click")', priority=7)
    plus = submit(client, headers, note="+1+1", external_ref="@SUM(A1)")
    plain = submit(client, headers, note="plain, with a comma\nand a new line")
    away = submit(client, headers, destination="st_plate_reader", note="elsewhere")
    answer = client.get("/api/v1/jobs.csv", params={"station": "st_centrifuge"}, headers=viewer)
    assert answer.status_code == 200, answer.text
    assert answer.headers["content-type"].startswith("text/csv")
    assert "attachment" in answer.headers["content-disposition"]
    rows = list(csv.DictReader(io.StringIO(answer.text)))
    assert [int(r["id"]) for r in rows] == [plain["id"], plus["id"], evil["id"]]
    assert away["id"] not in {int(r["id"]) for r in rows}
    by_id = {int(r["id"]): r for r in rows}
    assert by_id[evil["id"]]["note"] == '\'=HYPERLINK("http://evil","click")'
    assert by_id[evil["id"]]["priority"] == "7"
    assert by_id[plus["id"]]["note"] == "'+1+1"
    assert by_id[plus["id"]]["external_ref"] == "'@SUM(A1)"
    assert by_id[plain["id"]]["note"] == "plain, with a comma\nand a new line"
    assert by_id[plain["id"]]["status"] == "queued"
    assert by_id[plain["id"]]["created_at"].startswith("20")
    assert by_id[plain["id"]]["robot_id"] == ""


def test_csv_export_streams_past_one_batch(client, monkeypatch) -> None:
    from backend.api.routes import jobs

    monkeypatch.setattr(jobs, "CSV_BATCH", 3)  # seven jobs: three batches
    headers = login(client)
    made = [submit(client, headers, note=f"batch {n}")["id"] for n in range(7)]
    submit(client, headers, note="not this one")
    answer = client.get("/api/v1/jobs.csv", params={"q": "batch"}, headers=headers)
    rows = list(csv.DictReader(io.StringIO(answer.text)))
    assert [int(r["id"]) for r in rows] == sorted(made, reverse=True)
