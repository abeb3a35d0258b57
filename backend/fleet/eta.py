"""Estimated times of arrival (issue 20): when each open job's plate is picked up and delivered.

The estimate runs the fleet's own rules forward from now, in model seconds scaled by what
the fleet has been observed to take:

- **Who takes a queued job, and when.** The dispatcher (paper 2 and 4, `dispatcher.py`)
  gives the front of the queue to the available robot with the most charge; a busy robot is
  available again once its job is `finished`, back on its charger (3.3.2 f). So the queue is
  walked in dispatch order, each job going to the robot free first (ties: most charge, then
  lowest id) and starting from that robot's charger. A robot below the dispatcher's minimum
  charge first charges up to it.
- **What a job still has to do.** The ITMS's sub-tasks (3.3.2 a-f): drive to the source,
  grasp, drive to the destination, place, drive home, dock. A drive is the backbone route
  (`maps.routing.Route`): its drive legs cost `Route.cost_s` less its rides; each ride is the
  elevator handler's two phases (3.4), `elevator_entry` and `elevator_ride`
  (`Router.ride_phases_s`: the router's elevator wait, and the map's travel time per floor
  and door time). A running job goes on from its robot's pose and phase; time already spent
  in a grasp, place, dock or elevator phase counts.
- **The elevator's queue.** A ride holds its car through both phases. All robots' work is
  played forward together in time order, so each car serves the robots in the order they
  reach it (the FIFO lease: the holder first, then the robots queued for it), and a robot
  that reaches a car another robot holds waits for it (`leases.py`).
- **Charging stops.** Before the leg to the source and before the leg to the destination
  the agent checks that its weakest battery covers that leg, the rest of the job and the
  way home (issue 4: `battery_per_metre` per metre plus a reserve); short, it drives home,
  docks and charges to that (a little more: it re-reads its battery only every so often),
  then goes on from its charger. The rule counts metres, but a robot drains with time and
  arm work too: the battery at each check is the one now less what was learned to drain.
- **What is learned.** Model seconds are not the fleet's seconds (robots stop to localize,
  turn, wait for doors; a simulator runs faster than real time). For each kind of phase a
  running mean of observed / modelled duration scales the model: drives, elevator entry (the
  wait for the lease taken out), ride, grasp, place, dock. A kind not observed yet uses the
  mean over all observations, and none at all 1.0. Charging speed is a running mean of the
  percent per second robots report on their chargers. The drain is the weakest battery's
  drop over each phase, per metre of a drive and per model second of the other kinds
  (unobserved: `battery_per_metre` for drives, nothing for the rest); the overshoot is how
  far above its aim a charging stop ended.

`EtaEstimator` is pure (plain data in, seconds from now out); `FleetEta` adapts it to the
hub: it learns from job events, re-estimates at a bounded rate, and publishes a job's ETA
only when it moves by more than `eta_min_change_s`.
"""

from __future__ import annotations

import collections
import contextlib
import heapq
import math
import time
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from datetime import UTC, datetime, timedelta
from typing import TYPE_CHECKING, Literal

from backend.states import JobStatus, RobotStatus
from maps.routing import DriveLeg, NoRoute, RideLeg, Router, nearest_node, polyline_length

if TYPE_CHECKING:
    from backend.fleet.jobs import JobRecord
    from backend.fleet.leases import Car
    from backend.fleet.robots import RobotLive
    from backend.settings import Settings
    from maps.index import BuildingIndex

StepKind = Literal[
    "drive", "elevator_entry", "elevator_ride", "grasping", "placing", "docking", "charging"
]
Mark = Literal["pickup", "delivery", "free"]
Node = tuple[int, str]  # (floor, node id)
TRAVEL_PHASES = frozenset({"to_source", "to_destination", "to_charger"})
STOP_PHASES = ("to_charger", "docking", "charging")  # a charging stop, before the delivery
ELEVATOR_PHASES = frozenset({"elevator_entry", "elevator_ride"})
RATIO_WINDOW = 50  # a running mean over about the last 50 observations of a kind
COST_SHARE = 10.0  # refreshes are at least this many times their own duration apart


@dataclass(frozen=True)
class EtaModel:
    """The estimator's figures: priors in model seconds and the agents' battery rule."""

    arm_s: float = 10.0
    docking_s: float = 20.0
    charge_percent_per_s: float = 1.0 / 60
    battery_per_metre: float = 0.05
    battery_reserve_percent: float = 10.0
    min_battery_percent: float = 20.0

    @classmethod
    def of(cls, settings: Settings) -> EtaModel:
        return cls(
            arm_s=settings.eta_arm_s,
            docking_s=settings.eta_docking_s,
            charge_percent_per_s=settings.eta_charge_percent_per_min / 60,
            battery_per_metre=settings.eta_battery_per_metre,
            battery_reserve_percent=settings.eta_battery_reserve_percent,
            min_battery_percent=settings.min_battery_percent,
        )


@dataclass(frozen=True, slots=True)
class Step:
    """One piece of work of a robot; its duration is `model_s` scaled by what was learned
    for its `kind`, less `spent_s` already spent on it (charging: `percent` to charge)."""

    kind: StepKind
    model_s: float = 0.0
    metres: float = 0.0
    elevator_id: str | None = None
    percent: float = 0.0
    spent_s: float = 0.0
    mark: Mark | None = None


