// The elevator and door panel: each car's floor, door and controller health (the server asks
// the cars' controllers, backend/fleet/elevator_watch.py), who holds its lease, who waits and
// who is inside, its last failures, the jobs waiting for it; an admin takes a car out of
// service with a reason (jobs riding it wait in the queue, saying why) and back in.

import { api, can, type Session } from "../api.ts";
import { msg, t } from "../i18n.ts";
import { mergeElevators, useLive } from "../live.ts";
import type { ElevatorState } from "../types.ts";
import { ServiceControl } from "../service.tsx";
import { formatTime, useMap } from "../util.ts";

const HEALTH_WORDS: Record<string, string> = {
  ok: msg("answers"),
  offline: msg("not answering"),
  none: msg("no controller"),
  unknown: msg("not asked yet"),
};

function CarCard({ car, name, waiting, admin }: { car: ElevatorState; name: string; waiting: number[]; admin: boolean }) {
  const path = `/elevators/${encodeURIComponent(car.id)}`;
  const take = async (reason: string) =>
    mergeElevators([await api<ElevatorState>(`${path}/out-of-service`, { method: "POST", json: { reason } })]);
  const back = async () => mergeElevators([await api<ElevatorState>(`${path}/in-service`, { method: "POST" })]);
  return (
    <section
      class="card elevator-card"
      aria-labelledby={`car-${car.id}`}
      data-testid="elevator-card"
      data-elevator-id={car.id}
      data-controller={car.controller}
    >
      <h2 id={`car-${car.id}`}>
        {t("Elevator {id}", { id: car.id })}
        {name && name !== car.id ? <span class="muted"> · {name}</span> : null}
      </h2>
      <dl class="facts">
        <dt>{t("Car at floor")}</dt>
        <dd data-testid="car-floor">{car.car_floor ?? "—"}</dd>
        <dt>{t("Door")}</dt>
        <dd data-testid="car-door">
          {car.door ?? "—"}
          {car.moving ? ` · ${t("moving")}` : ""}
        </dd>
        <dt>{t("Controller")}</dt>
        <dd data-testid="car-controller" class={car.controller === "offline" ? "error" : ""}>
          {t(HEALTH_WORDS[car.controller] ?? car.controller)}
          {car.controller_error ? ` · ${car.controller_error}` : ""}
          {car.checked_at ? <span class="muted"> · {t("asked {time}", { time: formatTime(car.checked_at) })}</span> : null}
        </dd>
        <dt>{t("Lease held by")}</dt>
        <dd data-testid="car-holder">
          {car.holder
            ? t("robot {robot}{job} since {time}", {
                robot: car.holder,
                job: car.job_id != null ? ` · ${t("job {id}", { id: car.job_id })}` : "",
                time: formatTime(car.since),
              })
            : t("free")}
        </dd>
        <dt>{t("Waiting for it")}</dt>
        <dd data-testid="car-queue">{car.queue.length ? car.queue.map((r) => t("robot {id}", { id: r })).join(", ") : t("nobody")}</dd>
        <dt>{t("Inside")}</dt>
        <dd>{car.occupants.length ? car.occupants.map((r) => t("robot {id}", { id: r })).join(", ") : t("nobody")}</dd>
        <dt>{t("Jobs held back")}</dt>
        <dd data-testid="car-held-jobs">{waiting.length ? waiting.map((id) => t("job {id}", { id })).join(", ") : t("none")}</dd>
      </dl>
      <ServiceControl id={`elevator-${car.id}`} subject={t("elevator {id}", { id: car.id })} state={car} allowed={admin} onTake={take} onBack={back} />
      <h3>{t("Last failures")}</h3>
      <ol class="events" aria-label={t("Last failures of {id}", { id: car.id })} data-testid="car-failures">
        {car.failures.map((f, i) => (
          <li key={`${f.ts}-${i}`}>
            <time dateTime={f.ts}>{formatTime(f.ts)}</time> {f.job_id != null ? `${t("job {id}", { id: f.job_id })} · ` : ""}
            {f.detail}
          </li>
        ))}
        {!car.failures.length && <li class="muted">{t("None.")}</li>}
      </ol>
    </section>
  );
}

export function ElevatorsPage({ session }: { session: Session }) {
  const live = useLive();
  const map = useMap(live.mapVersion);
  const names = new Map((map.data?.building?.elevators ?? []).map((e) => [e.id, e.name]));
  const cars = Object.values(live.elevators).sort((a, b) => a.id.localeCompare(b.id));
  const held = (id: string) =>
    Object.values(live.jobs)
      .filter((j) => j.status === "queued" && j.waiting_for?.startsWith(`elevator ${id} `))
      .map((j) => j.id)
      .sort((a, b) => a - b);
  return (
    <div class="page elevators-page">
      <h1>{t("Elevators")}</h1>
      <div class="two-col">
        {cars.map((car) => (
          <CarCard key={car.id} car={car} name={names.get(car.id) ?? ""} waiting={held(car.id)} admin={can(session.role, "admin")} />
        ))}
      </div>
      {!cars.length && <p class="muted">{t("No elevators in the map.")}</p>}
    </div>
  );
}
