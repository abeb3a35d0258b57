// Map editor (map_editor+): per floor, the measured offsets between landmarks (the Excel
// sheet's job, paper 3.1) with positions, residuals and flags from the server's survey solver
// (POST /map/survey, called as you type, debounced), the landmarks,
// key points, paths, stations and doors in forms, the 2D plan highlighting what is edited,
// CSV/XLSX import and export, Save (a new map version), the versions and robots' versions.

import { Fragment } from "preact";
import { msg, t } from "../i18n.ts";
import { useEffect, useMemo, useRef, useState } from "preact/hooks";
import { API, api, ApiError, errorMessage, getSession, type Session } from "../api.ts";
import { ConfirmButton } from "../confirm.tsx";
import { HiddenLabel, NumberInput } from "../fields.tsx";
import { useLive } from "../live.ts";
import { Plan, PlanLegend, type PlanKind } from "../plan.tsx";
import { isCutOff, residualsByRow, surveyCall } from "../survey.ts";
import type { Building, Floor, FloorSurvey, MapVersion, Measurement, Problem, SurveySuggestions } from "../types.ts";
import { clone, formatTime, useApi, useLeaveWarning } from "../util.ts";

type Tab = "measurements" | "landmarks" | "nodes" | "paths" | "stations" | "doors" | "floor" | "suggestions";
const TABS: { id: Tab; title: string }[] = [
  { id: "measurements", title: msg("Measurements") },
  { id: "landmarks", title: msg("Landmarks") },
  { id: "nodes", title: msg("Nodes") },
  { id: "paths", title: msg("Paths") },
  { id: "stations", title: msg("Stations") },
  { id: "doors", title: msg("Doors") },
  { id: "floor", title: msg("Floor") },
  { id: "suggestions", title: msg("Suggestions") },
];
const TAB_OF: Record<PlanKind, Tab> = {
  landmark: "landmarks",
  node: "nodes",
  path: "paths",
  station: "stations",
  door: "doors",
  elevator: "floor",
};

const round = (v: number) => Math.round(v * 10000) / 10000;
const fmt = (v: number | null | undefined, digits = 3) =>
  v === null || v === undefined || !Number.isFinite(v) ? "—" : v.toFixed(digits);

/** How long typing pauses before the survey is asked for again (ms). */
const SURVEY_DEBOUNCE_MS = 300;

/** What POST /map/survey needs of a draft floor; its JSON is also the key of the answer. */
function surveyRequest(floor: Floor) {
  const call = surveyCall(floor.measurements);
  return {
    floor: floor.number,
    measurements: call.measurements,
    rows: call.rows,
    origin_landmark: floor.origin_landmark ?? null,
    landmarks: floor.landmarks,
  };
}

/** The key of a survey: what changes the answer (not the landmarks the answer moves). */
function surveyKey(floor: Floor): string {
  const call = surveyCall(floor.measurements);
  const candidates = new Set([floor.origin_landmark, call.measurements[0]?.from_id]);
  const origins = floor.landmarks.filter((l) => candidates.has(l.id)).map((l) => [l.id, l.x, l.y]);
  return JSON.stringify([floor.number, call.measurements, call.rows, floor.origin_landmark ?? null, origins]);
}

/** The server's survey of a draft floor (the one solver: maps/survey.py). */
async function solveOnServer(floor: Floor): Promise<FloorSurvey> {
  return api<FloorSurvey>("/map/survey", { method: "POST", json: surveyRequest(floor) });
}

/** Writes solved positions into the floor's landmarks (adding landmarks named only by
 * measurements); true when anything moved. */
function applySurvey(floor: Floor, survey: FloorSurvey): boolean {
  let changed = false;
  for (const [key, [x, y]] of Object.entries(survey.positions)) {
    const id = Number(key);
    const lm = floor.landmarks.find((l) => l.id === id);
    if (!lm) {
      floor.landmarks.push({ id, x: round(x), y: round(y), orientation: 0, height: floor.landmarks[0]?.height ?? 2.4 });
      changed = true;
    } else if (lm.x !== round(x) || lm.y !== round(y)) {
      lm.x = round(x);
      lm.y = round(y);
      changed = true;
    }
  }
  return changed;
}

/** Where a problem points: maps/validation.py names elements "floor 2 / station st_prep",
 * "floor 2 / measurement 3", "elevator E1"; pydantic names them "floors.0.stations.1.node". */
interface Target {
  floor: number | null;
  floorIndex: number | null;
  kind: string | null;
  id: string | null;
  index: number | null;
}

function target(element: string | undefined): Target {
  const t: Target = { floor: null, floorIndex: null, kind: null, id: null, index: null };
  const e = element ?? "";
  const loc = e.match(/^floors\.(\d+)(?:\.(\w+)\.(\d+))?/);
  if (loc) {
    t.floorIndex = Number(loc[1]);
    if (loc[2]) {
      t.kind = loc[2].replace(/s$/, "").replace(/^measurement$/, "measurement");
      t.index = Number(loc[3]);
    }
    return t;
  }
  for (const part of e.split("/").map((x) => x.trim())) {
    const m = part.match(/^(\w+)\s+(.+)$/);
    if (!m) continue;
    if (m[1] === "floor") t.floor = Number(m[2]);
    else {
      t.kind = m[1];
      t.id = m[2];
    }
  }
  return t;
}

/** Problems that name element `id` (or the `index`th) of `kind` on `floor`. */
function problemsFor(problems: Problem[], floor: Floor, floorIndex: number, kind: string, id: string, index: number): Problem[] {
  return problems.filter((p) => {
    const t = target(p.element);
    if (t.kind !== kind) return false;
    if (t.floorIndex !== null) return t.floorIndex === floorIndex && t.index === index;
    if (t.floor !== null && t.floor !== floor.number) return false;
    return t.id === id;
  });
}

/** Problems about the floor itself ("floor 2") or an elevator ("elevator E1"). */
function floorProblems(problems: Problem[], floor: Floor, floorIndex: number): Problem[] {
  return problems.filter((p) => {
    const t = target(p.element);
    return t.kind === null && (t.floor === floor.number || t.floorIndex === floorIndex);
  });
}

function ProblemNote({ problems }: { problems: Problem[] }) {
  if (!problems.length) return null;
  return (
    <div class="problem" role="note" data-testid="element-problem">
      {problems.map((p) => p.message).join("; ")}
    </div>
  );
}

// ---------- generic entity table ----------

