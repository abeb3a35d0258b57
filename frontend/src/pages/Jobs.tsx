// Jobs: submit a transport job (operator+), the live jobs list with the floors on each route,
// a job's timeline (Escape closes it), cancel with confirmation.

import { useCallback, useEffect, useMemo, useState } from "preact/hooks";
import { t } from "../i18n.ts";
import { api, apiResponse, can, download, errorMessage, type Session } from "../api.ts";
import { mergeJobs, useLive } from "../live.ts";
import { ACTIVE_JOB_STATUSES, JOB_STATUSES, type Job, type JobSummary, type Station } from "../types.ts";
import { ConfirmButton } from "../confirm.tsx";
import { ChoiceField, EmptyRow } from "../fields.tsx";
import { eventWords, floorLabel, focusLater, formatTime, phaseWords, statusWords, useApi, useEscape, useMap, useMapChanges } from "../util.ts";

type StationIndex = Map<string, Station>;


/** What a cancelled-but-still-running job is doing: with the plate on board the robot
 * first takes it back to the source (robot_agent/itms.py), then drives home. */
function cancellingWords(job: JobSummary, plateOnBoard: boolean, stations: StationIndex): string {
  return plateOnBoard
    ? t("cancelling — returning the plate to {station}", { station: stationName(stations, job.source) })
    : t("cancelling — the robot stops at a safe point and drives back to its charger");
}

function StationSelect(props: {
  id: string;
  label: string;
  value: string;
  stations: Station[];
  floorName: (n: number) => string;
  onChange: (v: string) => void;
}) {
  const floors = [...new Set(props.stations.map((s) => s.floor))].sort((a, b) => a - b);
  return (
    <div class="field">
      <label for={props.id}>{props.label}</label>
      <select id={props.id} name={props.id} required value={props.value} onChange={(e) => props.onChange(e.currentTarget.value)}>
        <option value="">{t("— choose a station —")}</option>
        {floors.map((f) => (
          <optgroup label={props.floorName(f)} key={f}>
            {props.stations
              .filter((s) => s.floor === f)
              .map((s) => (
                <option value={s.id} key={s.id}>
                  {s.name} ({s.id})
                </option>
              ))}
          </optgroup>
        ))}
      </select>
    </div>
  );
}

/** A job as the form fills it: what templates and "repeat last" remember. */
interface JobSpec {
  source: string;
  destination: string;
  priority: number;
}

// Templates and the last job live in this browser (per user): a bench's usual runs.
const TEMPLATES_KEY = "labfleet.jobTemplates";
const LAST_KEY = "labfleet.lastJob";

function stored<T>(key: string, fallback: T): T {
  try {
    return (JSON.parse(localStorage.getItem(key) ?? "null") as T) ?? fallback;
  } catch {
    return fallback;
  }
}

