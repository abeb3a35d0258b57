// Robots: the fleet table (paper Table 3: Robot ID, Robot IP, Connection status,
// Transportation status; plus batteries, floor, current job, elevator lease, last seen), live,
// the elevators with who holds each and who waits for it (GET /elevators, then live), and a
// robot's detail with its recent events (Escape closes it).

import { useCallback, useEffect, useState } from "preact/hooks";
import { api, can, errorMessage, type Session } from "../api.ts";
import { mergeElevators, mergeRobots, useLive, type LiveState } from "../live.ts";
import type { Battery, ElevatorState, Robot, RobotEvent } from "../types.ts";
import { EmptyRow } from "../fields.tsx";
import { ServiceControl, serviceWords } from "../service.tsx";
import { focusLater, formatTime, phaseWords, useApi, useEscape, useMap } from "../util.ts";

/** The robot's elevator lease, else its place in an elevator's queue. */
function leaseText(r: Robot, elevators: ElevatorState[]): { held: string | null; text: string } {
  const held = r.elevator_lease ?? elevators.find((e) => e.holder === r.id)?.id ?? null;
  if (held) return { held, text: held };
  for (const e of elevators) {
    const k = (e.queue ?? []).indexOf(r.id);
    if (k >= 0) return { held: null, text: `waiting for ${e.id} (#${k + 1} in queue)` };
  }
  return { held: null, text: "—" };
}

function ElevatorsCard({ live }: { live: LiveState }) {
  const map = useMap(live.mapVersion);
  const names = new Map((map.data?.building?.elevators ?? []).map((e) => [e.id, e.name]));
  const elevators = Object.values(live.elevators).sort((a, b) => a.id.localeCompare(b.id));
  return (
    <section class="card" aria-labelledby="elevators-title">
      <h2 id="elevators-title">Elevators</h2>
      <div class="table-wrap">
        <table data-testid="elevators-table">
          <thead>
            <tr>
              <th scope="col">Elevator</th>
              <th scope="col">Lease held by</th>
              <th scope="col">Since</th>
              <th scope="col">Queue</th>
            </tr>
          </thead>
          <tbody>
            {elevators.map((e) => (
              <tr key={e.id} data-elevator-id={e.id} data-holder={e.holder ?? ""} data-queue={(e.queue ?? []).join(",")}>
                <td>
                  {e.id}
                  {names.get(e.id) && names.get(e.id) !== e.id ? <span class="muted"> · {names.get(e.id)}</span> : null}
                </td>
                <td>{e.holder ? `robot ${e.holder}${e.job_id != null ? ` · job ${e.job_id}` : ""}` : "free"}</td>
                <td>{e.holder ? <time dateTime={e.since ?? undefined}>{formatTime(e.since)}</time> : "—"}</td>
                <td>
                  {e.queue?.length ? (
                    <ol class="queue" aria-label={`Queue of ${e.id}`}>
                      {e.queue.map((id) => (
                        <li key={id}>robot {id}</li>
                      ))}
                    </ol>
                  ) : (
                    <span class="muted">empty</span>
                  )}
                </td>
              </tr>
            ))}
            {!elevators.length && (
              <EmptyRow columns={4}>No elevators in the map.</EmptyRow>
            )}
          </tbody>
        </table>
      </div>
    </section>
  );
}

/** The StarGazer's serial link as the robot reports it (null: read through the RMC). */
function stargazerText(r: Robot): string {
  switch (r.stargazer) {
    case "connected":
      return "serial port: connected";
    case "silent":
      return "serial port: open, but the sensor sends nothing";
    case "disconnected":
      return "serial port: disconnected (the robot keeps reopening it)";
    default:
      return "through the robot's RMC";
  }
}

function battery(b: Battery | undefined) {
  if (!b) return "—";
  return (
    <span class={b.percent < 20 ? "low" : ""}>
      {Math.round(b.percent)}%{b.charging ? " ⚡" : ""}
    </span>
  );
}

