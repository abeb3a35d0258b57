"""The ETA estimator (backend.fleet.eta) on hand-worked values.

The building: floor 0 is a straight backbone charger `ch` (x=0) - source `s` (10) -
destination `d` (20) - elevator entry `lift` (30) - cabin `cab` (31); floor 1 has `cab`,
`lift` and `u` (x=20). The router drives 0.5 m/s (2 model seconds a metre); a ride is
`elevator_wait_s` 20 s of entry and 4 s per floor + 3 s of doors of ride (27 s). The agent
drives a leg into a car only up to the node before its entry point, and a leg out of it from
the exit point on (the elevator handler drives the rest, holding the car): from s, the drive
is s-d (20 s), the entry 20 s + d-lift-cab (22 s), the ride 7 s + cab-lift on floor 1 (2 s).
Priors: 10 s per grasp or place, 20 s to dock, 1 % charge a minute.
"""

from __future__ import annotations

from datetime import UTC, datetime, timedelta

import pytest

from backend.fleet.eta import (
    EtaEstimator,
    EtaModel,
    FleetEta,
    JobPlan,
    Learned,
    RobotPlan,
    Step,
)
from backend.fleet.jobs import JobEventRecord, JobRecord
from backend.fleet.robots import RobotLive
from backend.settings import Settings
from backend.states import JobStatus
from maps.model import Building, Elevator, Floor, Node, Path, Station
from maps.routing import Router
from robot_agent import protocol as p

CH, S, D, U = (0, "ch"), (0, "s"), (0, "d"), (1, "u")
MODEL = EtaModel(arm_s=10.0, docking_s=20.0, charge_percent_per_s=1 / 60)


def building() -> Building:
    ground = Floor(
        number=0,
        nodes=[
            Node(id="ch", x=0, y=0),
            Node(id="s", x=10, y=0),
            Node(id="d", x=20, y=0),
            Node(id="lift", x=30, y=0, kind="elevator_entry"),
            Node(id="cab", x=31, y=0, kind="cabin"),
        ],
        paths=[
            Path(id="bb0", kind="backbone", nodes=["ch", "s", "d", "lift"]),
            Path(id="el0", kind="elevator", nodes=["lift", "cab"]),
        ],
        stations=[
            Station(id="st_ch", name="charger", kind="charger", node="ch"),
            Station(id="s", name="source", node="s"),
            Station(id="d", name="destination", node="d"),
        ],
    )
    upper = Floor(
        number=1,
        nodes=[
            Node(id="u", x=20, y=0),
            Node(id="lift", x=30, y=0, kind="elevator_entry"),
            Node(id="cab", x=31, y=0, kind="cabin"),
        ],
        paths=[
            Path(id="bb1", kind="backbone", nodes=["u", "lift"]),
            Path(id="el1", kind="elevator", nodes=["lift", "cab"]),
        ],
    )
    lift = Elevator(
        id="E", entries={0: "lift", 1: "lift"}, cabins={0: "cab", 1: "cab"}, cabin_landmark=99
    )
    return Building(name="eta", floors=[ground, upper], elevators=[lift])


@pytest.fixture(scope="module")
def router() -> Router:
    return Router(building(), speed_m_s=0.5, elevator_wait_s=20.0, door_s=4.0)


def estimator(router: Router, learned: Learned | None = None, **model: float) -> EtaEstimator:
    est = EtaEstimator(EtaModel(**{**MODEL.__dict__, **model}), learned)
    est.use(router)
    return est


def robot(robot_id: str = "1A", battery: float = 90.0, node=CH, **more) -> RobotPlan:
    return RobotPlan(robot_id, True, battery, node, CH, **more)


def test_a_drive_is_the_route_cost_less_its_rides_split_by_length(router: Router) -> None:
    est = estimator(router)
    assert est.drive(CH, S) == [Step("drive", 20.0, metres=10.0)]
    steps = est.drive(S, U)  # 21 m on floor 0, the ride, 11 m on floor 1: 91 s in all
    assert [(s.kind, round(s.model_s, 6), round(s.metres, 6)) for s in steps] == [
        ("drive", 20.0, 10.0),  # s-d: the agent stops before the entry point
        ("elevator_entry", 42.0, 11.0),  # the handler drives d-lift-cab
        ("elevator_ride", 9.0, 1.0),  # and out of the cabin to the exit point
        ("drive", 20.0, 10.0),
    ]
    assert sum(s.model_s for s in steps) == pytest.approx(router.route(S, U).cost_s)