@dataclass
class RunningMean:
    """A plain mean of the first `window` values, then an exponential one of that weight."""

    window: int = RATIO_WINDOW
    count: int = 0
    mean: float = 0.0

    def add(self, value: float) -> None:
        self.count += 1
        self.mean += (value - self.mean) / min(self.count, self.window)


@dataclass
class RunningRatio:
    """Observed over modelled seconds, summed (a long drive weighs more than a short one:
    a mean of ratios would let the fixed cost of short drives inflate long ones); plain sums
    of the first `window` observations, then exponentially forgetting ones of that weight."""

    window: int = RATIO_WINDOW
    count: int = 0
    observed_s: float = 0.0
    model_s: float = 0.0

    def add(self, model_s: float, observed_s: float) -> None:
        self.count += 1
        keep = 1.0 - 1.0 / self.window if self.count > self.window else 1.0
        self.observed_s = self.observed_s * keep + observed_s
        self.model_s = self.model_s * keep + model_s

    @property
    def ratio(self) -> float:
        return self.observed_s / self.model_s


@dataclass
class Learned:
    """Observed / modelled duration per step kind, the battery drain per step kind, and the
    charging speed."""

    ratios: dict[str, RunningRatio] = field(default_factory=dict)
    overall: RunningRatio = field(default_factory=RunningRatio)
    charge: RunningMean = field(default_factory=RunningMean)
    # Percent of the weakest battery drained per metre of a drive, per model second of the
    # other kinds (a robot drains with time and per arm operation too, not only per metre).
    drains: dict[str, RunningRatio] = field(default_factory=dict)
    overshoot: RunningMean = field(default_factory=RunningMean)  # percent above a stop's aim

    def observe(self, kind: str, model_s: float, observed_s: float) -> None:
        if model_s <= 0 or observed_s <= 0:
            return
        self.ratios.setdefault(kind, RunningRatio()).add(model_s, observed_s)
        self.overall.add(model_s, observed_s)

    def factor(self, kind: str) -> float:
        ratio = self.ratios.get(kind)
        if ratio is not None and ratio.count:
            return ratio.ratio
        return self.overall.ratio if self.overall.count else 1.0

    def charge_rate(self, prior: float) -> float:
        """Percent per second on a charger."""
        return self.charge.mean if self.charge.count else prior

    def overshoot_percent(self) -> float:
        """Percent a charging stop ends above the charge it waited for (none unobserved)."""
        return self.overshoot.mean if self.overshoot.count else 0.0

    def observe_drain(self, kind: str, quantity: float, percent: float) -> None:
        """A step of `kind` (`quantity`: metres of a drive, model seconds of the rest) took
        `percent` of the weakest battery."""
        if quantity <= 0 or percent < 0 or kind == "charging":
            return
        self.drains.setdefault(kind, RunningRatio()).add(quantity, percent)

    def drain_rate(self, kind: str, prior_per_metre: float) -> float:
        """Percent per unit of `kind` (see `observe_drain`); unobserved, the agents' own
        rule: `prior_per_metre` for a drive, nothing for the rest."""
        drain = self.drains.get(kind)
        if drain is not None and drain.count and drain.model_s > 0:
            return drain.ratio
        return prior_per_metre if kind == "drive" else 0.0


# ---------------------------------------------------------------- what the estimator is given


@dataclass(frozen=True, slots=True)
class RobotPlan:
    """A robot as the estimate sees it. `node` is where it is (nearest map node)."""

    id: str
    available: bool  # connected, taking work or busy with a job (not in error, not away)
    battery_percent: float
    node: Node | None
    charger: Node | None
    holds: str | None = None  # the car whose lease it holds
    queued_for: tuple[str, int] | None = None  # (car, position) it waits for


@dataclass(frozen=True, slots=True)
class JobPlan:
    """An open job: where it goes and, on a robot, how far it got."""

    id: str | int
    source: Node
    destination: Node
    robot_id: str | None = None
    phase: str | None = None
    phase_spent_s: float = 0.0  # in the current phase (elevator entry: since the grant)
    picked_up: bool = False
    delivered: bool = False
    stop_needed_percent: float | None = None  # a charging stop under way: charge to this


@dataclass(frozen=True, slots=True)
class Eta:
    """Seconds from now; None: already passed."""

    pickup_s: float | None
    delivery_s: float | None


# ---------------------------------------------------------------- the estimator


