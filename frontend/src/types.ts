// Shapes of the REST and websocket contract (docs/api.md) and of the map (maps/model.py).

export type Role = "viewer" | "operator" | "map_editor" | "admin";

export type RobotStatus = "unknown" | "idle" | "executing" | "charging" | "error";
export type JobStatus = "queued" | "assigned" | "running" | "completed" | "failed" | "cancelled";

export const JOB_STATUSES: JobStatus[] = ["queued", "assigned", "running", "completed", "failed", "cancelled"];
export const ACTIVE_JOB_STATUSES: JobStatus[] = ["queued", "assigned", "running"];

export interface Battery {
  name: string;
  percent: number;
  charging?: boolean;
}

export interface Pose {
  x: number;
  y: number;
  theta: number;
  floor: number;
  landmark?: number | null;
  inferred?: boolean;
}

export interface Robot {
  id: string;
  name?: string;
  ip: string | null;
  connected: boolean;
  status: RobotStatus;
  batteries: Battery[];
  floor: number | null;
  pose: Pose | null;
  current_job: number | null;
  phase?: string | null;
  map_version?: number | null;
  elevator_lease?: string | null;
  last_seen?: string | null;
  charger?: string | null;
  /** the plate on board: from which job, grasped at which station */
  payload?: { job_id?: number | null; station?: string | null } | null;
  /** the elevator car the robot stands in */
  elevator?: string | null;
}

export interface JobEvent {
  seq: number;
  kind: string;
  phase?: string | null;
  reason?: string | null;
  detail?: unknown;
  ts: string;
}

export interface Job {
  id: number;
  source: string;
  destination: string;
  source_floor?: number | null;
  destination_floor?: number | null;
  floors?: number[];
  priority: number;
  external_ref?: string | null;
  note?: string | null;
  status: JobStatus;
  robot_id: string | null;
  phase: string | null;
  map_version?: number | null;
  reason?: string | null;
  created_at: string;
  updated_at?: string;
  created_by?: string | null;
  events?: JobEvent[];
}

export interface RobotEvent extends JobEvent {
  job_id?: number;
  robot_id?: string;
}

export interface Alert {
  id: number;
  kind: string;
  message: string;
  robot_id?: string | null;
  job_id?: number | null;
  created_at: string;
  acknowledged_at?: string | null;
  acknowledged_by?: string | null;
}

export interface ElevatorState {
  id: string;
  holder: string | null;
  job_id?: number | null;
  since?: string | null;
  queue?: string[];
  /** robots that report standing in the car */
  occupants?: string[];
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
  building?: Building;
}

export interface Problem {
  element?: string;
  message: string;
  row?: number;
  column?: string;
}