interface Col {
  key: string;
  label: string;
  type: "text" | "number" | "select" | "list";
  options?: string[];
  readOnly?: (row: Record<string, unknown>) => boolean;
}

function EntityTable(props: {
  kind: PlanKind;
  noun: string;
  rows: Record<string, unknown>[];
  cols: Col[];
  selected: string | null;
  problems: Problem[];
  floor: Floor;
  floorIndex: number;
  onSelect: (id: string) => void;
  onChange: (index: number, key: string, value: unknown) => void;
  onAdd: () => void;
  onDelete: (index: number) => void;
  note?: string;
}) {
  const { kind, noun } = props;
  return (
    <div>
      {props.note && <p class="muted">{props.note}</p>}
      <div class="table-wrap">
        <table class="edit-table" data-testid={`${kind}-table`}>
          <thead>
            <tr>
              {props.cols.map((c) => (
                <th scope="col" key={c.key}>
                  {t(c.label)}
                </th>
              ))}
              <th scope="col">
                <span class="sr-only">{t("Actions")}</span>
              </th>
            </tr>
          </thead>
          <tbody>
            {props.rows.map((row, i) => {
              const id = String(row.id);
              const probs = problemsFor(props.problems, props.floor, props.floorIndex, kind, id, i);
              return (
                <Fragment key={i}>
                  <tr
                    data-row={i + 1}
                    data-id={id}
                    class={`${props.selected === id ? "selected" : ""}${probs.length ? " has-problem" : ""}`}
                  >
                    {props.cols.map((c) => {
                      const fid = `${kind}-${i + 1}-${c.key}`;
                      const label = t("{column} of {noun} {n}", { column: t(c.label), noun: t(noun), n: i + 1 });
                      const v = row[c.key];
                      const ro = c.readOnly?.(row) ?? false;
                      const focus = () => props.onSelect(id);
                      return (
                        <td key={c.key}>
                          <HiddenLabel for={fid}>{label}</HiddenLabel>
                          {c.type === "number" ? (
                            <NumberInput
                              id={fid}
                              value={v as number}
                              disabled={ro}
                              onFocus={focus}
                              onChange={(n) => props.onChange(i, c.key, n)}
                            />
                          ) : c.type === "select" ? (
                            <select id={fid} value={String(v ?? "")} onFocus={focus} onChange={(e) => props.onChange(i, c.key, e.currentTarget.value)}>
                              {!c.options?.includes(String(v ?? "")) && <option value={String(v ?? "")}>{String(v ?? "")}</option>}
                              {c.options!.map((o) => (
                                <option value={o} key={o}>
                                  {o}
                                </option>
                              ))}
                            </select>
                          ) : c.type === "list" ? (
                            <input
                              id={fid}
                              value={(v as string[]).join(", ")}
                              onFocus={focus}
                              onChange={(e) =>
                                props.onChange(
                                  i,
                                  c.key,
                                  e.currentTarget.value
                                    .split(",")
                                    .map((s) => s.trim())
                                    .filter(Boolean),
                                )
                              }
                            />
                          ) : (
                            <input
                              id={fid}
                              value={String(v ?? "")}
                              onFocus={focus}
                              onInput={(e) => props.onChange(i, c.key, e.currentTarget.value)}
                            />
                          )}
                        </td>
                      );
                    })}
                    <td>
                      <button type="button" class="secondary small" aria-label={t("Delete {noun} {n}", { noun: t(noun), n: i + 1 })} onClick={() => props.onDelete(i)}>
                        {t("Delete")}
                      </button>
                    </td>
                  </tr>
                  {probs.length > 0 && (
                    <tr class="problem-row">
                      <td colSpan={props.cols.length + 1}>
                        <ProblemNote problems={probs} />
                      </td>
                    </tr>
                  )}
                </Fragment>
              );
            })}
          </tbody>
        </table>
      </div>
      <button type="button" class="secondary" onClick={props.onAdd}>
        {t("Add {noun}", { noun: t(noun) })}
      </button>
    </div>
  );
}

// ---------- measurements (eq. 2) ----------

const FLAG_WORDS: Record<"outlier" | "suspect" | "residual", string> = {
  outlier: msg("bad (left out)"),
  suspect: msg("suspect"),
  residual: msg("over the limit"),
};

