// Robots: the fleet table (paper Table 3: Robot ID, Robot IP, Connection status,
// Transportation status; plus batteries, floor, current job, elevator lease, last seen), live,
// the elevators with who holds each and who waits for it (GET /elevators, then live), and a
// robot's detail with its recent events (Escape closes it).

import { useCallback, useEffect, useState } from "preact/hooks";
import { t } from "../i18n.ts";
import { api, can, errorMessage, type Session } from "../api.ts";
import { mergeElevators, mergeRobots, useLive, type LiveState } from "../live.ts";
import type { Battery, ElevatorState, Robot, RobotEvent } from "../types.ts";
import { EmptyRow } from "../fields.tsx";
import { ServiceControl, serviceWords } from "../service.tsx";
import { eventWords, focusLater, formatTime, phaseWords, statusWords, useApi, useEscape, useMap } from "../util.ts";

/** The robot's elevator lease, else its place in an elevator's queue. */
function leaseText(r: Robot, elevators: ElevatorState[]): { held: string | null; text: string } {
  const held = r.elevator_lease ?? elevators.find((e) => e.holder === r.id)?.id ?? null;
  if (held) return { held, text: held };
  for (const e of elevators) {
    const k = (e.queue ?? []).indexOf(r.id);
    if (k >= 0) return { held: null, text: t("waiting for {elevator} (#{n} in queue)", { elevator: e.id, n: k + 1 }) };
  }
  return { held: null, text: "—" };
}

