// Small helpers shared by the pages: time formatting, the current map, async loading.

import { useCallback, useEffect, useRef, useState } from "preact/hooks";
import { api, errorMessage } from "./api.ts";
import { locale, msg, t } from "./i18n.ts";
import type { Building, MapVersion } from "./types.ts";

/** The time of day for today's instants, else date and time, in the user's locale. */
export function formatTime(iso: string | null | undefined): string {
  if (!iso) return "—";
  const d = new Date(iso);
  if (Number.isNaN(d.getTime())) return iso;
  const time: Intl.DateTimeFormatOptions = { hour: "2-digit", minute: "2-digit", second: "2-digit" };
  if (d.toDateString() === new Date().toDateString()) return d.toLocaleTimeString(locale(), time);
  return d.toLocaleString(locale(), { year: "numeric", month: "2-digit", day: "2-digit", ...time });
}

export function floorLabel(building: Building | null, n: number | null | undefined): string {
  if (n === null || n === undefined) return "—";
  const f = building?.floors.find((x) => x.number === n);
  return f?.name ? f.name : t("Floor {n}", { n });
}

export interface Loaded<T> {
  data: T | null;
  error: string | null;
  loading: boolean;
  reload: () => void;
}

/** Loads `path` from the API; reloads when `deps` change or on reload(). */
export function useApi<T>(path: string | null, deps: unknown[] = []): Loaded<T> {
  const [data, setData] = useState<T | null>(null);
  const [error, setError] = useState<string | null>(null);
  const [loading, setLoading] = useState(false);
  const [n, setN] = useState(0);
  useEffect(() => {
    if (!path) return;
    let live = true;
    setLoading(true);
    api<T>(path)
      .then((d) => live && (setData(d), setError(null)))
      .catch((e) => live && setError(errorMessage(e)))
      .finally(() => live && setLoading(false));
    return () => {
      live = false;
    };
  }, [path, n, ...deps]);
  const reload = useCallback(() => setN((x) => x + 1), []);
  return { data, error, loading, reload };
}

/** A key for reloading what depends on the map: it changes when the server announces a
 * map version other than the first one it announced (that one is what the page loaded:
 * the events stream's first snapshot names the version just fetched, and fetching it again
 * was a second GET of /map and /stations on every page load). */
export function useMapChanges(mapVersion: number | null): number {
  const first = useRef<number | null>(null);
  if (first.current === null && mapVersion !== null) first.current = mapVersion;
  return mapVersion === null || mapVersion === first.current ? 0 : mapVersion;
}

/** The current map version (GET /map), reloaded when the server announces a new one. */
export function useMap(mapVersion: number | null): Loaded<MapVersion> {
  return useApi<MapVersion>("/map", [useMapChanges(mapVersion)]);
}

/** Calls `onEscape` when Escape is pressed anywhere on the page (while `active`), unless
 * something closer to the focus handled it first (a confirm question calls preventDefault). */
export function useEscape(onEscape: () => void, active = true): void {
  useEffect(() => {
    if (!active) return;
    const onKey = (e: KeyboardEvent) => {
      if (e.key !== "Escape" || e.defaultPrevented) return;
      e.preventDefault();
      onEscape();
    };
    window.addEventListener("keydown", onKey);
    return () => window.removeEventListener("keydown", onKey);
  }, [onEscape, active]);
}

/** Moves the focus to the first element matching `selector` once the page re-rendered. */
export function focusLater(selector: string): void {
  window.setTimeout(() => document.querySelector<HTMLElement>(selector)?.focus(), 0);
}

export function clone<T>(v: T): T {
  return JSON.parse(JSON.stringify(v)) as T;
}

// Lab staff read what the robot is doing, not the protocol's phase codes.
const PHASE_WORDS: Record<string, string> = {
  to_source: msg("driving to the source"),
  grasping: msg("picking up the plate"),
  to_destination: msg("carrying the plate"),
  placing: msg("putting the plate down"),
  to_charger: msg("driving back to its charger"),
  docking: msg("docking on its charger"),
  elevator_entry: msg("entering the elevator"),
  elevator_ride: msg("riding the elevator"),
  charging: msg("charging"),
};

export function phaseWords(phase: string | null | undefined): string {
  return phase ? t(PHASE_WORDS[phase] ?? phase.replace(/_/g, " ")) : "—";
}

const STATUS_WORDS: Record<string, string> = {
  queued: msg("queued"),
  assigned: msg("assigned"),
  running: msg("running"),
  completed: msg("completed"),
  failed: msg("failed"),
  cancelled: msg("cancelled"),
  unknown: msg("unknown"),
  idle: msg("idle"),
  executing: msg("executing"),
  charging: msg("charging"),
  error: msg("error"),
  viewer: msg("viewer"),
  operator: msg("operator"),
  map_editor: msg("map editor"),
  admin: msg("admin"),
};

// A job's timeline events (the hub's and the robots', robot_agent/protocol.py) in words.
const EVENT_WORDS: Record<string, string> = {
  created: msg("created"),
  assigned: msg("assigned"),
  accepted: msg("accepted"),
  started: msg("started"),
  phase: msg("phase"),
  problem: msg("problem"),
  picked_up: msg("picked up"),
  delivered: msg("delivered"),
  finished: msg("finished"),
  completed: msg("completed"),
  failed: msg("failed"),
  cancelled: msg("cancelled"),
  cancel_requested: msg("cancel requested"),
  returned: msg("plate returned"),
  landmark_unknown: msg("unknown landmark"),
  reconnected: msg("reconnected"),
  withdrawn: msg("withdrawn"),
  paused: msg("paused"),
  resumed: msg("resumed"),
  held: msg("held"),
  released: msg("released"),
};

/** A job event's kind in the user's language. */
export function eventWords(kind: string): string {
  return t(EVENT_WORDS[kind] ?? kind.replace(/_/g, " "));
}

/** A job's or robot's status, or a role, in the user's language. */
export function statusWords(status: string | null | undefined): string {
  return status ? t(STATUS_WORDS[status] ?? status.replace(/_/g, " ")) : "—";
}

// ------------------------------------------------------------ leaving with unsaved work

let leaveWarning: string | null = null;

/** While `message` is set, leaving the page (another page of the app, reload, tab close)
 * asks first. */
export function useLeaveWarning(message: string | null): void {
  useEffect(() => {
    leaveWarning = message;
    if (!message) return;
    const onUnload = (e: BeforeUnloadEvent) => {
      e.preventDefault();
      e.returnValue = message; // older browsers show no dialog without it
    };
    window.addEventListener("beforeunload", onUnload);
    return () => {
      window.removeEventListener("beforeunload", onUnload);
      if (leaveWarning === message) leaveWarning = null;
    };
  }, [message]);
}

/** Whether the user may leave the current page now (asked when there is unsaved work). */
export function mayLeave(): boolean {
  return leaveWarning === null || window.confirm(leaveWarning);
}