function MeasurementsTable(props: {
  floor: Floor;
  survey: FloorSurvey | null;
  surveyError: string | null;
  pending: boolean;
  selectedRow: number | null;
  onSelectRow: (i: number) => void;
  update: (fn: (f: Floor) => void) => void;
  problems: Problem[];
  floorIndex: number;
}) {
  const { floor, survey, update } = props;
  const byRow = residualsByRow(survey);
  const local = surveyCall(floor.measurements).rowProblems;
  const flagged = (survey?.residuals ?? []).filter((r) => r.flag).length;
  const maxResidual = Math.max(0, ...(survey?.residuals ?? []).map((r) => r.residual_m));
  const limit = survey?.residual_limit_m ?? 0.05;
  const field = (i: number, key: "from_id" | "to_id" | "dx" | "dy", label: string) => {
    const id = `meas-${i + 1}-${key}`;
    return (
      <td>
        <HiddenLabel for={id}>{`${label}, row ${i + 1}`}</HiddenLabel>
        <NumberInput
          id={id}
          value={floor.measurements[i][key]}
          onFocus={() => props.onSelectRow(i)}
          onChange={(v) =>
            update((f) => {
              f.measurements[i][key] = v;
            })
          }
        />
      </td>
    );
  };
  return (
    <div>
      <p class="muted">
        {t("Measured offsets dX, dY (metres, floor axes) from one landmark to its neighbour. Positions follow eq. 2,")} X
        <sub>n+1</sub> = X<sub>n</sub> + dX<sub>n</sub>
        {t(
          ", from the origin landmark; the server solves loops by least squares, leaves out a measurement that does not fit and flags residuals above {limit} m.",
          { limit },
        )}
      </p>
      <p data-testid="survey-summary" role="status" aria-busy={props.pending}>
        {t("{n} measurement(s), origin {origin}, max residual {residual} m", {
          n: floor.measurements.length,
          origin: survey?.origin_id ?? "—",
          residual: survey ? fmt(maxResidual) : "—",
        })}
        {props.pending ? ` · ${t("solving…")}` : ""}
        {flagged > 0 && (
          <strong class="error">
            {" "}
            · {flagged > 1 ? t("{n} flagged measurements", { n: flagged }) : t("1 flagged measurement")}
          </strong>
        )}
        {props.surveyError && <strong class="error"> · survey: {props.surveyError}</strong>}
      </p>
      <div class="table-wrap">
        <table class="edit-table measurements-table" data-testid="measurements-table">
          <thead>
            <tr>
              <th scope="col">{t("Row")}</th>
              <th scope="col">{t("From ID")}</th>
              <th scope="col">{t("To ID")}</th>
              <th scope="col">{t("dX (m)")}</th>
              <th scope="col">{t("dY (m)")}</th>
              <th scope="col">{t("Computed To (x, y)")}</th>
              <th scope="col">{t("Residual (m)")}</th>
              <th scope="col">
                <span class="sr-only">{t("Actions")}</span>
              </th>
            </tr>
          </thead>
          <tbody>
            {floor.measurements.map((m, i) => {
              const r = byRow.get(i + 1);
              const problem = local.get(i + 1) ?? (survey && isCutOff(survey, m) ? "not connected to the origin landmark" : null);
              const to = survey?.positions[String(m.to_id)];
              const bad = !!r?.flag;
              const probs = problemsFor(props.problems, floor, props.floorIndex, "measurement", String(i + 1), i);
              return (
                <tr
                  key={i}
                  data-row={i + 1}
                  data-bad={String(bad)}
                  data-flag={r?.flag ?? ""}
                  class={`${props.selectedRow === i ? "selected" : ""}${bad ? " bad" : ""}`}
                >
                  <td>{i + 1}</td>
                  {field(i, "from_id", t("From ID"))}
                  {field(i, "to_id", t("To ID"))}
                  {field(i, "dx", "dX")}
                  {field(i, "dy", "dY")}
                  <td data-testid="computed-to" class="computed-to">
                    {to ? `${fmt(to[0])}, ${fmt(to[1])}` : "—"}
                  </td>
                  <td data-testid="residual" class={bad ? "error" : ""}>
                    {problem ? <span class="error">{problem}</span> : fmt(r?.residual_m)}
                    {r?.flag && <strong> {t(FLAG_WORDS[r.flag])}</strong>}
                    {r?.message && (
                      <div class="problem" role="note" data-testid="survey-flag">
                        {r.message}
                      </div>
                    )}
                    <ProblemNote problems={probs} />
                  </td>
                  <td>
                    <button
                      type="button"
                      class="secondary small"
                      aria-label={t("Delete measurement row {n}", { n: i + 1 })}
                      title={t("Delete this measurement")}
                      onClick={() => update((f) => void f.measurements.splice(i, 1))}
                    >
                      ✕
                    </button>
                  </td>
                </tr>
              );
            })}
          </tbody>
        </table>
      </div>
      <button
        type="button"
        class="secondary"
        onClick={() =>
          update((f) => {
            const last = f.measurements.at(-1);
            f.measurements.push({ from_id: last ? last.to_id : (f.origin_landmark ?? Number.NaN), to_id: Number.NaN, dx: Number.NaN, dy: Number.NaN });
          })
        }
      >
        {t("Add measurement")}
      </button>
      <h3>{t("Computed landmark positions")}</h3>
      <div class="table-wrap">
        <table data-testid="computed-positions">
          <thead>
            <tr>
              <th scope="col">{t("Landmark")}</th>
              <th scope="col">{t("x (m)")}</th>
              <th scope="col">{t("y (m)")}</th>
            </tr>
          </thead>
          <tbody>
            {Object.entries(survey?.positions ?? {})
              .map(([id, [x, y]]) => [Number(id), { x, y }] as const)
              .sort((a, b) => a[0] - b[0])
              .map(([id, p]) => (
                <tr key={id} data-landmark-id={id}>
                  <td>
                    {id}
                    {id === survey?.origin_id ? " (origin)" : ""}
                  </td>
                  <td data-testid="pos-x">{fmt(p.x)}</td>
                  <td data-testid="pos-y">{fmt(p.y)}</td>
                </tr>
              ))}
          </tbody>
        </table>
      </div>
    </div>
  );
}

// ---------- import / export ----------

/** One floor of POST /map/sheet (backend/schemas/survey.py SheetFloor): the survey of its rows. */
export interface SheetFloor {
  origin_id: number | null;
  positions: Record<string, [number, number]>;
  residuals: { from_id: number; to_id: number; residual_m: number; outlier: boolean; row?: number | null }[];
  disconnected?: number[];
  problems?: string[];
  measurements: (Measurement & { orientation?: number | null; row: number })[];
}

function SheetTools({ onImported }: { onImported: (floors: Record<string, SheetFloor>) => void }) {
  const [file, setFile] = useState<File | null>(null);
  const [problems, setProblems] = useState<Problem[]>([]);
  const [message, setMessage] = useState<{ ok: boolean; text: string } | null>(null);

  async function importSheet(e: Event) {
    e.preventDefault();
    if (!file) return;
    const form = new FormData();
    form.append("file", file);
    setProblems([]);
    try {
      const r = await api<{ floors: Record<string, SheetFloor> }>("/map/sheet", { method: "POST", body: form });
      const floors = r.floors ?? {};
      onImported(floors);
      const parts = Object.values(floors);
      // The server names the rows (1 = the first under the header, as the table counts).
      const warn = Object.entries(floors).flatMap(([n, f]) => (f.problems ?? []).map((m) => `${t("floor {n}", { n })}: ${m}`));
      setMessage({
        ok: !warn.length,
        text:
          t("Imported {file}: {n} floor(s).", { file: file.name, n: parts.length }) +
          " " +
          (warn.length ? `${t("Check: {problems}.", { problems: warn.join("; ") })} ` : "") +
          t("Review, then Save map to keep it."),
      });
    } catch (err) {
      setProblems(err instanceof ApiError ? err.problems : []);
      setMessage({ ok: false, text: t("Import failed: {error}. Nothing was changed.", { error: errorMessage(err) }) });
    }
  }

  async function exportSheet(format: "csv" | "xlsx") {
    try {
      const res = await fetch(`${API}/map/sheet?format=${format}`, {
        headers: { Authorization: `Bearer ${getSession()?.token ?? ""}` },
      });
      if (!res.ok) throw new Error(`HTTP ${res.status}`);
      const url = URL.createObjectURL(await res.blob());
      const a = document.createElement("a");
      a.href = url;
      a.download = `labfleet-map.${format}`;
      document.body.appendChild(a);
      a.click();
      a.remove();
      setTimeout(() => URL.revokeObjectURL(url), 10_000);
    } catch (err) {
      setMessage({ ok: false, text: t("Export failed: {error}", { error: errorMessage(err) }) });
    }
  }

  return (
    <section class="card" aria-labelledby="sheet-title">
      <h2 id="sheet-title">{t("Survey sheet")}</h2>
      <form class="row" onSubmit={importSheet}>
        <div class="field grow">
          <label for="sheet-file">{t("Sheet file (CSV or XLSX)")}</label>
          <input
            id="sheet-file"
            type="file"
            accept=".csv,.xlsx,text/csv,application/vnd.openxmlformats-officedocument.spreadsheetml.sheet"
            onChange={(e) => setFile(e.currentTarget.files?.[0] ?? null)}
          />
        </div>
        <div class="field end">
          <button type="submit" disabled={!file}>
            {t("Import")}
          </button>
        </div>
        <div class="field end">
          <button type="button" class="secondary" onClick={() => exportSheet("csv")}>
            {t("Export CSV")}
          </button>
        </div>
        <div class="field end">
          <button type="button" class="secondary" onClick={() => exportSheet("xlsx")}>
            {t("Export XLSX")}
          </button>
        </div>
      </form>
      {message && (
        <p role="status" class={message.ok ? "ok" : "error"} data-testid="import-result">
          {message.text}
        </p>
      )}
      {problems.length > 0 && (
        <ul class="problems" data-testid="import-problems">
          {problems.map((p, i) => (
            <li key={i} data-row={p.row}>
              {p.row ? t("Row {n}", { n: p.row }) : p.column ? t("Header row") : t("Sheet")}
              {p.column ? `, ${t("column {name}", { name: p.column })}` : ""}: {p.message}
            </li>
          ))}
        </ul>
      )}
    </section>
  );
}

