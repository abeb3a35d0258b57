"""The robot agent (MFS): connects the RRC's websocket to the robot's RMC.

One asyncio process per robot. It keeps the websocket up (reconnecting with backoff),
loads each map version the RRC pushes, runs assigned jobs through the ITMS, reports state
at a steady rate (soft: newest wins) and job events as hard state (kept in an outbox until
the RRC acknowledges them, resent after every reconnect).

Cargo and cars are state the robot reports (`payload`, `elevator`, held `leases`) in its
hello and every state. Besides jobs it runs two errands of its own: getting out of a car it
finds itself in (after a restart, or a ride that failed inside), before it takes any work;
and putting down the plate of an ended job when the RRC sends `return_payload`.
"""

from __future__ import annotations

import asyncio
import contextlib
import itertools
import logging
import math
import random
from collections.abc import Awaitable, Callable
from typing import Any

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidStatus

from maps.index import BuildingIndex
from maps.io import building_from_dict
from maps.model import Elevator
from robot_agent import protocol as p
from robot_agent.elevator import CarWatch, ElevatorHandler, open_controller
from robot_agent.itms import (
    ChargerRun,
    EmitEvent,
    JobContext,
    MapContext,
    PlateReturn,
    Problem,
    Transport,
)
from robot_agent.leases import Leases
from robot_agent.localization import Localizer
from robot_agent.navigation import NavigationError, Navigator
from robot_agent.rmc import RmcClient, RmcConnectionError, RmcError
from robot_agent.settings import AgentSettings, controller_address
from robot_agent.stargazer import StarGazerLineError, StarGazerSource, parse_line
from robot_agent.stargazer_serial import SerialStarGazer

log = logging.getLogger("labfleet.agent")

AGENT_VERSION = "0.1.0"
START_WAIT_LINES = 5  # at start, a serial StarGazer is waited for this many `stargazer_wait_s`


