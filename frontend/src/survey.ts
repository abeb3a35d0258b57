// The survey as the map editor's table shows it. The solver is the server's (maps/survey.py,
// POST /map/survey, the same one the CLI and every save use); this module only prepares the
// call (the table's complete rows with their row numbers) and says what is wrong with a row
// before any call can: an empty cell, or a landmark measured against itself.

import type { FloorSurvey, Measurement, SurveyResidual } from "./types.ts";

export interface SurveyCall {
  /** the complete rows, in table order */
  measurements: Measurement[];
  /** each one's row number in the table (1 = the first row) */
  rows: number[];
  /** row number -> why it is not sent */
  rowProblems: Map<number, string>;
}

export function surveyCall(measurements: Measurement[]): SurveyCall {
  const call: SurveyCall = { measurements: [], rows: [], rowProblems: new Map() };
  measurements.forEach((m, i) => {
    const row = i + 1;
    if (![m.from_id, m.to_id, m.dx, m.dy].every(Number.isFinite)) call.rowProblems.set(row, "incomplete row");
    else if (m.from_id === m.to_id) call.rowProblems.set(row, "from and to are the same landmark");
    else {
      call.measurements.push({ from_id: m.from_id, to_id: m.to_id, dx: m.dx, dy: m.dy });
      call.rows.push(row);
    }
  });
  return call;
}

/** The server's residual of each row, by row number. */
export function residualsByRow(survey: FloorSurvey | null): Map<number, SurveyResidual> {
  return new Map((survey?.residuals ?? []).filter((r) => r.row != null).map((r) => [r.row as number, r]));
}

/** Rows whose landmark no chain of measurements links to the origin. */
export function isCutOff(survey: FloorSurvey | null, m: Measurement): boolean {
  const cut = survey?.disconnected ?? [];
  return cut.includes(m.from_id) || cut.includes(m.to_id);
}
