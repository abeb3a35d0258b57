// A tiny in-memory stand-in for the LabFleet backend, for developing the web app only.
// It follows docs/api.md loosely; the real server is backend/. Usage:
//   npm run build && npm run mock          # serves dist/ + the mock API on :8765
//   LABFLEET_API=http://127.0.0.1:8765 npm run dev
// Users: admin/admin, editor/editor, operator/operator, viewer/viewer.
import { createServer } from "node:http";
import { readFile } from "node:fs/promises";
import { extname, join, normalize } from "node:path";
import { fileURLToPath } from "node:url";
import { WebSocketServer } from "ws";

const PORT = Number(process.env.PORT ?? 8765);
const DIST = fileURLToPath(new URL("../dist/", import.meta.url));
const now = () => new Date().toISOString();

function floor(number, name, stations, y0) {
  const nodes = [];
  const landmarks = [];
  const measurements = [];
  for (let i = 0; i <= 6; i++) {
    nodes.push({ id: `f${number}_k${i}`, x: i * 3, y: y0, kind: "key" });
    landmarks.push({ id: number * 100 + i, x: i * 3, y: y0, orientation: [0, 90, 180, -90][i % 4], height: 2.4 });
    if (i > 0) measurements.push({ from_id: number * 100 + i - 1, to_id: number * 100 + i, dx: 3, dy: 0 });
  }
  const paths = [{ id: `f${number}_backbone`, kind: "backbone", nodes: nodes.map((n) => n.id) }];
  const st = stations.map(([id, nm, kind], i) => {
    const k = i % 6;
    const node = { id: `${id}_pt`, x: k * 3 + 0.5, y: y0 + (i % 2 ? -1.5 : 1.5), kind: kind === "charger" ? "charger" : "station" };
    nodes.push(node);
    paths.push({ id: `${id}_sub`, kind: "subpath", nodes: [`f${number}_k${k}`, node.id] });
    return { id, name: nm, kind, node: node.id, heading: 90 };
  });
  nodes.push({ id: `f${number}_lift`, x: 18, y: y0 + 2, kind: "elevator_entry" });
  paths.push({ id: `f${number}_lift_path`, kind: "elevator", nodes: [`f${number}_k6`, `f${number}_lift`] });
  return {
    number, name, elevation: (number - 2) * 4, reference: { x: 0, y: 0 }, origin_landmark: number * 100,
    landmarks, measurements, nodes, paths, stations: st,
    doors: [{ id: `f${number}_door`, path: `f${number}_backbone`, a: `f${number}_k2`, b: `f${number}_k3`, controller: null }],
  };
}

let building = {
  name: "CELISCA (mock)",
  floors: [
    floor(2, "Floor 2", [["st_prep", "Sample prep", "lab"], ["st_reader", "Plate reader", "lab"], ["st_store", "Storage", "lab"],
      ["st_wash", "Washer", "lab"], ["st_charger_1", "Charger 1", "charger"], ["st_charger_2", "Charger 2", "charger"]], 0),
    floor(3, "Floor 3", [["st_hplc", "HPLC", "lab"], ["st_ms", "Mass spec", "lab"], ["st_incub", "Incubator", "place"],
      ["st_charger_3", "Charger 3", "charger"]], 0),
  ],
  elevators: [{ id: "lift_1", name: "Main elevator", entries: { 2: "f2_lift", 3: "f3_lift" }, cabin_landmark: 900 }],
};
const versions = [{ version: 1, created_at: now(), created_by: "admin", note: "initial", building }];
const users = new Map([
  ["admin", { username: "admin", password: "admin", role: "admin", created_at: now() }],
  ["editor", { username: "editor", password: "editor", role: "map_editor", created_at: now() }],
  ["operator", { username: "operator", password: "operator", role: "operator", created_at: now() }],
  ["viewer", { username: "viewer", password: "viewer", role: "viewer", created_at: now() }],
]);
const tokens = new Map();
const apiKeys = [];
const jobs = [];
const alerts = [];
const robotEvents = [];
const robots = ["1A", "1B", "1C"].map((id, i) => ({
  id, name: `Robot ${id}`, ip: `127.0.0.1`, connected: true, status: "idle",
  batteries: [{ name: "drive", percent: 90 - i * 10, charging: false }, { name: "arm", percent: 85 - i * 5, charging: false }],
  floor: 2, pose: { x: i * 3, y: 0, theta: 0, floor: 2, landmark: 200 + i, inferred: false },
  current_job: null, phase: null, map_version: 1, elevator_lease: null, last_seen: now(), charger: `st_charger_${i + 1}`,
}));