def test_a_queued_job_on_a_free_robot(router: Router) -> None:
    est = estimator(router)
    eta = est.estimate([robot()], [], [JobPlan(1, S, D)])[1]
    # drive 20 + grasp 10 = 30; + drive 20 + place 10 = 60
    assert (eta.pickup_s, eta.delivery_s) == pytest.approx((30.0, 60.0))


def test_a_queued_job_waits_for_the_busy_robot_to_be_home(router: Router) -> None:
    est = estimator(router)
    running = JobPlan(1, S, D, robot_id="1A", phase="to_source")
    etas = est.estimate([robot()], [running], [JobPlan(2, S, D)])
    assert (etas[1].pickup_s, etas[1].delivery_s) == pytest.approx((30.0, 60.0))
    # Job 1 is done at 120 (home 40, dock 20); job 2 then runs as job 1 did.
    assert (etas[2].pickup_s, etas[2].delivery_s) == pytest.approx((150.0, 180.0))


def test_the_front_of_the_queue_goes_to_the_robot_with_most_charge(router: Router) -> None:
    est = estimator(router)
    far = robot("1A", battery=80.0, node=D)  # 20 m further from s
    near = robot("2B", battery=70.0, node=CH)
    etas = est.estimate([near, far], [], [JobPlan(1, S, D), JobPlan(2, S, D)])
    assert etas[1].pickup_s == pytest.approx(30.0)  # 1A (80 %) starts at d: 20 s to s
    assert etas[2].pickup_s == pytest.approx(30.0)  # 2B from its charger, also 20 s


def test_learned_ratios_scale_the_model(router: Router) -> None:
    learned = Learned()
    learned.observe("drive", 40.0, 80.0)  # drives take twice the model
    est = estimator(router, learned)
    eta = est.estimate([robot()], [], [JobPlan(1, S, D)])[1]
    assert (eta.pickup_s, eta.delivery_s) == pytest.approx((60.0, 120.0))  # not seen: x2 too
    learned.observe("grasping", 10.0, 5.0)  # grasps take half; the rest: 85 s / 50 s
    eta = est.estimate([robot()], [], [JobPlan(1, S, D)])[1]
    assert eta.pickup_s == pytest.approx(40.0 + 5.0)
    assert eta.delivery_s == pytest.approx(45.0 + 40.0 + 10.0 * 1.7)


def test_a_ratio_weighs_long_observations_more() -> None:
    learned = Learned()
    learned.observe("drive", 2.0, 8.0)  # a short drive: mostly the fixed cost of stopping
    learned.observe("drive", 60.0, 72.0)
    assert learned.factor("drive") == pytest.approx(80.0 / 62.0)


def test_a_running_job_counts_the_time_spent_in_its_phase(router: Router) -> None:
    est = estimator(router)
    job = JobPlan(1, S, D, robot_id="1A", phase="grasping", phase_spent_s=4.0)
    eta = est.estimate([robot(node=S)], [job], [])[1]
    assert (eta.pickup_s, eta.delivery_s) == pytest.approx((6.0, 36.0))
    placing = JobPlan(1, S, D, "1A", "placing", 25.0, picked_up=True)  # longer than modelled
    eta = est.estimate([robot(node=D)], [placing], [])[1]
    assert (eta.pickup_s, eta.delivery_s) == (None, 0.0)


def test_a_robot_in_the_elevator_goes_on_from_its_ride(router: Router) -> None:
    est = estimator(router)
    at_lift = robot(node=(0, "lift"), holds="E")
    job = JobPlan(1, S, U, "1A", "elevator_entry", 5.0, picked_up=True)
    eta = est.estimate([at_lift], [job], [])[1]
    # At the entry point: entry 20 + lift-cab 2 s, 5 s spent; ride 7 + 2, 20 s on, place.
    assert eta.delivery_s == pytest.approx(17.0 + 9.0 + 20.0 + 10.0)
    riding = JobPlan(1, S, U, "1A", "elevator_ride", 3.0, picked_up=True)
    eta = est.estimate([robot(node=(0, "cab"), holds="E")], [riding], [])[1]
    assert eta.delivery_s == pytest.approx(6.0 + 20.0 + 10.0)


def test_a_robot_waits_for_the_car_another_robot_holds(router: Router) -> None:
    est = estimator(router)
    holder = JobPlan(1, S, U, "1A", "elevator_entry", 0.0, picked_up=True)
    waiting = JobPlan(2, S, U, "2B", "elevator_entry", 0.0, picked_up=True)
    robots = [
        robot("1A", node=(0, "lift"), holds="E"),
        robot("2B", node=(0, "lift"), queued_for=("E", 1)),
    ]
    etas = est.estimate(robots, [waiting, holder], [])
    # Each holds the car 22 + 9 = 31 s (from the entry point).
    assert etas[1].delivery_s == pytest.approx(31.0 + 20.0 + 10.0)
    assert etas[2].delivery_s == pytest.approx(31.0 + 31.0 + 20.0 + 10.0)