// ---------- versions ----------

function Versions({ current, reloadKey }: { current: number | null; reloadKey: number }) {
  const live = useLive();
  const versions = useApi<MapVersion[]>("/map/versions", [reloadKey, live.mapVersion]);
  const robots = Object.values(live.robots).sort((a, b) => a.id.localeCompare(b.id));
  return (
    <div class="two-col">
      <section class="card" aria-labelledby="versions-title">
        <h2 id="versions-title">{t("Map versions")}</h2>
        {versions.error && <p class="error">{versions.error}</p>}
        <div class="table-wrap short">
          <table data-testid="versions-table">
            <thead>
              <tr>
                <th scope="col">{t("Version")}</th>
                <th scope="col">{t("Saved")}</th>
                <th scope="col">{t("By")}</th>
                <th scope="col">{t("Note")}</th>
                <th scope="col">{t("Saved past")}</th>
              </tr>
            </thead>
            <tbody>
              {(versions.data ?? [])
                .slice()
                .sort((a, b) => b.version - a.version)
                .map((v) => (
                  <tr key={v.version} data-version={v.version} class={v.version === current ? "selected" : ""}>
                    <td>{v.version}</td>
                    <td>{formatTime(v.created_at)}</td>
                    <td>{v.created_by ?? "—"}</td>
                    <td>{v.note || ""}</td>
                    <td data-testid="version-overrides">
                      {v.forced_by ? (
                        <details>
                          <summary>
                            {v.overrides?.length ?? 0} problem(s), confirmed by {v.forced_by}
                          </summary>
                          <ul>
                            {(v.overrides ?? []).map((o, k) => (
                              <li key={k}>{o}</li>
                            ))}
                          </ul>
                        </details>
                      ) : (
                        ""
                      )}
                    </td>
                  </tr>
                ))}
            </tbody>
          </table>
        </div>
      </section>
      <section class="card" aria-labelledby="robot-versions-title">
        <h2 id="robot-versions-title">{t("Robots' map versions")}</h2>
        <table data-testid="robot-map-versions">
          <thead>
            <tr>
              <th scope="col">{t("Robot")}</th>
              <th scope="col">{t("Map version")}</th>
              <th scope="col">{t("State")}</th>
            </tr>
          </thead>
          <tbody>
            {robots.map((r) => (
              <tr key={r.id} data-robot-id={r.id} data-map-version={r.map_version ?? ""}>
                <td>{r.id}</td>
                <td>{r.map_version ?? "—"}</td>
                <td>{!r.connected ? t("disconnected") : r.map_version === current ? t("up to date") : t("behind")}</td>
              </tr>
            ))}
          </tbody>
        </table>
      </section>
    </div>
  );
}

// ---------- the page ----------

/** The confirmation before a save past problems the server marks `override` (survey
 * measurements that do not fit, stretches out of landmark view): it names each one, and
 * only "Save anyway" saves (PUT /map?force=true; the version records who confirmed what). */
function SaveAnyway(props: { problems: Problem[]; onConfirm: () => void; onKeep: () => void }) {
  const confirmRef = useRef<HTMLButtonElement>(null);
  useEffect(() => confirmRef.current?.focus(), []);
  return (
    <section
      class="card warn save-anyway"
      role="alertdialog"
      aria-labelledby="save-anyway-title"
      aria-describedby="save-anyway-list"
      data-testid="save-anyway"
      onKeyDown={(e) => {
        if (e.key === "Escape") {
          e.preventDefault();
          props.onKeep();
        }
      }}
    >
      <h2 id="save-anyway-title">{t("Save the map with {n} problem(s)?", { n: props.problems.length })}</h2>
      <p>{t("Robots get a saved map at once. Check each of these; save anyway only if they are what was measured:")}</p>
      <ul id="save-anyway-list">
        {props.problems.map((p, i) => (
          <li key={i}>
            {p.element ? <code>{p.element}</code> : null} {p.message}
          </li>
        ))}
      </ul>
      <div class="row">
        <button type="button" class="danger" ref={confirmRef} onClick={props.onConfirm}>
          {t("Save anyway")}
        </button>
        <button type="button" class="secondary" onClick={props.onKeep}>
          {t("Keep editing")}
        </button>
      </div>
    </section>
  );
}

