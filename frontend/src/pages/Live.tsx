// Live view: viser's 3D view (same origin, /live/) and the 2D plan of a floor with live robots.

import { useEffect, useRef, useState } from "preact/hooks";
import { t } from "../i18n.ts";
import { errorMessage, type Session, wsTicket } from "../api.ts";
import { useLive } from "../live.ts";
import { Plan, PlanLegend } from "../plan.tsx";
import { ACTIVE_JOB_STATUSES, type JobRoute } from "../types.ts";
import { useApi, useMap } from "../util.ts";

const TRAIL = 120; // poses kept per robot (about a minute at 2 Hz)

export function LivePage(_props: { session: Session }) {
  const live = useLive();
  const map = useMap(live.mapVersion);
  const [floorNo, setFloorNo] = useState<number | null>(null);
  const building = map.data?.building;
  const floor = building?.floors.find((f) => f.number === floorNo) ?? building?.floors[0];
  const robots = Object.values(live.robots);

  // A job's planned route and its robot's recent trail, on the floor shown.
  const active = Object.values(live.jobs)
    .filter((j) => ACTIVE_JOB_STATUSES.includes(j.status))
    .sort((a, b) => a.id - b.id);
  const [jobId, setJobId] = useState<number | null>(null);
  const { data: route } = useApi<JobRoute>(jobId !== null ? `/jobs/${jobId}/route` : null, [live.mapVersion]);
  const trails = useRef(new Map<string, { floor: number; xy: [number, number] }[]>());
  for (const r of robots) {
    if (!r.pose) continue;
    const trail = trails.current.get(r.id) ?? [];
    const lastPose = trail.at(-1);
    if (!lastPose || lastPose.xy[0] !== r.pose.x || lastPose.xy[1] !== r.pose.y) {
      trail.push({ floor: r.pose.floor, xy: [r.pose.x, r.pose.y] });
      trails.current.set(r.id, trail.slice(-TRAIL));
    }
  }
  const job = jobId !== null ? live.jobs[jobId] : undefined;
  const routeHere = (route?.legs ?? [])
    .filter((leg) => leg.kind === "drive" && leg.floor === floor?.number)
    .map((leg) => leg.points as [number, number][]);
  const trailHere = job?.robot_id
    ? (trails.current.get(job.robot_id) ?? []).filter((p) => p.floor === floor?.number).map((p) => p.xy)
    : undefined;
  // The 3D view needs this login too: a single-use ticket, traded by the server for the
  // view's own cookie (so no token goes into the frame's URL or its later requests).
  const [viewSrc, setViewSrc] = useState<string | null>(null);
  const [viewError, setViewError] = useState<string | null>(null);
  useEffect(() => {
    wsTicket().then(
      (ticket) => setViewSrc(`/live/?ticket=${encodeURIComponent(ticket)}`),
      (e) => setViewError(errorMessage(e)),
    );
  }, []);

  return (
    <div class="page live-page">
      <h1>{t("Live view")}</h1>
      <div class="live-grid">
        <section class="card" aria-labelledby="plan-title">
          <div class="card-head">
            <h2 id="plan-title">{t("Floor plan")}</h2>
            {building && (
              <div class="field inline">
                <label for="live-floor">{t("Floor")}</label>
                <select
                  id="live-floor"
                  value={floor?.number}
                  onChange={(e) => setFloorNo(Number(e.currentTarget.value))}
                >
                  {building.floors.map((f) => (
                    <option value={f.number} key={f.number}>
                      {f.name || `Floor ${f.number}`}
                    </option>
                  ))}
                </select>
              </div>
            )}
          </div>
          {map.error && <p class="error">{map.error}</p>}
          <div class="field inline">
            <label for="live-job">{t("Route of job")}</label>
            <select
              id="live-job"
              value={jobId ?? ""}
              onChange={(e) => setJobId(e.currentTarget.value ? Number(e.currentTarget.value) : null)}
            >
              <option value="">{t("none")}</option>
              {active.map((j) => (
                <option value={j.id} key={j.id}>
                  {j.id}: {j.source} → {j.destination}
                  {j.robot_id ? ` (${j.robot_id})` : ""}
                </option>
              ))}
            </select>
          </div>
          {floor && (
            <Plan floor={floor} elevators={building!.elevators} robots={robots} route={routeHere} trail={trailHere} />
          )}
          <PlanLegend />
          <p class="muted" data-testid="live-robots-summary">
            {t("{n} robot(s) on this floor", { n: robots.filter((r) => (r.pose?.floor ?? r.floor) === floor?.number).length })} ·{" "}
            {t("map version {v}", { v: map.data?.version ?? "—" })}
          </p>
        </section>
        <section class="card" aria-labelledby="viser-title">
          <div class="card-head">
            <h2 id="viser-title">{t("3D view")}</h2>
            <a href="/live/" target="_blank" rel="noopener">
              {t("Open in a new tab")}
            </a>
          </div>
          {viewError && <p class="error">{viewError}</p>}
          {viewSrc && <iframe src={viewSrc} title={t("Live 3D view")} class="viser" data-testid="viser-frame" />}
        </section>
      </div>
    </div>
  );
}
