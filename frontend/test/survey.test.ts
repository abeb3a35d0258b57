// Unit tests of the survey solver (eq. 2 chains and least-squares loops): `npm test`.
import { test } from "node:test";
import assert from "node:assert/strict";
import { RESIDUAL_LIMIT, solveSurvey } from "../src/survey.ts";

const near = (a: number, b: number, eps = 1e-9) => assert.ok(Math.abs(a - b) < eps, `${a} != ${b}`);

test("a chain is eq. 2: X_{n+1} = X_n + dX_n from the origin", () => {
  const s = solveSurvey(
    [
      { from_id: 1, to_id: 2, dx: 2, dy: 0 },
      { from_id: 2, to_id: 3, dx: 2, dy: 0.5 },
      { from_id: 4, to_id: 3, dx: -1, dy: 0 }, // measured backwards
    ],
    1,
  );
  assert.equal(s.loops, 0);
  near(s.positions.get(2)!.x, 2);
  near(s.positions.get(3)!.x, 4);
  near(s.positions.get(3)!.y, 0.5);
  near(s.positions.get(4)!.x, 5);
  assert.ok(s.measurements.every((m) => m.residual !== null && m.residual < 1e-12));
});

test("the origin may sit anywhere (its stored position)", () => {
  const s = solveSurvey([{ from_id: 7, to_id: 8, dx: 1, dy: 1 }], 7, { x: 10, y: -2 });
  near(s.positions.get(8)!.x, 11);
  near(s.positions.get(8)!.y, -1);
});

test("a consistent loop has zero residuals", () => {
  const s = solveSurvey(
    [
      { from_id: 1, to_id: 2, dx: 2, dy: 0 },
      { from_id: 2, to_id: 3, dx: 0, dy: 2 },
      { from_id: 3, to_id: 4, dx: -2, dy: 0 },
      { from_id: 4, to_id: 1, dx: 0, dy: -2 },
    ],
    1,
  );
  assert.equal(s.loops, 1);
  near(s.positions.get(3)!.x, 2);
  near(s.positions.get(3)!.y, 2);
  assert.ok(s.maxResidual < 1e-9);
});

test("a bad measurement in a loop is spread by least squares and flagged", () => {
  const s = solveSurvey(
    [
      { from_id: 1, to_id: 2, dx: 2, dy: 0 },
      { from_id: 2, to_id: 3, dx: 0, dy: 2 },
      { from_id: 3, to_id: 1, dx: -2.4, dy: -2 }, // 0.4 m off
    ],
    1,
  );
  // a triangle shares the misclosure equally: 0.4 / 3 on each measurement
  for (const m of s.measurements) near(m.residual!, 0.4 / 3, 1e-6);
  assert.ok(s.measurements.every((m) => m.bad));
  near(s.positions.get(2)!.x, 2 + 0.4 / 3, 1e-6);
});

test("an extra measurement locates the bad one: it gets the largest residual", () => {
  // a grid of two squares with a diagonal-free ladder; one rung is wrong by 0.3 m
  const good = [
    { from_id: 1, to_id: 2, dx: 2, dy: 0 },
    { from_id: 2, to_id: 3, dx: 2, dy: 0 },
    { from_id: 4, to_id: 5, dx: 2, dy: 0 },
    { from_id: 5, to_id: 6, dx: 2, dy: 0 },
    { from_id: 1, to_id: 4, dx: 0, dy: 2 },
    { from_id: 3, to_id: 6, dx: 0, dy: 2 },
  ];
  const s = solveSurvey([...good, { from_id: 2, to_id: 5, dx: 0.3, dy: 2 }], 1);
  const worst = s.measurements.reduce((w, m, i) => (m.residual! > s.measurements[w].residual! ? i : w), 0);
  assert.equal(worst, 6);
  assert.ok(s.measurements[6].bad);
  assert.ok(s.maxResidual > RESIDUAL_LIMIT);
});

test("rows that do not connect to the origin or are incomplete are reported", () => {
  const s = solveSurvey(
    [
      { from_id: 1, to_id: 2, dx: 1, dy: 0 },
      { from_id: 8, to_id: 9, dx: 1, dy: 0 },
      { from_id: 3, to_id: 3, dx: 1, dy: 0 },
      { from_id: 2, to_id: 4, dx: Number.NaN, dy: 0 },
    ],
    1,
  );
  assert.equal(s.measurements[1].problem, "not connected to the origin landmark");
  assert.match(s.measurements[2].problem!, /same landmark/);
  assert.equal(s.measurements[3].problem, "incomplete row");
  assert.equal(s.positions.has(9), false);
});

test("no origin given: the first measurement's from landmark is the origin", () => {
  const s = solveSurvey([{ from_id: 5, to_id: 6, dx: 0, dy: 3 }], null);
  assert.equal(s.origin, 5);
  near(s.positions.get(6)!.y, 3);
});

test("a long chain with loops solves quickly", () => {
  const offsets = [];
  for (let i = 0; i < 500; i++) offsets.push({ from_id: i, to_id: i + 1, dx: 2, dy: 0 });
  for (let i = 0; i < 500; i += 10) offsets.push({ from_id: i, to_id: i + 10, dx: 20, dy: 0 });
  const t0 = Date.now();
  const s = solveSurvey(offsets, 0);
  assert.ok(Date.now() - t0 < 1000);
  near(s.positions.get(500)!.x, 1000, 1e-6);
  assert.equal(s.loops, 50);
});