export function MapEditorPage(_props: { session: Session }) {
  const live = useLive();
  const [base, setBase] = useState<MapVersion | null>(null);
  const [draft, setDraft] = useState<Building | null>(null);
  const [loadError, setLoadError] = useState<string | null>(null);
  const [floorNo, setFloorNo] = useState<number | null>(null);
  const [tab, setTab] = useState<Tab>("measurements");
  const [selected, setSelected] = useState<{ kind: PlanKind; id: string } | null>(null);
  const [selectedRow, setSelectedRow] = useState<number | null>(null);
  const [follow, setFollow] = useState(true);
  const [note, setNote] = useState("");
  const [problems, setProblems] = useState<Problem[]>([]);
  const [saveMessage, setSaveMessage] = useState<{ ok: boolean; text: string } | null>(null);
  const [dirty, setDirty] = useState(false);
  useLeaveWarning(dirty ? t("The map has unsaved changes. Leave the editor and lose them?") : null);
  const [saving, setSaving] = useState(false);
  const [versionsKey, setVersionsKey] = useState(0);
  /** Problems the server lets a map editor save past: asked about before `force`. */
  const [overridable, setOverridable] = useState<Problem[] | null>(null);
  const [survey, setSurvey] = useState<{ key: string; result: FloorSurvey | null; error: string | null } | null>(null);

  async function load() {
    try {
      const v = await api<MapVersion>("/map");
      setBase(v);
      setDraft(clone(v.building!));
      setDirty(false);
      setProblems([]);
      setLoadError(null);
    } catch (e) {
      setLoadError(errorMessage(e));
    }
  }
  useEffect(() => {
    void load();
  }, []);

  const floor = draft?.floors.find((f) => f.number === floorNo) ?? draft?.floors[0] ?? null;
  const key = useMemo(() => (floor ? surveyKey(floor) : ""), [floor]);

  // The survey of the floor shown, from the server, once typing pauses; an answer for
  // measurements since changed is dropped. With "follow", solved positions go into the draft
  // (only after an edit: a loaded map is shown as it was saved).
  useEffect(() => {
    if (!floor) return;
    if (!floor.measurements.length) {
      setSurvey({ key, result: null, error: null });
      return;
    }
    let current = true;
    const timer = setTimeout(async () => {
      try {
        const result = await solveOnServer(floor);
        if (!current) return;
        setSurvey({ key, result, error: null });
        if (follow && dirty) {
          setDraft((d) => {
            if (!d) return d;
            const next = clone(d);
            const f = next.floors.find((x) => x.number === floor.number);
            return f && surveyKey(f) === key && applySurvey(f, result) ? next : d;
          });
        }
      } catch (e) {
        if (current) setSurvey({ key, result: null, error: errorMessage(e) });
      }
    }, SURVEY_DEBOUNCE_MS);
    return () => {
      current = false;
      clearTimeout(timer);
    };
  }, [key, follow, dirty]);
  const shown = survey?.key === key ? survey : null;

  /** Applies a change to the selected floor of a copy of the draft. */
  function update(fn: (f: Floor) => void) {
    if (!draft || !floor) return;
    const next = clone(draft);
    const f = next.floors.find((x) => x.number === floor.number)!;
    fn(f);
    setDraft(next);
    setDirty(true);
  }

  /** Puts an imported sheet into the draft: each floor's measurements (replacing the floor's
   * list, as POST /map/sheet?apply=true does), the installed orientations the sheet gives
   * for `to` landmarks, and the positions the server solved. Only map fields are copied:
   * the survey's `positions`, `residuals`, `origin_id`, `disconnected` are not part of a
   * Floor and PUT /map refuses extra fields. */
  function importFloors(floors: Record<string, SheetFloor>) {
    if (!draft) return;
    const next = clone(draft);
    for (const [key, sheet] of Object.entries(floors)) {
      const number = Number(key);
      let f = next.floors.find((x) => x.number === number);
      if (!f) {
        f = { number, name: `Floor ${number}`, elevation: 0, reference: { x: 0, y: 0 }, origin_landmark: null,
          landmarks: [], measurements: [], nodes: [], paths: [], stations: [], doors: [] };
        next.floors.push(f);
      }
      f.measurements = sheet.measurements.map(({ from_id, to_id, dx, dy }) => ({ from_id, to_id, dx, dy }));
      const height = f.landmarks[0]?.height ?? 2.4;
      for (const [id, [x, y]] of Object.entries(sheet.positions ?? {})) {
        const lm = f.landmarks.find((l) => l.id === Number(id));
        if (!lm) f.landmarks.push({ id: Number(id), x: round(x), y: round(y), orientation: 0, height });
        else if (follow) {
          lm.x = round(x);
          lm.y = round(y);
        }
      }
      for (const r of sheet.measurements) {
        const lm = f.landmarks.find((l) => l.id === r.to_id);
        if (lm && typeof r.orientation === "number") lm.orientation = r.orientation;
      }
    }
    next.floors.sort((a, b) => a.number - b.number);
    setDraft(next);
    setDirty(true);
  }

  /** The draft with every floor's positions solved now (no debounce can be pending). */
  async function solvedDraft(): Promise<Building> {
    const next = clone(draft!);
    if (follow && dirty) {
      for (const f of next.floors) {
        if (surveyCall(f.measurements).measurements.length) applySurvey(f, await solveOnServer(f));
      }
    }
    return next;
  }

  async function save(force = false) {
    if (!draft) return;
    const incomplete = draft.floors.flatMap((f) =>
      f.measurements
        .map((m, i) => ({ m, i }))
        .filter(({ m }) => ![m.from_id, m.to_id, m.dx, m.dy].every(Number.isFinite))
        .map(({ i }) => t("floor {floor} measurement row {n}", { floor: f.number, n: i + 1 })),
    );
    if (incomplete.length) {
      setSaveMessage({ ok: false, text: t("Not saved: incomplete {rows}.", { rows: incomplete.join(", ") }) });
      return;
    }
    setSaving(true);
    setOverridable(null);
    try {
      const building = await solvedDraft();
      setDraft(building);
      const v = await api<MapVersion>(force ? "/map?force=true" : "/map", { method: "PUT", json: { building, note } });
      // The server makes no version for the building it already has (it answers that one).
      const unchanged = base !== null && v.version === base.version;
      setSaveMessage({
        ok: true,
        text: unchanged
          ? t("No changes: map version {v} is still current.", { v: v.version })
          : v.forced_by
            ? t("Saved map version {v} past {n} problem(s), as you confirmed.", { v: v.version, n: v.overrides?.length ?? 0 })
            : t("Saved map version {v}.", { v: v.version }),
      });
      setProblems([]);
      setNote("");
      setBase({ ...v, building: v.building ?? draft });
      setDirty(false);
      setVersionsKey((k) => k + 1);
    } catch (e) {
      const found = e instanceof ApiError ? e.problems : [];
      setProblems(found);
      if (e instanceof ApiError && e.status === 422 && found.length && found.every((p) => p.override)) {
        // Problems a robot can run with but that may be mistakes: ask, naming each.
        setOverridable(found);
        setSaveMessage({ ok: false, text: t("Not saved yet: the map has {n} problem(s) to confirm.", { n: found.length }) });
      } else {
        setSaveMessage({ ok: false, text: t("Not saved: {error}", { error: errorMessage(e) }) });
      }
    } finally {
      setSaving(false);
    }
  }

  if (loadError) return <p class="error">{t("Map: {error}", { error: loadError })}</p>;
  if (!draft || !floor) return <p>{t("Loading map…")}</p>;

  const highlight = new Set<string>();
  if (selected) highlight.add(`${selected.kind}:${selected.id}`);
  if (tab === "measurements" && selectedRow !== null && floor.measurements[selectedRow]) {
    highlight.add(`landmark:${floor.measurements[selectedRow].from_id}`);
    highlight.add(`landmark:${floor.measurements[selectedRow].to_id}`);
  }
  const solved = new Set(Object.keys(shown?.result?.positions ?? {}).map(Number));
  const nodeIds = floor.nodes.map((n) => n.id);
  const pathIds = floor.paths.map((p) => p.id);
  const select = (kind: PlanKind) => (id: string) => setSelected({ kind, id });
  const setField =
    (list: "landmarks" | "nodes" | "paths" | "stations" | "doors") => (i: number, key: string, value: unknown) =>
      update((f) => {
        (f[list][i] as unknown as Record<string, unknown>)[key] = value;
      });
  const del = (list: "landmarks" | "nodes" | "paths" | "stations" | "doors") => (i: number) =>
    update((f) => void f[list].splice(i, 1));
  const floorIndex = draft.floors.indexOf(floor);
  const KIND_OF_TAB: Record<Tab, string | null> = {
    measurements: "measurement", landmarks: "landmark", nodes: "node", paths: "path", stations: "station", doors: "door", floor: null,
    suggestions: "suggestion", // no problem is about a suggestion
  };
  const tabProblems = (t: Tab) =>
    problems.filter((p) => {
      const at = target(p.element);
      const onFloor = at.floorIndex !== null ? at.floorIndex === floorIndex : at.floor === null || at.floor === floor.number;
      return onFloor && (KIND_OF_TAB[t] === null ? at.kind === null || at.kind === "elevator" : at.kind === KIND_OF_TAB[t]);
    }).length;
  const newerOnServer = live.mapVersion !== null && base !== null && live.mapVersion > base.version;

  return (
    <div class="page map-page">
      <div class="page-head">
        <h1>{t("Map editor")}</h1>
        <span class="muted" data-testid="map-base-version">
          {draft.name} · {t("editing version {v}", { v: base?.version ?? "—" })}
          {dirty ? ` · ${t("unsaved changes")}` : ""}
        </span>
      </div>
      {newerOnServer && (
        <p class="warn" role="status">
          {t("Version {v} was saved meanwhile.", { v: live.mapVersion ?? "—" })}{" "}
          <button type="button" class="secondary small" onClick={() => void load()}>
            {t("Load version {v}", { v: live.mapVersion ?? "—" })}
          </button>
        </p>
      )}
      <div class="toolbar">
        <div class="field inline">
          <label for="map-floor">{t("Floor")}</label>
          <select
            id="map-floor"
            value={floor.number}
            onChange={(e) => {
              setFloorNo(Number(e.currentTarget.value));
              setSelected(null);
              setSelectedRow(null);
            }}
          >
            {draft.floors.map((f) => (
              <option value={f.number} key={f.number}>
                {f.name || `Floor ${f.number}`}
              </option>
            ))}
          </select>
        </div>
        <div class="field inline">
          <input id="map-follow" type="checkbox" checked={follow} onChange={(e) => setFollow(e.currentTarget.checked)} />
          <label for="map-follow">{t("Landmark positions follow measurements")}</label>
        </div>
        <div class="field inline grow">
          <label for="map-note">{t("Version note")}</label>
          <input id="map-note" value={note} onInput={(e) => setNote(e.currentTarget.value)} />
        </div>
        <button type="button" onClick={() => void save()} disabled={saving}>
          {t("Save map")}
        </button>
        {dirty && (
          <ConfirmButton label={t("Discard changes")} question={t("Discard all unsaved changes?")} confirmLabel={t("Discard")} onConfirm={() => void load()} />
        )}
      </div>
      {saveMessage && (
        <p role="status" class={saveMessage.ok ? "ok" : "error"} data-testid="save-result">
          {saveMessage.text}
        </p>
      )}
      {overridable && (
        <SaveAnyway
          problems={overridable}
          onConfirm={() => void save(true)}
          onKeep={() => {
            setOverridable(null);
            setSaveMessage({ ok: false, text: t("Not saved: fix the problems, or save and confirm them.") });
          }}
        />
      )}
      {problems.length > 0 && (
        <ul class="problems" data-testid="save-problems" aria-label={t("Validation problems")}>
          {problems.map((p, i) => (
            <li key={i}>
              {p.element ? <code>{p.element}</code> : null} {p.message}
            </li>
          ))}
        </ul>
      )}
      <div class="editor-grid">
        <section class="card plan-card" aria-labelledby="editor-plan-title">
          <h2 id="editor-plan-title">{t("Plan of {floor}", { floor: floor.name || t("floor {n}", { n: floor.number }) })}</h2>
          <Plan
            floor={floor}
            elevators={draft.elevators}
            robots={Object.values(live.robots)}
            highlight={highlight}
            onSelect={(kind, id) => {
              setSelected({ kind, id });
              setTab(TAB_OF[kind]);
            }}
          />
          <PlanLegend />
        </section>
        <section class="card forms-card" aria-label={t("Edit floor")}>
          <div class="tabs" role="tablist" aria-label={t("What to edit")}>
            {TABS.map((tb) => (
              <button
                type="button"
                role="tab"
                key={tb.id}
                id={`tab-${tb.id}`}
                aria-selected={tab === tb.id}
                class={tab === tb.id ? "tab active" : "tab"}
                onClick={() => setTab(tb.id)}
              >
                {t(tb.title)}
                {tb.id !== "floor" && tb.id !== "suggestions" ? ` (${floor[tb.id].length})` : ""}
                {tabProblems(tb.id) > 0 && <span class="tab-problems" aria-label={t("{n} problems", { n: tabProblems(tb.id) })}> ⚠ {tabProblems(tb.id)}</span>}
              </button>
            ))}
          </div>
          <div role="tabpanel" aria-labelledby={`tab-${tab}`}>
            {tab === "measurements" && (
              <MeasurementsTable
                floor={floor}
                floorIndex={floorIndex}
                problems={problems}
                survey={shown?.result ?? null}
                surveyError={shown?.error ?? null}
                pending={!shown && floor.measurements.length > 0}
                selectedRow={selectedRow}
                onSelectRow={setSelectedRow}
                update={update}
              />
            )}
            {tab === "landmarks" && (
              <EntityTable
                kind="landmark"
                noun={msg("landmark")}
                rows={floor.landmarks as unknown as Record<string, unknown>[]}
                note={follow ? "x and y of landmarks reached by measurements are computed (Measurements tab)." : undefined}
                cols={[
                  { key: "id", label: msg("ID"), type: "number" },
                  { key: "x", label: msg("x (m)"), type: "number", readOnly: (r) => follow && solved.has(r.id as number) },
                  { key: "y", label: msg("y (m)"), type: "number", readOnly: (r) => follow && solved.has(r.id as number) },
                  { key: "orientation", label: msg("Orientation θR (°)"), type: "number" },
                  { key: "height", label: msg("Height (m)"), type: "number" },
                ]}
                selected={selected?.kind === "landmark" ? selected.id : null}
                problems={problems}
                floor={floor}
                floorIndex={floorIndex}
                onSelect={select("landmark")}
                onChange={setField("landmarks")}
                onDelete={del("landmarks")}
                onAdd={() =>
                  update((f) => {
                    const id = Math.max(0, ...draft.floors.flatMap((x) => x.landmarks.map((l) => l.id))) + 1;
                    f.landmarks.push({ id, x: 0, y: 0, orientation: 0, height: 2.4 });
                  })
                }
              />
            )}
            {tab === "nodes" && (
              <EntityTable
                kind="node"
                noun={msg("node")}
                rows={floor.nodes as unknown as Record<string, unknown>[]}
                cols={[
                  { key: "id", label: msg("ID"), type: "text" },
                  { key: "x", label: msg("x (m)"), type: "number" },
                  { key: "y", label: msg("y (m)"), type: "number" },
                  { key: "kind", label: msg("Kind"), type: "select", options: ["key", "station", "charger", "elevator_entry", "door"] },
                ]}
                selected={selected?.kind === "node" ? selected.id : null}
                problems={problems}
                floor={floor}
                floorIndex={floorIndex}
                onSelect={select("node")}
                onChange={setField("nodes")}
                onDelete={del("nodes")}
                onAdd={() => update((f) => void f.nodes.push({ id: `f${f.number}_n${f.nodes.length + 1}`, x: 0, y: 0, kind: "key" }))}
              />
            )}
            {tab === "paths" && (
              <EntityTable
                kind="path"
                noun={msg("path")}
                rows={floor.paths as unknown as Record<string, unknown>[]}
                note={t("Nodes: the path's node ids in order, separated by commas.")}
                cols={[
                  { key: "id", label: msg("ID"), type: "text" },
                  { key: "kind", label: msg("Kind"), type: "select", options: ["backbone", "subpath", "elevator"] },
                  { key: "nodes", label: msg("Nodes"), type: "list" },
                ]}
                selected={selected?.kind === "path" ? selected.id : null}
                problems={problems}
                floor={floor}
                floorIndex={floorIndex}
                onSelect={select("path")}
                onChange={setField("paths")}
                onDelete={del("paths")}
                onAdd={() =>
                  update((f) => void f.paths.push({ id: `f${f.number}_p${f.paths.length + 1}`, kind: "subpath", nodes: nodeIds.slice(0, 2) }))
                }
              />
            )}
            {tab === "stations" && (
              <EntityTable
                kind="station"
                noun={msg("station")}
                rows={floor.stations as unknown as Record<string, unknown>[]}
                cols={[
                  { key: "id", label: msg("ID"), type: "text" },
                  { key: "name", label: msg("Name"), type: "text" },
                  { key: "kind", label: msg("Kind"), type: "select", options: ["lab", "grasp", "place", "charger"] },
                  { key: "node", label: msg("Node"), type: "select", options: nodeIds },
                  { key: "heading", label: msg("Heading (°)"), type: "number" },
                ]}
                selected={selected?.kind === "station" ? selected.id : null}
                problems={problems}
                floor={floor}
                floorIndex={floorIndex}
                onSelect={select("station")}
                onChange={setField("stations")}
                onDelete={del("stations")}
                onAdd={() =>
                  update(
                    (f) =>
                      void f.stations.push({ id: `st_new_${f.stations.length + 1}`, name: "New station", kind: "lab", node: nodeIds[0] ?? "", heading: 0 }),
                  )
                }
              />
            )}
            {tab === "doors" && (
              <EntityTable
                kind="door"
                noun={msg("door")}
                rows={floor.doors as unknown as Record<string, unknown>[]}
                cols={[
                  { key: "id", label: msg("ID"), type: "text" },
                  { key: "path", label: msg("Path"), type: "select", options: pathIds },
                  { key: "a", label: msg("Node a"), type: "select", options: nodeIds },
                  { key: "b", label: msg("Node b"), type: "select", options: nodeIds },
                  { key: "controller", label: msg("Controller host:port"), type: "text" },
                ]}
                selected={selected?.kind === "door" ? selected.id : null}
                problems={problems}
                floor={floor}
                floorIndex={floorIndex}
                onSelect={select("door")}
                onChange={setField("doors")}
                onDelete={del("doors")}
                onAdd={() =>
                  update(
                    (f) =>
                      void f.doors.push({ id: `door_${f.doors.length + 1}`, path: pathIds[0] ?? "", a: nodeIds[0] ?? "", b: nodeIds[1] ?? "", controller: null }),
                  )
                }
              />
            )}
            {tab === "suggestions" && <SuggestionsPanel floor={floor} update={update} />}
            {tab === "floor" && <FloorForm floor={floor} floorIndex={floorIndex} draft={draft} update={update} problems={problems} />}
          </div>
        </section>
      </div>
      <SheetTools onImported={importFloors} />
      <Versions current={base?.version ?? null} reloadKey={versionsKey} />
    </div>
  );
}