function ElevatorsCard({ live }: { live: LiveState }) {
  const map = useMap(live.mapVersion);
  const names = new Map((map.data?.building?.elevators ?? []).map((e) => [e.id, e.name]));
  const elevators = Object.values(live.elevators).sort((a, b) => a.id.localeCompare(b.id));
  return (
    <section class="card" aria-labelledby="elevators-title">
      <h2 id="elevators-title">{t("Elevators")}</h2>
      <div class="table-wrap">
        <table data-testid="elevators-table">
          <thead>
            <tr>
              <th scope="col">{t("Elevator")}</th>
              <th scope="col">{t("Lease held by")}</th>
              <th scope="col">{t("Since")}</th>
              <th scope="col">{t("Queue")}</th>
            </tr>
          </thead>
          <tbody>
            {elevators.map((e) => (
              <tr key={e.id} data-elevator-id={e.id} data-holder={e.holder ?? ""} data-queue={(e.queue ?? []).join(",")}>
                <td>
                  {e.id}
                  {names.get(e.id) && names.get(e.id) !== e.id ? <span class="muted"> · {names.get(e.id)}</span> : null}
                </td>
                <td>
                  {e.holder
                    ? `${t("robot {id}", { id: e.holder })}${e.job_id != null ? ` · ${t("job {id}", { id: e.job_id })}` : ""}`
                    : t("free")}
                </td>
                <td>{e.holder ? <time dateTime={e.since ?? undefined}>{formatTime(e.since)}</time> : "—"}</td>
                <td>
                  {e.queue?.length ? (
                    <ol class="queue" aria-label={t("Queue of {id}", { id: e.id })}>
                      {e.queue.map((id) => (
                        <li key={id}>{t("robot {id}", { id })}</li>
                      ))}
                    </ol>
                  ) : (
                    <span class="muted">{t("empty")}</span>
                  )}
                </td>
              </tr>
            ))}
            {!elevators.length && (
              <EmptyRow columns={4}>{t("No elevators in the map.")}</EmptyRow>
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
      return t("serial port: connected");
    case "silent":
      return t("serial port: open, but the sensor sends nothing");
    case "disconnected":
      return t("serial port: disconnected (the robot keeps reopening it)");
    default:
      return t("through the robot's RMC");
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
      <h3 id="robot-commands-title">{t("Commands")}</h3>
      <div class="actions">
        {robot.paused ? (
          <button type="button" disabled={busy} onClick={() => void command("resume", t("Robot {id} goes on.", { id: robot.id }))}>
            {t("Resume")}
          </button>
        ) : (
          <button type="button" class="secondary" disabled={busy} onClick={() => void command("pause", t("Robot {id} stops after its step.", { id: robot.id }))}>
            {t("Pause")}
          </button>
        )}
        <button
          type="button"
          class="secondary"
          disabled={busy || !robot.connected || robot.paused || robot.current_job != null}
          title={robot.current_job != null ? t("it has a job: cancel the job instead") : undefined}
          onClick={() => void command("go-charge", t("Robot {id} drives to its charger.", { id: robot.id }))}
        >
          {t("Send to charger")}
        </button>
        {message && (
          <span role="status" class={message.ok ? "ok" : "error"} data-testid="robot-command-result">
            {message.text}
          </span>
        )}
      </div>
      <ServiceControl
        id="robot"
        subject={t("robot {id}", { id: robot.id })}
        state={robot}
        allowed
        onTake={(reason) => command("out-of-service", t("Robot {id} is out of service.", { id: robot.id }), { reason })}
        onBack={() => command("in-service", t("Robot {id} takes jobs again.", { id: robot.id }))}
      />
    </section>
  );
}

/** What an operator set on the robot: paused, out of service (with the reason). */
function operatorState(r: Robot): string | null {
  const words = [r.paused ? t("paused") : null, serviceWords(r)].filter(Boolean);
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
      <dt>{t("Kind")}</dt>
      <dd data-testid="robot-kind">
        {t("VDA 5050 vehicle {manufacturer}/{serial} on {interface}", {
          manufacturer: id.manufacturer,
          serial: id.serial_number,
          interface: id.interface_name ?? "uagv",
        })}
      </dd>
      <dt>{t("Factsheet")}</dt>
      <dd data-testid="robot-factsheet">
        {robot.factsheet
          ? [
              sheet.typeSpecification?.seriesName,
              sheet.typeSpecification?.agvKinematic,
              sheet.physicalParameters?.speedMax !== undefined ? `${sheet.physicalParameters.speedMax} m/s` : null,
              actions ? t("actions: {list}", { list: actions }) : null,
            ]
              .filter(Boolean)
              .join(" · ")
          : t("not received yet")}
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
        <h2 id="robot-title">{t("Robot {id}", { id: robot.id })}</h2>
        <button type="button" class="secondary" onClick={onClose}>
          {t("Close")}
        </button>
      </div>
      <dl class="facts">
        <dt>{t("Name")}</dt>
        <dd>{robot.name ?? "—"}</dd>
        <dt>{t("Status")}</dt>
        <dd>
          {robot.connected
            ? statusWords(robot.status)
            : t("unknown: disconnected (last reported {status})", { status: statusWords(robot.status) })}
        </dd>
        <dt>{t("Set by an operator")}</dt>
        <dd data-testid="robot-operator-state">{operatorState(robot) ?? "—"}</dd>
        <dt>{t("Phase")}</dt>
        <dd>{phaseWords(robot.phase)}</dd>
        <dt>{t("Pose")}</dt>
        <dd>
          {robot.pose
            ? `x ${robot.pose.x.toFixed(2)} m, y ${robot.pose.y.toFixed(2)} m, θ ${robot.pose.theta.toFixed(0)}°` +
              (robot.pose.landmark !== null && robot.pose.landmark !== undefined ? `, ${t("landmark {id}", { id: robot.pose.landmark })}` : "") +
              (robot.pose.inferred ? ` (${t("inferred")})` : "")
            : "—"}
        </dd>
        <dt>{t("Batteries")}</dt>
        <dd>{robot.batteries.map((b) => `${b.name} ${Math.round(b.percent)}%${b.charging ? ` ${t("charging")}` : ""}`).join(", ") || "—"}</dd>
        <dt>{t("StarGazer")}</dt>
        <dd data-testid="robot-stargazer-link" data-stargazer={robot.stargazer ?? ""}>
          {stargazerText(robot)}
        </dd>
        <dt>{t("Elevator lease")}</dt>
        <dd data-testid="robot-lease">{lease}</dd>
        <dt>{t("Map version")}</dt>
        <dd>{robot.map_version ?? "—"}</dd>
        <dt>{t("Charger")}</dt>
        <dd>{robot.charger ?? "—"}</dd>
        {robot.kind === "vda5050" && robot.vda5050 ? <Vda5050Facts robot={robot} /> : null}
      </dl>
      {props.operator && <RobotCommands robot={robot} />}
      <h3>{t("Recent events")}</h3>
      {error && <p class="error">{error}</p>}
      <ol class="events" aria-label={t("Recent events")}>
        {(events ?? []).map((ev, i) => (
          <li key={`${ev.job_id}-${ev.seq}-${i}`} data-kind={ev.kind}>
            <time dateTime={ev.ts}>{formatTime(ev.ts)}</time> {ev.job_id != null ? `${t("job {id}", { id: ev.job_id })} · ` : ""}
            <strong>{eventWords(ev.kind)}</strong>
            {ev.phase ? ` · ${phaseWords(ev.phase)}` : ""}
            {ev.reason ? ` · ${ev.reason}` : ""}
            {typeof ev.detail === "string" && ev.detail ? <span class="muted"> · {ev.detail}</span> : null}
          </li>
        ))}
        {events && !events.length && <li class="muted">{t("No events yet.")}</li>}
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
    if (selected !== null) focusLater(`button[aria-label="${t("Show robot {id}", { id: selected })}"]`);
    setSelected(null);
  }, [selected]);

  return (
    <div class="page robots-page">
      <h1>{t("Robots")}</h1>
      <div class="stack">
        <section class="card grow" aria-labelledby="fleet-title">
          <h2 id="fleet-title">{t("Fleet")}</h2>
          <div class="table-wrap">
            <table data-testid="robots-table">
              <thead>
                <tr>
                  <th scope="col">{t("Robot ID")}</th>
                  <th scope="col">{t("Robot IP")}</th>
                  <th scope="col">{t("Connection status")}</th>
                  <th scope="col">{t("Transportation status")}</th>
                  <th scope="col">{t("Battery 1")}</th>
                  <th scope="col">{t("Battery 2")}</th>
                  <th scope="col">{t("Floor")}</th>
                  <th scope="col">{t("Current job")}</th>
                  <th scope="col">{t("Elevator lease")}</th>
                  <th scope="col">{t("Last seen")}</th>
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
                      <button type="button" class="link" onClick={() => setSelected(r.id)} aria-label={t("Show robot {id}", { id: r.id })}>
                        {r.id}
                      </button>
                    </td>
                    <td>{r.ip ?? "—"}</td>
                    <td>
                      <span class={`status ${r.connected ? "status-connected" : "status-disconnected"}`}>
                        {r.connected ? t("connected") : t("disconnected")}
                      </span>
                      {r.connected && (r.stargazer === "disconnected" || r.stargazer === "silent") ? (
                        // Without its sensor the robot only dead-reckons: say so where it shows.
                        <span class="low" data-testid="robot-stargazer" data-stargazer={r.stargazer}>
                          {" "}
                          · {r.stargazer === "silent" ? t("StarGazer silent") : t("StarGazer disconnected")}
                        </span>
                      ) : null}
                    </td>
                    <td data-testid="robot-transport">
                      {r.connected ? (
                        <>
                          <span class={`status status-${r.status}`}>{statusWords(r.status)}</span>
                          {r.phase ? <span class="muted"> · {phaseWords(r.phase)}</span> : null}
                        </>
                      ) : (
                        // What it last said is history, not what it is doing now.
                        <>
                          <span class="status status-unknown">{t("unknown")}</span>
                          <span class="muted">
                            {" "}
                            · {t("last reported {status}", { status: statusWords(r.status) })}
                            {r.phase ? ` · ${phaseWords(r.phase)}` : ""}
                          </span>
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
                  <EmptyRow columns={10}>{t("No robots known yet.")}</EmptyRow>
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
