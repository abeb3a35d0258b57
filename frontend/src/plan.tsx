// The 2D floor plan (SVG) drawn from one floor of the map: backbone paths, subpaths, elevator
// paths, doors, key points, stations, elevator entries, ceiling landmarks with their installed
// orientation (theta_R) and IDs, and optionally live robot markers. Map x/y are metres in the
// floor frame (paper 3.1); SVG y grows downwards, so y is flipped. Every element that a
// click selects is also reached with Tab and selected with Enter or Space (a named button
// with a focus ring); robots are reached with Tab too and named with battery and job. Robot
// labels are placed so that robots side by side (neighbouring chargers) do not share one.

import type { Elevator, Floor, Robot } from "./types.ts";
import { msg, t } from "./i18n.ts";
import { statusWords } from "./util.ts";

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
// The map's kinds (maps/model.py) in words, for names and tooltips.
const PATH_KIND: Record<string, string> = { backbone: msg("backbone"), subpath: msg("subpath"), elevator: msg("elevator") };
const NODE_KIND: Record<string, string> = {
  key: msg("key"),
  station: msg("station"),
  charger: msg("charger"),
  elevator_entry: msg("elevator entry"),
  door: msg("door"),
  cabin: msg("cabin"),
};
const STATION_KIND: Record<string, string> = { lab: msg("lab"), grasp: msg("grasp"), place: msg("place"), charger: msg("charger") };

/** A label to place: anchored (middle) near the point (x, y) in SVG coordinates. */
export interface LabelItem {
  id: string;
  x: number;
  y: number;
  chars: number;
}

interface Box {
  x0: number;
  y0: number;
  x1: number;
  y1: number;
}

const overlaps = (a: Box, b: Box) => a.x0 < b.x1 && b.x0 < a.x1 && a.y0 < b.y1 && b.y0 < a.y1;

/**
 * Baseline positions (SVG coordinates, text-anchor middle) for labels of markers of radius
 * `r` at the items' points, with font size `font`: below the marker if free, else above, else
 * further down or up a line at a time, so that no label covers another label or a marker.
 * Greedy in the given order; a label with no free place takes the first one tried.
 */
export function placeLabels(items: LabelItem[], font: number, r: number): Map<string, { x: number; y: number }> {
  const markers: Box[] = items.map((it) => ({ x0: it.x - r, y0: it.y - r, x1: it.x + r, y1: it.y + r }));
  const placed: Box[] = [];
  const out = new Map<string, { x: number; y: number }>();
  const line = 1.25 * font;
  for (const it of items) {
    const half = (it.chars * 0.62 * font) / 2;
    const below = it.y + r + font;
    const above = it.y - r - 0.3 * font;
    const tries = [below, above];
    for (let k = 1; k <= 4; k++) tries.push(below + k * line, above - k * line);
    const box = (y: number): Box => ({ x0: it.x - half, y0: y - font, x1: it.x + half, y1: y + 0.3 * font });
    const free = tries.find((y) => {
      const b = box(y);
      return !placed.some((o) => overlaps(o, b)) && !markers.some((m) => overlaps(m, b));
    });
    const y = free ?? tries[0];
    placed.push(box(y));
    out.set(it.id, { x: it.x, y });
  }
  return out;
}