const sockets = new Set();
const broadcast = (msg) => sockets.forEach((ws) => ws.send(JSON.stringify(msg)));
const stationFloor = (id) => building.floors.find((f) => f.stations.some((s) => s.id === id))?.number;

function jobEvent(job, kind, phase = null, reason = null) {
  const ev = { seq: (job.events.at(-1)?.seq ?? 0) + 1, kind, phase, reason, detail: null, ts: now() };
  job.events.push(ev);
  job.updated_at = ev.ts;
  if (job.robot_id) robotEvents.push({ ...ev, job_id: job.id, robot_id: job.robot_id });
  broadcast({ type: "job", job });
}

function runJob(job, robot) {
  const phases = ["to_source", "grasp", "to_destination", "place", "to_charger"];
  job.status = "assigned"; job.robot_id = robot.id; robot.status = "executing"; robot.current_job = job.id;
  jobEvent(job, "assigned");
  let i = 0;
  const step = () => {
    if (job.status === "cancelled") { robot.status = "idle"; robot.current_job = null; return; }
    if (i < phases.length) {
      job.status = "running"; job.phase = phases[i]; robot.phase = phases[i];
      if (job.note === "fail" && i === 2) {
        job.status = "failed"; job.reason = "elevator failure";
        jobEvent(job, "failed", job.phase, job.reason);
        const alert = { id: alerts.length + 1, kind: "job_failed", message: `Job ${job.id} failed: elevator failure`,
          robot_id: robot.id, job_id: job.id, created_at: now(), acknowledged_at: null, acknowledged_by: null };
        alerts.push(alert); broadcast({ type: "alert", alert });
        robot.status = "idle"; robot.current_job = null; robot.phase = null;
        return;
      }
      jobEvent(job, "phase", job.phase); i++; setTimeout(step, 1500);
    } else {
      job.status = "completed"; job.phase = null; robot.phase = null;
      jobEvent(job, "completed"); robot.status = "idle"; robot.current_job = null;
    }
  };
  setTimeout(step, 500);
}

function dispatch() {
  for (const job of jobs.filter((j) => j.status === "queued").sort((a, b) => b.priority - a.priority || a.id - b.id)) {
    const free = robots.filter((r) => r.connected && r.status === "idle").sort((a, b) => b.batteries[0].percent - a.batteries[0].percent)[0];
    if (!free) return;
    runJob(job, free);
  }
}
setInterval(dispatch, 500);
setInterval(() => {
  for (const r of robots) {
    if (r.status === "executing") {
      r.pose = { ...r.pose, x: (r.pose.x + 0.4) % 18, theta: 0 };
      r.batteries = r.batteries.map((b) => ({ ...b, percent: Math.max(5, +(b.percent - 0.1).toFixed(1)) }));
    }
    r.last_seen = now();
    broadcast({ type: "robot", robot: r });
  }
}, 1000);

const tickets = new Map();
const refreshTokens = new Map();

function issue(u) {
  const token = `t_${Math.random().toString(36).slice(2)}`;
  const refresh = `lfs_${Math.random().toString(36).slice(2)}`;
  tokens.set(token, u);
  refreshTokens.set(refresh, u);
  return { access_token: token, token_type: "bearer", role: u.role, username: u.username, expires_in: 900, refresh_token: refresh, refresh_expires_in: 43200 };
}

