// A small fetch wrapper for /api/v1: adds the bearer token, turns errors into messages.
// The session (tokens, username, role) lives in sessionStorage, so it ends with the tab.
// Access tokens live minutes: a 401 trades the refresh token for new ones (once, shared
// by every request that got it) and repeats the request; logout ends the login on the
// server too.

import type { Problem, Role } from "./types.ts";

export const API = "/api/v1";
const SESSION_KEY = "labfleet.session";

export interface Session {
  token: string;
  refresh: string;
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

interface Tokens {
  access_token: string;
  refresh_token: string;
  username?: string;
  role: Role;
}

function sessionOf(r: Tokens, username: string): Session {
  return { token: r.access_token, refresh: r.refresh_token, username: r.username ?? username, role: r.role };
}

let refreshing: Promise<boolean> | null = null;

/** Trades the refresh token for new tokens; false (and logged out) when the login ended. */
function refreshSession(): Promise<boolean> {
  refreshing ??= (async () => {
    const session = getSession();
    if (!session) return false;
    try {
      const { data: r } = await call<Tokens>("/auth/refresh", { method: "POST", json: { refresh_token: session.refresh } }, null);
      setSession(sessionOf(r, session.username));
      return true;
    } catch {
      setSession(null);
      return false;
    }
  })().finally(() => {
    refreshing = null;
  });
  return refreshing;
}

const NO_REFRESH = new Set(["/auth/token", "/auth/refresh"]);

/** Calls the API; returns parsed JSON (or null for 204). Throws ApiError. */
export async function api<T = unknown>(path: string, init: RequestInit & { json?: unknown } = {}): Promise<T> {
  return (await apiResponse<T>(path, init)).data;
}

/** Like `api`, with the response's headers too (e.g. `X-Next-Cursor` of a page of jobs). */
export async function apiResponse<T = unknown>(
  path: string,
  init: RequestInit & { json?: unknown; text?: boolean } = {},
): Promise<{ data: T; headers: Headers }> {
  const session = getSession();
  try {
    return await call<T>(path, init, session);
  } catch (e) {
    if (!(e instanceof ApiError) || e.status !== 401 || !session || NO_REFRESH.has(path)) throw e;
    if (getSession()?.token === session.token && !(await refreshSession())) throw e;
    const renewed = getSession();
    if (!renewed) throw e;
    try {
      return await call<T>(path, init, renewed);
    } catch (again) {
      if (again instanceof ApiError && again.status === 401) setSession(null); // still refused
      throw again;
    }
  }
}

/** Fetches `path` (text, e.g. CSV) and saves it in the browser as `filename`; the token goes
 * in the header, as for every call, so this cannot be a plain link. */
export async function download(path: string, filename: string): Promise<void> {
  const { data, headers } = await apiResponse<string>(path, { text: true });
  const blob = new Blob([data], { type: headers.get("Content-Type") ?? "text/plain" });
  const given = /filename="([^"]+)"/.exec(headers.get("Content-Disposition") ?? "")?.[1];
  const link = document.createElement("a");
  link.href = URL.createObjectURL(blob);
  link.download = given ?? filename;
  document.body.append(link);
  link.click();
  link.remove();
  setTimeout(() => URL.revokeObjectURL(link.href), 10_000);
}

async function call<T>(
  path: string,
  init: RequestInit & { json?: unknown; text?: boolean },
  session: Session | null,
): Promise<{ data: T; headers: Headers }> {
  const headers = new Headers(init.headers);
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
  if (text && init.text && res.ok) {
    data = text;
  } else if (text) {
    try {
      data = JSON.parse(text);
    } catch {
      data = text;
    }
  }
  if (!res.ok) throw describeError(res.status, data);
  return { data: data as T, headers: res.headers };
}

export async function login(username: string, password: string): Promise<Session> {
  const r = await api<Tokens>("/auth/token", { method: "POST", json: { username, password } });
  const s = sessionOf(r, username);
  setSession(s);
  return s;
}

/** Ends the login on the server (its tokens stop working, its websockets close), then here. */
export async function logout(): Promise<void> {
  try {
    await api("/auth/logout", { method: "POST" });
  } catch {
    /* ended already, or the server is away: the tab forgets it either way */
  }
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
