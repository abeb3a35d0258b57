// The 2D floor plan (SVG) drawn from one floor of the map: backbone paths, subpaths, elevator
// paths, doors, key points, stations, elevator entries, ceiling landmarks with their installed
// orientation (theta_R) and IDs, and optionally live robot markers. Map x/y are metres in the
// floor frame (paper 3.1); SVG y grows downwards, so y is flipped.

import type { Elevator, Floor, Robot } from "./types.ts";
import { t } from "./i18n.ts";

export type PlanKind = "landmark" | "node" | "path" | "station" | "door" | "elevator";

export interface PlanProps {
  floor: Floor;
  elevators?: Elevator[];
  robots?: Robot[];
  /** "kind:id" keys to highlight, e.g. "station:st_prep" */
  highlight?: Set<string>;
  onSelect?: (kind: PlanKind, id: string) => void;
  /** positions to show for landmarks (e.g. computed by the survey solver) */
  landmarkPositions?: Map<number, { x: number; y: number }>;
  /** a job's planned route on this floor: polylines in the building frame */
  route?: [number, number][][];
  /** a robot's recent poses on this floor, building frame, oldest first */
  trail?: [number, number][];
  title?: string;
}

const PATH_STYLE: Record<string, string> = { backbone: "plan-backbone", subpath: "plan-subpath", elevator: "plan-elevator" };