function SubmitJobForm({ stations, floorName }: { stations: Station[]; floorName: (n: number) => string }) {
  const [source, setSource] = useState("");
  const [destination, setDestination] = useState("");
  const [priority, setPriority] = useState(5);
  const [note, setNote] = useState("");
  const [message, setMessage] = useState<{ ok: boolean; text: string } | null>(null);
  const [busy, setBusy] = useState(false);
  const [templates, setTemplates] = useState<JobSpec[]>(() => stored(TEMPLATES_KEY, []));
  const [last, setLast] = useState<JobSpec | null>(() => stored(LAST_KEY, null));
  const usable = stations.filter((s) => s.kind !== "charger");
  const known = (spec: JobSpec) => usable.some((s) => s.id === spec.source) && usable.some((s) => s.id === spec.destination);
  const name = (id: string) => stations.find((s) => s.id === id)?.name ?? id;
  const label = (spec: JobSpec) =>
    t("{source} → {destination}, priority {priority}", { source: name(spec.source), destination: name(spec.destination), priority: spec.priority });

  async function send(spec: JobSpec) {
    setBusy(true);
    try {
      const job = await api<Job>("/jobs", {
        method: "POST",
        json: { ...spec, ...(note.trim() ? { note: note.trim() } : {}) },
        headers: { "Idempotency-Key": crypto.randomUUID?.() ?? `${Date.now()}-${Math.random()}` },
      });
      mergeJobs([job]);
      setMessage({ ok: true, text: t("Job {id} submitted.", { id: job.id }) });
      setNote("");
      localStorage.setItem(LAST_KEY, JSON.stringify(spec));
      setLast(spec);
    } catch (err) {
      setMessage({ ok: false, text: errorMessage(err) });
    } finally {
      setBusy(false);
    }
  }

  function submit(e: Event) {
    e.preventDefault();
    void send({ source, destination, priority });
  }

  function use(spec: JobSpec) {
    setSource(spec.source);
    setDestination(spec.destination);
    setPriority(spec.priority);
  }

  function keep(next: JobSpec[]) {
    localStorage.setItem(TEMPLATES_KEY, JSON.stringify(next));
    setTemplates(next);
  }

  return (
    <form class="card submit-job" onSubmit={submit} aria-labelledby="submit-title" data-testid="submit-job-form">
      <h2 id="submit-title">{t("New transport job")}</h2>
      <div class="row">
        <StationSelect id="job-source" label={t("Source")} value={source} stations={usable} floorName={floorName} onChange={setSource} />
        <StationSelect
          id="job-destination"
          label={t("Destination")}
          value={destination}
          stations={usable}
          floorName={floorName}
          onChange={setDestination}
        />
        <div class="field narrow">
          <label for="job-priority">{t("Priority")}</label>
          <input
            id="job-priority"
            type="number"
            min={0}
            max={10}
            value={priority}
            onInput={(e) => setPriority(Number(e.currentTarget.value))}
          />
        </div>
        <div class="field grow">
          <label for="job-note">{t("Note")}</label>
          <input id="job-note" value={note} maxLength={500} onInput={(e) => setNote(e.currentTarget.value)} />
        </div>
      </div>
      <div class="actions">
        <button type="submit" disabled={busy || !source || !destination}>
          {t("Submit job")}
        </button>
        <button
          type="button"
          class="secondary"
          disabled={!source || !destination}
          onClick={() => {
            const spec = { source, destination, priority };
            if (!templates.some((tpl) => label(tpl) === label(spec))) keep([...templates, spec]);
          }}
        >
          {t("Save as template")}
        </button>
        {last && known(last) && (
          <button type="button" class="secondary" disabled={busy} onClick={() => void send(last)} data-testid="repeat-last">
            {t("Repeat last: {job}", { job: label(last) })}
          </button>
        )}
        {message && (
          <span role="status" class={message.ok ? "ok" : "error"} data-testid="submit-result">
            {message.text}
          </span>
        )}
      </div>
      {templates.length > 0 && (
        <ul class="templates" aria-label={t("Job templates")} data-testid="job-templates">
          {templates.map((tpl) => (
            <li key={label(tpl)}>
              <button type="button" class="link" disabled={!known(tpl)} onClick={() => use(tpl)}>
                {label(tpl)}
              </button>{" "}
              <button
                type="button"
                class="secondary small"
                aria-label={t("Remove template {job}", { job: label(tpl) })}
                onClick={() => keep(templates.filter((x) => label(x) !== label(tpl)))}
              >
                ✕
              </button>
            </li>
          ))}
        </ul>
      )}
    </form>
  );
}

function stationName(index: StationIndex, id: string): string {
  return index.get(id)?.name ?? id;
}

/** The floors a job's route crosses, in order: source floor → destination floor. */
export function jobFloors(j: JobSummary): number[] {
  if (j.floors?.length) return j.floors;
  return [...new Set([j.source_floor, j.destination_floor].filter((f): f is number => typeof f === "number"))];
}

function routeFloors(j: JobSummary, floorName: (n: number) => string): string {
  const floors = jobFloors(j);
  if (!floors.length) return "—";
  return floors.map(floorName).join(" → ") + (floors.length > 1 ? " (elevator)" : "");
}