function auth(req) {
  const url = new URL(req.url, "http://x");
  const h = req.headers.authorization ?? "";
  if (h.startsWith("Bearer ")) return tokens.get(h.slice(7)) ?? null;
  const ticket = url.searchParams.get("ticket"); // websockets: single use, as the server
  const user = tickets.get(ticket) ?? null;
  tickets.delete(ticket);
  return user;
}
const RANK = { viewer: 0, operator: 1, map_editor: 2, admin: 3 };

async function body(req) {
  const chunks = [];
  for await (const c of req) chunks.push(c);
  return Buffer.concat(chunks);
}

function send(res, status, data) {
  res.writeHead(status, { "Content-Type": "application/json" });
  res.end(data === undefined ? "" : JSON.stringify(data));
}

async function handleApi(req, res, path) {
  const method = req.method;
  if (path === "/health") return send(res, 200, { status: "ok", version: "mock", map_version: versions.at(-1).version });
  if (path === "/auth/token" && method === "POST") {
    const { username, password } = JSON.parse((await body(req)).toString() || "{}");
    const u = users.get(username);
    if (!u || u.password !== password) return send(res, 401, { detail: "Incorrect username or password" });
    return send(res, 200, issue(u));
  }
  if (path === "/auth/refresh" && method === "POST") {
    const { refresh_token } = JSON.parse((await body(req)).toString() || "{}");
    const u = refreshTokens.get(refresh_token);
    refreshTokens.delete(refresh_token);
    return u ? send(res, 200, issue(u)) : send(res, 401, { detail: "invalid or expired refresh token; log in again" });
  }
  const user = auth(req);
  if (!user) return send(res, 401, { detail: "Not authenticated" });
  const need = (role) => { if (RANK[user.role] < RANK[role]) { send(res, 403, { detail: "Not allowed" }); return false; } return true; };
  const url = new URL(req.url, "http://x");
  let m;
  if (path === "/auth/ws-ticket" && method === "POST") {
    const ticket = `lft_${Math.random().toString(36).slice(2)}`;
    tickets.set(ticket, user);
    return send(res, 200, { ticket, expires_in: 30 });
  }
  if (path === "/auth/logout" && method === "POST") {
    tokens.delete((req.headers.authorization ?? "").slice(7));
    res.writeHead(204);
    return res.end();
  }
  if (path === "/auth/me") return send(res, 200, { username: user.username, role: user.role });
  if (path === "/robots") return send(res, 200, robots);
  if ((m = path.match(/^\/robots\/([^/]+)\/events$/))) return send(res, 200, robotEvents.filter((e) => e.robot_id === m[1]).slice(-50).reverse());
  if ((m = path.match(/^\/robots\/([^/]+)$/))) { const r = robots.find((x) => x.id === m[1]); return r ? send(res, 200, r) : send(res, 404, { detail: "Unknown robot" }); }
  if (path === "/stations") return send(res, 200, building.floors.flatMap((f) => f.stations.map((s) => ({ id: s.id, name: s.name, floor: f.number, kind: s.kind, node: s.node }))));
  if (path === "/map" && method === "GET") { const v = versions.at(-1); return send(res, 200, v); }
  if (path === "/map" && method === "PUT") {
    if (!need("map_editor")) return;
    const { building: b, note } = JSON.parse((await body(req)).toString());
    const problems = [];
    b.floors.forEach((f) => f.stations.forEach((s) => { if (!f.nodes.some((n) => n.id === s.node)) problems.push({ element: `floor ${f.number} / station ${s.id}`, message: `node ${s.node} does not exist` }); }));
    if (problems.length) return send(res, 422, { detail: { problems } });
    building = b;
    const v = { version: versions.length + 1, created_at: now(), created_by: user.username, note: note ?? "", building };
    versions.push(v);
    broadcast({ type: "map", version: v.version });
    setTimeout(() => robots.forEach((r) => { r.map_version = v.version; broadcast({ type: "robot", robot: r }); }), 1500);
    return send(res, 201, v);
  }
  if (path === "/map/versions") return send(res, 200, versions.map(({ building: _b, ...v }) => v).reverse());
  if (path === "/map/sheet" && method === "GET") {
    res.writeHead(200, { "Content-Type": "text/csv", "Content-Disposition": "attachment; filename=map.csv" });
    return res.end("floor,from_id,to_id,dx,dy\n" + building.floors.flatMap((f) => f.measurements.map((x) => [f.number, x.from_id, x.to_id, x.dx, x.dy].join(","))).join("\n"));
  }
  if (path === "/map/sheet" && method === "POST") {
    if (!need("map_editor")) return;
    const text = (await body(req)).toString();
    const problems = [];
    const floors = {};
    const lines = text.split(/\r?\n/);
    // a naive multipart scan: rows "floor,from_id,to_id,dx,dy" between the part headers
    let row = 0;
    for (const line of lines) {
      if (!/^[\d\-.,a-z_ ]+$/i.test(line) || !line.includes(",")) continue;
      row++;
      if (row === 1) continue;
      const [fl, a, b, dx, dy] = line.split(",");
      if ([fl, a, b, dx, dy].some((v) => v === undefined || Number.isNaN(Number(v)))) { problems.push({ row, column: "dx", message: "not a number" }); continue; }
      (floors[fl] ??= { origin_id: null, positions: {}, residuals: [], disconnected: [], measurements: [] }).measurements.push({ from_id: +a, to_id: +b, dx: +dx, dy: +dy, orientation: null, row });
    }
    if (problems.length) return send(res, 422, { detail: { problems } });
    return send(res, 200, { floors });
  }
  if (path === "/jobs" && method === "POST") {
    if (!need("operator")) return;
    const b = JSON.parse((await body(req)).toString());
    for (const f of ["source", "destination"]) if (stationFloor(b[f]) === undefined) return send(res, 422, { detail: [{ loc: ["body", f], msg: "unknown station" }] });
    const sf = stationFloor(b.source), df = stationFloor(b.destination);
    const job = { id: jobs.length + 1, source: b.source, destination: b.destination, source_floor: sf, destination_floor: df,
      floors: [...new Set([2, sf, df])], priority: b.priority ?? 5, external_ref: null, note: b.note ?? null, status: "queued",
      robot_id: null, phase: null, map_version: versions.at(-1).version, reason: null, created_at: now(), updated_at: now(),
      created_by: user.username, events: [] };
    jobs.push(job);
    jobEvent(job, "created");
    return send(res, 201, job);
  }
  if (path === "/jobs") {
    const st = url.searchParams.get("status")?.split(",");
    return send(res, 200, jobs.filter((j) => !st || st.includes(j.status)).slice().reverse());
  }
  if ((m = path.match(/^\/jobs\/(\d+)\/cancel$/))) {
    if (!need("operator")) return;
    const j = jobs.find((x) => x.id === +m[1]);
    if (!j) return send(res, 404, { detail: "Unknown job" });
    if (["completed", "failed", "cancelled"].includes(j.status)) return send(res, 409, { detail: "Job already ended" });
    j.status = "cancelled"; jobEvent(j, "cancelled", j.phase, `cancelled by ${user.username}`);
    return send(res, 200, j);
  }
  if ((m = path.match(/^\/jobs\/(\d+)$/))) { const j = jobs.find((x) => x.id === +m[1]); return j ? send(res, 200, j) : send(res, 404, { detail: "Unknown job" }); }
  if (path === "/elevators") return send(res, 200, [{ id: "lift_1", holder: null, job_id: null, since: null, queue: [] }]);
  if (path === "/alerts") return send(res, 200, alerts.filter((a) => url.searchParams.get("active") !== "true" || !a.acknowledged_at));
  if ((m = path.match(/^\/alerts\/(\d+)\/ack$/))) {
    if (!need("operator")) return;
    const a = alerts.find((x) => x.id === +m[1]);
    a.acknowledged_at = now(); a.acknowledged_by = user.username;
    broadcast({ type: "alert", alert: a });
    return send(res, 200, a);
  }
  if (path === "/users") {
    if (!need("admin")) return;
    if (method === "POST") {
      const b = JSON.parse((await body(req)).toString());
      if (users.has(b.username)) return send(res, 409, { detail: "User exists" });
      users.set(b.username, { ...b, created_at: now() });
      return send(res, 201, { username: b.username, role: b.role, created_at: now() });
    }
    return send(res, 200, [...users.values()].map(({ password: _p, ...u }) => u));
  }
  if ((m = path.match(/^\/users\/([^/]+)$/)) && method === "DELETE") { if (!need("admin")) return; users.delete(decodeURIComponent(m[1])); return send(res, 204); }
  if (path === "/api-keys") {
    if (!need("admin")) return;
    if (method === "POST") {
      const b = JSON.parse((await body(req)).toString());
      const key = `lf_${Math.random().toString(36).slice(2)}${Math.random().toString(36).slice(2)}`;
      const k = { id: apiKeys.length + 1, name: b.name, prefix: key.slice(0, 7), role: "operator", created_at: now(), revoked_at: null };
      apiKeys.push(k); tokens.set(key, { username: `key:${b.name}`, role: "operator" });
      return send(res, 201, { id: k.id, name: k.name, key });
    }
    return send(res, 200, apiKeys);
  }
  if ((m = path.match(/^\/api-keys\/(\d+)$/)) && method === "DELETE") { const k = apiKeys.find((x) => x.id === +m[1]); if (k) k.revoked_at = now(); return send(res, 204); }
  return send(res, 404, { detail: "Not Found" });
}