def test_rides_are_booked_in_the_order_robots_reach_the_car(router: Router) -> None:
    est = estimator(router)
    far = JobPlan(1, S, U, "1A", "to_destination", 0.0, picked_up=True)  # at s: 20 s away
    near = JobPlan(2, D, U, "2B", "to_destination", 0.0, picked_up=True)  # at d: there
    robots = [robot("1A", node=S), robot("2B", node=D)]
    etas = est.estimate(robots, [far, near], [])
    # 2B holds the car 0-51 s (entry 42, ride 9), then 20 s on floor 1 and the place: 81.
    # 1A asks at 20, waits until 51: 51 + 51 + 20 + 10 = 132.
    assert etas[2].delivery_s == pytest.approx(81.0)
    assert etas[1].delivery_s == pytest.approx(132.0)


def test_a_queued_jobs_ride_is_not_put_behind_a_later_ride_of_a_running_job(
    router: Router,
) -> None:
    est = estimator(router)
    running = JobPlan(1, S, U, "1A", "to_source")  # 1A at ch: 20 + 10 + 20, asks at 50
    robots = [robot("1A", node=CH), robot("2B", battery=80.0, node=S)]
    etas = est.estimate(robots, [running], [JobPlan(2, S, U)])
    # 2B is at s: grasp 10, drive 20, asks at 30: it holds the car 30-81, then 20 s on
    # floor 1 and the place: 111. 1A waits from 50 to 81: 81 + 51 + 20 + 10 = 162.
    assert (etas[2].pickup_s, etas[2].delivery_s) == pytest.approx((10.0, 111.0))
    assert (etas[1].pickup_s, etas[1].delivery_s) == pytest.approx((30.0, 162.0))


def test_a_battery_short_of_the_job_charges_first(router: Router) -> None:
    est = estimator(router, min_battery_percent=5.0)
    # The job needs (10 + 10 + 20 m) x 0.05 % + 10 % = 12 %.
    assert est.estimate([robot(battery=12.0)], [], [JobPlan(1, S, D)])[1].pickup_s == 30.0
    eta = est.estimate([robot(battery=11.0)], [], [JobPlan(1, S, D)])[1]
    # Dock 20, charge 1 % at 1 %/min = 60, drive 20, grasp 10; then 11.5 % covers the rest.
    assert (eta.pickup_s, eta.delivery_s) == pytest.approx((110.0, 140.0))


def test_a_charging_stop_under_way_waits_for_its_charge(router: Router) -> None:
    est = estimator(router, min_battery_percent=5.0)
    job = JobPlan(1, S, D, "1A", "charging", 100.0, stop_needed_percent=12.0)
    eta = est.estimate([robot(battery=11.5)], [job], [])[1]
    assert (eta.pickup_s, eta.delivery_s) == pytest.approx((30.0 + 30.0, 90.0))


def test_drain_is_learned_per_metre_of_a_drive_and_per_model_second_of_the_rest() -> None:
    learned = Learned()
    assert learned.drain_rate("drive", 0.05) == 0.05  # unobserved: the agents' own rule
    assert learned.drain_rate("grasping", 0.05) == 0.0
    learned.observe_drain("drive", 100.0, 6.0)
    learned.observe_drain("drive", 50.0, 3.0)
    learned.observe_drain("grasping", 10.0, 0.5)
    learned.observe_drain("placing", 10.0, -0.2)  # a rise is no drain: not learned
    learned.observe_drain("charging", 10.0, 1.0)
    assert learned.drain_rate("drive", 0.05) == pytest.approx(9.0 / 150.0)
    assert learned.drain_rate("grasping", 0.05) == pytest.approx(0.05)
    assert learned.drain_rate("placing", 0.05) == 0.0
    assert "charging" not in learned.drains


