// The LabFleet web app: session, hash routing (#/jobs, #/robots, ...), navigation, alerts.

import { render } from "preact";
import { useEffect, useState } from "preact/hooks";
import { can, getSession, logout, onSessionChange, type Session } from "./api.ts";
import { startLive, useLive } from "./live.ts";
import type { Role } from "./types.ts";
import { msg, t } from "./i18n.ts";
import { LanguageSwitch } from "./language.tsx";
import { mayLeave, statusWords } from "./util.ts";
import { AlertsBanner } from "./pages/Alerts.tsx";
import { AlertHistoryPage } from "./pages/AlertHistory.tsx";
import { LoginPage } from "./pages/Login.tsx";
import { JobsPage } from "./pages/Jobs.tsx";
import { RobotsPage } from "./pages/Robots.tsx";
import { ElevatorsPage } from "./pages/Elevators.tsx";
import { LivePage } from "./pages/Live.tsx";
import { MapEditorPage } from "./pages/MapEditor.tsx";
import { AdminPage } from "./pages/Admin.tsx";
import "./style.css";

interface Route {
  path: string;
  title: string;
  role: Role;
  page: (p: { session: Session }) => preact.JSX.Element;
}

const ROUTES: Route[] = [
  { path: "/jobs", title: msg("Jobs"), role: "viewer", page: JobsPage },
  { path: "/robots", title: msg("Robots"), role: "viewer", page: RobotsPage },
  { path: "/elevators", title: msg("Elevators"), role: "viewer", page: ElevatorsPage },
  { path: "/live", title: msg("Live view"), role: "viewer", page: LivePage },
  { path: "/alerts", title: msg("Alerts"), role: "viewer", page: AlertHistoryPage },
  { path: "/map", title: msg("Map editor"), role: "map_editor", page: MapEditorPage },
  { path: "/admin", title: msg("Admin"), role: "admin", page: AdminPage },
];

function currentPath(): string {
  const p = location.hash.replace(/^#/, "");
  return p || "/jobs";
}

export function navigate(path: string): void {
  location.hash = path;
}

function useRoute(): string {
  const [path, setPath] = useState(currentPath());
  useEffect(() => {
    let shown = currentPath();
    const on = () => {
      const next = currentPath();
      if (next === shown) return;
      if (!mayLeave()) {
        history.replaceState(null, "", `#${shown}`); // back, without another hashchange
        return;
      }
      shown = next;
      setPath(next);
    };
    window.addEventListener("hashchange", on);
    return () => window.removeEventListener("hashchange", on);
  }, []);
  return path;
}

function ConnectionBadge() {
  const { connection } = useLive();
  const text = t({ open: msg("Live"), connecting: msg("Connecting…"), closed: msg("Offline") }[connection]);
  return (
    <span class={`badge conn-${connection}`} data-testid="connection" data-state={connection} title={t("Events stream")}>
      {text}
    </span>
  );
}

function App() {
  const [session, setSession] = useState<Session | null>(getSession());
  const path = useRoute();
  useEffect(() => onSessionChange(setSession), []);

  if (!session) return <LoginPage />;

  const route = ROUTES.find((r) => path === r.path || path.startsWith(r.path + "/")) ?? ROUTES[0];
  const allowed = can(session.role, route.role);
  const Page = route.page;
  return (
    <div class="app">
      <header class="topbar">
        <a class="brand" href="#/jobs">
          LabFleet
        </a>
        <nav aria-label={t("Main")}>
          {ROUTES.filter((r) => can(session.role, r.role)).map((r) => (
            <a href={`#${r.path}`} aria-current={r === route ? "page" : undefined} data-testid={`nav-${r.path.slice(1)}`}>
              {t(r.title)}
            </a>
          ))}
        </nav>
        <div class="who">
          <LanguageSwitch />
          <ConnectionBadge />
          <span data-testid="whoami">
            {session.username} <span class="role">({statusWords(session.role)})</span>
          </span>
          <button type="button" class="secondary" onClick={() => logout()}>
            {t("Log out")}
          </button>
        </div>
      </header>
      <AlertsBanner session={session} />
      <main id="main">
        {allowed ? (
          <Page session={session} />
        ) : (
          <p role="alert">{t("Your role ({role}) may not open {page}.", { role: statusWords(session.role), page: t(route.title) })}</p>
        )}
      </main>
    </div>
  );
}

startLive();
render(<App />, document.getElementById("app")!);