/** What a robot's label says: id, main battery, job. */
function robotLabel(r: Robot): string {
  const battery = r.batteries[0] ? ` ${Math.round(r.batteries[0].percent)}%` : "";
  return `${r.id}${battery}${r.current_job ? ` ${t("job {id}", { id: r.current_job })}` : ""}`;
}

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
  /** A selectable element: clicked, or reached with Tab and chosen with Enter or Space. */
  const click = (kind: PlanKind, id: string | number, name: string) =>
    onSelect
      ? {
          onClick: () => onSelect(kind, String(id)),
          onKeyDown: (e: KeyboardEvent) => {
            if (e.key !== "Enter" && e.key !== " ") return;
            e.preventDefault();
            onSelect(kind, String(id));
          },
          tabindex: 0, // lowercase: SVG attributes keep their case, and tabIndex does nothing
          role: "button" as const,
          "aria-label": name,
          style: { cursor: "pointer" },
        }
      : {};
  const entryNodes = new Set(
    (props.elevators ?? []).map((e) => e.entries[String(floor.number)]).filter((x): x is string => !!x),
  );

  return (
    <svg
      class="plan"
      viewBox={viewBox}
      role="group"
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
              {...click("path", p.id, t("{kind} path {id}", { kind: t(PATH_KIND[p.kind] ?? p.kind), id: p.id }))}
            >
              <title>{`${t(PATH_KIND[p.kind] ?? p.kind)} ${p.id}`}</title>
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
            <g key={d.id} class={`plan-door${hl("door", d.id)}`} data-door-id={d.id} {...click("door", d.id, t("door {id}", { id: d.id }))}>
              <rect x={mx - 0.6 * u} y={-my - 2 * u} width={1.2 * u} height={4 * u} />
              <title>{t("door {id}", { id: d.id })}</title>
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
            {...click("node", n.id, t("{kind} node {id}", { kind: t(NODE_KIND[n.kind] ?? n.kind), id: n.id }))}
          >
            <title>{`${t(NODE_KIND[n.kind] ?? n.kind)} ${n.id} (${n.x}, ${n.y})`}</title>
          </circle>
        ))}
      </g>
      <g class="plan-elevators">
        {[...entryNodes].map((id) => {
          const n = nodes.get(id);
          const el = (props.elevators ?? []).find((e) => e.entries[String(floor.number)] === id)!;
          if (!n) return null;
          return (
            <g key={id} class={`plan-elevator-entry${hl("elevator", el.id)}`} data-elevator-id={el.id} {...click("elevator", el.id, t("elevator {id}", { id: el.name || el.id }))}>
              <rect x={n.x - 1.8 * u} y={-n.y - 1.8 * u} width={3.6 * u} height={3.6 * u} />
              <text x={n.x} y={-n.y + 0.6 * u} text-anchor="middle" class="plan-label-inv">
                E
              </text>
              <title>{t("elevator {id}, entry {node}", { id: el.name || el.id, node: id })}</title>
            </g>
          );
        })}
      </g>
      <g class="plan-stations">
        {floor.stations.map((s) => {
          const n = nodes.get(s.node);
          if (!n) return null;
          return (
            <g key={s.id} class={`plan-station station-${s.kind}${hl("station", s.id)}`} data-station-id={s.id} {...click("station", s.id, t("station {name}", { name: s.name || s.id }))}>
              <rect x={n.x - 1.2 * u} y={-n.y - 1.2 * u} width={2.4 * u} height={2.4 * u} />
              <text x={n.x} y={-n.y - 2 * u} text-anchor="middle" class="plan-label">
                {s.name || s.id}
              </text>
              <title>{t("{kind} station {id} at {node}", { kind: t(STATION_KIND[s.kind] ?? s.kind), id: s.id, node: s.node })}</title>
            </g>
          );
        })}
      </g>
      <g class="plan-landmarks">
        {landmarks.map((l) => {
          const theta = (l.orientation * Math.PI) / 180;
          const len = 2.4 * u;
          return (
            <g key={l.id} class={`plan-landmark${hl("landmark", l.id)}`} data-landmark-id={l.id} {...click("landmark", l.id, t("landmark {id}", { id: l.id }))}>
              <circle cx={l.x} cy={-l.y} r={0.9 * u} />
              <line
                x1={l.x}
                y1={-l.y}
                x2={l.x + len * Math.cos(theta)}
                y2={-l.y - len * Math.sin(theta)}
                style={{ strokeWidth: 0.3 * u }}
                marker-end="url(#arrow)"
              />
              <text x={l.x + 1.1 * u} y={-l.y + 2 * u} class="plan-id" style={{ fontSize: `${1.05 * u}px` }}>
                {l.id}
              </text>
              <title>{`${t("landmark {id}", { id: l.id })} (${l.x.toFixed(2)}, ${l.y.toFixed(2)}) θR ${l.orientation}°`}</title>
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
        {(() => {
          const sorted = [...robots].sort((a, b) => a.id.localeCompare(b.id));
          const labels = placeLabels(
            sorted.map((r) => ({ id: r.id, x: robotXY(r).x, y: -robotXY(r).y, chars: robotLabel(r).length })),
            1.25 * u,
            1.6 * u,
          );
          return sorted.map((r) => {
            const p = robotXY(r);
            const heading = (r.pose!.theta * Math.PI) / 180;
            const at = labels.get(r.id)!;
            const label = robotLabel(r).replace(/%/, `% ${t("battery")}`);
            const name = t("robot {label}, {status}", { label, status: statusWords(r.status) });
            return (
              <g
                key={r.id}
                class={`plan-robot robot-${r.status}`}
                data-robot-id={r.id}
                data-x={p.x.toFixed(2)}
                data-y={p.y.toFixed(2)}
                tabindex={0}
                role="img"
                aria-label={name}
              >
                <circle cx={p.x} cy={-p.y} r={1.6 * u} />
                <line x1={p.x} y1={-p.y} x2={p.x + 2.8 * u * Math.cos(heading)} y2={-p.y - 2.8 * u * Math.sin(heading)} style={{ strokeWidth: 0.5 * u }} />
                <text x={at.x} y={at.y} text-anchor="middle" class="plan-robot-label" data-testid="robot-label">
                  {robotLabel(r)}
                </text>
                <title>{name}</title>
              </g>
            );
          });
        })()}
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
        <span class="sw sw-backbone" /> {t("backbone")}
      </li>
      <li>
        <span class="sw sw-subpath" /> {t("subpath")}
      </li>
      <li>
        <span class="sw sw-elevator" /> {t("elevator path")}
      </li>
      <li>
        <span class="sw sw-station" /> {t("station")}
      </li>
      <li>
        <span class="sw sw-landmark" /> {t("landmark (arrow: θR)")}
      </li>
      <li>
        <span class="sw sw-door" /> {t("door")}
      </li>
      <li>
        <span class="sw sw-robot" /> {t("robot")}
      </li>
    </ul>
  );
}
