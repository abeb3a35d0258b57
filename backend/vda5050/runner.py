"""Running a job on a VDA 5050 vehicle: the MFS's part, played by the master control.

`OrderRunner` (a part of `vehicle.VehicleSession`) turns the hub's `assign_job` into one
order (`orders.Plan`: charger -> source (pick) -> destination (drop) -> charger, paper
3.3.2 a-f) and releases its base gate by gate: a door with a controller is opened first
(paper 2: the MFS controls the automated doors), the elevator is leased from the hub like a
LabFleet robot's, called and held open through the AEC, and sent to the other floor once
the vehicle is in (3.4). A cancel becomes `cancelOrder` at the next safe point (never in a
car); a failure becomes a problem and a failed job, and the vehicle goes home on an order of
its own.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import math
import time
from collections.abc import Awaitable, Callable
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any, Literal

from backend.vda5050.orders import Gate, Plan, Planner, StationAction, Stop, floor_of
from maps.routing import NoRoute, nearest_node
from robot_agent import protocol as p
from robot_agent.rmc import (
    DoorControllerClient,
    ElevatorControllerClient,
    RmcConnectionError,
    RmcError,
)

if TYPE_CHECKING:
    from backend.fleet.hub import FleetHub
    from backend.fleet.robots import Connection
    from backend.vda5050.bridge import Vda5050Bridge
    from backend.vda5050.vehicle import Identity

log = logging.getLogger("labfleet.vda5050")

POLL_S = 0.05  # real seconds between controller status reads
WAKE_S = 0.5  # a waiting job looks again at least this often (cancel, hub state)
DOOR_TRIES = 3
CANCEL_RESEND_S = 5.0  # real seconds; cancelOrder is sent again if not confirmed by then
CANCEL_WAIT_S = 120.0
ORDER_RESEND_S = 5.0  # real seconds; an order (update) not in the vehicle's state is resent
HOME_TRIES = 3  # a refused order home is planned again from the newest state


class Stopped(Exception):
    """The job ends early: `kind` failed or cancelled (with a reason and detail), or `ended`
    when the fleet ended it meanwhile (failed after a disconnect: nothing to report)."""

    def __init__(
        self,
        kind: Literal["failed", "cancelled", "ended"],
        reason: p.ProblemReason | None = None,
        detail: str = "",
    ) -> None:
        super().__init__(detail)
        self.kind = kind
        self.reason = reason
        self.detail = detail


@dataclass
class Run:
    """What the session does for the hub: a job (or a plate return, or the way home)."""

    job_id: int | None
    order_id: str
    phase: p.Phase | None = None
    leg: p.Phase = "to_source"  # the leg's phase, again after a ride
    reported_end: bool = False  # finished, failed or cancelled was sent
    stopping: bool = False  # ending early: no cancel or fleet check stops that again
    cancel_requested: bool = False
    in_car: str | None = None  # between entering and leaving a car: no cancel there
    task: asyncio.Task[None] | None = None
    aec: ElevatorControllerClient | None = None
    door_holder: asyncio.Task[None] | None = None


@dataclass
class Progress:
    """The order being followed: its plan, id, update id and how far the base goes."""

    plan: Plan
    order_id: str
    update_id: int = 0
    base_end: int = 0


class OrderRunner:
    """The job-running part of a vehicle session (its state is the session's)."""

    if TYPE_CHECKING:  # provided by VehicleSession
        bridge: Vda5050Bridge
        hub: FleetHub
        robot_id: str
        identity: Identity
        conn: Connection | None
        state: dict[str, Any] | None
        state_fresh: bool
        run: Run | None
        progress: Progress | None
        map_version: int | None
        payload: p.Payload | None
        inside: str | None
        leases: set[str]
        granted: set[str]
        claims: set[str]
        _seq: itertools.count[int]
        _wake: asyncio.Event
        _home_orders: itertools.count[int]

        async def _send(self, message: p.Message) -> None: ...
        async def _emit(
            self,
            kind: p.JobEventKind,
            phase: p.Phase | None = None,
            reason: p.ProblemReason | None = None,
            detail: str = "",
        ) -> None: ...
        async def _phase(self, phase: p.Phase, detail: str = "") -> None: ...
        async def instant(self, *actions: dict[str, Any]) -> None: ...
        def _loaded(self) -> bool: ...
        def _push_state(self) -> None: ...

    # ------------------------------------------------------------ jobs

    async def _guarded(self, work: Awaitable[None], what: str) -> None:
        """Run a job (or a return); whatever happens, the vehicle is free afterwards."""
        try:
            await work
        except Exception:  # a bug must not leave the vehicle busy for ever
            log.exception("robot %s: %s crashed", self.robot_id, what)
        finally:
            self.run = None
            self._push_state()

    async def _transport(self, job: p.AssignJob) -> None:
        """Charger -> source (pick) -> destination (drop) -> charger (3.3.2 a-f)."""
        run = self.run
        assert run is not None
        home_after = True
        try:
            planner = self._planner()
            pick = StationAction(f"{job.order_id}-pick", "pick", job.source, f"job-{job.job_id}")
            drop = StationAction(
                f"{job.order_id}-drop", "drop", job.destination, f"job-{job.job_id}"
            )
            stops = [
                planner.station_stop(job.source, pick),
                planner.station_stop(job.destination, drop),
            ]
            charger = self._charger_stop(planner)
            plan = planner.plan(self._start(planner), stops + ([charger] if charger else []))
            await self._emit("started", detail=f"VDA 5050 order {job.order_id}")
            await self._phase("to_source")

            async def at_action(action: StationAction, status: str) -> None:
                if status == "RUNNING":
                    await self._phase("grasping" if action is pick else "placing")
                elif action is pick:
                    self.payload = p.Payload(job_id=job.job_id, station=job.source)
                    await self._phase("to_destination")
                else:
                    self.payload = None
                    await self._emit("finished", detail=f"placed at {job.destination}")
                    await self._phase("to_charger")

            await self._follow(Progress(plan, job.order_id), at_action)
            home_after = False
        except Stopped as stop:
            run.stopping = True
            await self._stop_vehicle()
            if self._action_status(f"{job.order_id}-pick") == "FINISHED" and self._loaded():
                # Picked while the fleet was not looking (offline): the plate is this job's.
                self.payload = p.Payload(job_id=job.job_id, station=job.source)
            if stop.kind == "failed" and not run.reported_end:
                await self._emit("problem", reason=stop.reason, detail=stop.detail)
            if stop.kind != "ended" and not run.reported_end:
                await self._emit(stop.kind, reason=stop.reason, detail=stop.detail)
            home_after = stop.reason != "vehicle_error"
        except (LookupError, NoRoute) as exc:
            await self._emit("problem", reason="wrong_points", detail=str(exc))
            await self._emit("failed", reason="wrong_points", detail=str(exc))
            home_after = False
        except asyncio.CancelledError:
            raise
        except Exception:
            log.exception("robot %s: job %s crashed", self.robot_id, job.job_id)
            await self._emit(
                "failed", reason="lost", detail="VDA 5050 bridge error; see the server log"
            )
            home_after = False
        finally:
            await self._end_car_work()
        if home_after:
            await self._go_home()

    async def _put_back(self, message: p.ReturnPayload) -> None:
        """Put the plate of an ended job down at `message.station`, then go home."""
        run = self.run
        assert run is not None
        try:
            planner = self._planner()
            drop = StationAction(
                f"{run.order_id}-drop",
                "drop",
                message.station,
                f"job-{message.job_id}",
            )
            plan = planner.plan(self._start(planner), [planner.station_stop(message.station, drop)])
            await self._phase("to_source", detail=f"returning the plate to {message.station}")

            async def at_action(action: StationAction, status: str) -> None:
                if status == "RUNNING":
                    await self._phase("placing")
                else:
                    self.payload = None
                    await self._emit("returned", detail=f"plate put down at {message.station}")

            await self._follow(Progress(plan, f"job-{message.job_id}-return"), at_action)
        except Stopped as stop:
            run.stopping = True
            await self._stop_vehicle()
            await self._emit("problem", reason=stop.reason or "arm_failure", detail=stop.detail)
        except (LookupError, NoRoute) as exc:
            await self._emit("problem", reason="wrong_points", detail=str(exc))
        finally:
            await self._end_car_work()
        await self._go_home()

    async def _go_home(self) -> None:
        """After a job ended early (or a return): an order of its own to the charger, from
        where the vehicle's newest state says it is (planned again if it refuses it)."""
        try:
            for attempt in range(1, HOME_TRIES + 1):
                try:
                    await self._go_home_once()
                    return
                except Stopped as exc:
                    if exc.reason != "wrong_points" or attempt == HOME_TRIES:
                        raise
                    log.info(
                        "robot %s: order home refused (%s); planning again", self.robot_id, exc
                    )
        except (Stopped, LookupError, NoRoute) as exc:
            log.warning("robot %s: cannot go home: %s", self.robot_id, exc)
        finally:
            await self._end_car_work()

    async def _go_home_once(self) -> None:
        planner = self._planner()
        charger = self._charger_stop(planner)
        if charger is None:
            return
        if self.run is not None:
            self.run.stopping = True  # the way home is not cancelled
        # Where it stands: from a state it sent since it was last online, not before.
        await self._until(self._online, "the vehicle online", checks=False)
        await self._until(lambda: not self._base_left(), "the vehicle to stop")
        start = self._start(planner)
        if start == (charger.floor, charger.node):
            return
        if self.run is not None:
            await self._phase("to_charger")
        order_id = (
            f"{self.run.order_id if self.run else self.robot_id}-home-{next(self._home_orders)}"
        )
        await self._follow(Progress(planner.plan(start, [charger]), order_id), None)

    def _online(self) -> bool:
        """Online, with a state sent since it came back (one from before may be stale)."""
        return self.conn is not None and self.state_fresh

    def _planner(self) -> Planner:
        planner = self.bridge.planner(self.map_version)
        if planner is None:
            raise LookupError("no map is loaded")
        return planner

    def _charger_stop(self, planner: Planner) -> Stop | None:
        robot = self.hub.robots.live.get(self.robot_id)
        charger = robot.charger if robot else None
        return planner.station_stop(charger) if charger else None

    def _start(self, planner: Planner) -> tuple[int, str]:
        """Where the vehicle stands: its last node if it is there, else the nearest node."""
        state = self.state
        if state is None or state.get("agvPosition") is None:
            raise LookupError(f"vehicle {self.identity} has not said where it is")
        position = state["agvPosition"]
        floor = floor_of(position["mapId"])
        node = planner.index.node(floor, state["lastNodeId"])
        if (
            node is not None
            and math.dist((node.node.x, node.node.y), (position["x"], position["y"])) < 0.3
        ):
            return floor, node.node.id
        reference = planner.index.floors[floor].reference
        return floor, nearest_node(
            planner.index, floor, position["x"] + reference.x, position["y"] + reference.y
        )

    # ------------------------------------------------------------ following an order

    async def _follow(
        self,
        progress: Progress,
        at_action: Callable[[StationAction, str], Any] | None,
    ) -> None:
        """Release the plan gate by gate until the vehicle has traversed its last node."""
        plan = progress.plan
        self.progress = progress
        progress.base_end = plan.next_gate(0)
        await self._send_order(progress, 0)
        await self._until(
            lambda: self._on_order(progress), f"the vehicle to take {progress.order_id}"
        )
        i = progress.base_end
        while True:
            gate = plan.edges[i].gate if i < len(plan.edges) else None
            if gate is not None and gate.kind == "enter_car":
                await self._claim_car(gate)
            await self._until(
                lambda i=i, gate=gate: self._reached(progress, i) or self._door_near(plan, i, gate),
                f"node {plan.nodes[i].node_id}",
            )
            for action in plan.nodes[i].actions:
                await self._until(
                    lambda i=i: self._reached(progress, i), f"node {plan.nodes[i].node_id}"
                )
                await self._await_action(action, at_action)
            if i == len(plan.nodes) - 1:
                return
            if gate is not None:
                await self._open(gate, progress, i)
            stitch = i
            progress.base_end = plan.next_gate(i + 1)
            progress.update_id += 1
            await self._send_order(progress, stitch)
            i = progress.base_end

    async def _send_order(self, progress: Progress, stitch: int) -> None:
        """Publish the order (update) and wait until the vehicle's state shows it; QoS 0 and
        a vehicle offline lose messages, so it is sent again every `ORDER_RESEND_S`."""
        while True:
            header = self.bridge.header(self.identity, "order")
            body = progress.plan.order(
                header, progress.order_id, progress.update_id, stitch, progress.base_end
            )
            await self.bridge.publish(self.identity, "order", body)
            resend = time.monotonic() + ORDER_RESEND_S
            await self._until(
                lambda: self._on_order(progress) or time.monotonic() > resend,  # noqa: B023
                f"the vehicle to take {progress.order_id}/{progress.update_id}",
            )
            if self._on_order(progress):
                return

    async def _until(
        self, done: Callable[[], bool], what: str, cancellable: bool = True, checks: bool = True
    ) -> None:
        """Wait until `done()`; raise Stopped on a cancel (outside a car), a FATAL vehicle
        error, a refused order, or a job the hub ended meanwhile (none of them if not
        `checks`: while stopping the vehicle)."""
        while True:
            if checks:
                self._check_stop(cancellable)
            if done():
                return
            self._wake.clear()
            with contextlib.suppress(TimeoutError):
                await asyncio.wait_for(self._wake.wait(), WAKE_S)

    def _check_stop(self, cancellable: bool) -> None:
        run = self.run
        if run is None:
            return
        if run.stopping:
            pass
        elif cancellable and run.cancel_requested and run.in_car is None:
            raise Stopped("cancelled", "cancelled", "cancelled at a safe point (cancelOrder)")
        elif run.job_id is not None and not run.reported_end and run.task is not None:
            job = self.hub.jobs.get(run.job_id)
            if job is not None and job.ended and not run.order_id.endswith("-return"):
                raise Stopped("ended", None, f"the fleet ended job {run.job_id} ({job.status})")
        state = self.state
        if state is None:
            return
        fatal = [e for e in state["errors"] if e["errorLevel"] == "FATAL"]
        if fatal:
            e = fatal[0]
            raise Stopped(
                "failed",
                "vehicle_error",
                f"vehicle error {e['errorType']}: {e.get('errorDescription', '')}"[:300],
            )
        progress = self.progress
        if progress is not None:
            for e in state["errors"]:
                if e["errorType"] in ("orderError", "orderUpdateError", "validationError") and any(
                    r.get("referenceValue") == progress.order_id
                    for r in e.get("errorReferences", [])
                ):
                    raise Stopped(
                        "failed",
                        "wrong_points",
                        f"the vehicle refused order {progress.order_id}: "
                        f"{e.get('errorDescription', e['errorType'])}",
                    )

    def _on_order(self, progress: Progress) -> bool:
        state = self.state
        return (
            state is not None
            and state["orderId"] == progress.order_id
            and state["orderUpdateId"] >= progress.update_id
        )

    def _reached(self, progress: Progress, i: int) -> bool:
        state = self.state
        return (
            state is not None
            and state["orderId"] == progress.order_id
            and state["lastNodeSequenceId"] >= progress.plan.node_seq(i)
        )

    def _door_near(self, plan: Plan, i: int, gate: Gate | None) -> bool:
        """Open a door ahead while the vehicle is still driving to it (lookahead)."""
        state = self.state
        if gate is None or gate.kind != "door" or gate.door is None or state is None:
            return False
        position = state.get("agvPosition")
        if position is None:
            return False
        a, b = plan.nodes[i], plan.nodes[i + 1]
        if floor_of(position["mapId"]) != a.floor:
            return False
        centre = ((a.x + b.x) / 2, (a.y + b.y) / 2)
        near = math.dist(centre, (position["x"], position["y"]))
        return near <= self.bridge.settings.vda5050_door_lookahead_m

    def _base_left(self) -> bool:
        """Whether released nodes are still ahead of the vehicle (or it is driving)."""
        state = self.state
        return state is not None and (
            state["driving"] or any(n["released"] for n in state["nodeStates"])
        )

    async def _await_action(
        self, action: StationAction, at_action: Callable[[StationAction, str], Any] | None
    ) -> None:
        running = False
        while True:
            status = self._action_status(action.action_id)
            if status in ("RUNNING", "INITIALIZING") and not running:
                running = True
                if at_action is not None:
                    await at_action(action, "RUNNING")
            if status == "FINISHED":
                if at_action is not None:
                    await at_action(action, "FINISHED")
                return
            if status == "FAILED":
                why = self._action_result(action.action_id)
                raise Stopped(
                    "failed",
                    "arm_failure",
                    f"{action.action_type} at {action.station} failed: {why}"[:300],
                )
            await self._until(
                lambda status=status: self._action_status(action.action_id) != status,
                f"{action.action_type}",
            )

    def _action_status(self, action_id: str) -> str | None:
        for state in (self.state or {}).get("actionStates", []):
            if state["actionId"] == action_id:
                return str(state["actionStatus"])
        return None

    def _action_result(self, action_id: str) -> str:
        for state in (self.state or {}).get("actionStates", []):
            if state["actionId"] == action_id:
                return str(state.get("resultDescription", "no reason given"))
        return "no reason given"

    # ------------------------------------------------------------ gates

    async def _open(self, gate: Gate, progress: Progress, i: int) -> None:
        if gate.kind == "door":
            await self._open_door(gate)
        elif gate.kind == "enter_car":
            await self._enter_car(gate)
        elif gate.kind == "ride":
            await self._ride(gate)

    async def _open_door(self, gate: Gate) -> None:
        """OPEN through the door's controller until its STATUS says open (doors, paper 2)."""
        door = gate.door
        assert door is not None
        address = self.bridge.controller(door.id, door.controller)
        if address is None:
            raise Stopped("failed", "door_failure", f"door {door.id} has no controller address")
        timeout = self.bridge.settings.vda5050_door_timeout_s
        for attempt in range(1, DOOR_TRIES + 1):
            client = DoorControllerClient()
            try:
                await client.connect(*address)
                await client.open()
                deadline = time.monotonic() + timeout
                while time.monotonic() < deadline:
                    if await client.status() == "open":
                        return
                    self._check_stop(cancellable=True)
                    await asyncio.sleep(POLL_S)
            except (OSError, RmcError, RmcConnectionError) as exc:
                log.warning("door %s controller (try %d): %s", door.id, attempt, exc)
            finally:
                await client.close()
        raise Stopped(
            "failed",
            "door_failure",
            f"door {door.id} stayed shut: {DOOR_TRIES} tries of {timeout:g} s",
        )

    async def _claim_car(self, gate: Gate) -> None:
        """Ask the hub for the car's lease, as an agent does before it drives in (3.4)."""
        assert gate.elevator is not None and gate.from_floor is not None
        if gate.elevator in self.leases:
            return
        self.claims.add(gate.elevator)
        run = self.run
        await self._send(
            p.LeaseRequest(
                seq=next(self._seq),
                elevator_id=gate.elevator,
                job_id=run.job_id if run else None,
                from_floor=gate.from_floor,
                to_floor=gate.to_floor if gate.to_floor is not None else gate.from_floor,
            )
        )

    def _aec(self, elevator_id: str) -> tuple[str, int]:
        current = self.hub.map
        elevator = current.index.elevators.get(elevator_id) if current else None
        address = self.bridge.controller(elevator_id, elevator.controller if elevator else None)
        if address is None:
            raise Stopped("failed", "elevator_failure", f"elevator {elevator_id} has no controller")
        return address

    async def _enter_car(self, gate: Gate) -> None:
        """Lease held, the car called through the AEC and open at the floor: drive in."""
        assert gate.elevator is not None and gate.from_floor is not None
        run = self.run
        assert run is not None
        await self._until(lambda: gate.elevator in self.granted, f"the lease of {gate.elevator}")
        run.in_car = gate.elevator  # from here until out of the car, a cancel waits
        try:
            aec = ElevatorControllerClient()
            await aec.connect(*self._aec(gate.elevator))
            run.aec = aec
            await aec.call(gate.from_floor)
            await self._car_at(aec, gate.from_floor)
            occupants = set((await aec.occupants()).inside) - {self.identity.serial, self.robot_id}
            if occupants:
                raise Stopped(
                    "failed",
                    "elevator_failure",
                    f"the car of {gate.elevator} holds {', '.join(sorted(occupants))}",
                )
        except (OSError, RmcError, RmcConnectionError) as exc:
            run.in_car = None
            raise Stopped("failed", "elevator_failure", f"elevator controller: {exc}") from None
        except Stopped:
            run.in_car = None
            raise
        await self._phase("elevator_entry", detail=f"the car of {gate.elevator} is open (AEC)")
        run.door_holder = asyncio.create_task(self._hold_door(aec, gate.elevator))

    async def _ride(self, gate: Gate) -> None:
        """In the car: send it to the target floor; release the way out once it is there."""
        assert gate.to_floor is not None and gate.elevator is not None
        run = self.run
        assert run is not None and run.aec is not None
        if run.door_holder is not None:
            run.door_holder.cancel()
        await self._phase("elevator_ride", detail=f"to floor {gate.to_floor}")
        try:
            await run.aec.goto(gate.to_floor)
            await self._car_at(run.aec, gate.to_floor)
        except (OSError, RmcError, RmcConnectionError) as exc:
            raise Stopped("failed", "elevator_failure", f"elevator controller: {exc}") from None
        run.door_holder = asyncio.create_task(self._hold_door(run.aec, gate.elevator))
        await self._until(
            lambda: (
                floor_of(((self.state or {}).get("agvPosition") or {}).get("mapId", ""))
                == gate.to_floor
            ),
            f"the vehicle on floor {gate.to_floor}",
            cancellable=False,
        )
        await self._phase(self._leg_phase(), detail=f"out of {gate.elevator}")

    def _leg_phase(self) -> p.Phase:
        return self.run.leg if self.run is not None else "to_charger"

    async def _car_at(self, aec: ElevatorControllerClient, floor: int) -> None:
        deadline = time.monotonic() + self.bridge.settings.vda5050_car_timeout_s
        calls = 0
        while time.monotonic() < deadline:
            status = await aec.status()
            if status.floor == floor and status.door == "open" and not status.moving:
                await aec.hold(10.0)
                return
            calls += 1
            if calls % 100 == 0:  # a stop lost to a stuck door: call again
                await aec.call(floor)
            await asyncio.sleep(POLL_S)
        raise Stopped(
            "failed", "elevator_failure", f"the car did not open at floor {floor} in time"
        )

    async def _hold_door(self, aec: ElevatorControllerClient, elevator_id: str) -> None:
        """Keep the car's doors open while the vehicle drives through them."""
        with contextlib.suppress(OSError, RmcError, RmcConnectionError):
            while True:
                await aec.hold(10.0)
                await asyncio.sleep(0.2)

    async def _end_car_work(self) -> None:
        run = self.run
        if run is None:
            return
        if run.door_holder is not None:
            run.door_holder.cancel()
            with contextlib.suppress(asyncio.CancelledError, Exception):
                await run.door_holder
            run.door_holder = None
        if run.aec is not None:
            await run.aec.close()
            run.aec = None
        if self.inside is None:  # never while the vehicle may be in a car (paper 3.4)
            for elevator_id in sorted(self.leases | self.granted | self.claims):
                # A release also ends a place in the car's queue.
                await self._send(p.LeaseRelease(seq=next(self._seq), elevator_id=elevator_id))
            self.leases.clear()
            self.granted.clear()
            self.claims.clear()

    async def _stop_vehicle(self) -> None:
        """cancelOrder, then wait until the vehicle has stopped (at its next node). An
        offline vehicle is waited for: whether it took the order (and where it went while
        offline) only its first state after it is back can say."""
        progress = self.progress
        if progress is None:
            return
        await self._until(self._online, "the vehicle online", checks=False)
        state = self.state
        if state is None or state["orderId"] != progress.order_id:
            return
        if not state["nodeStates"] and not state["driving"]:
            return  # nothing left to cancel: the order is done
        action_id = f"{progress.order_id}-cancel-{next(self._seq)}"
        cancel = {"actionType": "cancelOrder", "actionId": action_id, "blockingType": "HARD"}
        deadline = time.monotonic() + CANCEL_WAIT_S
        while time.monotonic() < deadline:
            # Instant actions are not queued for an offline vehicle: send once it is back.
            await self._until(self._online, "the vehicle online", checks=False)
            await self.instant(cancel)
            resend = time.monotonic() + CANCEL_RESEND_S
            await self._until(
                lambda: (
                    self._action_status(action_id) in ("FINISHED", "FAILED")
                    or time.monotonic() > resend  # noqa: B023 (read at once)
                ),
                "cancelOrder",
                checks=False,
            )
            if self._action_status(action_id) in ("FINISHED", "FAILED"):
                return
        log.warning("robot %s: cancelOrder %s not confirmed", self.robot_id, action_id)