def test_a_learned_drain_brings_a_charging_stop_the_metres_alone_do_not(router: Router) -> None:
    est = estimator(router, min_battery_percent=5.0)
    # The agent's rule at the charger: (10 + 10 + 20 m) x 0.05 % + 10 % = 12 %: 12.5 % go.
    # Drained per metre only, 12 % is left at s, and the next leg needs (10 + 20 m) x 0.05
    # + 10 = 11.5 %: no stop.
    eta = est.estimate([robot(battery=12.5)], [], [JobPlan(1, S, D)])[1]
    assert (eta.pickup_s, eta.delivery_s) == pytest.approx((30.0, 60.0))
    # Learned: 0.1 % a metre, 0.1 % a model second of grasping. 12.5 - 1 - 1 = 10.5 % at
    # s: home (20 s, to 9.5 %), dock 20, charge 2 % (120 s), drive to d 40, place 10.
    est.learned.observe_drain("drive", 10.0, 1.0)
    est.learned.observe_drain("grasping", 10.0, 1.0)
    eta = est.estimate([robot(battery=12.5)], [], [JobPlan(1, S, D)])[1]
    assert (eta.pickup_s, eta.delivery_s) == pytest.approx((30.0, 30 + 20 + 20 + 120 + 40 + 10))


def test_the_battery_left_for_the_next_job_is_drained_as_learned(router: Router) -> None:
    est = estimator(router, min_battery_percent=5.0)
    est.learned.observe_drain("drive", 10.0, 0.1)  # 0.01 % a metre
    est.learned.observe_drain("placing", 10.0, 0.5)  # 0.05 % a model second
    running = JobPlan(1, S, D, "1A", "placing", 0.0, picked_up=True)
    # Job 1: place (0.5 %) and 20 m home (0.2 %) leave 11.8 %; job 2 needs 12 %: its robot
    # docks 20 and charges 0.2 % (12 s) before it leaves.
    etas = est.estimate([robot(battery=12.5, node=D)], [running], [JobPlan(2, S, D)])
    free = 10.0 + 40.0 + 20.0
    assert etas[2].pickup_s == pytest.approx(free + 20.0 + 12.0 + 20.0 + 10.0)


def test_a_stop_waits_for_the_charge_the_agent_asked_for_where_it_checked(
    router: Router,
) -> None:
    est = estimator(router)
    # Before the leg to the source, at the charger: (10 + 10 + 20 m) x 0.05 % + 10 %.
    assert est.stop_needed(JobPlan(1, S, D, "1A", "to_charger"), CH) == pytest.approx(12.0)
    # Plate on board, at the source: (10 m to d + 20 m home) x 0.05 % + 10 %.
    picked = JobPlan(1, S, D, "1A", "to_charger", picked_up=True)
    assert est.stop_needed(picked, CH) == pytest.approx(11.5)


def test_a_stop_charges_past_its_aim_as_learned(router: Router) -> None:
    est = estimator(router, min_battery_percent=5.0)
    est.learned.overshoot.add(0.5)  # the agent reads its battery every so often
    eta = est.estimate([robot(battery=11.0)], [], [JobPlan(1, S, D)])[1]
    # Dock 20, charge 12.5 - 11 = 1.5 % (90 s), drive 20, grasp 10.
    assert eta.pickup_s == pytest.approx(140.0)


def test_a_robot_below_the_dispatch_minimum_charges_to_it_first(router: Router) -> None:
    est = estimator(router, min_battery_percent=20.0)
    eta = est.estimate([robot(battery=15.0)], [], [JobPlan(1, S, D)])[1]
    assert eta.pickup_s == pytest.approx(300.0 + 30.0)


def test_a_robot_below_the_dispatch_minimum_is_passed_over_while_another_comes_free(
    router: Router,
) -> None:
    est = estimator(router, min_battery_percent=20.0)
    low = robot("1A", battery=15.0)  # 5 % to charge first: 300 s
    busy = robot("2B", battery=90.0)
    running = JobPlan(1, S, D, "2B", "to_source")
    # 2B: drive 20 + grasp 10 + drive 20 + place 10 = 60, home d-ch 40 + dock 20: free at
    # 120, before 1A has charged; the dispatcher gives it job 2: 120 + 30 = 150, 180.
    eta = est.estimate([low, busy], [running], [JobPlan(2, S, D)])[2]
    assert (eta.pickup_s, eta.delivery_s) == pytest.approx((150.0, 180.0))
    # 2B is free again at 240, still before 1A has charged: job 3 is its as well.
    etas = est.estimate([low, busy], [running], [JobPlan(2, S, D), JobPlan(3, S, D)])
    assert etas[3].pickup_s == pytest.approx(240.0 + 30.0)
    # Three jobs: 2B is free at 360 only; 1A, charged at 300, takes the third: 330.
    etas = est.estimate([low, busy], [running], [JobPlan(n, S, D) for n in (2, 3, 4)])
    assert etas[4].pickup_s == pytest.approx(300.0 + 30.0)


