// Alert history: every alert, acknowledged ones too, newest first, with severity and filters
// (state, severity, robot), older pages on demand, and optional sound and browser
// notifications for new alerts while the app is open.

import { useEffect, useRef, useState } from "preact/hooks";
import { msg, t } from "../i18n.ts";
import { api, errorMessage, type Session } from "../api.ts";
import { useLive } from "../live.ts";
import type { Alert } from "../types.ts";
import { formatTime } from "../util.ts";
import { ChoiceField } from "../fields.tsx";

const PAGE = 50;
const SEVERITIES = [msg("critical"), msg("warning"), msg("info")];

function query(state: string, severity: string, robot: string, beforeId?: number): string {
  const q = new URLSearchParams({ limit: String(PAGE) });
  if (state === "active") q.set("active", "true");
  if (severity) q.set("severity", severity);
  if (robot.trim()) q.set("robot_id", robot.trim());
  if (beforeId !== undefined) q.set("before_id", String(beforeId));
  return `/alerts?${q}`;
}

function matches(a: Alert, state: string, severity: string, robot: string): boolean {
  return (
    (state !== "active" || !a.acknowledged_at) &&
    (!severity || a.severity === severity) &&
    (!robot.trim() || a.robot_id === robot.trim())
  );
}

/** A short two-tone beep from the browser itself (no sound file to fetch). */
function beep(): void {
  const Context = window.AudioContext;
  if (!Context) return;
  const audio = new Context();
  const tone = audio.createOscillator();
  tone.frequency.setValueAtTime(880, audio.currentTime);
  tone.frequency.setValueAtTime(660, audio.currentTime + 0.15);
  tone.connect(audio.destination);
  tone.start();
  tone.stop(audio.currentTime + 0.3);
}

export function AlertHistoryPage(_props: { session: Session }) {
  const live = useLive();
  const [state, setState] = useState("all");
  const [severity, setSeverity] = useState("");
  const [robot, setRobot] = useState("");
  const [rows, setRows] = useState<Alert[]>([]);
  const [more, setMore] = useState(false);
  const [error, setError] = useState<string | null>(null);
  const [notify, setNotify] = useState(localStorage.getItem("labfleet.notify") === "on");
  const seen = useRef<Set<number> | null>(null);

  useEffect(() => {
    let current = true;
    api<Alert[]>(query(state, severity, robot))
      .then((page) => current && (setRows(page), setMore(page.length === PAGE), setError(null)))
      .catch((e) => current && setError(errorMessage(e)));
    return () => {
      current = false;
    };
  }, [state, severity, robot]);

  // New and changed alerts from the events stream join the list (and may ring).
  useEffect(() => {
    const alerts = Object.values(live.alerts);
    const fresh = seen.current === null ? [] : alerts.filter((a) => !seen.current!.has(a.id) && !a.acknowledged_at);
    seen.current = new Set(alerts.map((a) => a.id));
    setRows((old) => {
      const byId = new Map(old.map((a) => [a.id, a]));
      for (const a of alerts) if (byId.has(a.id) || matches(a, state, severity, robot)) byId.set(a.id, a);
      return [...byId.values()].filter((a) => matches(a, state, severity, robot)).sort((a, b) => b.id - a.id);
    });
    if (notify && fresh.length) {
      beep();
      if ("Notification" in window && Notification.permission === "granted") {
        for (const a of fresh) new Notification(`LabFleet: ${a.kind.replace(/_/g, " ")}`, { body: a.message, tag: `alert-${a.id}` });
      }
    }
  }, [live.alerts]);

  async function older() {
    const last = rows.at(-1);
    if (!last) return;
    try {
      const page = await api<Alert[]>(query(state, severity, robot, last.id));
      setRows([...rows, ...page]);
      setMore(page.length === PAGE);
    } catch (e) {
      setError(errorMessage(e));
    }
  }

  async function toggleNotify() {
    const on = !notify;
    if (on && "Notification" in window && Notification.permission === "default") await Notification.requestPermission();
    localStorage.setItem("labfleet.notify", on ? "on" : "off");
    setNotify(on);
  }

  return (
    <div class="page">
      <section class="card" aria-labelledby="history-title">
        <div class="card-head">
          <h2 id="history-title">{t("Alert history")}</h2>
          <button type="button" class="secondary" aria-pressed={notify} onClick={toggleNotify} data-testid="notify-toggle">
            {notify ? t("Sound and notifications on") : t("Sound and notifications off")}
          </button>
        </div>
        <form class="row" aria-label={t("Filter alerts")} onSubmit={(e) => e.preventDefault()}>
          <div class="field">
            <label for="alert-state">{t("Show")}</label>
            <select id="alert-state" value={state} onChange={(e) => setState(e.currentTarget.value)}>
              <option value="all">{t("all alerts")}</option>
              <option value="active">{t("unacknowledged only")}</option>
            </select>
          </div>
          <ChoiceField
            id="alert-severity"
            label={t("Severity")}
            value={severity}
            options={[["", t("any")], ...SEVERITIES.map((s): [string, string] => [s, t(s)])]}
            onChange={setSeverity}
          />
          <div class="field">
            <label for="alert-robot">{t("Robot")}</label>
            <input id="alert-robot" value={robot} placeholder={t("any")} onChange={(e) => setRobot(e.currentTarget.value)} />
          </div>
        </form>
        {error && <p class="error" role="alert">{error}</p>}
        <div class="table-wrap">
          <table data-testid="alert-history">
            <thead>
              <tr>
                <th scope="col">{t("Time")}</th>
                <th scope="col">{t("Severity")}</th>
                <th scope="col">{t("Kind")}</th>
                <th scope="col">{t("Robot")}</th>
                <th scope="col">{t("Job")}</th>
                <th scope="col">{t("Message")}</th>
                <th scope="col">{t("Acknowledged")}</th>
              </tr>
            </thead>
            <tbody>
              {rows.map((a) => (
                <tr key={a.id} data-alert-id={a.id} data-severity={a.severity} data-acknowledged={String(!!a.acknowledged_at)}>
                  <td>{formatTime(a.created_at)}</td>
                  <td>
                    <span class={`status severity-${a.severity}`}>{t(a.severity)}</span>
                  </td>
                  <td>{a.kind.replace(/_/g, " ")}</td>
                  <td>{a.robot_id ? <a href={`#/robots/${encodeURIComponent(a.robot_id)}`}>{a.robot_id}</a> : "—"}</td>
                  <td>{a.job_id ?? "—"}</td>
                  <td>{a.message}</td>
                  <td>{a.acknowledged_at ? t("{time} by {user}", { time: formatTime(a.acknowledged_at), user: a.acknowledged_by ?? "?" }) : "—"}</td>
                </tr>
              ))}
              {!rows.length && (
                <tr>
                  <td colSpan={7} class="muted">
                    {t("No alerts.")}
                  </td>
                </tr>
              )}
            </tbody>
          </table>
        </div>
        {more && (
          <button type="button" class="secondary" onClick={older}>
            {t("Older alerts")}
          </button>
        )}
      </section>
    </div>
  );
}
