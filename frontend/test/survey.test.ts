// Unit tests of the survey's display code (the solver is the server's): `npm test`.
import { test } from "node:test";
import assert from "node:assert/strict";
import { isCutOff, residualsByRow, surveyCall } from "../src/survey.ts";

test("complete rows are sent with their table row numbers; others are named", () => {
  const call = surveyCall([
    { from_id: 1, to_id: 2, dx: 1, dy: 0 },
    { from_id: 2, to_id: 3, dx: Number.NaN, dy: 0 },
    { from_id: 3, to_id: 3, dx: 1, dy: 0 },
    { from_id: 3, to_id: 4, dx: 1, dy: 0.5 },
  ]);
  assert.deepEqual(call.rows, [1, 4]);
  assert.deepEqual(call.measurements.map((m) => m.to_id), [2, 4]);
  assert.equal(call.rowProblems.get(2), "incomplete row");
  assert.match(call.rowProblems.get(3)!, /same landmark/);
});

test("the server's residuals are found by row; cut-off rows are told", () => {
  const survey = {
    origin_id: 1,
    positions: {},
    residuals: [{ from_id: 1, to_id: 2, residual_m: 0.3, outlier: true, suspect: true, row: 4, flag: "outlier" as const, message: "row 4" }],
    disconnected: [9],
    residual_limit_m: 0.05,
    sigma_m: 0,
  };
  assert.equal(residualsByRow(survey).get(4)?.residual_m, 0.3);
  assert.equal(residualsByRow(null).size, 0);
  assert.equal(isCutOff(survey, { from_id: 8, to_id: 9, dx: 1, dy: 0 }), true);
  assert.equal(isCutOff(survey, { from_id: 1, to_id: 2, dx: 1, dy: 0 }), false);
});
