// The survey solver (paper 3.1, eq. 2): measured offsets between neighbouring landmarks ->
// landmark positions on a floor. A chain is eq. 2, X_{n+1} = X_n + dX_n, walked from the
// floor's origin landmark. Where measurements form loops the positions are the least-squares
// solution (conjugate gradients on the graph Laplacian, started from the chain solution),
// and each measurement's residual shows which one does not fit.

export interface Offset {
  from_id: number;
  to_id: number;
  dx: number;
  dy: number;
}

export interface Point {
  x: number;
  y: number;
}

export interface MeasurementResult {
  /** (X_to - X_from) - dX, metres; null when the measurement is not connected to the origin */
  rx: number | null;
  ry: number | null;
  residual: number | null;
  bad: boolean;
  problem: string | null;
}

export interface Solution {
  origin: number | null;
  positions: Map<number, Point>;
  measurements: MeasurementResult[];
  /** independent loops: measurements beyond a spanning tree */
  loops: number;
  maxResidual: number;
}

/** Residuals above this (metres) are flagged as bad measurements. */
export const RESIDUAL_LIMIT = 0.05;

function usable(m: Offset): boolean {
  return [m.from_id, m.to_id, m.dx, m.dy].every(Number.isFinite) && m.from_id !== m.to_id;
}

/**
 * Solves landmark positions from offsets.
 * @param offsets measurements of one floor
 * @param origin the floor's origin landmark (defaults to the first measurement's from_id)
 * @param originAt the origin landmark's position (the floor's start point: 0, 0)
 */
export function solveSurvey(offsets: Offset[], origin: number | null, originAt: Point = { x: 0, y: 0 }): Solution {
  const anchor = origin ?? offsets.find(usable)?.from_id ?? null;
  const positions = new Map<number, Point>();
  const results: MeasurementResult[] = offsets.map((m) => ({
    rx: null,
    ry: null,
    residual: null,
    bad: false,
    problem: usable(m) ? null : m.from_id === m.to_id ? "from and to are the same landmark" : "incomplete row",
  }));
  if (anchor === null) return { origin: null, positions, measurements: results, loops: 0, maxResidual: 0 };

  // adjacency over usable measurements
  const adj = new Map<number, { other: number; index: number; sign: 1 | -1 }[]>();
  const link = (a: number, e: { other: number; index: number; sign: 1 | -1 }) => {
    if (!adj.has(a)) adj.set(a, []);
    adj.get(a)!.push(e);
  };
  offsets.forEach((m, index) => {
    if (!usable(m)) return;
    link(m.from_id, { other: m.to_id, index, sign: 1 });
    link(m.to_id, { other: m.from_id, index, sign: -1 });
  });

  // eq. 2 along a breadth-first spanning tree from the origin
  positions.set(anchor, { ...originAt });
  const queue = [anchor];
  let treeEdges = 0;
  while (queue.length) {
    const id = queue.shift()!;
    const p = positions.get(id)!;
    for (const e of adj.get(id) ?? []) {
      if (positions.has(e.other)) continue;
      const m = offsets[e.index];
      positions.set(e.other, { x: p.x + e.sign * m.dx, y: p.y + e.sign * m.dy });
      treeEdges++;
      queue.push(e.other);
    }
  }

  const connected = offsets
    .map((_, i) => i)
    .filter((i) => usable(offsets[i]) && positions.has(offsets[i].from_id));
  const loops = connected.length - treeEdges;
  if (loops > 0) leastSquares(offsets, connected, positions, anchor);

  let maxResidual = 0;
  offsets.forEach((m, i) => {
    if (results[i].problem) return;
    const a = positions.get(m.from_id);
    const b = positions.get(m.to_id);
    if (!a || !b) {
      results[i].problem = "not connected to the origin landmark";
      return;
    }
    const rx = b.x - a.x - m.dx;
    const ry = b.y - a.y - m.dy;
    const residual = Math.hypot(rx, ry);
    maxResidual = Math.max(maxResidual, residual);
    results[i] = { rx, ry, residual, bad: residual > RESIDUAL_LIMIT, problem: null };
  });
  return { origin: anchor, positions, measurements: results, loops, maxResidual };
}

/** Least squares with the origin fixed: L p = b per axis, solved by conjugate gradients. */
function leastSquares(offsets: Offset[], edges: number[], positions: Map<number, Point>, anchor: number): void {
  const ids = [...positions.keys()].filter((id) => id !== anchor);
  const index = new Map(ids.map((id, i) => [id, i]));
  const fixed = positions.get(anchor)!;
  for (const axis of ["x", "y"] as const) {
    const d = (m: Offset) => (axis === "x" ? m.dx : m.dy);
    // A v: for each measurement (f -> t), r = v_t - v_f adds +r at t and -r at f (anchor fixed at 0)
    const apply = (v: Float64Array): Float64Array => {
      const out = new Float64Array(ids.length);
      for (const e of edges) {
        const f = index.get(offsets[e].from_id);
        const t = index.get(offsets[e].to_id);
        const r = (t === undefined ? 0 : v[t]) - (f === undefined ? 0 : v[f]);
        if (t !== undefined) out[t] += r;
        if (f !== undefined) out[f] -= r;
      }
      return out;
    };
    const b = new Float64Array(ids.length);
    for (const e of edges) {
      const m = offsets[e];
      const f = index.get(m.from_id);
      const t = index.get(m.to_id);
      const c = d(m) + (f === undefined ? fixed[axis] : 0) - (t === undefined ? fixed[axis] : 0);
      if (t !== undefined) b[t] += c;
      if (f !== undefined) b[f] -= c;
    }
    const x = Float64Array.from(ids, (id) => positions.get(id)![axis]);
    conjugateGradient(apply, b, x);
    ids.forEach((id, i) => {
      positions.get(id)![axis] = x[i];
    });
  }
}

function dot(a: Float64Array, b: Float64Array): number {
  let s = 0;
  for (let i = 0; i < a.length; i++) s += a[i] * b[i];
  return s;
}

/** Solves A x = b in place for a symmetric positive definite A given as a function. */
function conjugateGradient(apply: (v: Float64Array) => Float64Array, b: Float64Array, x: Float64Array): void {
  const ax = apply(x);
  const r = b.map((bi, i) => bi - ax[i]);
  const p = Float64Array.from(r);
  let rr = dot(r, r);
  for (let k = 0; k < 4 * x.length + 10 && rr > 1e-24; k++) {
    const ap = apply(p);
    const alpha = rr / dot(p, ap);
    for (let i = 0; i < x.length; i++) {
      x[i] += alpha * p[i];
      r[i] -= alpha * ap[i];
    }
    const next = dot(r, r);
    const beta = next / rr;
    rr = next;
    for (let i = 0; i < p.length; i++) p[i] = r[i] + beta * p[i];
  }
}
