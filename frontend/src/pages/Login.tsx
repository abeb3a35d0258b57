// Login: username + password -> POST /auth/token; the token is kept in sessionStorage.

import { useState } from "preact/hooks";
import { errorMessage, login } from "../api.ts";
import { t } from "../i18n.ts";
import { LanguageSwitch } from "../language.tsx";

export function LoginPage() {
  const [username, setUsername] = useState("");
  const [password, setPassword] = useState("");
  const [error, setError] = useState<string | null>(null);
  const [busy, setBusy] = useState(false);

  async function submit(e: Event) {
    e.preventDefault();
    setBusy(true);
    setError(null);
    try {
      await login(username.trim(), password);
    } catch (err) {
      setError(errorMessage(err));
    } finally {
      setBusy(false);
    }
  }

  return (
    <main class="login" id="main">
      <form class="card" onSubmit={submit} aria-labelledby="login-title" data-testid="login-form">
        <h1 id="login-title">LabFleet</h1>
        <p class="muted">{t("Fleet manager for lab transport robots")}</p>
        <label for="login-username">{t("Username")}</label>
        <input
          id="login-username"
          name="username"
          autoComplete="username"
          required
          value={username}
          onInput={(e) => setUsername(e.currentTarget.value)}
        />
        <label for="login-password">{t("Password")}</label>
        <input
          id="login-password"
          name="password"
          type="password"
          autoComplete="current-password"
          required
          value={password}
          onInput={(e) => setPassword(e.currentTarget.value)}
        />
        {error && (
          <p role="alert" class="error" data-testid="login-error">
            {error}
          </p>
        )}
        <button type="submit" disabled={busy}>
          {t("Log in")}
        </button>
        <LanguageSwitch />
      </form>
    </main>
  );
}