class EtaEstimator:
    """Plans every open job's remaining steps and times them (no I/O, no clock)."""

    def __init__(self, model: EtaModel, learned: Learned | None = None) -> None:
        self.model = model
        self.learned = learned or Learned()
        self._router: Router | None = None
        self._drives: dict[tuple[Node, Node], tuple[Step, ...]] = {}

    # ------------------------------------------------------------ routes

    def use(self, router: Router) -> None:
        """Plan on this map's router (drives are cached per router)."""
        if router is not self._router:
            self._router, self._drives = router, {}

    def drive(self, start: Node, goal: Node) -> list[Step]:
        """The steps of the backbone route from `start` to `goal` (raises NoRoute)."""
        key = (start, goal)
        cached = self._drives.get(key)
        if cached is None:
            cached = tuple(self._route_steps(start, goal))
            if len(self._drives) > 20_000:
                self._drives.clear()
            self._drives[key] = cached
        return list(cached)

    def _route_steps(self, start: Node, goal: Node) -> list[Step]:
        assert self._router is not None, "call use(router) first"
        if start == goal:
            return []
        route = self._router.route(start, goal)
        rides = [leg for leg in route.legs if isinstance(leg, RideLeg)]
        phases = [self._router.ride_phases_s(leg) for leg in rides]
        drive_s = max(0.0, route.cost_s - sum(sum(p) for p in phases))
        length = sum(leg.length_m for leg in route.legs if isinstance(leg, DriveLeg))
        drives = sum(isinstance(leg, DriveLeg) for leg in route.legs)
        steps: list[Step] = []
        ride_no = 0
        approach = (0.0, 0.0)  # (model s, m) of the drive into the next car
        for k, leg in enumerate(route.legs):
            if isinstance(leg, RideLeg):
                entry_s, ride_s = phases[ride_no]
                ride_no += 1
                steps.append(
                    Step(
                        "elevator_entry",
                        entry_s + approach[0],
                        metres=approach[1],
                        elevator_id=leg.elevator_id,
                    )
                )
                steps.append(Step("elevator_ride", ride_s, elevator_id=leg.elevator_id))
                continue
            leg_m = leg.length_m
            leg_s = drive_s * (leg_m / length if length > 0 else 1 / drives)
            # The ITMS drives a leg only up to the node before a car's entry point and from
            # the car's exit point on; the elevator handler drives the rest in its phases,
            # holding the car (robot_agent.itms `_drive`): so do their seconds and metres.
            into = k + 1 < len(route.legs) and isinstance(route.legs[k + 1], RideLeg)
            out_of = k > 0 and isinstance(route.legs[k - 1], RideLeg)
            tail = polyline_length(leg.points[-3:]) if into and leg_m > 0 else 0.0
            head = (
                min(polyline_length(leg.points[:2]), leg_m - tail) if out_of and leg_m > 0 else 0.0
            )
            per_m = leg_s / leg_m if leg_m > 0 else 0.0
            if out_of and head > 0:
                ride = steps[-1]
                steps[-1] = replace(ride, model_s=ride.model_s + head * per_m, metres=head)
            own_m = leg_m - tail - head
            if own_m > 0 or not (into or out_of):
                steps.append(Step("drive", leg_s - (tail + head) * per_m, metres=own_m))
            approach = (tail * per_m, tail)
        return steps

    def first_stretch_s(self, start: Node, goal: Node) -> tuple[float, float, float]:
        """Model seconds of a drive from `start` up to its first ride (or `goal`), and of
        that ride's entry and ride phases (0 without a ride)."""
        drive_s, entry_s, ride_s = 0.0, 0.0, 0.0
        for step in self.drive(start, goal):
            if step.kind == "drive":
                drive_s += step.model_s
                continue
            if step.kind == "elevator_entry":
                entry_s = step.model_s
            else:
                ride_s = step.model_s
                break
        return drive_s, entry_s, ride_s

    # ------------------------------------------------------------ plans

    def _metres(self, steps: Iterable[Step]) -> float:
        return sum(s.metres for s in steps)

    def drain(self, steps: Iterable[Step]) -> float:
        """Percent of the weakest battery the steps take, as learned (what is left of a
        step under way, by the time left of it); charging is not drain."""
        prior, learned = self.model.battery_per_metre, self.learned
        total = 0.0
        for step in steps:
            quantity = step.metres if step.kind == "drive" else step.model_s
            if quantity <= 0 or step.kind == "charging":
                continue
            if step.spent_s > 0:
                full = step.model_s * learned.factor(step.kind)
                quantity *= max(0.0, full - step.spent_s) / full if full > 0 else 0.0
            total += quantity * learned.drain_rate(step.kind, prior)
        return total

    def _checked_leg(
        self, start: Node, battery: float, target: Node, rest_metres: float, charger: Node
    ) -> tuple[list[Step], float]:
        """The leg to `target` after the agent's battery check (issue 4): if the battery
        does not cover it, `rest_metres` and the reserve, home and charge first."""
        # The agent's rule counts metres only; what the battery really holds at the check
        # is what was learned to drain (`drain`).
        direct = self.drive(start, target)
        needed = (self._metres(direct) + rest_metres) * self.model.battery_per_metre
        needed += self.model.battery_reserve_percent
        if battery >= needed:
            return direct, battery - self.drain(direct)
        home = self.drive(start, charger)
        battery -= self.drain(home)
        steps = [*home, *self._charge_stop("to_charger", 0.0, needed, battery)]
        leg = self.drive(charger, target)
        return [*steps, *leg], max(battery, self.charged_to(needed)) - self.drain(leg)

    def charged_to(self, needed: float) -> float:
        """The charge a stop that waits for `needed` ends with: the agent reads its battery
        only every so often, so it leaves with more (as learned)."""
        return needed + self.learned.overshoot_percent()

    def _charge_stop(self, phase: str, spent_s: float, needed: float, battery: float) -> list[Step]:
        """What is left of a charging stop in `phase` (after its drive home)."""
        charge = Step("charging", percent=max(0.0, self.charged_to(needed) - battery))
        if phase == "charging":
            return [charge]
        return [Step("docking", self.model.docking_s, spent_s=spent_s), charge]

    def _after_pickup(
        self, source: Node, battery: float, destination: Node, charger: Node
    ) -> tuple[list[Step], float]:
        """From the source (plate on board): to the destination, place, home, dock."""
        home_m = self._metres(self.drive(destination, charger))
        leg, battery = self._checked_leg(source, battery, destination, home_m, charger)
        end = [
            Step("placing", self.model.arm_s, mark="delivery"),
            *self.drive(destination, charger),
        ]
        end.append(Step("docking", self.model.docking_s, mark="free"))
        return [*leg, *end], battery - self.drain(end)

    def transport(
        self, start: Node, battery: float, source: Node, destination: Node, charger: Node
    ) -> tuple[list[Step], float]:
        """A whole job from `start`: its steps, and the battery left at its end."""
        rest = self._metres(self.drive(source, destination))
        rest += self._metres(self.drive(destination, charger))
        leg, battery = self._checked_leg(start, battery, source, rest, charger)
        grasp = Step("grasping", self.model.arm_s, mark="pickup")
        after, battery = self._after_pickup(
            source, battery - self.drain([grasp]), destination, charger
        )
        return [*leg, grasp, *after], battery

    def _from_here(
        self, start: Node, target: Node, phase: str | None, spent_s: float
    ) -> list[Step]:
        """The drive on to `target`, from inside an elevator phase if the robot is in one."""
        steps = self.drive(start, target)
        if phase not in ELEVATOR_PHASES:
            return steps
        at = next((k for k, s in enumerate(steps) if s.kind == phase), None)
        if at is None:
            return steps  # the robot is out already (its pose is on the new floor)
        steps = steps[at:]
        steps[0] = replace(steps[0], spent_s=spent_s)
        return steps

    def running(self, job: JobPlan, robot: RobotPlan) -> tuple[list[Step], float] | None:
        """What is left of a job on `robot`, from its phase, and the battery left at its
        end; None if it cannot be planned."""
        charger, here = robot.charger, robot.node or robot.charger
        if charger is None or here is None:
            return None
        battery, phase, spent = robot.battery_percent, job.phase, job.phase_spent_s
        src, dst = job.source, job.destination
        arm_s, dock_s = self.model.arm_s, self.model.docking_s
        if job.delivered:
            steps = [] if phase == "docking" else self.drive(here, charger)
            steps.append(Step("docking", dock_s, spent_s=spent, mark="free"))
            return steps, battery - self.drain(steps)
        if job.picked_up:
            if phase == "placing":
                steps = [Step("placing", arm_s, spent_s=spent, mark="delivery")]
                steps += [*self.drive(dst, charger), Step("docking", dock_s, mark="free")]
                return steps, battery - self.drain(steps)
            if phase in STOP_PHASES and job.stop_needed_percent is not None:
                stop = self.drive(here, charger) if phase == "to_charger" else []
                battery -= self.drain(stop)
                stop += self._charge_stop(phase, spent, job.stop_needed_percent, battery)
                after, battery = self._after_pickup(
                    charger, max(battery, self.charged_to(job.stop_needed_percent)), dst, charger
                )
                return [*stop, *after], battery
            if phase == "grasping":  # picked up, then short of charge for the next leg
                return self._after_pickup(src, battery, dst, charger)
            steps = [*self._from_here(here, dst, phase, spent)]
            steps.append(Step("placing", arm_s, mark="delivery"))
            steps += [*self.drive(dst, charger), Step("docking", dock_s, mark="free")]
            return steps, battery - self.drain(steps)
        if phase is None:
            return self.transport(here, battery, src, dst, charger)
        grasp = Step("grasping", arm_s, mark="pickup")
        if phase == "grasping":
            first = [replace(grasp, spent_s=spent)]
        elif phase in STOP_PHASES and job.stop_needed_percent is not None:
            home = self.drive(here, charger) if phase == "to_charger" else []
            battery -= self.drain(home)
            stop = [*home, *self._charge_stop(phase, spent, job.stop_needed_percent, battery)]
            battery = max(battery, self.charged_to(job.stop_needed_percent))
            first = [*self.drive(charger, src), grasp]
            battery -= self.drain(first)
            after, battery = self._after_pickup(src, battery, dst, charger)
            return [*stop, *first, *after], battery
        elif phase == "to_source" or phase in ELEVATOR_PHASES:
            first = [*self._from_here(here, src, phase, spent), grasp]
        else:
            return None
        battery -= self.drain(first)
        after, battery = self._after_pickup(src, battery, dst, charger)
        return [*first, *after], battery

    def stop_needed(self, job: JobPlan, charger: Node) -> float:
        """The charge a stop of `job` waits for, by the agent's rule (issue 4): the metres of
        its next leg from where the robot checked its battery, the rest of the job and the
        way home. It checks before the leg to the source (at its charger: a robot takes work
        only docked) and, plate on board, at the source."""
        start = job.source if job.picked_up else charger
        legs = [self.drive(start, job.destination)] if job.picked_up else []
        if not job.picked_up:
            legs = [self.drive(start, job.source), self.drive(job.source, job.destination)]
        legs.append(self.drive(job.destination, charger))
        metres = sum(self._metres(leg) for leg in legs)
        return metres * self.model.battery_per_metre + self.model.battery_reserve_percent

    # ------------------------------------------------------------ timing

    def duration_s(self, step: Step) -> float:
        if step.kind == "charging":
            return step.percent / self.learned.charge_rate(self.model.charge_percent_per_s)
        return max(0.0, step.model_s * self.learned.factor(step.kind) - step.spent_s)

    def hold_s(self) -> float:
        """A car's hold by a robot the estimate knows nothing more of (model: one ride)."""
        assert self._router is not None
        return self._router.elevator_wait_s * self.learned.factor("elevator_entry")

    def estimate(
        self, robots: list[RobotPlan], jobs: list[JobPlan], queue: list[JobPlan]
    ) -> dict[str | int, Eta]:
        """ETAs of the running `jobs` and of the `queue` (in dispatch order).

        All robots' work is played forward together in time order, as the fleet lives it:
        a robot that reaches a car asks for it, and the car serves the robots in the order
        they asked (the FIFO lease, `leases.py`: the holder first, then its queue); a robot
        that is free again takes the front of the queue (`dispatcher.py`)."""
        by_id = {r.id: r for r in robots}
        out: dict[str | int, Eta] = {}
        cars: dict[str, float] = {}  # when each car is free again
        busy = {j.robot_id for j in jobs if j.robot_id}
        for robot in robots:  # a car held by a robot without a job here (leaving it)
            if robot.holds and robot.id not in busy:
                cars[robot.holds] = max(cars.get(robot.holds, 0.0), self.hold_s())
        agenda = _Agenda()
        for job in jobs:
            robot = by_id.get(job.robot_id or "")
            plan = self.running(job, robot) if robot is not None and robot.available else None
            if plan is None or robot is None or robot.charger is None:
                out[job.id] = Eta(None, None)
                continue
            rank = QUEUE_RANK
            if robot.holds:
                rank = 0
            elif robot.queued_for:
                rank = robot.queued_for[1]
            self._walk(_Walk(robot, robot.charger, plan[0], plan[1], job.id, rank), agenda, out)
        for robot in robots:
            if robot.available and robot.id not in busy and robot.charger is not None:
                agenda.free(0.0, robot, robot.node or robot.charger, robot.battery_percent)
        waiting = collections.deque(queue)
        while agenda.heap:
            t, event = agenda.pop()
            if isinstance(event, _Walk):
                self._ride(event, t, cars)
                self._walk(event, agenda, out)
                continue
            robot, here, battery = event
            if not waiting:
                continue  # nothing left for this robot; the others may still ride
            charger = robot.charger
            assert charger is not None
            if battery < self.model.min_battery_percent:
                # The dispatcher passes it over (its filter) until it has charged that far;
                # a robot free meanwhile takes the job.
                least = self.model.min_battery_percent
                charged = t + self.duration_s(Step("charging", percent=least - battery))
                agenda.free(charged, robot, here, least)
                continue
            job = waiting.popleft()
            try:
                steps, left = self.transport(here, battery, job.source, job.destination, charger)
            except NoRoute:
                out[job.id] = Eta(None, None)
                agenda.free(t, robot, here, battery)
                continue
            self._walk(_Walk(robot, charger, steps, left, job.id, QUEUE_RANK, t), agenda, out)
        for job in waiting:  # no robot to take them
            out[job.id] = Eta(None, None)
        return out

    def _walk(self, walk: _Walk, agenda: _Agenda, out: dict[str | int, Eta]) -> None:
        """Go on with `walk` up to its next ride (it asks for the car) or its end (its job's
        ETA is known, its robot is free)."""
        steps = walk.steps
        while walk.k < len(steps):
            step = steps[walk.k]
            if step.kind in ELEVATOR_PHASES and step.elevator_id:
                agenda.ask(walk)
                return
            walk.t += self.duration_s(step)
            if step.mark is not None:
                walk.marks[step.mark] = walk.t
            walk.k += 1
        out[walk.job_id] = Eta(walk.marks.get("pickup"), walk.marks.get("delivery"))
        agenda.free(walk.t, walk.robot, walk.home, walk.left)

    def _ride(self, walk: _Walk, asked: float, cars: dict[str, float]) -> None:
        """The car `walk` asked for at `asked` is its own once free: it holds it through the
        entry and the ride (a robot riding now: for what is left of the ride)."""
        steps = walk.steps
        step = steps[walk.k]
        assert step.elevator_id is not None
        hold = self.duration_s(step)
        walk.k += 1
        if step.kind == "elevator_entry" and walk.k < len(steps):
            ride = steps[walk.k]
            if ride.kind == "elevator_ride":
                hold += self.duration_s(ride)
                walk.k += 1
        start = max(asked, cars.get(step.elevator_id, 0.0))
        walk.t = cars[step.elevator_id] = start + hold