/** An operator's commands for one robot: pause/resume, send to charger, out of service. */
function RobotCommands({ robot }: { robot: Robot }) {
  const [busy, setBusy] = useState(false);
  const [message, setMessage] = useState<{ ok: boolean; text: string } | null>(null);
  const path = `/robots/${encodeURIComponent(robot.id)}`;

  async function command(verb: string, done: string, body?: unknown) {
    setBusy(true);
    try {
      mergeRobots([await api<Robot>(`${path}/${verb}`, { method: "POST", ...(body ? { json: body } : {}) })]);
      setMessage({ ok: true, text: done });
    } catch (e) {
      setMessage({ ok: false, text: errorMessage(e) });
    } finally {
      setBusy(false);
    }
  }

  return (
    <section aria-labelledby="robot-commands-title" data-testid="robot-commands">
      <h3 id="robot-commands-title">Commands</h3>
      <div class="actions">
        {robot.paused ? (
          <button type="button" disabled={busy} onClick={() => void command("resume", `Robot ${robot.id} goes on.`)}>
            Resume
          </button>
        ) : (
          <button type="button" class="secondary" disabled={busy} onClick={() => void command("pause", `Robot ${robot.id} stops after its step.`)}>
            Pause
          </button>
        )}
        <button
          type="button"
          class="secondary"
          disabled={busy || !robot.connected || robot.paused || robot.current_job != null}
          title={robot.current_job != null ? "it has a job: cancel the job instead" : undefined}
          onClick={() => void command("go-charge", `Robot ${robot.id} drives to its charger.`)}
        >
          Send to charger
        </button>
        {message && (
          <span role="status" class={message.ok ? "ok" : "error"} data-testid="robot-command-result">
            {message.text}
          </span>
        )}
      </div>
      <ServiceControl
        id="robot"
        subject={`robot ${robot.id}`}
        state={robot}
        allowed
        onTake={(reason) => command("out-of-service", `Robot ${robot.id} is out of service.`, { reason })}
        onBack={() => command("in-service", `Robot ${robot.id} takes jobs again.`)}
      />
    </section>
  );
}

/** What an operator set on the robot: paused, out of service (with the reason). */
function operatorState(r: Robot): string | null {
  const words = [r.paused ? "paused" : null, serviceWords(r)].filter(Boolean);
  return words.length ? words.join(" · ") : null;
}

/** A VDA 5050 vehicle's identity on MQTT and what its factsheet says (docs/vda5050.md). */
function Vda5050Facts({ robot }: { robot: Robot }) {
  const id = robot.vda5050!;
  const sheet = (robot.factsheet ?? {}) as {
    typeSpecification?: { seriesName?: string; agvKinematic?: string };
    physicalParameters?: { speedMax?: number };
    protocolFeatures?: { agvActions?: { actionType: string }[] };
  };
  const actions = (sheet.protocolFeatures?.agvActions ?? []).map((a) => a.actionType).join(", ");
  return (
    <>
      <dt>Kind</dt>
      <dd data-testid="robot-kind">
        VDA 5050 vehicle {id.manufacturer}/{id.serial_number} on {id.interface_name ?? "uagv"}
      </dd>
      <dt>Factsheet</dt>
      <dd data-testid="robot-factsheet">
        {robot.factsheet
          ? [
              sheet.typeSpecification?.seriesName,
              sheet.typeSpecification?.agvKinematic,
              sheet.physicalParameters?.speedMax !== undefined ? `${sheet.physicalParameters.speedMax} m/s` : null,
              actions ? `actions: ${actions}` : null,
            ]
              .filter(Boolean)
              .join(" · ")
          : "not received yet"}
      </dd>
    </>
  );
}

function RobotDetail(props: { robot: Robot; lease: string; operator: boolean; onClose: () => void }) {
  const { robot, lease, onClose } = props;
  useEscape(onClose);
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
        <dd>{robot.connected ? robot.status : `unknown: disconnected (last reported ${robot.status})`}</dd>
        <dt>Set by an operator</dt>
        <dd data-testid="robot-operator-state">{operatorState(robot) ?? "—"}</dd>
        <dt>Phase</dt>
        <dd>{phaseWords(robot.phase)}</dd>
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
        <dt>StarGazer</dt>
        <dd data-testid="robot-stargazer-link" data-stargazer={robot.stargazer ?? ""}>
          {stargazerText(robot)}
        </dd>
        <dt>Elevator lease</dt>
        <dd data-testid="robot-lease">{lease}</dd>
        <dt>Map version</dt>
        <dd>{robot.map_version ?? "—"}</dd>
        <dt>Charger</dt>
        <dd>{robot.charger ?? "—"}</dd>
        {robot.kind === "vda5050" && robot.vda5050 ? <Vda5050Facts robot={robot} /> : null}
      </dl>
      {props.operator && <RobotCommands robot={robot} />}
      <h3>Recent events</h3>
      {error && <p class="error">{error}</p>}
      <ol class="events" aria-label="Recent events">
        {(events ?? []).map((ev, i) => (
          <li key={`${ev.job_id}-${ev.seq}-${i}`} data-kind={ev.kind}>
            <time dateTime={ev.ts}>{formatTime(ev.ts)}</time> {ev.job_id != null ? `job ${ev.job_id} · ` : ""}
            <strong>{ev.kind}</strong>
            {ev.phase ? ` · ${phaseWords(ev.phase)}` : ""}
            {ev.reason ? ` · ${ev.reason}` : ""}
            {typeof ev.detail === "string" && ev.detail ? <span class="muted"> · {ev.detail}</span> : null}
          </li>
        ))}
        {events && !events.length && <li class="muted">No events yet.</li>}
      </ol>
    </section>
  );
}

