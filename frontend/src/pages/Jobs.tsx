// Jobs: submit a transport job (operator+), the live jobs list with the floors on each route,
// a job's timeline (Escape closes it), cancel with confirmation.

import { useCallback, useEffect, useMemo, useState } from "preact/hooks";
import { api, can, errorMessage, type Session } from "../api.ts";
import { mergeJobs, useLive } from "../live.ts";
import { ACTIVE_JOB_STATUSES, JOB_STATUSES, type Job, type JobSummary, type Station } from "../types.ts";
import { ConfirmButton } from "../confirm.tsx";
import { EmptyRow } from "../fields.tsx";
import { floorLabel, focusLater, formatTime, phaseWords, useApi, useEscape, useMap, useMapChanges } from "../util.ts";

type StationIndex = Map<string, Station>;

/** What a cancelled-but-still-running job is doing: with the plate on board the robot
 * first takes it back to the source (robot_agent/itms.py), then drives home. */
function cancellingWords(job: JobSummary, plateOnBoard: boolean, stations: StationIndex): string {
  return plateOnBoard
    ? `cancelling — returning the plate to ${stationName(stations, job.source)}`
    : "cancelling — the robot stops at a safe point and drives back to its charger";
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
        <option value="">— choose a station —</option>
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
  const label = (spec: JobSpec) => `${name(spec.source)} → ${name(spec.destination)}, priority ${spec.priority}`;

  async function send(spec: JobSpec) {
    setBusy(true);
    try {
      const job = await api<Job>("/jobs", {
        method: "POST",
        json: { ...spec, ...(note.trim() ? { note: note.trim() } : {}) },
        headers: { "Idempotency-Key": crypto.randomUUID?.() ?? `${Date.now()}-${Math.random()}` },
      });
      mergeJobs([job]);
      setMessage({ ok: true, text: `Job ${job.id} submitted.` });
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
      <h2 id="submit-title">New transport job</h2>
      <div class="row">
        <StationSelect id="job-source" label="Source" value={source} stations={usable} floorName={floorName} onChange={setSource} />
        <StationSelect
          id="job-destination"
          label="Destination"
          value={destination}
          stations={usable}
          floorName={floorName}
          onChange={setDestination}
        />
        <div class="field narrow">
          <label for="job-priority">Priority</label>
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
          <label for="job-note">Note</label>
          <input id="job-note" value={note} maxLength={500} onInput={(e) => setNote(e.currentTarget.value)} />
        </div>
      </div>
      <div class="actions">
        <button type="submit" disabled={busy || !source || !destination}>
          Submit job
        </button>
        <button
          type="button"
          class="secondary"
          disabled={!source || !destination}
          onClick={() => {
            const spec = { source, destination, priority };
            if (!templates.some((t) => label(t) === label(spec))) keep([...templates, spec]);
          }}
        >
          Save as template
        </button>
        {last && known(last) && (
          <button type="button" class="secondary" disabled={busy} onClick={() => void send(last)} data-testid="repeat-last">
            Repeat last: {label(last)}
          </button>
        )}
        {message && (
          <span role="status" class={message.ok ? "ok" : "error"} data-testid="submit-result">
            {message.text}
          </span>
        )}
      </div>
      {templates.length > 0 && (
        <ul class="templates" aria-label="Job templates" data-testid="job-templates">
          {templates.map((t) => (
            <li key={label(t)}>
              <button type="button" class="link" disabled={!known(t)} onClick={() => use(t)}>
                {label(t)}
              </button>{" "}
              <button
                type="button"
                class="secondary small"
                aria-label={`Remove template ${label(t)}`}
                onClick={() => keep(templates.filter((x) => label(x) !== label(t)))}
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
        <h2 id="timeline-title">Job {jobId}</h2>
        <button type="button" class="secondary" onClick={onClose}>
          Close
        </button>
      </div>
      {error && <p class="error">{error}</p>}
      {shown && (
        <dl class="facts">
          <dt>Route</dt>
          <dd>
            {stationName(stations, shown.source)} → {stationName(stations, shown.destination)}
          </dd>
          <dt>Floors</dt>
          <dd data-testid="timeline-floors">{routeFloors(shown, props.floorName)}</dd>
          <dt>Status</dt>
          <dd data-testid="timeline-status">
            {liveJob?.status ?? shown.status}
            {(liveJob ?? shown).cancel_requested && ACTIVE_JOB_STATUSES.includes(liveJob?.status ?? shown.status)
              ? " (cancelling)"
              : ""}
          </dd>
          <dt>Robot</dt>
          <dd>{shown.robot_id ?? "—"}</dd>
          <dt>Priority</dt>
          <dd>{shown.priority}</dd>
          {shown.note && (
            <>
              <dt>Note</dt>
              <dd>{shown.note}</dd>
            </>
          )}
          {shown.reason && (
            <>
              <dt>Reason</dt>
              <dd>{shown.reason}</dd>
            </>
          )}
          <dt>Created</dt>
          <dd>
            {formatTime(shown.created_at)} {shown.created_by ? `by ${shown.created_by}` : ""}
          </dd>
          <dt>Picked up</dt>
          <dd data-testid="job-picked-up">
            {shown.picked_up_at ? `${formatTime(shown.picked_up_at)} at ${shown.picked_up_station}` : "—"}
          </dd>
          <dt>Delivered</dt>
          <dd data-testid="job-delivered">
            {shown.delivered_at ? `${formatTime(shown.delivered_at)} at ${shown.delivered_station}` : "—"}
          </dd>
        </dl>
      )}
      <ol class="events" aria-label="Events">
        {(job?.events ?? []).map((ev) => (
          <li key={ev.seq} data-kind={ev.kind}>
            <time dateTime={ev.ts}>{formatTime(ev.ts)}</time> <strong>{ev.kind}</strong>
            {ev.phase ? ` · ${phaseWords(ev.phase)}` : ""}
            {ev.reason ? ` · ${ev.reason}` : ""}
            {typeof ev.detail === "string" && ev.detail ? <span class="muted"> · {ev.detail}</span> : null}
          </li>
        ))}
      </ol>
    </section>
  );
}

export function JobsPage({ session }: { session: Session }) {
  const live = useLive();
  const map = useMap(live.mapVersion);
  const stationsLoad = useApi<Station[]>("/stations", [useMapChanges(live.mapVersion)]);
  const [filter, setFilter] = useState<string>("all");
  const [selected, setSelected] = useState<number | null>(null);
  const [cancelError, setCancelError] = useState<string | null>(null);
  const operator = can(session.role, "operator");

  useEffect(() => {
    api<Job[]>("/jobs?limit=100")
      .then(mergeJobs)
      .catch(() => undefined);
  }, []);

  const stations = stationsLoad.data ?? [];
  const index: StationIndex = useMemo(() => new Map(stations.map((s) => [s.id, s])), [stations]);
  const floorName = (n: number) => floorLabel(map.data?.building ?? null, n);

  const jobs = Object.values(live.jobs)
    .filter((j) =>
      filter === "all" ? true : filter === "active" ? ACTIVE_JOB_STATUSES.includes(j.status) : j.status === filter,
    )
    .sort((a, b) => b.id - a.id);

  const plateOn = (j: JobSummary) => !!j.robot_id && live.robots[j.robot_id]?.payload?.job_id === j.id;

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
    if (selected !== null) focusLater(`button[aria-label="Show job ${selected}"]`);
    setSelected(null);
  }, [selected]);

  return (
    <div class="page jobs-page">
      <h1>Jobs</h1>
      {operator && <SubmitJobForm stations={stations} floorName={floorName} />}
      {stationsLoad.error && <p class="error">Stations: {stationsLoad.error}</p>}
      <div class="split">
        <section class="card grow" aria-labelledby="jobs-title">
          <div class="card-head">
            <h2 id="jobs-title">Jobs list</h2>
            <div class="field inline">
              <label for="job-filter">Status filter</label>
              <select id="job-filter" value={filter} onChange={(e) => setFilter(e.currentTarget.value)}>
                <option value="all">all</option>
                <option value="active">active</option>
                {JOB_STATUSES.map((s) => (
                  <option value={s} key={s}>
                    {s}
                  </option>
                ))}
              </select>
            </div>
          </div>
          {cancelError && <p class="error" role="alert">{cancelError}</p>}
          <div class="table-wrap">
            <table data-testid="jobs-table">
              <thead>
                <tr>
                  <th scope="col">ID</th>
                  <th scope="col">Source → Destination</th>
                  <th scope="col">Floors on the route</th>
                  <th scope="col">Status</th>
                  <th scope="col">Phase</th>
                  <th scope="col">Robot</th>
                  <th scope="col">Created</th>
                  <th scope="col">Delivered</th>
                  {operator && <th scope="col">Actions</th>}
                </tr>
              </thead>
              <tbody>
                {jobs.map((j) => (
                  <tr key={j.id} data-job-id={j.id} data-status={j.status} class={selected === j.id ? "selected" : ""}>
                    <td>
                      <button type="button" class="link" onClick={() => setSelected(j.id)} aria-label={`Show job ${j.id}`}>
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
                        {j.status}
                      </span>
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
                    <td data-testid="job-delivered-at">{j.delivered_at ? formatTime(j.delivered_at) : "—"}</td>
                    {operator && (
                      <td>
                        {ACTIVE_JOB_STATUSES.includes(j.status) && !j.cancel_requested && (
                          <ConfirmButton
                            label="Cancel"
                            ariaLabel={`Cancel job ${j.id}`}
                            question={`Cancel job ${j.id}?`}
                            confirmLabel="Confirm cancel"
                            keepLabel="Keep job"
                            onConfirm={() => cancel(j.id)}
                          />
                        )}
                      </td>
                    )}
                  </tr>
                ))}
                {!jobs.length && (
                  <EmptyRow columns={8}>No jobs.</EmptyRow>
                )}
              </tbody>
            </table>
          </div>
        </section>
        {selected !== null && (
          <JobTimeline jobId={selected} stations={index} floorName={floorName} onClose={closeTimeline} />
        )}
      </div>
    </div>
  );
}