function JobTimeline(props: {
  jobId: number;
  stations: StationIndex;
  floorName: (n: number) => string;
  onClose: () => void;
}) {
  const { jobId, stations, onClose } = props;
  const live = useLive();
  useEscape(onClose);
  const liveJob = live.jobs[jobId];
  const { data: job, error } = useApi<Job>(`/jobs/${jobId}`, [liveJob?.updated_at, liveJob?.status, liveJob?.phase]);
  const shown = job ?? liveJob;
  return (
    <section class="card timeline" aria-labelledby="timeline-title" data-testid="job-timeline" data-job-id={jobId}>
      <div class="card-head">
        <h2 id="timeline-title">{t("Job {id}", { id: jobId })}</h2>
        <button type="button" class="secondary" onClick={onClose}>
          {t("Close")}
        </button>
      </div>
      {error && <p class="error">{error}</p>}
      {shown && (
        <dl class="facts">
          <dt>{t("Route")}</dt>
          <dd>
            {stationName(stations, shown.source)} → {stationName(stations, shown.destination)}
          </dd>
          <dt>{t("Floors")}</dt>
          <dd data-testid="timeline-floors">{routeFloors(shown, props.floorName)}</dd>
          <dt>{t("Status")}</dt>
          <dd data-testid="timeline-status">
            {statusWords(liveJob?.status ?? shown.status)}
            {(liveJob ?? shown).cancel_requested && ACTIVE_JOB_STATUSES.includes(liveJob?.status ?? shown.status)
              ? ` (${t("cancelling")})`
              : ""}
          </dd>
          <dt>{t("Robot")}</dt>
          <dd>{shown.robot_id ?? "—"}</dd>
          <dt>{t("Priority")}</dt>
          <dd>{shown.priority}</dd>
          {shown.note && (
            <>
              <dt>{t("Note")}</dt>
              <dd>{shown.note}</dd>
            </>
          )}
          {shown.reason && (
            <>
              <dt>{t("Reason")}</dt>
              <dd>{shown.reason}</dd>
            </>
          )}
          <dt>{t("Created")}</dt>
          <dd>
            {formatTime(shown.created_at)} {shown.created_by ? t("by {user}", { user: shown.created_by }) : ""}
          </dd>
          <dt>{t("Picked up")}</dt>
          <dd data-testid="job-picked-up">
            {shown.picked_up_at ? t("{time} at {station}", { time: formatTime(shown.picked_up_at), station: shown.picked_up_station ?? "—" }) : "—"}
          </dd>
          <dt>{t("Delivered")}</dt>
          <dd data-testid="job-delivered">
            {shown.delivered_at ? t("{time} at {station}", { time: formatTime(shown.delivered_at), station: shown.delivered_station ?? "—" }) : "—"}
          </dd>
          {(liveJob?.eta_pickup ?? shown.eta_pickup) && (
            <>
              <dt>{t("Expected pick-up")}</dt>
              <dd data-testid="job-eta-pickup">{formatTime(liveJob?.eta_pickup ?? shown.eta_pickup)}</dd>
            </>
          )}
          {(liveJob?.eta_delivery ?? shown.eta_delivery) && (
            <>
              <dt>{t("Expected delivery")}</dt>
              <dd data-testid="job-eta-delivery">{formatTime(liveJob?.eta_delivery ?? shown.eta_delivery)}</dd>
            </>
          )}
        </dl>
      )}
      <ol class="events" aria-label={t("Events")}>
        {(job?.events ?? []).map((ev) => (
          <li key={ev.seq} data-kind={ev.kind}>
            <time dateTime={ev.ts}>{formatTime(ev.ts)}</time> <strong>{eventWords(ev.kind)}</strong>
            {ev.phase ? ` · ${phaseWords(ev.phase)}` : ""}
            {ev.reason ? ` · ${ev.reason}` : ""}
            {typeof ev.detail === "string" && ev.detail ? <span class="muted"> · {ev.detail}</span> : null}
          </li>
        ))}
      </ol>
    </section>
  );
}

/** The jobs list's filters as the form holds them (dates are the browser's local days). */
interface JobQuery {
  status: string;
  station: string;
  robot: string;
  user: string;
  ref: string;
  from: string;
  to: string;
  q: string;
}

const NO_FILTER: JobQuery = { status: "all", station: "", robot: "", user: "", ref: "", from: "", to: "", q: "" };
export const JOBS_PAGE_SIZE = 50;

/** The query of GET /jobs (and /jobs.csv) for `f`: the server filters, so every job is
 * reachable however many there are. */
