"""The robot agent (MFS): connects the RRC's websocket to the robot's RMC.

One asyncio process per robot. It keeps the websocket up (reconnecting with backoff),
loads each map version the RRC pushes, runs assigned jobs through the ITMS, reports state
at a steady rate (soft: newest wins) and job events as hard state (kept in an outbox until
the RRC acknowledges them, resent after every reconnect).
"""

from __future__ import annotations

import asyncio
import contextlib
import logging
import math
import random
from collections.abc import Awaitable, Callable
from typing import Any

from websockets.asyncio.client import ClientConnection, connect
from websockets.exceptions import ConnectionClosed, InvalidHandshake, InvalidStatus

from maps.index import BuildingIndex
from maps.io import building_from_dict
from maps.routing import Router
from robot_agent import protocol as p
from robot_agent.elevator import ElevatorHandler
from robot_agent.itms import MapContext, Transport
from robot_agent.localization import Localizer
from robot_agent.navigation import NavigationError, Navigator
from robot_agent.rmc import DoorControllerClient, RmcClient, RmcConnectionError, RmcError
from robot_agent.settings import AgentSettings, controller_address

log = logging.getLogger("labfleet.agent")

AGENT_VERSION = "0.1.0"


class RobotAgent:
    def __init__(self, settings: AgentSettings) -> None:
        self.settings = settings
        self.rmc = RmcClient()
        self.maps: dict[int, MapContext] = {}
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
        self.elevator = ElevatorHandler(self)
        self.connected = asyncio.Event()
        self._handlers: dict[type, Callable[[Any], Awaitable[None]]] = {
            p.Welcome: self._on_welcome,
            p.MapUpdate: self._on_map,
            p.AssignJob: self._on_assign,
            p.CancelJob: self._on_cancel,
            p.LeaseGranted: self.elevator.on_lease_granted,
            p.LeaseQueued: self.elevator.on_lease_queued,
            p.Ack: self._on_ack,
            p.ErrorReply: self._on_error,
        }

    # ------------------------------------------------------------- running

    async def run(self) -> None:
        """Run until cancelled."""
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
            if self.job_task:
                self.job_task.cancel()
            await self.rmc.close()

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
        delay = 0.2
        headers = {"Authorization": f"Bearer {self.settings.token}"}
        while True:
            try:
                async with connect(
                    self.settings.server_url,
                    additional_headers=headers,
                    max_size=p.MAX_MESSAGE_BYTES,
                    open_timeout=5,
                ) as ws:
                    delay = 0.2
                    await self._session(ws)
            except (OSError, ConnectionClosed, InvalidHandshake, TimeoutError) as exc:
                if isinstance(exc, InvalidStatus) and exc.response.status_code in (401, 403):
                    log.error("the RRC refused this robot's token (%s)", exc)
                else:
                    log.info("RRC connection lost or refused: %s", exc)
            finally:
                self.ws = None
                self.connected.clear()
            # Jittered exponential backoff, so a restarted server is not hit by all at once.
            await asyncio.sleep(delay * (0.5 + random.random()))
            delay = min(delay * 2, self.settings.reconnect_max_s)

    async def _session(self, ws: ClientConnection) -> None:
        self.ws = ws
        version = self.current_map.version if self.current_map else None
        await self.send(
            p.Hello(
                seq=self.next_seq(),
                robot_id=self.settings.robot_id,
                agent_version=AGENT_VERSION,
                map_version=version,
                active_jobs=self.open_jobs(),
            )
        )
        # Hard state survives the reconnect: resend what was never acknowledged, in order.
        for seq in sorted(self.outbox):
            await ws.send(p.dump(self.outbox[seq]))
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

    async def send(self, message: p.Message) -> None:
        """Send now if connected; hard messages wait in the outbox otherwise."""
        if self.ws is None:
            return
        # Hard messages stay in the outbox when this fails; soft ones are newer next time.
        with contextlib.suppress(ConnectionClosed):
            await self.ws.send(p.dump(message))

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
                    "executing"
                    if self.transport
                    else "charging"
                    if power.charging and power.main < 99.5
                    else "idle"
                )
            except (RmcError, RmcConnectionError) as exc:
                log.warning("RMC unavailable: %s", exc)
                status = "error"
                with contextlib.suppress(OSError):
                    await self.rmc.connect(self.settings.rmc_host, self.settings.rmc_port)
            if self.nav is None:
                status = "error" if status == "error" else "unknown"
            await self.send(
                p.State(
                    seq=self.next_seq(),
                    status=status,
                    pose=self.nav.pose if self.nav else None,
                    batteries=self.batteries,
                    job_id=self.transport.job_id if self.transport else None,
                    phase=self.transport.phase if self.transport else None,
                    map_version=self.current_map.version if self.current_map else None,
                    charger=self.charger,
                )
            )

    # ------------------------------------------------------------- messages

    async def _on_welcome(self, message: p.Welcome) -> None:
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
        ctx = MapContext(message.map_version, index, Router(building))
        self.maps[message.map_version] = ctx
        self.current_map = ctx
        if self.nav is None:
            self.nav = Navigator(self.rmc, Localizer(index), self.settings)
            self.nav.open_door = self._open_door
            try:
                await self.nav.fix(self.settings.readings_per_fix)
            except NavigationError as exc:
                log.error("cannot localize at start: %s", exc)
        elif self.transport is None:
            self.nav.localizer = Localizer(index)
        if self.charger is None:
            self.charger = self._nearest_charger(ctx)
        await self.send(p.MapAck(seq=self.next_seq(), map_version=message.map_version))

    async def _open_door(self, door_id: str) -> bool:
        """Open an automatic door on the path through its controller; True once it is open."""
        ctx = self.current_map
        door = (
            next((d for f in ctx.index.building.floors for d in f.doors if d.id == door_id), None)
            if ctx
            else None
        )
        if door is None:
            return False
        address = controller_address(self.settings, door.id, door.controller)
        if address is None:
            log.info("door %s has no controller; waiting for it to open by itself", door_id)
            await asyncio.sleep(0.2)
            return True
        client = DoorControllerClient()
        try:
            await client.connect(*address)
            await client.open()
            started = await self.rmc.clock()
            while await self.rmc.clock() - started < 30.0:
                if await client.status() == "open":
                    log.info("door %s is open", door_id)
                    return True
                await asyncio.sleep(0.02)
        except (OSError, RmcError, RmcConnectionError) as exc:
            log.warning("door %s: %s", door_id, exc)
        finally:
            await client.close()
        return False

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
        if self.transport is not None or self.nav is None or self.charger is None:
            reason = "busy with another job" if self.transport else "not localized or no charger"
            await self.send(
                p.ErrorReply(seq=self.next_seq(), code="busy", message=reason, ref_seq=message.seq)
            )
            return
        ctx = self.maps.get(message.map_version) or self.current_map
        assert ctx is not None
        self.transport = Transport(
            job_id=message.job_id,
            source=message.source,
            destination=message.destination,
            charger=self.charger,
            ctx=ctx,
            nav=self.nav,
            rmc=self.rmc,
            settings=self.settings,
            emit=self._job_emitter(message.job_id, ctx.version),
            elevator=self.elevator,
            battery_percent=self._battery_percent,
        )
        await self.send(ack)
        await self._job_emitter(message.job_id, ctx.version)(kind="accepted")
        self.job_task = asyncio.create_task(self._run_job(self.transport))

    async def _run_job(self, transport: Transport) -> None:
        try:
            await transport.run()
        except Exception:  # a bug must not kill the agent; the RRC is told
            log.exception("job %s crashed", transport.job_id)
            await self._job_emitter(transport.job_id, transport.ctx.version)(
                kind="failed", reason="lost", detail="agent error; see the robot's log"
            )
        finally:
            self.done_jobs.add(transport.job_id)
            self.transport = None
            self.job_task = None

    async def _on_cancel(self, message: p.CancelJob) -> None:
        if self.transport and self.transport.job_id == message.job_id:
            self.transport.cancel_requested = True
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

    def _job_emitter(self, job_id: int, map_version: int) -> Callable[..., Awaitable[None]]:
        async def emit(
            kind: p.JobEventKind,
            phase: p.Phase | None = None,
            reason: p.ProblemReason | None = None,
            detail: str = "",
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
            )
            self.outbox[event.seq] = event
            await self.send(event)

        return emit

    async def _battery_percent(self) -> float:
        power = await self.rmc.power()
        return min(power.main, power.aux)


def run_agent(settings: AgentSettings) -> None:
    """Run the agent in this process until interrupted."""
    logging.basicConfig(
        level=logging.INFO,
        format=f"%(asctime)s agent {settings.robot_id} %(levelname)s %(message)s",
    )
    with contextlib.suppress(KeyboardInterrupt):
        asyncio.run(RobotAgent(settings).run())
