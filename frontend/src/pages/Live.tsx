// Live view: viser's 3D view (same origin, /live/) and the 2D plan of a floor with live robots.

import { useEffect, useState } from "preact/hooks";
import { errorMessage, type Session, wsTicket } from "../api.ts";
import { useLive } from "../live.ts";
import { Plan, PlanLegend } from "../plan.tsx";
import { useMap } from "../util.ts";

export function LivePage(_props: { session: Session }) {
  const live = useLive();
  const map = useMap(live.mapVersion);
  const [floorNo, setFloorNo] = useState<number | null>(null);
  const building = map.data?.building;
  const floor = building?.floors.find((f) => f.number === floorNo) ?? building?.floors[0];
  const robots = Object.values(live.robots);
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
      <h1>Live view</h1>
      <div class="live-grid">
        <section class="card" aria-labelledby="plan-title">
          <div class="card-head">
            <h2 id="plan-title">Floor plan</h2>
            {building && (
              <div class="field inline">
                <label for="live-floor">Floor</label>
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
          {floor && <Plan floor={floor} elevators={building!.elevators} robots={robots} />}
          <PlanLegend />
          <p class="muted" data-testid="live-robots-summary">
            {robots.filter((r) => (r.pose?.floor ?? r.floor) === floor?.number).length} robot(s) on this floor ·{" "}
            map version {map.data?.version ?? "—"}
          </p>
        </section>
        <section class="card" aria-labelledby="viser-title">
          <div class="card-head">
            <h2 id="viser-title">3D view</h2>
            <a href="/live/" target="_blank" rel="noopener">
              Open in a new tab
            </a>
          </div>
          {viewError && <p class="error">{viewError}</p>}
          {viewSrc && <iframe src={viewSrc} title="Live 3D view" class="viser" data-testid="viser-frame" />}
        </section>
      </div>
    </div>
  );
}