class RobotAgent:
    def __init__(self, settings: AgentSettings) -> None:
        self.settings = settings
        self.rmc = RmcClient()
        # The StarGazer on the robot's serial port when one is set, else through the RMC.
        self.serial_stargazer = (
            SerialStarGazer.from_settings(settings) if settings.stargazer_port else None
        )
        self.stargazer: StarGazerSource = self.serial_stargazer or self.rmc
        self.maps: dict[int, MapContext] = {}
        self.localizers: dict[int, Localizer] = {}  # map version -> its localizer
        self.nav_version: int | None = None  # the map version the navigator localizes on
        self.current_map: MapContext | None = None
        self.nav: Navigator | None = None
        self.charger: str | None = settings.charger
        self.ws: ClientConnection | None = None
        self.seq = 0
        self.outbox: dict[int, p.JobEvent] = {}  # seq -> unacknowledged hard message
        self.transport: Transport | None = None
        self.job_task: asyncio.Task[None] | None = None
        self.event_seq: dict[int, int] = {}
        self.done_jobs: set[int] = set()
        self.batteries: list[p.Battery] = []
        self.connected = asyncio.Event()
        self.welcomed = False  # the RRC welcomed this session (an active server)
        self.leases = Leases(self.send, self.next_seq, self.connected)
        self.elevator = ElevatorHandler()
        self.cars = CarWatch()
        self.localized = asyncio.Event()  # the first map is loaded and a fix was tried
        # Errands of the robot's own: getting out of a car, putting down an ended job's plate.
        self.leaving: asyncio.Task[None] | None = None
        self.leaving_car: str | None = None
        self.stuck: str | None = None  # why the robot could not get out of the car yet
        self.returning: p.ReturnPayload | None = None
        self.plate_return: PlateReturn | None = None
        self.return_task: asyncio.Task[None] | None = None
        self.returns_taken: set[int] = set()  # job ids whose return_payload was acknowledged
        self.cargo: p.Payload | None = None  # the plate left on board when a job ended
        # Operators' commands: a pause holds whatever drives the robot; "go_charge" is an
        # errand of its own (robot_agent.itms.ChargerRun).
        self.paused = False
        self.charger_run: ChargerRun | None = None
        self.charger_task: asyncio.Task[None] | None = None
        self._payload_seen: p.Payload | None = None  # the last payload reported
        self._handlers: dict[type, Callable[[Any], Awaitable[None]]] = {
            p.Welcome: self._on_welcome,
            p.MapUpdate: self._on_map,
            p.AssignJob: self._on_assign,
            p.CancelJob: self._on_cancel,
            p.ReturnPayload: self._on_return_payload,
            p.RobotCommand: self._on_command,
            p.LeaseGranted: self.leases.on_granted,
            p.LeaseQueued: self.leases.on_queued,
            p.Ack: self._on_ack,
            p.ErrorReply: self._on_error,
        }

    # ------------------------------------------------------------- running

    async def run(self) -> None:
        """Run until cancelled."""
        if self.serial_stargazer is not None:
            self.serial_stargazer.start()
        await self._connect_rmc()
        tasks = [
            asyncio.create_task(self._connection_loop(), name="connection"),
            asyncio.create_task(self._state_loop(), name="state"),
        ]
        try:
            await asyncio.gather(*tasks)
        finally:
            for t in tasks:
                t.cancel()
            for task in (self.job_task, self.leaving, self.return_task, self.charger_task):
                if task is not None:
                    task.cancel()
            await self.cars.close()
            await self.rmc.close()
            if self.serial_stargazer is not None:
                await self.serial_stargazer.close()

    async def _connect_rmc(self) -> None:
        delay = 0.2
        while True:
            try:
                await self.rmc.connect(self.settings.rmc_host, self.settings.rmc_port)
                return
            except OSError as exc:
                log.warning(
                    "RMC %s:%s not reachable (%s); retrying",
                    self.settings.rmc_host,
                    self.settings.rmc_port,
                    exc,
                )
                await asyncio.sleep(delay)
                delay = min(delay * 2, self.settings.reconnect_max_s)

    async def _connection_loop(self) -> None:
        """Keep a session with the RRC: its servers in turn (failover), each attempt after a
        jittered backoff that doubles after every round of them that failed."""
        delay = 0.2
        headers = {"Authorization": f"Bearer {self.settings.token}"}
        urls = self.settings.server_urls
        tried = 0  # servers tried since the last session was up
        for url in itertools.cycle(urls):
            self.welcomed = False
            try:
                async with connect(
                    url,
                    additional_headers=headers,
                    max_size=p.MAX_MESSAGE_BYTES,
                    open_timeout=5,
                ) as ws:
                    await self._session(ws)
            except (OSError, ConnectionClosed, InvalidHandshake, TimeoutError) as exc:
                if isinstance(exc, InvalidStatus) and exc.response.status_code in (401, 403):
                    log.error("the RRC at %s refused this robot's token (%s)", url, exc)
                else:
                    # A standby closes with 1013 (try again later): the next server is active.
                    log.info("RRC connection to %s lost or refused: %s", url, exc)
            finally:
                self.ws = None
                self.connected.clear()
            if self.welcomed:  # a session was up: back off from the start again
                delay, tried = 0.2, 0
            tried += 1
            # Jittered, so a restarted server is not hit by all robots at once.
            await asyncio.sleep(delay * (0.5 + random.random()))
            if tried % len(urls) == 0:
                delay = min(delay * 2, self.settings.reconnect_max_s)

    async def _session(self, ws: ClientConnection) -> None:
        # What the robot carries and where it stands, asked before anything is sent: the
        # hello goes first.
        payload, car = await self.payload(), await self.car_now()
        self.ws = ws
        version = self.current_map.version if self.current_map else None
        await self.send(
            p.Hello(
                seq=self.next_seq(),
                robot_id=self.settings.robot_id,
                agent_version=AGENT_VERSION,
                map_version=version,
                active_jobs=self.open_jobs(),
                payload=payload,
                elevator=car,
                leases=self.leases.holding,
            )
        )
        # Hard state survives the reconnect: resend what was never acknowledged, in order.
        for seq in sorted(self.outbox):
            await ws.send(p.dump(self.outbox[seq]))
        # The RRC keeps leases across a lost connection: claim again what this robot holds.
        await self.leases.resume()
        self.connected.set()
        async for raw in ws:
            try:
                message = p.parse_to_agent(raw)
            except p.ProtocolError as exc:
                log.warning("bad message from the RRC: %s", exc.message)
                continue
            await self._handlers[type(message)](message)

    def open_jobs(self) -> list[int]:
        """The jobs the RRC must keep open: the running one, and any whose events it has not
        acknowledged yet (a job that ended while the RRC was down is still being reported;
        unlisted, the RRC would fail it as lost before the replayed events arrive)."""
        jobs = {event.job_id for event in self.outbox.values()}
        if self.transport is not None:
            jobs.add(self.transport.job_id)
        return sorted(jobs)

    def next_seq(self) -> int:
        self.seq += 1
        return self.seq

    async def send(self, message: p.Message) -> bool:
        """Send now if connected (True); hard messages wait in the outbox otherwise."""
        if self.ws is None:
            return False
        # Hard messages stay in the outbox when this fails; soft ones are newer next time.
        try:
            await self.ws.send(p.dump(message))
        except ConnectionClosed:
            return False
        return True

    # ------------------------------------------------------------- cargo and cars

    def _task_on_board(self) -> Transport | PlateReturn | None:
        return self.transport or self.plate_return

    async def payload(self) -> p.Payload | None:
        """The plate on board: the running task's, else what the gripper says.

        A plate a job left on the robot is reported with that job while this process knows
        it; after a restart only the gripper knows (`Payload()`, the RRC knows the rest).
        """
        task = self._task_on_board()
        if task is not None:
            self._payload_seen = task.payload
            return self._payload_seen
        try:
            holding = await self.rmc.gripper()
        except (RmcError, RmcConnectionError) as exc:
            log.debug("gripper unknown: %s", exc)
            return self._payload_seen
        if not holding:
            self.cargo = None
        self._payload_seen = (self.cargo or p.Payload()) if holding else None
        return self._payload_seen

    def _elevator_controllers(self) -> dict[str, tuple[str, int]]:
        """Elevator id -> controller address, from the map; before one, every `--controller`
        (a door's controller does not know OCCUPANTS and is not asked again)."""
        if self.current_map is None:
            known = {element_id: None for element_id in self.settings.controllers}
        else:
            known = {e.id: e.controller for e in self.current_map.index.building.elevators}
        addresses = {i: controller_address(self.settings, i, a) for i, a in known.items()}
        return {i: a for i, a in addresses.items() if a is not None}

    def _car_by_landmark(self) -> Elevator | None:
        """The car whose cabin landmark the robot read at its last fix (the paper's way)."""
        if self.nav is None or self.current_map is None or self.nav.landmark_id is None:
            return None
        return self.current_map.index.cabin_elevator(self.nav.landmark_id)

    async def car_now(self) -> str | None:
        """The car the robot stands in: by its cabin landmark, or its controller's OCCUPANTS."""
        car = self._car_by_landmark()
        if car is not None:
            return car.id
        return await self.cars.car_of(self.settings.robot_id, self._elevator_controllers())

    async def _state_loop(self) -> None:
        while True:
            await asyncio.sleep(self.settings.state_interval_s)
            try:
                power = await self.rmc.power()
                self.batteries = [
                    p.Battery(name="main", percent=power.main, charging=power.charging),
                    p.Battery(name="aux", percent=power.aux, charging=power.charging),
                ]
                status: p.RobotStatus = (
                    "error"
                    if self.stuck
                    else "executing"
                    if self.busy_with() is not None
                    else "error"
                    if self.sensor_fault()
                    else "charging"
                    if power.charging and power.main < 99.5
                    else "idle"
                )
            except (RmcError, RmcConnectionError) as exc:
                log.warning("RMC unavailable: %s", exc)
                status = "error"
                with contextlib.suppress(OSError):
                    await self.rmc.connect(self.settings.rmc_host, self.settings.rmc_port)
            if self.nav is None or not self.localized.is_set():
                status = "error" if status == "error" else "unknown"
            task = self._task_on_board()
            errand = task or self.charger_run
            await self.send(
                p.State(
                    seq=self.next_seq(),
                    status=status,
                    pose=self.nav.pose if self.nav else None,
                    batteries=self.batteries,
                    job_id=task.job_id if task else None,
                    phase=errand.phase if errand else None,
                    map_version=self.current_map.version if self.current_map else None,
                    charger=self.charger,
                    payload=await self.payload(),
                    elevator=await self.car_now(),
                    stargazer=self.serial_stargazer.link if self.serial_stargazer else None,
                )
            )
            await self._send_survey()

    # ------------------------------------------------------------- messages

    async def _on_welcome(self, message: p.Welcome) -> None:
        self.welcomed = True
        log.info("connected to the RRC as %s", message.robot_id)

    async def _on_map(self, message: p.MapUpdate) -> None:
        try:
            building = building_from_dict(message.building)
        except ValueError as exc:
            await self.send(
                p.ErrorReply(
                    seq=self.next_seq(),
                    code="bad_map",
                    message=str(exc)[:500],
                    ref_seq=message.seq,
                )
            )
            return
        index = BuildingIndex(building)
        ctx = MapContext.of(message.map_version, index)
        self.maps[message.map_version] = ctx
        self.localizers[message.map_version] = Localizer(index)
        self.current_map = ctx
        car: tuple[Elevator, int] | None = None
        if self.nav is None:
            self.nav = Navigator(
                self.rmc,
                self.localizers[ctx.version],
                self.settings,
                on_unknown_landmark=self._unknown_landmark,
                stargazer=self.stargazer,
            )
            if self.paused:  # paused before the first map came
                self.nav.pause()
            self.nav_version = ctx.version
            car = await self._first_fix(ctx)
        elif self.busy_with() is None:
            self._use_map(ctx.version)
        if self.charger is None:
            self.charger = self._nearest_charger(ctx)
        await self.send(p.MapAck(seq=self.next_seq(), map_version=message.map_version))
        if car is not None:
            self._leave_car(*car)
        self.localized.set()

    async def _first_fix(self, ctx: MapContext) -> tuple[Elevator, int] | None:
        """Localize at start; returns (car, floor) when the robot stands in a car.

        In a car the reading is its cabin landmark, which lies over the cabin node of the
        floor the car is at: that floor comes from the car's controller when it answers,
        else it is taken to be the home charger's (the robot sends the car there).
        """
        assert self.nav is not None
        car: Elevator | None = None
        with contextlib.suppress(StarGazerLineError, RmcError, RmcConnectionError):
            readings = parse_line(await self._first_line() or "")
            if readings:
                nearest = min(readings, key=lambda r: r.x * r.x + r.y * r.y)
                car = ctx.index.cabin_elevator(nearest.landmark_id)
        if car is None:
            car_id = await self.cars.car_of(self.settings.robot_id, self._elevator_controllers())
            car = ctx.index.elevators.get(car_id) if car_id else None
        floor = None
        if car is not None:
            floor = await self._car_floor(car)
            if floor is None:
                floor = self._home_floor(ctx, car)
            self.nav.floor_hint = floor
            log.warning("started inside the car of %s (floor %d)", car.id, floor)
        try:
            await self.nav.fix(self.settings.readings_per_fix)
        except NavigationError as exc:
            log.error("cannot localize at start: %s", exc)
        return (car, floor) if car is not None and floor is not None else None

    async def _first_line(self) -> str | None:
        """The sensor's first line; a serial sensor just opened gets a few seconds to speak."""
        if self.serial_stargazer is not None:
            return await self.serial_stargazer.stargazer_line(
                timeout=START_WAIT_LINES * self.settings.stargazer_wait_s
            )
        return await self.rmc.stargazer_line()

    async def _car_floor(self, car: Elevator) -> int | None:
        """The floor the car is at, from its controller (None when there is none)."""
        client = await open_controller(self.settings, car, timeout=2.0)
        if client is None:
            return None
        try:
            return (await client.status()).floor
        except (RmcError, RmcConnectionError) as exc:
            log.warning("controller of %s: %s", car.id, exc)
            return None
        finally:
            await client.close()

    def _home_floor(self, ctx: MapContext, car: Elevator) -> int:
        """The home charger's floor if the car serves it, else the car's lowest floor."""
        home = ctx.index.stations.get(self.charger or "")
        if home is not None and home[0] in car.entries:
            return home[0]
        return min(car.entries)

    def _nearest_charger(self, ctx: MapContext) -> str | None:
        pose = self.nav.pose if self.nav else None
        best: tuple[float, str] | None = None
        for station_id, (floor, station) in ctx.index.stations.items():
            if station.kind != "charger":
                continue
            node = ctx.index.station_node(station_id)
            if node is None:
                continue
            d = math.hypot(node.x - pose.x, node.y - pose.y) if pose else 0.0
            if pose and floor != pose.floor:
                d += 1e6
            if best is None or d < best[0]:
                best = (d, station_id)
        return best[1] if best else None

    def busy_with(self) -> str | None:
        """What keeps the robot from taking a job now (None: it is free)."""
        if self.transport is not None:
            return f"busy with job {self.transport.job_id}"
        if self.leaving is not None:
            return f"leaving the elevator {self.leaving_car} first"
        if self.returning is not None:
            return f"returning the plate of job {self.returning.job_id} to {self.returning.station}"
        if self.charger_run is not None:
            return "driving to its charger (sent by an operator)"
        return None

    def sensor_fault(self) -> str | None:
        """Why the robot cannot localize now (its serial StarGazer sends nothing), or None.

        Such a robot takes no job and reports `error`, so the RRC dispatches elsewhere; a
        job already running goes on as under a dead zone (dead reckoning, 3.2), since a
        USB adapter that resets comes back within the backoff.
        """
        sensor = self.serial_stargazer
        if sensor is None or sensor.link == "connected":
            return None
        return f"its StarGazer on {sensor.port} is {sensor.link}"

    def _context(self, job_id: int | None, ctx: MapContext, emit: EmitEvent) -> JobContext:
        """One job's context: its map version (the navigator localizes on it), the RMC,
        the navigator, the elevator handler and leases, its own stop token."""
        assert self.nav is not None
        self._use_map(ctx.version)
        return JobContext(
            job_id=job_id,
            map=ctx,
            nav=self.nav,
            rmc=self.rmc,
            settings=self.settings,
            elevator=self.elevator,
            leases=self.leases,
            charger=self.charger,
            emit=emit,
            battery_percent=self._battery_percent,
        )

    def _use_map(self, version: int) -> None:
        """Localize on map `version` from now on."""
        if self.nav is not None:
            self.nav.use_map(self.localizers[version])
            self.nav_version = version

    async def _send_survey(self) -> None:
        """Offsets read between landmarks since the last report (soft: lost if not sent)."""
        nav = self.nav
        if nav is None or not nav.survey or self.nav_version is None or self.ws is None:
            return
        batch = [nav.survey.popleft() for _ in range(min(len(nav.survey), 500))]
        pairs = [
            p.SurveyPair(floor=r.floor, from_id=r.from_id, to_id=r.to_id, dx=r.dx, dy=r.dy)
            for r in batch
        ]
        await self.send(
            p.SurveyReadings(seq=self.next_seq(), map_version=self.nav_version, readings=pairs)
        )

    async def _unknown_landmark(self, landmark_id: int, pose: p.Pose) -> None:
        """A landmark the map lacks was read (3.2): the running job's event tells the RRC,
        which alerts the map editors once per landmark and map version."""
        task = self._task_on_board()
        version = (
            task.ctx.version if task else (self.current_map.version if self.current_map else None)
        )
        detail = f"landmark {landmark_id} seen but not in the map version {version}"
        if task is None or task.job_id is None:
            log.warning("%s (no job to report it with)", detail)
            return
        await task.job.emit(
            kind="landmark_unknown", phase=task.phase, detail=detail, landmark=landmark_id
        )

    async def _refuse(self, message: p.Message, reason: str) -> None:
        await self.send(
            p.ErrorReply(seq=self.next_seq(), code="busy", message=reason, ref_seq=message.seq)
        )

    async def _on_assign(self, message: p.AssignJob) -> None:
        ack = p.Ack(seq=self.next_seq(), ack_seq=message.seq)
        if message.job_id in self.done_jobs or (
            self.transport and self.transport.job_id == message.job_id
        ):
            await self.send(ack)  # a retransmission: already ours
            return
        if self.transport is not None and self.transport.ended and self.job_task is not None:
            # The RRC saw the last job's final event before that job's task returned.
            await asyncio.shield(self.job_task)
        busy = self.busy_with()
        if busy is None and (self.nav is None or self.charger is None):
            busy = "not localized or no charger"
        if busy is None:
            busy = self.sensor_fault()
        if busy is None and await self._gripper_holds():
            busy = "a plate is still on the robot (it takes no job until it is put down)"
        if busy is not None:
            await self._refuse(message, busy)
            return
        ctx = self.maps.get(message.map_version) or self.current_map
        assert ctx is not None
        emit = self._job_emitter(message.job_id, ctx.version)
        self.transport = Transport(
            self._context(message.job_id, ctx, emit), message.source, message.destination
        )
        await self.send(ack)
        await emit(kind="accepted")
        self.job_task = asyncio.create_task(self._run_job(self.transport))

    async def _gripper_holds(self) -> bool:
        try:
            return await self.rmc.gripper()
        except (RmcError, RmcConnectionError):
            return False  # an RMC without GRIPPER: the arm will tell at the grasp

    async def _run_job(self, transport: Transport) -> None:
        try:
            await transport.run()
        except Exception:  # a bug must not kill the agent; the RRC is told
            log.exception("job %s crashed", transport.job_id)
            await transport.job.emit(
                kind="failed", reason="lost", detail="agent error; see the robot's log"
            )
        finally:
            if transport.holding:
                self.cargo = transport.payload
            assert transport.job_id is not None
            self.done_jobs.add(transport.job_id)
            self.transport = None
            self.job_task = None
            if self.current_map is not None:
                self._use_map(self.current_map.version)
            self._leave_car_if_inside()

    # ------------------------------------------------------------- errands

    def _leave_car_if_inside(self) -> None:
        """A ride that failed inside the car left the robot there: get out first."""
        car = self._car_by_landmark()
        if car is not None and self.nav is not None and self.nav.pose is not None:
            self._leave_car(car, self.nav.pose.floor)

    def _leave_car(self, car: Elevator, floor: int) -> None:
        """Start getting out of `car` (5): nothing else runs until the robot is out."""
        if self.leaving is not None:
            return
        self.leaving_car = car.id
        self.leaving = asyncio.create_task(self._leave(car, floor), name=f"leave {car.id}")

    async def _leave(self, car: Elevator, floor: int) -> None:
        try:
            attempt = 0
            while True:
                ctx = self.current_map
                assert ctx is not None
                try:
                    out = await self.elevator.leave(self._context(None, ctx, _log_only), car, floor)
                except (Problem, NavigationError, RmcError, RmcConnectionError) as exc:
                    attempt += 1
                    self.stuck = f"cannot get out of the car of {car.id}: {exc}"
                    log.error("%s (try %d); trying again", self.stuck, attempt)
                    await asyncio.sleep(min(self.settings.reconnect_max_s, 0.5 * attempt))
                    continue
                log.info("out of the car of %s on floor %d", car.id, out)
                break
            if self.charger is None:
                self.charger = self._nearest_charger(ctx)
        finally:
            self.stuck = None
            self.leaving = None
            self.leaving_car = None

    async def _on_return_payload(self, message: p.ReturnPayload) -> None:
        """Hard: acknowledge (again for a retransmission), then put the plate down."""
        ack = p.Ack(seq=self.next_seq(), ack_seq=message.seq)
        if message.job_id in self.returns_taken:
            await self.send(ack)  # a retransmission: taken already, not run twice
            return
        if self.transport is not None and self.transport.ended and self.job_task is not None:
            await asyncio.shield(self.job_task)
        if self.transport is not None or self.returning is not None:
            await self._refuse(message, self.busy_with() or "busy")
            return
        self.returns_taken.add(message.job_id)
        self.returning = message
        await self.send(ack)
        self.return_task = asyncio.create_task(
            self._return_plate(message), name=f"return plate {message.job_id}"
        )

    async def _return_plate(self, message: p.ReturnPayload) -> None:
        """Put the plate of ended job `message.job_id` down at its station, then go home."""
        try:
            await self.localized.wait()
            if self.leaving is not None:
                await asyncio.shield(self.leaving)  # leaving the car comes first
            ctx = self.current_map
            assert ctx is not None
            self.event_seq[message.job_id] = message.event_seq_from - 1
            emit = self._job_emitter(message.job_id, ctx.version)
            job = self._context(message.job_id, ctx, emit)
            self.plate_return = PlateReturn(job, message.station)
            await self.plate_return.run()
        except Exception:  # a bug must not kill the agent
            log.exception("returning the plate of job %s crashed", message.job_id)
        finally:
            done = self.plate_return
            if done is not None:
                self.cargo = done.payload if done.holding else None
            self.plate_return = None
            self.returning = None
            self.return_task = None

    async def _on_command(self, message: p.RobotCommand) -> None:
        """Hard: an operator's pause, resume or go-to-charger; acknowledged once taken (a
        retransmission is taken again: each command says a state, not a step)."""
        if message.command == "go_charge":
            if self.charger_run is None:
                busy = self.busy_with()
                if busy is None and (self.nav is None or self.charger is None):
                    busy = "not localized or no charger"
                if busy is not None:
                    await self._refuse(message, busy)
                    return
                self._go_charge()
        else:
            self.paused = message.command == "pause"
            if self.nav is not None:
                if self.paused:
                    self.nav.pause()
                else:
                    self.nav.resume()
            log.info("%s by the RRC %s", message.command, message.reason)
        await self.send(p.Ack(seq=self.next_seq(), ack_seq=message.seq))

    def _go_charge(self) -> None:
        ctx = self.current_map
        assert ctx is not None
        self.charger_run = ChargerRun(self._context(None, ctx, _log_only))
        self.charger_task = asyncio.create_task(self._run_to_charger(self.charger_run))

    async def _run_to_charger(self, run: ChargerRun) -> None:
        try:
            await run.run()
        except (Problem, NavigationError, RmcError, RmcConnectionError) as exc:
            log.error("could not drive to the charger: %s", exc)
        except Exception:  # a bug must not kill the agent
            log.exception("driving to the charger crashed")
        finally:
            self.charger_run = None
            self.charger_task = None

    async def _on_cancel(self, message: p.CancelJob) -> None:
        if self.transport and self.transport.job_id == message.job_id:
            self.transport.job.stop.request()
        await self.send(p.Ack(seq=self.next_seq(), ack_seq=message.seq))

    async def _on_ack(self, message: p.Ack) -> None:
        self.outbox.pop(message.ack_seq, None)

    async def _on_error(self, message: p.ErrorReply) -> None:
        log.warning(
            "the RRC refused message %s: %s %s", message.ref_seq, message.code, message.message
        )
        if message.code == "unknown_job" and message.ref_seq is not None:
            self.outbox.pop(message.ref_seq, None)  # never accepted: stop resending and listing it

    # ------------------------------------------------------------- job events

    def _job_emitter(self, job_id: int, map_version: int) -> EmitEvent:
        async def emit(
            kind: p.JobEventKind,
            phase: p.Phase | None = None,
            reason: p.ProblemReason | None = None,
            detail: str = "",
            landmark: int | None = None,
        ) -> None:
            n = self.event_seq.get(job_id, 0) + 1
            self.event_seq[job_id] = n
            event = p.JobEvent(
                seq=self.next_seq(),
                job_id=job_id,
                event_seq=n,
                kind=kind,
                phase=phase,
                reason=reason,
                detail=detail,
                map_version=map_version,
                landmark=landmark,
            )
            self.outbox[event.seq] = event
            await self.send(event)

        return emit

    async def _battery_percent(self) -> float:
        power = await self.rmc.power()
        return min(power.main, power.aux)


async def _log_only(
    kind: str,
    phase: str | None = None,
    reason: str | None = None,
    detail: str = "",
    **_more: object,
) -> None:
    """Events of work that belongs to no job are logged, not sent."""
    log.info("%s %s %s", kind, phase or "", detail)


def run_agent(settings: AgentSettings) -> None:
    """Run the agent in this process until interrupted."""
    logging.basicConfig(
        level=logging.INFO,
        format=f"%(asctime)s agent {settings.robot_id} %(levelname)s %(message)s",
    )
    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(RobotAgent(settings).run())
