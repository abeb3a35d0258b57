// The events websocket (/api/v1/events) as a store: a snapshot first, then updates.
// One connection per tab; it reconnects with exponential backoff while a session exists.
// Each connection opens with a single-use ticket (POST /auth/ws-ticket), never the token.

import { useEffect, useState } from "preact/hooks";
import { eventsUrl, getSession, onSessionChange, wsTicket } from "./api.ts";
import type { Alert, ElevatorState, EventFrame, FleetEvent, Job, JobSummary, Robot } from "./types.ts";

export type Connection = "connecting" | "open" | "closed";

export interface LiveState {
  connection: Connection;
  robots: Record<string, Robot>;
  jobs: Record<number, JobSummary>;
  alerts: Record<number, Alert>;
  elevators: Record<string, ElevatorState>;
  mapVersion: number | null;
  /** increases with every message; pages use it to refetch details */
  tick: number;
}

// A frame of the stream (EventFrame, from the server's OpenAPI): the snapshot (first, and
// again after a long gap), or a batch of the newest change of every robot, job, alert and
// elevator since the last frame. REST results are applied as single events.
type Message = EventFrame | FleetEvent;

const empty = (): LiveState => ({
  connection: "closed",
  robots: {},
  jobs: {},
  alerts: {},
  elevators: {},
  mapVersion: null,
  tick: 0,
});

let state: LiveState = empty();
const listeners = new Set<(s: LiveState) => void>();
let socket: WebSocket | null = null;
let connecting = false; // a ticket is on its way
let retryDelay = 500;
let retryTimer: number | undefined;

function set(patch: Partial<LiveState>): void {
  state = { ...state, ...patch, tick: state.tick + 1 };
  listeners.forEach((l) => l(state));
}

function byKey<T, K extends string | number>(items: T[] | undefined, key: (t: T) => K): Record<K, T> {
  const out = {} as Record<K, T>;
  for (const item of items ?? []) out[key(item)] = item;
  return out;
}

/** Applies one server message to the state (exported for REST results too). */
export function apply(msg: Message): void {
  if (msg.type === "snapshot") {
    set({
      robots: byKey(msg.robots, (r) => r.id),
      // keep jobs we already know (older ones loaded over REST); the snapshot wins
      jobs: { ...state.jobs, ...byKey(msg.jobs, (j) => j.id) },
      alerts: byKey(msg.alerts, (a) => a.id),
      elevators: byKey(msg.elevators, (e) => e.id),
      mapVersion: msg.map_version ?? state.mapVersion,
    });
    return;
  }
  // One copy of each table per frame, however many events it holds (a frame may carry
  // every robot of a large fleet).
  const next = {
    robots: { ...state.robots },
    jobs: { ...state.jobs },
    alerts: { ...state.alerts },
    elevators: { ...state.elevators },
    mapVersion: state.mapVersion,
  };
  for (const event of msg.type === "events" ? msg.events : [msg]) {
    switch (event.type) {
      case "robot":
        next.robots[event.robot.id] = event.robot;
        break;
      case "job":
        next.jobs[event.job.id] = { ...next.jobs[event.job.id], ...event.job };
        break;
      case "alert":
        next.alerts[event.alert.id] = event.alert;
        break;
      case "elevator":
        next.elevators[event.elevator.id] = event.elevator;
        break;
      case "map":
        next.mapVersion = event.version;
        break;
    }
  }
  set(next);
}

/** Merges jobs fetched over REST without dropping newer live ones. */
export function mergeJobs(jobs: Job[]): void {
  const next = { ...state.jobs };
  for (const j of jobs) {
    const known = next[j.id];
    if (!known || (known.updated_at ?? "") <= (j.updated_at ?? "")) next[j.id] = { ...known, ...j };
  }
  set({ jobs: next });
}

export function mergeAlerts(alerts: Alert[]): void {
  set({ alerts: { ...state.alerts, ...byKey(alerts, (a) => a.id) } });
}

export function mergeElevators(elevators: ElevatorState[]): void {
  set({ elevators: { ...state.elevators, ...byKey(elevators, (e) => e.id) } });
}

export function mergeRobots(robots: Robot[]): void {
  set({ robots: { ...state.robots, ...byKey(robots, (r) => r.id) } });
}

function retry(): void {
  if (!getSession()) return;
  retryTimer = window.setTimeout(connect, retryDelay);
  retryDelay = Math.min(retryDelay * 2, 10_000);
}

function connect(): void {
  if (!getSession() || socket || connecting) return;
  connecting = true;
  set({ connection: "connecting" });
  wsTicket().then(open, () => {
    connecting = false;
    set({ connection: "closed" });
    retry();
  });
}

function open(ticket: string): void {
  connecting = false;
  if (!getSession() || socket) return; // logged out (or connected) meanwhile
  const ws = new WebSocket(eventsUrl(ticket));
  socket = ws;
  ws.onopen = () => {
    retryDelay = 500;
    set({ connection: "open" });
  };
  ws.onmessage = (ev) => {
    try {
      apply(JSON.parse(ev.data as string) as Message);
    } catch {
      /* ignore a malformed message */
    }
  };
  ws.onclose = () => {
    if (socket !== ws) return;
    socket = null;
    set({ connection: "closed" });
    retry();
  };
}

function disconnect(): void {
  window.clearTimeout(retryTimer);
  const ws = socket;
  socket = null;
  ws?.close();
  state = empty();
  listeners.forEach((l) => l(state));
}

/** Starts the stream when a session exists and follows login/logout. */
export function startLive(): void {
  onSessionChange((s) => (s ? connect() : disconnect()));
  if (getSession()) connect();
}

export function getLive(): LiveState {
  return state;
}

/** Preact hook: the current live state, re-rendered on every change. */
export function useLive(): LiveState {
  const [s, setS] = useState(state);
  useEffect(() => {
    listeners.add(setS);
    setS(state);
    return () => {
      listeners.delete(setS);
    };
  }, []);
  return s;
}