export function Plan(props: PlanProps) {
  const { floor, highlight = new Set(), onSelect } = props;
  const lmPos = (id: number, x: number, y: number) => props.landmarkPositions?.get(id) ?? { x, y };
  const nodes = new Map(floor.nodes.map((n) => [n.id, n]));
  const landmarks = floor.landmarks.map((l) => ({ ...l, ...lmPos(l.id, l.x, l.y) }));
  const robots = (props.robots ?? []).filter((r) => r.pose && (r.pose.floor ?? r.floor) === floor.number);
  // robot poses are in the building frame (eqs. 6-7); subtract the floor reference
  const robotXY = (r: Robot) => ({ x: r.pose!.x - floor.reference.x, y: r.pose!.y - floor.reference.y });

  const xs = [...floor.nodes.map((n) => n.x), ...landmarks.map((l) => l.x), ...robots.map((r) => robotXY(r).x)];
  const ys = [...floor.nodes.map((n) => n.y), ...landmarks.map((l) => l.y), ...robots.map((r) => robotXY(r).y)];
  if (!xs.length) {
    xs.push(0, 10);
    ys.push(0, 10);
  }
  const minX = Math.min(...xs);
  const maxX = Math.max(...xs);
  const minY = Math.min(...ys);
  const maxY = Math.max(...ys);
  const extent = Math.max(maxX - minX, maxY - minY, 4);
  const u = extent / 60; // one drawing unit
  const pad = 6 * u;
  const viewBox = `${minX - pad} ${-maxY - pad} ${maxX - minX + 2 * pad} ${maxY - minY + 2 * pad}`;
  const hl = (kind: PlanKind, id: string | number) => (highlight.has(`${kind}:${id}`) ? " hl" : "");
  const click = (kind: PlanKind, id: string | number) =>
    onSelect ? { onClick: () => onSelect(kind, String(id)), style: { cursor: "pointer" } } : {};
  const entryNodes = new Set(
    (props.elevators ?? []).map((e) => e.entries[String(floor.number)]).filter((x): x is string => !!x),
  );

  return (
    <svg
      class="plan"
      viewBox={viewBox}
      role="img"
      aria-label={props.title ?? t("Plan of {floor}", { floor: floor.name || t("floor {n}", { n: floor.number }) })}
      data-testid="floor-plan"
      data-floor={floor.number}
      style={{ fontSize: `${1.25 * u}px` }}
    >
      <g class="plan-paths">
        {floor.paths.map((p) => {
          const pts = p.nodes
            .map((id) => nodes.get(id))
            .filter((n) => n)
            .map((n) => `${n!.x},${-n!.y}`)
            .join(" ");
          return (
            <polyline
              key={p.id}
              points={pts}
              class={`${PATH_STYLE[p.kind] ?? ""}${hl("path", p.id)}`}
              style={{ strokeWidth: (p.kind === "backbone" ? 0.8 : 0.45) * u }}
              data-path-id={p.id}
              {...click("path", p.id)}
            >
              <title>{`${p.kind} ${p.id}`}</title>
            </polyline>
          );
        })}
      </g>
      <g class="plan-doors">
        {floor.doors.map((d) => {
          const a = nodes.get(d.a);
          const b = nodes.get(d.b);
          if (!a || !b) return null;
          const mx = (a.x + b.x) / 2;
          const my = (a.y + b.y) / 2;
          return (
            <g key={d.id} class={`plan-door${hl("door", d.id)}`} data-door-id={d.id} {...click("door", d.id)}>
              <rect x={mx - 0.6 * u} y={-my - 2 * u} width={1.2 * u} height={4 * u} />
              <title>{`door ${d.id}`}</title>
            </g>
          );
        })}
      </g>
      <g class="plan-nodes">
        {floor.nodes.map((n) => (
          <circle
            key={n.id}
            cx={n.x}
            cy={-n.y}
            r={(n.kind === "key" ? 0.6 : 0.8) * u}
            class={`plan-node node-${n.kind}${hl("node", n.id)}`}
            data-node-id={n.id}
            {...click("node", n.id)}
          >
            <title>{`${n.kind} ${n.id} (${n.x}, ${n.y})`}</title>
          </circle>
        ))}
      </g>
      <g class="plan-elevators">
        {[...entryNodes].map((id) => {
          const n = nodes.get(id);
          const el = (props.elevators ?? []).find((e) => e.entries[String(floor.number)] === id)!;
          if (!n) return null;
          return (
            <g key={id} class={`plan-elevator-entry${hl("elevator", el.id)}`} data-elevator-id={el.id} {...click("elevator", el.id)}>
              <rect x={n.x - 1.8 * u} y={-n.y - 1.8 * u} width={3.6 * u} height={3.6 * u} />
              <text x={n.x} y={-n.y + 0.6 * u} text-anchor="middle" class="plan-label-inv">
                E
              </text>
              <title>{`elevator ${el.name || el.id}, entry ${id}`}</title>
            </g>
          );
        })}
      </g>
      <g class="plan-stations">
        {floor.stations.map((s) => {
          const n = nodes.get(s.node);
          if (!n) return null;
          return (
            <g key={s.id} class={`plan-station station-${s.kind}${hl("station", s.id)}`} data-station-id={s.id} {...click("station", s.id)}>
              <rect x={n.x - 1.2 * u} y={-n.y - 1.2 * u} width={2.4 * u} height={2.4 * u} />
              <text x={n.x} y={-n.y - 2 * u} text-anchor="middle" class="plan-label">
                {s.name || s.id}
              </text>
              <title>{`${s.kind} station ${s.id} at ${s.node}`}</title>
            </g>
          );
        })}
      </g>
      <g class="plan-landmarks">
        {landmarks.map((l) => {
          const t = (l.orientation * Math.PI) / 180;
          const len = 2.4 * u;
          return (
            <g key={l.id} class={`plan-landmark${hl("landmark", l.id)}`} data-landmark-id={l.id} {...click("landmark", l.id)}>
              <circle cx={l.x} cy={-l.y} r={0.9 * u} />
              <line
                x1={l.x}
                y1={-l.y}
                x2={l.x + len * Math.cos(t)}
                y2={-l.y - len * Math.sin(t)}
                style={{ strokeWidth: 0.3 * u }}
                marker-end="url(#arrow)"
              />
              <text x={l.x + 1.1 * u} y={-l.y + 2 * u} class="plan-id" style={{ fontSize: `${1.05 * u}px` }}>
                {l.id}
              </text>
              <title>{`landmark ${l.id} (${l.x.toFixed(2)}, ${l.y.toFixed(2)}) θR ${l.orientation}°`}</title>
            </g>
          );
        })}
      </g>
      {/* Building frame -> floor frame: subtract the floor reference, as for robots. */}
      {(props.route ?? []).map((line, i) => (
        <polyline
          key={`route-${i}`}
          class="plan-route"
          data-testid="plan-route"
          points={line.map(([x, y]) => `${x - floor.reference.x},${-(y - floor.reference.y)}`).join(" ")}
          style={{ strokeWidth: 1.4 * u }}
        />
      ))}
      {props.trail && props.trail.length > 1 && (
        <polyline
          class="plan-trail"
          data-testid="plan-trail"
          points={props.trail.map(([x, y]) => `${x - floor.reference.x},${-(y - floor.reference.y)}`).join(" ")}
          style={{ strokeWidth: 0.5 * u }}
        />
      )}
      <g class="plan-robots">
        {robots.map((r) => {
          const p = robotXY(r);
          const t = (r.pose!.theta * Math.PI) / 180;
          return (
            <g key={r.id} class={`plan-robot robot-${r.status}`} data-robot-id={r.id} data-x={p.x.toFixed(2)} data-y={p.y.toFixed(2)}>
              <circle cx={p.x} cy={-p.y} r={1.6 * u} />
              <line x1={p.x} y1={-p.y} x2={p.x + 2.8 * u * Math.cos(t)} y2={-p.y - 2.8 * u * Math.sin(t)} style={{ strokeWidth: 0.5 * u }} />
              <text x={p.x} y={-p.y + 3.6 * u} text-anchor="middle" class="plan-robot-label">
                {r.id}
                {r.batteries[0] ? ` ${Math.round(r.batteries[0].percent)}%` : ""}
                {r.current_job ? ` job ${r.current_job}` : ""}
              </text>
              <title>{`robot ${r.id}`}</title>
            </g>
          );
        })}
      </g>
      <defs>
        <marker id="arrow" viewBox="0 0 10 10" refX="5" refY="5" markerWidth="4" markerHeight="4" orient="auto-start-reverse">
          <path d="M 0 0 L 10 5 L 0 10 z" class="plan-arrow" />
        </marker>
      </defs>
    </svg>
  );
}

export function PlanLegend() {
  return (
    <ul class="legend" aria-label={t("Legend")}>
      <li>
        <span class="sw sw-backbone" /> backbone
      </li>
      <li>
        <span class="sw sw-subpath" /> subpath
      </li>
      <li>
        <span class="sw sw-elevator" /> elevator path
      </li>
      <li>
        <span class="sw sw-station" /> station
      </li>
      <li>
        <span class="sw sw-landmark" /> landmark (arrow: θR)
      </li>
      <li>
        <span class="sw sw-door" /> door
      </li>
      <li>
        <span class="sw sw-robot" /> robot
      </li>
    </ul>
  );
}
