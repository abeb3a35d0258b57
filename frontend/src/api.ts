// A small fetch wrapper for /api/v1: adds the bearer token, turns errors into messages.
// The session (token, username, role) lives in sessionStorage, so it ends with the tab.

import type { Problem, Role } from "./types.ts";

export const API = "/api/v1";
const SESSION_KEY = "labfleet.session";

export interface Session {
  token: string;
  username: string;
  role: Role;
}

const ROLE_RANK: Record<Role, number> = { viewer: 0, operator: 1, map_editor: 2, admin: 3 };

/** True when `role` includes the rights of `needed` (viewer < operator < map_editor < admin). */
export function can(role: Role | undefined, needed: Role): boolean {
  return role !== undefined && (ROLE_RANK[role] ?? -1) >= ROLE_RANK[needed];
}

type Listener = (s: Session | null) => void;
const listeners = new Set<Listener>();

export function getSession(): Session | null {
  const raw = sessionStorage.getItem(SESSION_KEY);
  if (!raw) return null;
  try {
    return JSON.parse(raw) as Session;
  } catch {
    return null;
  }
}

function setSession(s: Session | null): void {
  if (s) sessionStorage.setItem(SESSION_KEY, JSON.stringify(s));
  else sessionStorage.removeItem(SESSION_KEY);
  listeners.forEach((l) => l(s));
}

export function onSessionChange(l: Listener): () => void {
  listeners.add(l);
  return () => listeners.delete(l);
}

/** An HTTP error with a human message and, for 422s, the list of problems. */
export class ApiError extends Error {
  constructor(
    readonly status: number,
    message: string,
    readonly problems: Problem[] = [],
    readonly body: unknown = null,
  ) {
    super(message);
  }
}

/** Turns FastAPI's `{"detail": ...}` shapes into one readable message plus problems. */
export function describeError(status: number, body: unknown): ApiError {
  const detail = (body as { detail?: unknown } | null)?.detail;
  let problems: Problem[] = [];
  let message = `HTTP ${status}`;
  if (typeof detail === "string") {
    message = detail;
  } else if (Array.isArray(detail)) {
    // FastAPI validation errors: [{loc: [...], msg}]
    problems = detail.map((d: { loc?: unknown[]; msg?: string }) => ({
      element: (d.loc ?? []).filter((p) => p !== "body").join("."),
      message: d.msg ?? String(d),
    }));
    message = problems.map((p) => (p.element ? `${p.element}: ${p.message}` : p.message)).join("; ");
  } else if (detail && typeof detail === "object") {
    const d = detail as { problems?: Problem[]; message?: string };
    problems = d.problems ?? [];
    message = d.message ?? (problems.length ? `${problems.length} problem(s)` : JSON.stringify(detail));
  }
  return new ApiError(status, message, problems, body);
}

/** Calls the API; returns parsed JSON (or null for 204). Throws ApiError. */
export async function api<T = unknown>(
  path: string,
  init: RequestInit & { json?: unknown } = {},
): Promise<T> {
  const headers = new Headers(init.headers);
  const session = getSession();
  if (session) headers.set("Authorization", `Bearer ${session.token}`);
  let body = init.body;
  if (init.json !== undefined) {
    headers.set("Content-Type", "application/json");
    body = JSON.stringify(init.json);
  }
  let res: Response;
  try {
    res = await fetch(API + path, { ...init, headers, body });
  } catch {
    throw new ApiError(0, "The server cannot be reached.");
  }
  const text = await res.text();
  let data: unknown = null;
  if (text) {
    try {
      data = JSON.parse(text);
    } catch {
      data = text;
    }
  }
  if (!res.ok) {
    if (res.status === 401 && session && path !== "/auth/token") setSession(null);
    throw describeError(res.status, data);
  }
  return data as T;
}

export async function login(username: string, password: string): Promise<Session> {
  const r = await api<{ access_token: string; username?: string; role: Role }>("/auth/token", {
    method: "POST",
    json: { username, password },
  });
  const s: Session = { token: r.access_token, username: r.username ?? username, role: r.role };
  setSession(s);
  return s;
}

export function logout(): void {
  setSession(null);
}

/** A single-use ticket (valid ~30 s) for opening one websocket: no token goes in a URL. */
export async function wsTicket(): Promise<string> {
  const r = await api<{ ticket: string }>("/auth/ws-ticket", { method: "POST" });
  return r.ticket;
}

/** The websocket URL of the events stream, with a ticket from `wsTicket()`. */
export function eventsUrl(ticket: string): string {
  const proto = location.protocol === "https:" ? "wss:" : "ws:";
  return `${proto}//${location.host}${API}/events?ticket=${encodeURIComponent(ticket)}`;
}

export function errorMessage(e: unknown): string {
  return e instanceof Error ? e.message : String(e);
}
