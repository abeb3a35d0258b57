// Alerts on every page: active alerts from GET /alerts?active=true and the events stream,
// each with its time and robot (the message names the job), and an Acknowledge button for operators and above.

import { useEffect, useState } from "preact/hooks";
import { t } from "../i18n.ts";
import { api, can, errorMessage, type Session } from "../api.ts";
import { mergeAlerts, useLive } from "../live.ts";
import type { Alert } from "../types.ts";
import { formatTime } from "../util.ts";

export function AlertsBanner({ session }: { session: Session }) {
  const live = useLive();
  const [error, setError] = useState<string | null>(null);

  useEffect(() => {
    api<Alert[]>("/alerts?active=true")
      .then(mergeAlerts)
      .catch(() => undefined);
  }, []);

  const active = Object.values(live.alerts)
    .filter((a) => !a.acknowledged_at)
    .sort((a, b) => b.id - a.id);

  async function ack(a: Alert) {
    try {
      mergeAlerts([await api<Alert>(`/alerts/${a.id}/ack`, { method: "POST" })]);
      setError(null);
    } catch (e) {
      setError(errorMessage(e));
    }
  }

  if (!active.length && !error) return null;
  return (
    <section class="alerts" aria-label={t("Alerts")} data-testid="alerts">
      {error && <p class="error" role="alert">{error}</p>}
      <ul>
        {active.map((a) => (
          <li key={a.id} class={`alert alert-${a.kind}`} data-alert-id={a.id} data-kind={a.kind}>
            <time class="alert-time" dateTime={a.created_at} data-testid="alert-time">
              {formatTime(a.created_at)}
            </time>
            <span class="alert-kind">{a.kind.replace(/_/g, " ")}</span>
            {a.robot_id ? (
              <a class="alert-robot" href={`#/robots/${encodeURIComponent(a.robot_id)}`} data-testid="alert-robot" data-robot-id={a.robot_id}>
                robot {a.robot_id}
              </a>
            ) : null}
            <span class="alert-message" role="alert">{a.message}</span>
            {can(session.role, "operator") && (
              <button type="button" onClick={() => ack(a)} aria-label={t("Acknowledge alert {id}", { id: a.id })}>
                {t("Acknowledge")}
              </button>
            )}
          </li>
        ))}
      </ul>
    </section>
  );
}
