// Out of service, for a robot (operator) or an elevator (admin): the state with its reason,
// a reason field and "Take out of service", or "Back in service". Shared by both pages.

import { useState } from "preact/hooks";
import { t } from "./i18n.ts";
import { errorMessage } from "./api.ts";
import { formatTime } from "./util.ts";

export interface ServiceState {
  out_of_service?: boolean;
  service_reason?: string | null;
  service_by?: string | null;
  service_since?: string | null;
}

/** "out of service: <reason> (by <who>, since <when>)", or null when in service. */
export function serviceWords(s: ServiceState): string | null {
  if (!s.out_of_service) return null;
  const who = s.service_by ? t("by {user}", { user: s.service_by }) : t("set");
  const since = s.service_since ? `, ${t("since {time}", { time: formatTime(s.service_since) })}` : "";
  return t("out of service: {reason} ({who}{since})", { reason: s.service_reason ?? "—", who, since });
}

export function ServiceControl(props: {
  id: string;
  subject: string;
  state: ServiceState;
  allowed: boolean;
  onTake: (reason: string) => Promise<unknown>;
  onBack: () => Promise<unknown>;
}) {
  const [reason, setReason] = useState("");
  const [busy, setBusy] = useState(false);
  const [error, setError] = useState<string | null>(null);
  const words = serviceWords(props.state);

  async function run(action: () => Promise<unknown>) {
    setBusy(true);
    try {
      await action();
      setError(null);
      setReason("");
    } catch (e) {
      setError(errorMessage(e));
    } finally {
      setBusy(false);
    }
  }

  return (
    <div class="service" data-testid={`${props.id}-service`} data-out-of-service={String(!!props.state.out_of_service)}>
      <p class={words ? "warning" : "muted"} data-testid={`${props.id}-service-state`}>
        {words ?? t("in service")}
      </p>
      {props.allowed && !props.state.out_of_service && (
        <form
          class="row"
          onSubmit={(e) => {
            e.preventDefault();
            if (reason.trim()) void run(() => props.onTake(reason.trim()));
          }}
        >
          <div class="field grow">
            <label for={`${props.id}-reason`}>{t("Reason for taking {subject} out of service", { subject: props.subject })}</label>
            <input id={`${props.id}-reason`} value={reason} maxLength={256} onInput={(e) => setReason(e.currentTarget.value)} />
          </div>
          <button type="submit" class="danger" disabled={busy || !reason.trim()}>
            {t("Take out of service")}
          </button>
        </form>
      )}
      {props.allowed && props.state.out_of_service && (
        <button type="button" disabled={busy} onClick={() => void run(props.onBack)}>
          {t("Back in service")}
        </button>
      )}
      {error && (
        <p class="error" role="alert">
          {error}
        </p>
      )}
    </div>
  );
}