/** The robot a link names (`#/robots/<id>`, e.g. an alert's), or null. */
function robotInRoute(): string | null {
  const id = location.hash.match(/^#\/robots\/([^/?]+)/)?.[1];
  return id ? decodeURIComponent(id) : null;
}

export function RobotsPage(_props: { session: Session }) {
  const live = useLive();
  const [selected, setSelected] = useState<string | null>(robotInRoute());
  useEffect(() => {
    const follow = () => {
      const id = robotInRoute();
      if (id) setSelected(id);
    };
    window.addEventListener("hashchange", follow);
    return () => window.removeEventListener("hashchange", follow);
  }, []);

  useEffect(() => {
    api<Robot[]>("/robots")
      .then(mergeRobots)
      .catch(() => undefined);
    api<ElevatorState[]>("/elevators")
      .then(mergeElevators)
      .catch(() => undefined);
  }, []);

  const robots = Object.values(live.robots).sort((a, b) => a.id.localeCompare(b.id));
  const elevators = Object.values(live.elevators);
  const chosen = selected ? live.robots[selected] : undefined;
  // Closing (button or Escape) gives the focus back to the robot's "Show robot X" button.
  const closeDetail = useCallback(() => {
    if (selected !== null) focusLater(`button[aria-label="Show robot ${selected}"]`);
    setSelected(null);
  }, [selected]);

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
                      {r.connected && (r.stargazer === "disconnected" || r.stargazer === "silent") ? (
                        // Without its sensor the robot only dead-reckons: say so where it shows.
                        <span class="low" data-testid="robot-stargazer" data-stargazer={r.stargazer}>
                          {" "}
                          · StarGazer {r.stargazer}
                        </span>
                      ) : null}
                    </td>
                    <td data-testid="robot-transport">
                      {r.connected ? (
                        <>
                          <span class={`status status-${r.status}`}>{r.status}</span>
                          {r.phase ? <span class="muted"> · {phaseWords(r.phase)}</span> : null}
                        </>
                      ) : (
                        // What it last said is history, not what it is doing now.
                        <>
                          <span class="status status-unknown">unknown</span>
                          <span class="muted"> · last reported {r.status}{r.phase ? ` · ${phaseWords(r.phase)}` : ""}</span>
                        </>
                      )}
                      {operatorState(r) && (
                        <div class="warning" data-testid="robot-set-by-operator">
                          {operatorState(r)}
                        </div>
                      )}
                    </td>
                    <td>{battery(r.batteries[0])}</td>
                    <td>{battery(r.batteries[1])}</td>
                    <td>{r.floor ?? r.pose?.floor ?? "—"}</td>
                    <td>{r.current_job ?? "—"}</td>
                    <td data-testid="robot-lease" data-lease={leaseText(r, elevators).held ?? ""}>
                      {leaseText(r, elevators).text}
                    </td>
                    <td>{formatTime(r.last_seen)}</td>
                  </tr>
                ))}
                {!robots.length && (
                  <EmptyRow columns={10}>No robots known yet.</EmptyRow>
                )}
              </tbody>
            </table>
          </div>
        </section>
        <ElevatorsCard live={live} />
        {chosen && (
          <RobotDetail
            robot={chosen}
            lease={leaseText(chosen, elevators).text}
            operator={can(_props.session.role, "operator")}
            onClose={closeDetail}
          />
        )}
      </div>
    </div>
  );
}
