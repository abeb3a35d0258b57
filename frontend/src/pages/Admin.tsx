// Admin: users (list, create, delete), API keys for LIMS clients (create shows the key
// once, revoke) and webhooks (Webhooks.tsx).

import { useState } from "preact/hooks";
import { t } from "../i18n.ts";
import { api, errorMessage, type Session } from "../api.ts";
import type { ApiKey, Role, User } from "../types.ts";
import { ConfirmButton } from "../confirm.tsx";
import { formatTime, statusWords, useApi } from "../util.ts";
import { Webhooks } from "./Webhooks.tsx";

const ROLES: Role[] = ["viewer", "operator", "map_editor", "admin"];

function Users({ session }: { session: Session }) {
  const users = useApi<User[]>("/users");
  const [username, setUsername] = useState("");
  const [password, setPassword] = useState("");
  const [role, setRole] = useState<Role>("operator");
  const [message, setMessage] = useState<{ ok: boolean; text: string } | null>(null);

  async function create(e: Event) {
    e.preventDefault();
    try {
      await api("/users", { method: "POST", json: { username: username.trim(), password, role } });
      setMessage({ ok: true, text: t("User {name} created.", { name: username.trim() }) });
      setUsername("");
      setPassword("");
      users.reload();
    } catch (err) {
      setMessage({ ok: false, text: errorMessage(err) });
    }
  }

  async function changeRole(name: string, newRole: Role) {
    try {
      await api(`/users/${encodeURIComponent(name)}`, { method: "PATCH", json: { role: newRole } });
      setMessage({ ok: true, text: t("{name} is now {role}.", { name, role: statusWords(newRole) }) });
      users.reload();
    } catch (err) {
      setMessage({ ok: false, text: errorMessage(err) });
    }
  }

  async function remove(name: string) {
    try {
      await api(`/users/${encodeURIComponent(name)}`, { method: "DELETE" });
      setMessage({ ok: true, text: t("User {name} deleted.", { name }) });
      users.reload();
    } catch (err) {
      setMessage({ ok: false, text: errorMessage(err) });
    }
  }

  return (
    <section class="card" aria-labelledby="users-title">
      <h2 id="users-title">{t("Users")}</h2>
      {users.error && <p class="error">{users.error}</p>}
      <table data-testid="users-table">
        <thead>
          <tr>
            <th scope="col">{t("Username")}</th>
            <th scope="col">{t("Role")}</th>
            <th scope="col">{t("Created")}</th>
            <th scope="col">{t("Actions")}</th>
          </tr>
        </thead>
        <tbody>
          {(users.data ?? []).map((u) => (
            <tr key={u.username} data-username={u.username}>
              <td>{u.username}</td>
              <td>
                {u.username === session.username ? (
                  statusWords(u.role)
                ) : (
                  <select
                    aria-label={t("Role of {name}", { name: u.username })}
                    value={u.role}
                    onChange={(e) => changeRole(u.username, e.currentTarget.value as Role)}
                  >
                    {ROLES.map((r) => (
                      <option value={r} key={r}>
                        {statusWords(r)}
                      </option>
                    ))}
                  </select>
                )}
              </td>
              <td>{formatTime(u.created_at)}</td>
              <td>
                {u.username !== session.username && (
                  <ConfirmButton
                    label={t("Delete")}
                    ariaLabel={t("Delete user {name}", { name: u.username })}
                    question={t("Delete {name}?", { name: u.username })}
                    confirmLabel={t("Confirm delete")}
                    onConfirm={() => remove(u.username)}
                  />
                )}
              </td>
            </tr>
          ))}
        </tbody>
      </table>
      <form onSubmit={create} class="row" aria-label={t("Create user")}>
        <div class="field">
          <label for="user-name">{t("New username")}</label>
          <input id="user-name" required value={username} onInput={(e) => setUsername(e.currentTarget.value)} />
        </div>
        <div class="field">
          <label for="user-password">{t("New password")}</label>
          <input
            id="user-password"
            type="password"
            autoComplete="new-password"
            required
            value={password}
            onInput={(e) => setPassword(e.currentTarget.value)}
          />
        </div>
        <div class="field">
          <label for="user-role">{t("Role")}</label>
          <select id="user-role" value={role} onChange={(e) => setRole(e.currentTarget.value as Role)}>
            {ROLES.map((r) => (
              <option value={r} key={r}>
                {statusWords(r)}
              </option>
            ))}
          </select>
        </div>
        <div class="field end">
          <button type="submit">{t("Create user")}</button>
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

function ApiKeys() {
  const keys = useApi<ApiKey[]>("/api-keys");
  const [name, setName] = useState("");
  const [created, setCreated] = useState<{ name: string; key: string } | null>(null);
  const [error, setError] = useState<string | null>(null);

  async function create(e: Event) {
    e.preventDefault();
    try {
      const r = await api<{ id: number; name: string; key: string }>("/api-keys", { method: "POST", json: { name: name.trim() } });
      setCreated({ name: r.name, key: r.key });
      setName("");
      setError(null);
      keys.reload();
    } catch (err) {
      setError(errorMessage(err));
    }
  }

  async function revoke(k: ApiKey) {
    try {
      await api(`/api-keys/${k.id}`, { method: "DELETE" });
      keys.reload();
    } catch (err) {
      setError(errorMessage(err));
    }
  }

  return (
    <section class="card" aria-labelledby="keys-title">
      <h2 id="keys-title">{t("API keys")}</h2>
      <p class="muted">{t("LIMS clients use API keys; they act with the operator role.")}</p>
      {keys.error && <p class="error">{keys.error}</p>}
      {error && <p class="error" role="alert">{error}</p>}
      {created && (
        <div class="once" role="status" data-testid="new-api-key">
          <p>
            Key <strong>{created.name}</strong> — copy it now, it is shown only once:
          </p>
          <code data-testid="api-key-value" id="api-key-value">{created.key}</code>
          <CopyButton text={created.key} target="api-key-value" />
          <button type="button" class="secondary small" onClick={() => setCreated(null)}>
            {t("Done")}
          </button>
        </div>
      )}
      <table data-testid="keys-table">
        <thead>
          <tr>
            <th scope="col">{t("Name")}</th>
            <th scope="col">{t("Prefix")}</th>
            <th scope="col">{t("Role")}</th>
            <th scope="col">{t("Created")}</th>
            <th scope="col">{t("Revoked")}</th>
            <th scope="col">{t("Actions")}</th>
          </tr>
        </thead>
        <tbody>
          {(keys.data ?? []).map((k) => (
            <tr key={k.id} data-key-id={k.id}>
              <td>{k.name}</td>
              <td>
                <code>{k.prefix ?? ""}…</code>
              </td>
              <td>{statusWords(k.role ?? "operator")}</td>
              <td>{formatTime(k.created_at)}</td>
              <td>{k.revoked_at ? formatTime(k.revoked_at) : "—"}</td>
              <td>
                {!k.revoked_at && (
                  <ConfirmButton
                    label={t("Revoke")}
                    ariaLabel={t("Revoke key {name}", { name: k.name })}
                    question={t("Revoke {name}?", { name: k.name })}
                    confirmLabel={t("Confirm revoke")}
                    onConfirm={() => revoke(k)}
                  />
                )}
              </td>
            </tr>
          ))}
        </tbody>
      </table>
      <form onSubmit={create} class="row" aria-label={t("Create API key")}>
        <div class="field">
          <label for="key-name">{t("Key name")}</label>
          <input id="key-name" required value={name} onInput={(e) => setName(e.currentTarget.value)} />
        </div>
        <div class="field end">
          <button type="submit">{t("Create key")}</button>
        </div>
      </form>
    </section>
  );
}

export function AdminPage({ session }: { session: Session }) {
  return (
    <div class="page admin-page">
      <h1>{t("Admin")}</h1>
      <div class="two-col">
        <Users session={session} />
        <ApiKeys />
      </div>
      <Webhooks />
    </div>
  );
}

/** Copies `text`; where the clipboard API is missing (plain http on a lab host is not a
 * secure context) it selects the element `target` and copies the selection. */
function CopyButton({ text, target }: { text: string; target: string }) {
  const [state, setState] = useState<"idle" | "copied" | "select">("idle");
  async function copy() {
    try {
      await navigator.clipboard.writeText(text);
      setState("copied");
    } catch {
      const element = document.getElementById(target);
      if (element) window.getSelection()?.selectAllChildren(element);
      setState(document.execCommand?.("copy") ? "copied" : "select");
    }
  }
  return (
    <button type="button" class="small" onClick={copy} data-testid="copy-api-key">
      {state === "copied" ? t("Copied") : state === "select" ? t("Selected: press Ctrl+C") : t("Copy")}
    </button>
  );
}
