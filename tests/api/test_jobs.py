"""Job submission: station checks naming the field, idempotency, listing, cancel."""

from __future__ import annotations

from concurrent.futures import ThreadPoolExecutor

from tests.factories import api_key_headers, login


def post_job(client, headers, **body):
    body.setdefault("source", "st_sample_prep")
    body.setdefault("destination", "st_centrifuge")
    return client.post("/api/v1/jobs", json=body, headers=headers)


def test_create_job_is_queued_with_floors(client) -> None:
    response = post_job(client, login(client), destination="st_plate_reader", priority=3)
    assert response.status_code == 201
    job = response.json()
    assert job["status"] == "queued"
    assert (job["source_floor"], job["destination_floor"], job["floors"]) == (2, 3, [2, 3])
    assert job["events"][0]["kind"] == "created"


def test_create_job_unknown_station_is_422(client) -> None:
    headers = login(client)
    for field in ("source", "destination"):
        response = post_job(client, headers, **{field: "st_nowhere"})
        assert response.status_code == 422
        detail = response.json()["detail"]
        assert detail[0]["loc"] == ["body", field]
        assert "st_nowhere" in detail[0]["msg"]


def test_create_job_charger_or_same_station_is_422(client) -> None:
    headers = login(client)
    response = post_job(client, headers, source="ch_2a")
    assert response.status_code == 422 and response.json()["detail"][0]["loc"] == ["body", "source"]
    response = post_job(client, headers, destination="st_sample_prep")
    assert response.json()["detail"][0]["loc"] == ["body", "destination"]


def test_create_job_missing_field_is_422(client) -> None:
    response = client.post("/api/v1/jobs", json={"source": "st_sample_prep"}, headers=login(client))
    assert response.status_code == 422
    assert response.json()["detail"][0]["loc"] == ["body", "destination"]


def test_idempotency_key_returns_same_job(client) -> None:
    headers = {**api_key_headers(client), "Idempotency-Key": "lims-order-1"}
    first = post_job(client, headers)
    second = post_job(client, headers)
    assert (first.status_code, second.status_code) == (201, 200)
    assert first.json()["id"] == second.json()["id"]
    assert len(client.get("/api/v1/jobs", headers=headers).json()) == 1


def test_idempotency_key_under_concurrency_makes_one_job(client) -> None:
    headers = {**api_key_headers(client), "Idempotency-Key": "same-key"}
    with ThreadPoolExecutor(8) as pool:
        responses = list(pool.map(lambda _: post_job(client, headers), range(16)))
    assert {r.json()["id"] for r in responses} == {responses[0].json()["id"]}
    assert sorted(r.status_code for r in responses).count(201) == 1


def test_list_jobs_filters_by_status(client) -> None:
    headers = login(client)
    job_id = post_job(client, headers).json()["id"]
    post_job(client, headers)
    assert (
        client.post(f"/api/v1/jobs/{job_id}/cancel", headers=headers).json()["status"]
        == "cancelled"
    )
    cancelled = client.get("/api/v1/jobs?status=cancelled", headers=headers).json()
    assert [j["id"] for j in cancelled] == [job_id]
    assert len(client.get("/api/v1/jobs?status=queued,cancelled", headers=headers).json()) == 2
    assert client.get("/api/v1/jobs?status=bogus", headers=headers).status_code == 422


def test_cancel_ended_job_is_409_and_unknown_404(client) -> None:
    headers = login(client)
    job_id = post_job(client, headers).json()["id"]
    client.post(f"/api/v1/jobs/{job_id}/cancel", headers=headers)
    assert client.post(f"/api/v1/jobs/{job_id}/cancel", headers=headers).status_code == 409
    assert client.post("/api/v1/jobs/9999/cancel", headers=headers).status_code == 404
    assert client.get("/api/v1/jobs/9999", headers=headers).status_code == 404


def test_stations_list(client) -> None:
    stations = client.get("/api/v1/stations?floor=3", headers=login(client)).json()
    assert {s["floor"] for s in stations} == {3}
    assert "st_plate_reader" in {s["id"] for s in stations}


def test_a_jobs_route_follows_the_backbone_and_rides_the_elevator(client) -> None:
    headers = login(client)
    body = {"source": "st_sample_prep", "destination": "st_archive"}
    job = client.post("/api/v1/jobs", json=body, headers=headers).json()
    route = client.get(f"/api/v1/jobs/{job['id']}/route", headers=headers)
    assert route.status_code == 200, route.text
    body = route.json()
    kinds = [leg["kind"] for leg in body["legs"]]
    assert kinds == ["drive", "ride", "drive"]  # floor 2, the car, floor 3
    first, ride, last = body["legs"]
    assert (first["floor"], ride["from_floor"], ride["to_floor"], last["floor"]) == (2, 2, 3, 3)
    assert len(first["points"]) == len(first["nodes"]) >= 2
    assert body["length_m"] > 0 and body["cost_s"] > body["length_m"] / 2  # a ride costs time
    missing = client.get("/api/v1/jobs/999999/route", headers=headers)
    assert missing.status_code == 404