QUEUE_RANK = 1_000_000  # who asks for a car at the same moment: holder 0, its queue 1, 2...


@dataclass(slots=True)
class _Walk:
    """A robot's steps of one job as the estimate plays them forward."""

    robot: RobotPlan
    home: Node  # where the robot is free again (its charger)
    steps: list[Step]
    left: float  # the battery at the end
    job_id: str | int
    rank: int  # its place among robots asking for a car at the same moment
    t: float = 0.0
    k: int = 0  # the next step
    marks: dict[Mark, float] = field(default_factory=dict)


@dataclass
class _Agenda:
    """What happens next, earliest first: a robot asks for a car, or a robot is free (robots
    free at once: the most charge first, then the lowest id, as the dispatcher picks)."""

    heap: list[tuple[float, int, float, str, int, object]] = field(default_factory=list)
    seq: int = 0

    def ask(self, walk: _Walk) -> None:
        self._push(walk.t, 0, walk.rank, str(walk.job_id), walk)

    def free(self, t: float, robot: RobotPlan, here: Node, battery: float) -> None:
        self._push(t, 1, -battery, robot.id, (robot, here, battery))

    def _push(self, t: float, kind: int, rank: float, name: str, event: object) -> None:
        self.seq += 1
        heapq.heappush(self.heap, (t, kind, rank, name, self.seq, event))

    def pop(self) -> tuple[float, _Walk | tuple[RobotPlan, Node, float]]:
        t, *_, event = heapq.heappop(self.heap)
        return t, event  # type: ignore[return-value]


