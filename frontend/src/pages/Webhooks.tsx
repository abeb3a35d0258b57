// Admin: webhooks to LIMS (docs/lims.md): subscribe a receiver (the signing secret is shown
// once), send a test event, read the delivery log, redeliver, delete.

import { useState } from "preact/hooks";
import { t } from "../i18n.ts";
import { api, errorMessage } from "../api.ts";
import type { Webhook, WebhookCreated, WebhookDelivery } from "../types.ts";
import { ConfirmButton } from "../confirm.tsx";
import { formatTime, useApi } from "../util.ts";

const EVENT_TYPES = [
  "job.created",
  "job.assigned",
  "job.picked_up",
  "job.delivered",
  "job.completed",
  "job.failed",
  "job.cancelled",
  "job.eta_changed",
  "robot.disconnected",
  "alert.raised",
] as const;
const DEFAULT_EVENTS = ["job.picked_up", "job.delivered", "job.completed", "job.failed", "job.cancelled"];

function Deliveries({ hook, onError }: { hook: Webhook; onError: (text: string) => void }) {
  const log = useApi<WebhookDelivery[]>(`/webhooks/${hook.id}/deliveries?limit=50`);

  async function redeliver(d: WebhookDelivery) {
    try {
      await api(`/webhooks/${hook.id}/deliveries/${d.id}/redeliver`, { method: "POST" });
      log.reload();
    } catch (err) {
      onError(errorMessage(err));
    }
  }

  return (
    <div data-testid="webhook-deliveries">
      <h3>
        Deliveries to {hook.url}{" "}
        <button type="button" class="secondary small" onClick={log.reload}>
          {t("Refresh")}
        </button>
      </h3>
      {log.error && <p class="error">{log.error}</p>}
      <table>
        <thead>
          <tr>
            <th scope="col">{t("Event")}</th>
            <th scope="col">{t("Job")}</th>
            <th scope="col">{t("Status")}</th>
            <th scope="col">{t("Attempts")}</th>
            <th scope="col">{t("Last answer")}</th>
            <th scope="col">{t("Next try")}</th>
            <th scope="col">{t("Actions")}</th>
          </tr>
        </thead>
        <tbody>
          {(log.data ?? []).map((d) => (
            <tr key={d.id} data-delivery-id={d.id}>
              <td>{d.event_type}</td>
              <td>{d.job_id ?? "—"}</td>
              <td>{d.status}</td>
              <td>{d.attempts}</td>
              <td title={d.last_error}>{d.last_status_code ?? (d.last_error || "—")}</td>
              <td>{d.next_attempt_at ? formatTime(d.next_attempt_at) : "—"}</td>
              <td>
                <button type="button" class="secondary small" onClick={() => redeliver(d)}>
                  {t("Redeliver")}
                </button>
              </td>
            </tr>
          ))}
        </tbody>
      </table>
    </div>
  );
}

