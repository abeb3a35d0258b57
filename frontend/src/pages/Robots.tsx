// Robots: the fleet table (paper Table 3: Robot ID, Robot IP, Connection status,
// Transportation status; plus batteries, floor, current job, elevator lease, last seen), live,
// and a robot's detail with its recent events.

import { useEffect, useState } from "preact/hooks";
import { api, type Session } from "../api.ts";
import { mergeRobots, useLive } from "../live.ts";
import type { Battery, Robot, RobotEvent } from "../types.ts";
import { formatTime, useApi } from "../util.ts";

function battery(b: Battery | undefined) {
  if (!b) return "—";
  return (
    <span class={b.percent < 20 ? "low" : ""}>
      {Math.round(b.percent)}%{b.charging ? " ⚡" : ""}
    </span>
  );
}

function RobotDetail({ robot, onClose }: { robot: Robot; onClose: () => void }) {
  const { data: events, error } = useApi<RobotEvent[]>(`/robots/${encodeURIComponent(robot.id)}/events?limit=50`, [
    robot.current_job,
    robot.phase,
    robot.status,
  ]);
  return (
    <section class="card detail" aria-labelledby="robot-title" data-testid="robot-detail" data-robot-id={robot.id}>
      <div class="card-head">
        <h2 id="robot-title">Robot {robot.id}</h2>
        <button type="button" class="secondary" onClick={onClose}>
          Close
        </button>
      </div>
      <dl class="facts">
        <dt>Name</dt>
        <dd>{robot.name ?? "—"}</dd>
        <dt>Status</dt>
        <dd>{robot.status}</dd>
        <dt>Phase</dt>
        <dd>{robot.phase ?? "—"}</dd>
        <dt>Pose</dt>
        <dd>
          {robot.pose
            ? `x ${robot.pose.x.toFixed(2)} m, y ${robot.pose.y.toFixed(2)} m, θ ${robot.pose.theta.toFixed(0)}°` +
              (robot.pose.landmark !== null && robot.pose.landmark !== undefined ? `, landmark ${robot.pose.landmark}` : "") +
              (robot.pose.inferred ? " (inferred)" : "")
            : "—"}
        </dd>
        <dt>Batteries</dt>
        <dd>{robot.batteries.map((b) => `${b.name} ${Math.round(b.percent)}%${b.charging ? " charging" : ""}`).join(", ") || "—"}</dd>
        <dt>Map version</dt>
        <dd>{robot.map_version ?? "—"}</dd>
        <dt>Charger</dt>
        <dd>{robot.charger ?? "—"}</dd>
      </dl>
      <h3>Recent events</h3>
      {error && <p class="error">{error}</p>}
      <ol class="events" aria-label="Recent events">
        {(events ?? []).map((ev, i) => (
          <li key={`${ev.job_id}-${ev.seq}-${i}`} data-kind={ev.kind}>
            <time dateTime={ev.ts}>{formatTime(ev.ts)}</time> {ev.job_id != null ? `job ${ev.job_id} · ` : ""}
            <strong>{ev.kind}</strong>
            {ev.phase ? ` · ${ev.phase}` : ""}
            {ev.reason ? ` · ${ev.reason}` : ""}
            {typeof ev.detail === "string" && ev.detail ? <span class="muted"> · {ev.detail}</span> : null}
          </li>
        ))}
        {events && !events.length && <li class="muted">No events yet.</li>}
      </ol>
    </section>
  );
}

export function RobotsPage(_props: { session: Session }) {
  const live = useLive();
  const [selected, setSelected] = useState<string | null>(null);

  useEffect(() => {
    api<Robot[]>("/robots")
      .then(mergeRobots)
      .catch(() => undefined);
  }, []);

  const robots = Object.values(live.robots).sort((a, b) => a.id.localeCompare(b.id));
  const leaseOf = (r: Robot) =>
    r.elevator_lease ?? Object.values(live.elevators).find((e) => e.holder === r.id)?.id ?? null;
  const chosen = selected ? live.robots[selected] : undefined;

  return (
    <div class="page robots-page">
      <h1>Robots</h1>
      <div class="stack">
        <section class="card grow" aria-labelledby="fleet-title">
          <h2 id="fleet-title">Fleet</h2>
          <div class="table-wrap">
            <table data-testid="robots-table">
              <thead>
                <tr>
                  <th scope="col">Robot ID</th>
                  <th scope="col">Robot IP</th>
                  <th scope="col">Connection status</th>
                  <th scope="col">Transportation status</th>
                  <th scope="col">Battery 1</th>
                  <th scope="col">Battery 2</th>
                  <th scope="col">Floor</th>
                  <th scope="col">Current job</th>
                  <th scope="col">Elevator lease</th>
                  <th scope="col">Last seen</th>
                </tr>
              </thead>
              <tbody>
                {robots.map((r) => (
                  <tr
                    key={r.id}
                    data-robot-id={r.id}
                    data-connected={String(r.connected)}
                    data-status={r.status}
                    class={selected === r.id ? "selected" : ""}
                  >
                    <td>
                      <button type="button" class="link" onClick={() => setSelected(r.id)} aria-label={`Show robot ${r.id}`}>
                        {r.id}
                      </button>
                    </td>
                    <td>{r.ip ?? "—"}</td>
                    <td>
                      <span class={`status ${r.connected ? "status-connected" : "status-disconnected"}`}>
                        {r.connected ? "connected" : "disconnected"}
                      </span>
                    </td>
                    <td>
                      <span class={`status status-${r.status}`}>{r.status}</span>
                      {r.phase ? <span class="muted"> · {r.phase}</span> : null}
                    </td>
                    <td>{battery(r.batteries[0])}</td>
                    <td>{battery(r.batteries[1])}</td>
                    <td>{r.floor ?? r.pose?.floor ?? "—"}</td>
                    <td>{r.current_job ?? "—"}</td>
                    <td>{leaseOf(r) ?? "—"}</td>
                    <td>{formatTime(r.last_seen)}</td>
                  </tr>
                ))}
                {!robots.length && (
                  <tr>
                    <td colSpan={10} class="muted">
                      No robots known yet.
                    </td>
                  </tr>
                )}
              </tbody>
            </table>
          </div>
        </section>
        {chosen && <RobotDetail robot={chosen} onClose={() => setSelected(null)} />}
      </div>
    </div>
  );
}
