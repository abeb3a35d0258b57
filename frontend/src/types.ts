// Shapes of the REST and websocket contract (docs/api.md) and of the map (maps/model.py).
// The fleet's shapes come from the server's OpenAPI (docs/openapi.json, `npm run types`).

import type { components } from "./generated/api.ts";

type Schemas = components["schemas"];
export type Battery = Schemas["Battery"];
export type Pose = Schemas["Pose"];
export type Robot = Schemas["Robot"];
export type JobEvent = Schemas["JobEvent"];
export type Job = Schemas["Job"];
export type JobRoute = Schemas["JobRoute"];
export type SurveySuggestions = Schemas["SurveySuggestions"];
/** One floor's survey from POST /map/survey (maps/survey.py solves it; the editor only shows it). */
export type FloorSurvey = Schemas["FloorSurvey"];
export type SurveyResidual = Schemas["Residual"];
/** A job as the events stream carries it: without its history (GET /jobs/{id} has it). */
export type JobSummary = Schemas["JobSummary"];
export type Alert = Schemas["Alert"];
export type Webhook = Schemas["Webhook"];
export type WebhookCreated = Schemas["WebhookCreated"];
export type WebhookDelivery = Schemas["WebhookDelivery"];
export type ElevatorState = Schemas["Elevator"];
/** A frame of the events websocket: the snapshot, or a batch of changes. */
export type EventFrame = Schemas["EventFrame"];
export type FleetEvent = Schemas["EventBatch"]["events"][number];

export type Role = "viewer" | "operator" | "map_editor" | "admin";

export type RobotStatus = "unknown" | "idle" | "executing" | "charging" | "error";
export type JobStatus = "queued" | "assigned" | "running" | "completed" | "failed" | "cancelled";

export const JOB_STATUSES: JobStatus[] = ["queued", "assigned", "running", "completed", "failed", "cancelled"];
export const ACTIVE_JOB_STATUSES: JobStatus[] = ["queued", "assigned", "running"];






export interface RobotEvent extends JobEvent {
  job_id?: number;
}



export interface Station {
  id: string;
  name: string;
  floor: number;
  kind: string;
  node: string;
}

export interface User {
  username: string;
  role: Role;
  created_at?: string;
}

export interface ApiKey {
  id: number | string;
  name: string;
  prefix?: string;
  role?: string;
  created_at?: string;
  revoked_at?: string | null;
}

// --- the building map (maps/model.py) ---

export interface Landmark {
  id: number;
  x: number;
  y: number;
  orientation: number;
  height?: number;
}

export interface Measurement {
  from_id: number;
  to_id: number;
  dx: number;
  dy: number;
}

export type NodeKind = "key" | "station" | "charger" | "elevator_entry" | "door";
export type PathKind = "backbone" | "subpath" | "elevator";
export type StationKind = "lab" | "grasp" | "place" | "charger";

export interface MapNode {
  id: string;
  x: number;
  y: number;
  kind: NodeKind;
}

export interface MapPath {
  id: string;
  kind: PathKind;
  nodes: string[];
}

export interface MapStation {
  id: string;
  name: string;
  kind: StationKind;
  node: string;
  heading: number;
}

export interface Door {
  id: string;
  path: string;
  a: string;
  b: string;
  controller?: string | null;
}

export interface Floor {
  number: number;
  name: string;
  elevation: number;
  reference: { x: number; y: number };
  origin_landmark: number | null;
  landmarks: Landmark[];
  measurements: Measurement[];
  nodes: MapNode[];
  paths: MapPath[];
  stations: MapStation[];
  doors: Door[];
}

export interface Elevator {
  id: string;
  name: string;
  entries: Record<string, string>;
  cabin_landmark: number;
  [extra: string]: unknown;
}

export interface Building {
  name: string;
  floors: Floor[];
  elevators: Elevator[];
}

export interface MapVersion {
  version: number;
  created_at: string;
  created_by: string | null;
  note: string | null;
  /** who saved this version past the problems in `overrides` (force) */
  forced_by?: string | null;
  overrides?: string[];
  building?: Building;
}

export interface Problem {
  element?: string;
  message: string;
  /** a map editor may save past it (PUT /map?force=true) */
  override?: boolean;
  row?: number;
  column?: string;
}