const TYPES = { ".html": "text/html", ".js": "text/javascript", ".css": "text/css", ".svg": "image/svg+xml" };

const server = createServer(async (req, res) => {
  const path = new URL(req.url, "http://x").pathname;
  try {
    if (path.startsWith("/api/v1/")) return await handleApi(req, res, path.slice(7));
    if (path.startsWith("/live/")) {
      res.writeHead(200, { "Content-Type": "text/html" });
      return res.end("<!doctype html><title>viser (mock)</title><body style='background:#222;color:#eee;font-family:sans-serif'><p>viser live 3D view (mock)</p>");
    }
    const file = normalize(join(DIST, path === "/" ? "index.html" : path));
    const ok = file.startsWith(DIST);
    const data = ok ? await readFile(file).catch(() => null) : null;
    res.writeHead(200, { "Content-Type": data ? (TYPES[extname(file)] ?? "application/octet-stream") : "text/html" });
    res.end(data ?? (await readFile(join(DIST, "index.html"))));
  } catch (e) {
    send(res, 500, { detail: String(e) });
  }
});

const wss = new WebSocketServer({ noServer: true });
server.on("upgrade", (req, socket, head) => {
  if (!req.url.startsWith("/api/v1/events") || !auth(req)) return socket.destroy();
  wss.handleUpgrade(req, socket, head, (ws) => {
    sockets.add(ws);
    ws.on("close", () => sockets.delete(ws));
    ws.send(JSON.stringify({ type: "snapshot", robots, jobs: jobs.slice(-50), alerts: alerts.filter((a) => !a.acknowledged_at),
      elevators: [{ id: "lift_1", holder: null, job_id: null, since: null, queue: [] }] }));
  });
});

server.listen(PORT, "127.0.0.1", () => console.log(`LabFleet mock on http://127.0.0.1:${PORT}/`));