export function jobQuery(f: JobQuery): URLSearchParams {
  const p = new URLSearchParams();
  if (f.status === "active") p.set("status", ACTIVE_JOB_STATUSES.join(","));
  else if (f.status !== "all") p.set("status", f.status);
  if (f.station) p.set("station", f.station);
  if (f.robot) p.set("robot_id", f.robot);
  if (f.user.trim()) p.set("created_by", f.user.trim());
  if (f.ref.trim()) p.set("external_ref", f.ref.trim());
  if (f.from) p.set("created_after", new Date(`${f.from}T00:00:00`).toISOString());
  if (f.to) {
    const end = new Date(`${f.to}T00:00:00`);
    end.setDate(end.getDate() + 1); // the whole "to" day
    p.set("created_before", end.toISOString());
  }
  if (f.q.trim()) p.set("q", f.q.trim());
  return p;
}

function JobFilters(props: {
  value: JobQuery;
  onChange: (f: JobQuery) => void;
  stations: Station[];
  robots: string[];
}) {
  const { value, onChange } = props;
  const [search, setSearch] = useState(value.q);
  // Search as one types, but ask the server once the typing pauses.
  useEffect(() => {
    const timer = setTimeout(() => {
      if (search !== value.q) onChange({ ...value, q: search });
    }, 300);
    return () => clearTimeout(timer);
  }, [search]);
  useEffect(() => setSearch(value.q), [value.q]);
  const set = (patch: Partial<JobQuery>) => onChange({ ...value, ...patch });
  const text = (id: string, label: string, key: "user" | "ref", placeholder: string) => (
    <div class="field">
      <label for={id}>{label}</label>
      <input id={id} value={value[key]} placeholder={placeholder} onChange={(e) => set({ [key]: e.currentTarget.value })} />
    </div>
  );
  return (
    <form class="job-filters row" role="search" aria-label={t("Filter jobs")} onSubmit={(e) => e.preventDefault()} data-testid="job-filters">
      <div class="field grow">
        <label for="job-search">{t("Search")}</label>
        <input
          id="job-search"
          type="search"
          value={search}
          placeholder={t("job id, external ref or note")}
          onInput={(e) => setSearch(e.currentTarget.value)}
        />
      </div>
      <ChoiceField
        id="job-filter"
        label={t("Status")}
        value={value.status}
        options={[["all", t("all")], ["active", t("active")], ...JOB_STATUSES.map((s): [string, string] => [s, statusWords(s)])]}
        onChange={(status) => set({ status })}
      />
      <ChoiceField
        id="job-filter-station"
        label={t("Station")}
        value={value.station}
        options={[["", t("any")], ...props.stations.filter((s) => s.kind !== "charger").map((s): [string, string] => [s.id, s.name])]}
        onChange={(station) => set({ station })}
      />
      <ChoiceField
        id="job-filter-robot"
        label={t("Robot")}
        value={value.robot}
        options={[["", t("any")], ...props.robots]}
        onChange={(robot) => set({ robot })}
      />
      {text("job-filter-user", t("Submitted by"), "user", t("user name"))}
      {text("job-filter-ref", t("External ref"), "ref", t("e.g. LIMS order"))}
      <div class="field">
        <label for="job-filter-from">{t("From")}</label>
        <input id="job-filter-from" type="date" value={value.from} onChange={(e) => set({ from: e.currentTarget.value })} />
      </div>
      <div class="field">
        <label for="job-filter-to">{t("To")}</label>
        <input id="job-filter-to" type="date" value={value.to} onChange={(e) => set({ to: e.currentTarget.value })} />
      </div>
      <div class="field actions-end">
        <button type="button" class="secondary" disabled={JSON.stringify(value) === JSON.stringify(NO_FILTER)} onClick={() => onChange(NO_FILTER)}>
          {t("Clear filters")}
        </button>
      </div>
    </form>
  );
}

interface JobPage {
  jobs: Job[];
  next: string | null;
}