def test_no_robot_no_estimate(router: Router) -> None:
    est = estimator(router)
    away = RobotPlan("1A", False, 90.0, CH, CH)
    assert est.estimate([], [], [JobPlan(1, S, D)])[1].delivery_s is None
    assert est.estimate([away], [JobPlan(2, S, D, "1A", "to_source")], [])[2].pickup_s is None


def test_charging_speed_is_learned() -> None:
    learned = Learned()
    assert learned.charge_rate(1 / 60) == pytest.approx(1 / 60)
    learned.charge.add(0.5)
    learned.charge.add(0.3)
    assert learned.charge_rate(1 / 60) == pytest.approx(0.4)


# ---------------------------------------------------------------- learning on the hub


def live(battery: float, node_x: float = 0.0, charging: bool = False) -> RobotLive:
    return RobotLive(
        id="1A",
        connected=True,
        batteries=[
            p.Battery(name="main", percent=battery + 5.0, charging=charging),
            p.Battery(name="aux", percent=battery, charging=charging),
        ],
        pose=p.Pose(x=node_x, y=0.0, theta=0.0, floor=0),
        charger="st_ch",
    )


def test_the_hub_learns_the_weakest_batterys_drain_per_phase(router: Router) -> None:
    fleet = FleetEta(Settings())
    job = job_record()
    job.robot_id = "1A"

    def event(phase: str, robot: RobotLive, now: float) -> None:
        job.phase = phase
        job.events.append(JobEventRecord(len(job.events), "phase", job.created_at, phase))
        fleet.observe_event(job, "phase", robot, router, {}, now)

    event("to_source", live(50.0), 0.0)  # from ch to s: 10 m
    event("grasping", live(49.2, node_x=10.0), 20.0)
    event("to_destination", live(48.7, node_x=10.0), 30.0)
    drains = fleet.estimator.learned.drains
    assert drains["drive"].ratio == pytest.approx(0.08)  # 0.8 % over 10 m
    assert drains["grasping"].ratio == pytest.approx(0.05)  # 0.5 % over 10 model s
    event("docking", live(48.0, node_x=0.0, charging=True), 40.0)  # on the charger: no drain
    assert drains["drive"].count == 1
    assert fleet.figures()["drain"] == {"drive": 0.08, "grasping": 0.05}


def test_the_hub_learns_how_far_a_charging_stop_overshoots(router: Router) -> None:
    fleet = FleetEta(Settings())
    job = job_record()
    job.robot_id = "1A"
    fleet._stops[job.id] = 12.0  # the stop's aim, fixed when it began
    for phase, percent, now in (("charging", 9.0, 0.0), ("to_source", 12.4, 200.0)):
        job.phase = phase
        job.events.append(JobEventRecord(len(job.events), "phase", job.created_at, phase))
        fleet.observe_event(job, "phase", live(percent, charging=True), router, {}, now)
    assert fleet.estimator.learned.overshoot_percent() == pytest.approx(0.4)


# ---------------------------------------------------------------- publishing


def job_record() -> JobRecord:
    now = datetime.now(UTC)
    return JobRecord(
        id=7,
        source="s",
        destination="d",
        source_floor=0,
        destination_floor=0,
        floors=[0],
        priority=5,
        external_ref=None,
        note="",
        idempotency_key=None,
        status=JobStatus.running,
        created_by="t",
        created_at=now,
        updated_at=now,
    )


def test_an_eta_is_republished_only_when_it_moves_by_more_than_the_limit() -> None:
    fleet = FleetEta(Settings(eta_min_change_s=30.0))
    job, published, notified = job_record(), [], []
    wall = datetime.now(UTC)

    def apply(pickup: float | None, delivery: float | None) -> None:
        from backend.fleet.eta import Eta

        fleet._apply(job, wall, Eta(pickup, delivery), published.append, notified.append)

    apply(100.0, 200.0)  # the first estimate
    assert (len(published), len(notified)) == (1, 1)
    assert job.eta_delivery == wall + timedelta(seconds=200)
    apply(110.0, 220.0)  # within 30 s: kept as it was
    assert (len(published), len(notified)) == (1, 1)
    assert job.eta_delivery == wall + timedelta(seconds=200)
    apply(100.0, 260.0)  # the delivery moved 60 s
    assert (len(published), len(notified)) == (2, 2)
    job.picked_up_at = wall
    job.eta_pickup = None  # JobBook.reach clears it
    apply(None, 265.0)  # passed pickup and a small move: no news for a LIMS
    assert (len(published), len(notified)) == (2, 2)
    apply(None, None)  # no robot can do it now: unknown is published, not sent
    assert (len(published), len(notified)) == (3, 2)
    assert (job.eta_pickup, job.eta_delivery) == (None, None)