export function Webhooks() {
  const hooks = useApi<Webhook[]>("/webhooks");
  const [url, setUrl] = useState("");
  const [events, setEvents] = useState<string[]>(DEFAULT_EVENTS);
  const [prefix, setPrefix] = useState("");
  const [created, setCreated] = useState<WebhookCreated | null>(null);
  const [shown, setShown] = useState<Webhook | null>(null);
  const [message, setMessage] = useState<{ ok: boolean; text: string } | null>(null);

  function toggle(type: string, on: boolean) {
    setEvents((now) => (on ? [...now, type] : now.filter((t) => t !== type)));
  }

  async function create(e: Event) {
    e.preventDefault();
    try {
      const body = { url: url.trim(), events, ...(prefix.trim() ? { external_ref_prefix: prefix.trim() } : {}) };
      setCreated(await api<WebhookCreated>("/webhooks", { method: "POST", json: body }));
      setUrl("");
      setPrefix("");
      setMessage(null);
      hooks.reload();
    } catch (err) {
      setMessage({ ok: false, text: errorMessage(err) });
    }
  }

  async function act(path: string, method: string, done: string) {
    try {
      await api(path, { method });
      setMessage({ ok: true, text: done });
      hooks.reload();
    } catch (err) {
      setMessage({ ok: false, text: errorMessage(err) });
    }
  }

  return (
    <section class="card" aria-labelledby="webhooks-title">
      <h2 id="webhooks-title">{t("Webhooks")}</h2>
      <p class="muted">{t("Signed POSTs to a LIMS when jobs move (Standard Webhooks; see docs/lims.md).")}</p>
      {hooks.error && <p class="error">{hooks.error}</p>}
      {created && (
        <div class="once" role="status" data-testid="new-webhook">
          <p>
            Webhook to <strong>{created.url}</strong> — copy its signing secret now, it is shown only once:
          </p>
          <code data-testid="webhook-secret">{created.secret}</code>
          <button type="button" class="secondary small" onClick={() => setCreated(null)}>
            {t("Done")}
          </button>
        </div>
      )}
      <table data-testid="webhooks-table">
        <thead>
          <tr>
            <th scope="col">{t("URL")}</th>
            <th scope="col">{t("Events")}</th>
            <th scope="col">{t("State")}</th>
            <th scope="col">{t("Actions")}</th>
          </tr>
        </thead>
        <tbody>
          {(hooks.data ?? []).map((h) => (
            <tr key={h.id} data-webhook-id={h.id}>
              <td>
                {h.url}
                {h.external_ref_prefix ? ` (refs ${h.external_ref_prefix}…)` : ""}
              </td>
              <td>{h.events.join(", ")}</td>
              <td class={h.failing ? "error" : ""}>
                {!h.enabled ? "disabled" : h.failing ? `failing (${h.consecutive_failures})` : "ok"}
              </td>
              <td>
                <button type="button" class="secondary small" onClick={() => act(`/webhooks/${h.id}/test`, "POST", t("Test event queued."))}>
                  {t("Send test")}
                </button>{" "}
                <button type="button" class="secondary small" onClick={() => setShown(shown?.id === h.id ? null : h)}>
                  {t("Deliveries")}
                </button>{" "}
                <ConfirmButton
                  label={t("Delete")}
                  ariaLabel={t("Delete webhook {url}", { url: h.url })}
                  question={t("Delete the webhook to {url}?", { url: h.url })}
                  confirmLabel={t("Confirm delete")}
                  onConfirm={() => act(`/webhooks/${h.id}`, "DELETE", t("Webhook deleted."))}
                />
              </td>
            </tr>
          ))}
        </tbody>
      </table>
      {shown && <Deliveries key={shown.id} hook={shown} onError={(text) => setMessage({ ok: false, text })} />}
      <form onSubmit={create} aria-label={t("Create webhook")}>
        <div class="field">
          <label for="webhook-url">{t("Receiver URL")}</label>
          <input id="webhook-url" type="url" required value={url} onInput={(e) => setUrl(e.currentTarget.value)} />
        </div>
        <fieldset>
          <legend>{t("Events")}</legend>
          {EVENT_TYPES.map((type) => (
            <label key={type} class="inline">
              <input type="checkbox" checked={events.includes(type)} onChange={(e) => toggle(type, e.currentTarget.checked)} />{" "}
              {type}
            </label>
          ))}
        </fieldset>
        <div class="field">
          <label for="webhook-prefix">{t("Only external refs starting with (optional)")}</label>
          <input id="webhook-prefix" value={prefix} onInput={(e) => setPrefix(e.currentTarget.value)} />
        </div>
        <div class="field end">
          <button type="submit" disabled={events.length === 0}>
            {t("Create webhook")}
          </button>
        </div>
      </form>
      {message && (
        <p role="status" class={message.ok ? "ok" : "error"}>
          {message.text}
        </p>
      )}
    </section>
  );
}