function FloorForm(props: { floor: Floor; floorIndex: number; draft: Building; update: (fn: (f: Floor) => void) => void; problems: Problem[] }) {
  const { floor, draft, update, problems } = props;
  const elevators = draft.elevators.filter((e) => e.entries[String(floor.number)] !== undefined);
  return (
    <div class="floor-form">
      <ProblemNote problems={floorProblems(problems, floor, props.floorIndex)} />
      <div class="row">
        <div class="field">
          <label for="floor-name">{t("Name")}</label>
          <input id="floor-name" value={floor.name} onInput={(e) => update((f) => void (f.name = e.currentTarget.value))} />
        </div>
        <div class="field narrow">
          <label for="floor-elevation">{t("Elevation (m)")}</label>
          <NumberInput id="floor-elevation" value={floor.elevation} onChange={(v) => update((f) => void (f.elevation = v))} />
        </div>
        <div class="field narrow">
          <label for="floor-ref-x">{t("Reference X_rF (m)")}</label>
          <NumberInput id="floor-ref-x" value={floor.reference.x} onChange={(v) => update((f) => void (f.reference.x = v))} />
        </div>
        <div class="field narrow">
          <label for="floor-ref-y">{t("Reference Y_rF (m)")}</label>
          <NumberInput id="floor-ref-y" value={floor.reference.y} onChange={(v) => update((f) => void (f.reference.y = v))} />
        </div>
        <div class="field narrow">
          <label for="floor-origin">{t("Origin landmark")}</label>
          <NumberInput
            id="floor-origin"
            value={floor.origin_landmark ?? Number.NaN}
            onChange={(v) => update((f) => void (f.origin_landmark = Number.isFinite(v) ? v : null))}
          />
        </div>
      </div>
      <h3>{t("Elevators on this floor")}</h3>
      <ul>
        {elevators.map((e) => (
          <li key={e.id}>
            {e.name || e.id}: entry node <code>{e.entries[String(floor.number)]}</code>, cabin landmark {e.cabin_landmark}
            <ProblemNote problems={problems.filter((p) => p.element === `elevator ${e.id}`)} />
          </li>
        ))}
        {!elevators.length && <li class="muted">{t("None.")}</li>}
      </ul>
    </div>
  );
}