# ---------------------------------------------------------------- on the hub


@dataclass(slots=True)
class Segment:
    """The phase a job's robot is in: since when, and what the model says it takes."""

    phase: str
    kind: StepKind
    started: float  # monotonic seconds
    model_s: float
    ride_model_s: float = 0.0  # an entry's ride, for the ride phase that follows
    elevator_id: str | None = None
    metres: float = 0.0  # of a drive, to the first ride or the target
    battery: float | None = None  # the weakest battery's percent when it began


def station_node(index: BuildingIndex, station_id: str | None) -> Node | None:
    node = index.station_node(station_id) if station_id else None
    return (node.floor, node.node.id) if node is not None else None


def robot_node(index: BuildingIndex, robot: RobotLive) -> Node | None:
    """The map node nearest the robot's pose (None without a pose on a known floor)."""
    if robot.pose is None:
        return None
    try:
        return robot.pose.floor, nearest_node(index, robot.pose.floor, robot.pose.x, robot.pose.y)
    except NoRoute:
        return None


def _far(a: datetime | None, b: datetime | None, limit_s: float) -> bool:
    """Whether two ETAs differ by more than `limit_s` (or one is unknown and not the other)."""
    if a is None or b is None:
        return a is not b
    return abs((a - b).total_seconds()) > limit_s