export function JobsPage({ session }: { session: Session }) {
  const live = useLive();
  const map = useMap(live.mapVersion);
  const stationsLoad = useApi<Station[]>("/stations", [useMapChanges(live.mapVersion)]);
  const [filter, setFilter] = useState<JobQuery>(NO_FILTER);
  // cursors[i] is the `cursor` of page i (page 0 has none): "Newer" walks back along it.
  const [cursors, setCursors] = useState<(string | null)[]>([null]);
  const [pageData, setPageData] = useState<JobPage | null>(null);
  const [listError, setListError] = useState<string | null>(null);
  const [reload, setReload] = useState(0);
  const [exporting, setExporting] = useState<string | null>(null);
  const [selected, setSelected] = useState<number | null>(null);
  const [cancelError, setCancelError] = useState<string | null>(null);
  const operator = can(session.role, "operator");
  const pageIndex = cursors.length - 1;
  const query = jobQuery(filter).toString();

  useEffect(() => {
    let current = true;
    const params = new URLSearchParams(query);
    params.set("limit", String(JOBS_PAGE_SIZE));
    const cursor = cursors[pageIndex];
    if (cursor) params.set("cursor", cursor);
    apiResponse<Job[]>(`/jobs?${params}`)
      .then(({ data, headers }) => {
        if (!current) return;
        mergeJobs(data);
        setPageData({ jobs: data, next: headers.get("X-Next-Cursor") });
        setListError(null);
      })
      .catch((e) => current && setListError(errorMessage(e)));
    return () => {
      current = false;
    };
  }, [query, cursors, reload]);

  // On the first page a job newer than its newest (just submitted) brings the page up to date.
  const newestLive = Math.max(0, ...Object.keys(live.jobs).map(Number));
  const newestShown = pageData?.jobs[0]?.id ?? 0;
  useEffect(() => {
    if (pageIndex !== 0 || !pageData || newestLive <= newestShown) return;
    const timer = setTimeout(() => setReload((n) => n + 1), 300);
    return () => clearTimeout(timer);
  }, [newestLive, newestShown, pageIndex]);

  const stations = stationsLoad.data ?? [];
  const index: StationIndex = useMemo(() => new Map(stations.map((s) => [s.id, s])), [stations]);
  const floorName = (n: number) => floorLabel(map.data?.building ?? null, n);
  const robotIds = Object.keys(live.robots).sort();

  // The page's jobs as the server listed them, each as the events stream has it now.
  const jobs: JobSummary[] = (pageData?.jobs ?? []).map((j) => {
    const now = live.jobs[j.id];
    return now && (now.updated_at ?? "") >= (j.updated_at ?? "") ? { ...j, ...now } : j;
  });

  const plateOn = (j: JobSummary) => !!j.robot_id && live.robots[j.robot_id]?.payload?.job_id === j.id;

  function changeFilter(next: JobQuery) {
    setFilter(next);
    setCursors([null]);
  }

  async function exportCsv() {
    setExporting(t("Exporting…"));
    try {
      await download(`/jobs.csv${query ? `?${query}` : ""}`, "jobs.csv");
      setExporting(null);
    } catch (e) {
      setExporting(t("Export failed: {error}", { error: errorMessage(e) }));
    }
  }

  async function cancel(id: number) {
    try {
      mergeJobs([await api<Job>(`/jobs/${id}/cancel`, { method: "POST" })]);
      setCancelError(null);
    } catch (e) {
      setCancelError(errorMessage(e));
    }
  }

  // Closing (button or Escape) gives the focus back to the job's "Show job N" button.
  const closeTimeline = useCallback(() => {
    if (selected !== null) focusLater(`button[aria-label="${t("Show job {id}", { id: selected })}"]`);
    setSelected(null);
  }, [selected]);

  const first = jobs[0]?.id;
  const last = jobs[jobs.length - 1]?.id;
  return (
    <div class="page jobs-page">
      <h1>{t("Jobs")}</h1>
      {operator && <SubmitJobForm stations={stations} floorName={floorName} />}
      {stationsLoad.error && <p class="error">Stations: {stationsLoad.error}</p>}
      <div class="split">
        <section class="card grow" aria-labelledby="jobs-title">
          <div class="card-head">
            <h2 id="jobs-title">{t("Jobs list")}</h2>
            <div class="actions">
              <button type="button" class="secondary" onClick={() => void exportCsv()} data-testid="jobs-export">
                {t("Export CSV")}
              </button>
              {exporting && (
                <span role="status" class="muted">
                  {exporting}
                </span>
              )}
            </div>
          </div>
          <JobFilters value={filter} onChange={changeFilter} stations={stations} robots={robotIds} />
          {listError && <p class="error" role="alert">Jobs: {listError}</p>}
          {cancelError && <p class="error" role="alert">{cancelError}</p>}
          <div class="table-wrap">
            <table data-testid="jobs-table">
              <thead>
                <tr>
                  <th scope="col">{t("ID")}</th>
                  <th scope="col">{t("Source → Destination")}</th>
                  <th scope="col">{t("Floors on the route")}</th>
                  <th scope="col">{t("Status")}</th>
                  <th scope="col">{t("Phase")}</th>
                  <th scope="col">{t("Robot")}</th>
                  <th scope="col">{t("Created")}</th>
                  <th scope="col">{t("Delivered")}</th>
                  {operator && <th scope="col">{t("Actions")}</th>}
                </tr>
              </thead>
              <tbody>
                {jobs.map((j) => (
                  <tr key={j.id} data-job-id={j.id} data-status={j.status} class={selected === j.id ? "selected" : ""}>
                    <td>
                      <button type="button" class="link" onClick={() => setSelected(j.id)} aria-label={t("Show job {id}", { id: j.id })}>
                        {j.id}
                      </button>
                    </td>
                    <td>
                      {stationName(index, j.source)} → {stationName(index, j.destination)}
                    </td>
                    <td
                      data-testid="job-floors"
                      data-source-floor={j.source_floor ?? ""}
                      data-destination-floor={j.destination_floor ?? ""}
                    >
                      {routeFloors(j, floorName)}
                    </td>
                    <td>
                      <span class={`status status-${j.status}`} data-testid="job-status">
                        {statusWords(j.status)}
                      </span>
                      {j.waiting_for && j.status === "queued" && (
                        <div class="warning" data-testid="job-waiting-for">
                          {t("waiting: {reason}", { reason: j.waiting_for })}
                        </div>
                      )}
                      {j.cancel_requested && ACTIVE_JOB_STATUSES.includes(j.status) && (
                        <div class="muted" data-testid="job-cancelling">
                          {cancellingWords(j, plateOn(j), index)}
                        </div>
                      )}
                    </td>
                    <td data-testid="job-phase" data-phase={j.phase ?? ""}>
                      {phaseWords(j.phase)}
                    </td>
                    <td>{j.robot_id ?? "—"}</td>
                    <td>{formatTime(j.created_at)}</td>
                    <td data-testid="job-delivered-at">
                      {j.delivered_at ? (
                        formatTime(j.delivered_at)
                      ) : j.eta_delivery ? (
                        <span class="muted" data-testid="job-eta" title={t("Expected delivery")}>
                          {t("ETA {time}", { time: formatTime(j.eta_delivery) })}
                        </span>
                      ) : (
                        "—"
                      )}
                    </td>
                    {operator && (
                      <td>
                        {ACTIVE_JOB_STATUSES.includes(j.status) && !j.cancel_requested && (
                          <ConfirmButton
                            label={t("Cancel")}
                            ariaLabel={t("Cancel job {id}", { id: j.id })}
                            question={t("Cancel job {id}?", { id: j.id })}
                            confirmLabel={t("Confirm cancel")}
                            keepLabel={t("Keep job")}
                            onConfirm={() => cancel(j.id)}
                          />
                        )}
                      </td>
                    )}
                  </tr>
                ))}
                {pageData && !jobs.length && <EmptyRow columns={8}>{query ? t("No jobs match these filters.") : t("No jobs.")}</EmptyRow>}
              </tbody>
            </table>
          </div>
          <nav class="pager actions" aria-label={t("Pages of the jobs list")}>
            <button
              type="button"
              class="secondary"
              disabled={pageIndex === 0}
              onClick={() => setCursors(cursors.slice(0, -1))}
              data-testid="jobs-newer"
            >
              {t("← Newer")}
            </button>
            <span data-testid="jobs-page" aria-live="polite">
              {t("Page {n}", { n: pageIndex + 1 })}
              {first !== undefined ? ` · ${t("jobs {first}–{last}", { first, last: last ?? first })}` : ""}
            </span>
            <button
              type="button"
              class="secondary"
              disabled={!pageData?.next}
              onClick={() => pageData?.next && setCursors([...cursors, pageData.next])}
              data-testid="jobs-older"
            >
              {t("Older →")}
            </button>
          </nav>
        </section>
        {selected !== null && (
          <JobTimeline jobId={selected} stations={index} floorName={floorName} onClose={closeTimeline} />
        )}
      </div>
    </div>
  );
}