/** What the robots' readings suggest for this floor (GET /map/survey/suggestions, issue 21):
 * landmarks that seem to have moved, with their implied position, and offsets robots read
 * differently from the map. "Use this position" changes the draft only; a save decides. */
function SuggestionsPanel({ floor, update }: { floor: Floor; update: (fn: (f: Floor) => void) => void }) {
  const { data, error, loading, reload } = useApi<SurveySuggestions>("/map/survey/suggestions");
  const moved = (data?.moved ?? []).filter((m) => m.floor === floor.number);
  const offsets = (data?.offsets ?? []).filter((o) => o.floor === floor.number);
  const m2 = (v: number) => v.toFixed(3);
  return (
    <div data-testid="suggestions">
      <p class="muted">
        {t(
          "From the offsets robots read between pairs of landmarks while they drove (since the server started, on map version {v}). Nothing changes the map until you save it.",
          { v: data?.map_version ?? "—" },
        )}{" "}
        <button type="button" class="secondary small" onClick={reload} disabled={loading}>
          {t("Refresh")}
        </button>
      </p>
      {error && <p class="error">{error}</p>}
      <h3>{t("Landmarks that seem to have moved")}</h3>
      {moved.length ? (
        <div class="table-wrap">
          <table data-testid="moved-landmarks">
            <thead>
              <tr>
                <th scope="col">{t("Landmark")}</th>
                <th scope="col">{t("In the map (x, y)")}</th>
                <th scope="col">{t("Robots read (x, y)")}</th>
                <th scope="col">{t("Moved (m)")}</th>
                <th scope="col">{t("Readings")}</th>
                <th scope="col">{t("Robots")}</th>
                <th scope="col">
                  <span class="sr-only">{t("Actions")}</span>
                </th>
              </tr>
            </thead>
            <tbody>
              {moved.map((m) => (
                <tr key={m.landmark_id} data-landmark-id={m.landmark_id}>
                  <td>{m.landmark_id}</td>
                  <td>
                    {m2(m.map_x)}, {m2(m.map_y)}
                  </td>
                  <td>
                    {m2(m.x)}, {m2(m.y)}
                  </td>
                  <td>{m2(m.moved_m)}</td>
                  <td>{m.n}</td>
                  <td>{m.robots.join(", ")}</td>
                  <td>
                    <button
                      type="button"
                      class="small"
                      onClick={() =>
                        update((f) => {
                          const lm = f.landmarks.find((l) => l.id === m.landmark_id);
                          if (lm) {
                            lm.x = Math.round(m.x * 1000) / 1000;
                            lm.y = Math.round(m.y * 1000) / 1000;
                          }
                        })
                      }
                    >
                      {t("Use this position")}
                    </button>
                  </td>
                </tr>
              ))}
            </tbody>
          </table>
        </div>
      ) : (
        <p class="muted">{t("None: every landmark is where the readings put it.")}</p>
      )}
      <h3>{t("Offsets read differently")}</h3>
      {offsets.length ? (
        <div class="table-wrap">
          <table data-testid="offset-suggestions">
            <thead>
              <tr>
                <th scope="col">{t("From → To")}</th>
                <th scope="col">{t("Map (dX, dY)")}</th>
                <th scope="col">{t("Read (dX, dY)")}</th>
                <th scope="col">{t("SD")}</th>
                <th scope="col">{t("Readings")}</th>
                <th scope="col">{t("Robots")}</th>
              </tr>
            </thead>
            <tbody>
              {offsets.map((o) => (
                <tr key={`${o.from_id}-${o.to_id}`}>
                  <td>
                    {o.from_id} → {o.to_id}
                  </td>
                  <td>
                    {m2(o.map_dx)}, {m2(o.map_dy)}
                  </td>
                  <td>
                    {m2(o.mean_dx)}, {m2(o.mean_dy)}
                  </td>
                  <td>
                    {m2(o.sd_dx)}, {m2(o.sd_dy)}
                  </td>
                  <td>{o.n}</td>
                  <td>{o.robots.join(", ")}</td>
                </tr>
              ))}
            </tbody>
          </table>
        </div>
      ) : (
        <p class="muted">{t("None above the threshold.")}</p>
      )}
    </div>
  );
}