class FleetEta:
    """The hub's ETAs: learns from job events, re-estimates at a bounded rate, publishes.

    The hub calls `observe_event` after each robot job event, `due` after each command and
    `refresh` when it is due; every call runs on the hub's owner task.
    """

    def __init__(self, settings: Settings) -> None:
        self.settings = settings
        self.estimator = EtaEstimator(EtaModel.of(settings))
        self.dirty = True
        self._last = -math.inf
        self.cost_s = 0.0  # how long the last refresh took
        self._segments: dict[int, Segment] = {}
        self._stops: dict[int, float] = {}  # job -> the charge its charging stop waits for
        self._charging: dict[str, tuple[float, float]] = {}  # robot -> (when, percent)

    def figures(self) -> dict[str, object]:
        """What has been learned (for /health): observed / modelled seconds per kind of
        phase, the drain (percent per metre of a drive, per model second of the rest),
        and the charging speed."""
        learned = self.estimator.learned
        return {
            "factors": {kind: round(r.ratio, 4) for kind, r in sorted(learned.ratios.items())},
            "drain": {
                kind: round(r.ratio, 5)
                for kind, r in sorted(learned.drains.items())
                if r.model_s > 0
            },
            "charge_overshoot_percent": round(learned.overshoot_percent(), 3),
            "charge_percent_per_min": round(
                60 * learned.charge_rate(self.estimator.model.charge_percent_per_s), 3
            ),
            "last_estimate_ms": round(self.cost_s * 1000, 1),
        }

    def due(self, now: float, open_jobs: int) -> bool:
        since = now - self._last
        # A long queue costs tens of milliseconds an estimate: it never takes more than a
        # tenth of the owner task's time, however often things change.
        if since < max(self.settings.eta_min_gap_s, COST_SHARE * self.cost_s):
            return False
        return self.dirty or (open_jobs > 0 and since >= self.settings.eta_interval_s)

    # ------------------------------------------------------------ learning

    def observe_event(
        self,
        job: JobRecord,
        kind: str,
        robot: RobotLive | None,
        router: Router | None,
        cars: dict[str, Car],
        now: float,
    ) -> None:
        """A robot event of `job` arrived now: end the phase it was in, begin the next."""
        self.dirty = True
        segment = self._segments.get(job.id)
        if kind == "phase" and segment is not None and segment.phase == job.phase:
            return  # the same phase again (a detail of it): it goes on
        if segment is not None:
            del self._segments[job.id]
            self._learn(segment, job, cars, now)
            self._learn_drain(segment, robot)
            if segment.kind == "charging" and kind == "phase" and job.phase in TRAVEL_PHASES:
                self._learn_overshoot(job, robot)
        if kind == "problem" and job.last_event and job.last_event.reason == "battery_low":
            self._stops.pop(job.id, None)  # computed when its first stop phase begins
        if kind != "phase" or job.phase is None or job.ended or robot is None or router is None:
            return
        with contextlib.suppress(NoRoute):  # no route: this phase is not learned from
            begun = self._begin(job, robot, router, segment, now)
            begun.battery = robot.battery_percent
            self._segments[job.id] = begun

    def _learn(self, segment: Segment, job: JobRecord, cars: dict[str, Car], now: float) -> None:
        started = segment.started
        if segment.kind == "elevator_entry" and segment.elevator_id:
            car = cars.get(segment.elevator_id)
            lease = car.lease if car is not None else None
            if lease is not None and lease.holder == job.robot_id:
                started = max(started, lease.since_monotonic)  # the wait for the car is not it
        if segment.kind != "charging":
            self.estimator.learned.observe(segment.kind, segment.model_s, now - started)

    def _learn_overshoot(self, job: JobRecord, robot: RobotLive | None) -> None:
        """A charging stop ended (the robot drives on): how far above its aim it charged."""
        needed = self._stops.get(job.id)
        percent = robot.battery_percent if robot is not None else None
        if needed is not None and percent is not None:
            self.estimator.learned.overshoot.add(max(0.0, percent - needed))

    def _learn_drain(self, segment: Segment, robot: RobotLive | None) -> None:
        """The weakest battery's drop over a phase (the one the agent's check reads); one on
        its charger by the end (a dock, a charge) is not a drain."""
        if robot is None or segment.battery is None or robot.battery_percent is None:
            return
        if any(b.charging for b in robot.batteries):
            return
        quantity = segment.metres if segment.kind == "drive" else segment.model_s
        drop = segment.battery - robot.battery_percent
        self.estimator.learned.observe_drain(segment.kind, quantity, drop)

    def _begin(
        self,
        job: JobRecord,
        robot: RobotLive,
        router: Router,
        before: Segment | None,
        now: float,
    ) -> Segment:
        phase = job.phase or ""
        est, model = self.estimator, self.estimator.model
        est.use(router)
        if phase in ("grasping", "placing"):
            return Segment(phase, phase, now, model.arm_s)  # type: ignore[arg-type]
        if phase == "docking":
            return Segment(phase, "docking", now, model.docking_s)
        if phase == "charging":
            return Segment(phase, "charging", now, 0.0)
        if phase == "elevator_ride" and before is not None and before.phase == "elevator_entry":
            return Segment(
                phase, "elevator_ride", now, before.ride_model_s, 0.0, before.elevator_id
            )
        here = robot_node(router.index, robot)
        target = self._travel_target(job, robot, router.index)
        if here is None or target is None:
            raise NoRoute("the robot's place or target is unknown")
        if phase in TRAVEL_PHASES:
            drive_s, _, _ = est.first_stretch_s(here, target)
            metres = 0.0
            for step in est.drive(here, target):
                if step.kind != "drive":
                    break
                metres += step.metres
            return Segment(phase, "drive", now, drive_s, metres=metres)
        steps = est.drive(here, target)
        entry = next((s for s in steps if s.kind == "elevator_entry"), None)
        ride = next((s for s in steps if s.kind == "elevator_ride"), None)
        if phase == "elevator_entry" and entry is not None:
            ride_s = ride.model_s if ride is not None else 0.0
            return Segment(phase, "elevator_entry", now, entry.model_s, ride_s, entry.elevator_id)
        if phase == "elevator_ride" and ride is not None:
            return Segment(phase, "elevator_ride", now, ride.model_s, 0.0, ride.elevator_id)
        raise NoRoute(f"no ride ahead in phase {phase}")

    @staticmethod
    def _travel_target(job: JobRecord, robot: RobotLive, index: BuildingIndex) -> Node | None:
        """Where the robot's current drive goes: the last travel phase it reported says."""
        travel = next(
            (e.phase for e in reversed(job.events) if e.phase in TRAVEL_PHASES),
            None,
        )
        station = {"to_source": job.source, "to_destination": job.destination}.get(
            travel or "", robot.charger
        )
        return station_node(index, station)

    def _learn_charging(self, robots: Iterable[RobotLive], now: float) -> None:
        """Charging speed from the batteries robots on their chargers report."""
        for robot in robots:
            percent = robot.battery_percent
            charging = robot.connected and any(b.charging for b in robot.batteries)
            if not charging or percent is None or percent >= 99.0:
                self._charging.pop(robot.id, None)
                continue
            seen = self._charging.get(robot.id)
            if seen is None or percent < seen[1]:
                self._charging[robot.id] = (now, percent)
            elif now - seen[0] >= 5.0 and percent > seen[1]:
                self.estimator.learned.charge.add((percent - seen[1]) / (now - seen[0]))
                self._charging[robot.id] = (now, percent)

    # ------------------------------------------------------------ estimating

    def refresh(
        self,
        now: float,
        open_jobs: list[JobRecord],
        queued: list[JobRecord],
        robots: dict[str, RobotLive],
        cars: dict[str, Car],
        router: Router | None,
        publish: Callable[[JobRecord], None],
        notify: Callable[[JobRecord], None],
    ) -> None:
        """Estimate every open job; publish those whose ETA moved by more than
        `eta_min_change_s` (`notify`: a LIMS hears of it, see `_apply`)."""
        self._last = now
        began = time.perf_counter()
        self._learn_charging(robots.values(), now)
        open_ids = {job.id for job in open_jobs}
        for table in (self._segments, self._stops):
            for job_id in [j for j in table if j not in open_ids]:
                del table[job_id]
        estimates: dict[str | int, Eta] = {}
        if router is not None:
            self.estimator.use(router)
            estimates = self._estimate(now, open_jobs, queued, robots, cars, router)
        wall = datetime.now(UTC)
        for job in open_jobs:
            eta = estimates.get(job.id, Eta(None, None))
            self._apply(job, wall, eta, publish, notify)
        self.dirty = False
        self.cost_s = time.perf_counter() - began

    def _estimate(
        self,
        now: float,
        open_jobs: list[JobRecord],
        queued: list[JobRecord],
        robots: dict[str, RobotLive],
        cars: dict[str, Car],
        router: Router,
    ) -> dict[str | int, Eta]:
        index = router.index
        queued_for = {
            robot_id: (car_id, position)
            for car_id, car in cars.items()
            for position, (robot_id, _) in enumerate(car.queue, 1)
        }
        holds = {car.lease.holder: car_id for car_id, car in cars.items() if car.lease}
        # A robot busy with something that is not a job here (a plate to put back, getting
        # out of a car) takes no queued job: it is left out of the queue's robots.
        on_robots = {
            job.robot_id for job in open_jobs if job.robot_id and job.status != JobStatus.queued
        }
        running: list[JobPlan] = []
        for job in open_jobs:
            if job.status == JobStatus.queued or job.robot_id is None:
                continue
            robot = robots.get(job.robot_id)
            charger = station_node(index, robot.charger) if robot is not None else None
            plan = self._job_plan(job, index, cars, now, charger)
            if plan is not None:
                running.append(plan)
        waiting = [
            plan
            for job in queued[: self.settings.eta_max_queued]
            if (plan := self._job_plan(job, index, cars, now, None)) is not None
        ]
        # With no job waiting only the running jobs' robots matter: a fleet of 1,000 idle
        # robots is not planned on every refresh.
        candidates = (
            robots.values() if waiting else [robots[r] for r in sorted(on_robots) if r in robots]
        )
        plans = [
            RobotPlan(
                id=robot.id,
                available=robot.status != RobotStatus.error,  # a job goes on after a reconnect
                battery_percent=robot.battery_percent or 0.0,
                node=robot_node(index, robot),
                charger=station_node(index, robot.charger),
                holds=holds.get(robot.id),
                queued_for=queued_for.get(robot.id),
            )
            for robot in candidates
            if robot.battery_percent is not None and (robot.id in on_robots or robot.takes_work)
        ]
        try:
            return self.estimator.estimate(plans, running, waiting)
        except NoRoute:
            return {}

    def _job_plan(
        self,
        job: JobRecord,
        index: BuildingIndex,
        cars: dict[str, Car],
        now: float,
        charger: Node | None,
    ) -> JobPlan | None:
        source, destination = station_node(index, job.source), station_node(index, job.destination)
        if source is None or destination is None or job.cancel_requested:
            return None
        if any(e.kind == "problem" and e.reason != "battery_low" for e in job.events):
            return None  # the job will not deliver: the robot returns home
        segment = self._segments.get(job.id)
        spent = now - segment.started if segment is not None else 0.0
        if segment is not None and segment.kind == "elevator_entry" and segment.elevator_id:
            car = cars.get(segment.elevator_id)
            lease = car.lease if car is not None else None
            held = lease is not None and lease.holder == job.robot_id
            spent = now - max(segment.started, lease.since_monotonic) if held and lease else 0.0
        plan = JobPlan(
            id=job.id,
            source=source,
            destination=destination,
            robot_id=job.robot_id,
            phase=job.phase if job.status == JobStatus.running else None,
            phase_spent_s=max(0.0, spent),
            picked_up=job.picked_up_at is not None,
            delivered=job.delivered_at is not None,
        )
        if plan.phase in STOP_PHASES and not plan.delivered and charger is not None:
            # The charge the stop waits for is fixed when it begins (the agent's check).
            needed = self._stops.get(job.id)
            if needed is None:
                with contextlib.suppress(NoRoute):
                    needed = self._stops[job.id] = self.estimator.stop_needed(plan, charger)
            plan = replace(plan, stop_needed_percent=needed)
        return plan

    def _apply(
        self,
        job: JobRecord,
        wall: datetime,
        eta: Eta,
        publish: Callable[[JobRecord], None],
        notify: Callable[[JobRecord], None],
    ) -> None:
        """Take the new ETA if it moved by more than `eta_min_change_s` or appeared or
        passed, and publish it; `notify` (job.eta_changed) when a delivery estimate
        appears or either estimate moves that much (not when one passes: `picked_up`,
        `delivered` say so)."""
        pickup = (
            None
            if eta.pickup_s is None or job.picked_up_at
            else wall + timedelta(seconds=eta.pickup_s)
        )
        delivery = (
            None
            if eta.delivery_s is None or job.delivered_at
            else wall + timedelta(seconds=eta.delivery_s)
        )
        limit = self.settings.eta_min_change_s
        if not (_far(pickup, job.eta_pickup, limit) or _far(delivery, job.eta_delivery, limit)):
            return
        moved = delivery is not None and (
            job.eta_delivery is None
            or _far(delivery, job.eta_delivery, limit)
            or (pickup is not None and _far(pickup, job.eta_pickup, limit))
        )
        job.eta_pickup, job.eta_delivery = pickup, delivery
        publish(job)
        if moved:
            notify(job)
