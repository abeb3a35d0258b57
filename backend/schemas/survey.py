"""Survey previews and measurement sheets (paper 3.1: offsets between neighbouring landmarks)."""

from __future__ import annotations

from typing import Literal

from pydantic import BaseModel, Field

from maps.model import Int, Landmark, Measurement


class SurveyRequest(BaseModel):
    """Measured offsets of one floor, to solve without saving (the map editor, as you type)."""

    floor: Int
    measurements: list[Measurement] = Field(max_length=20_000)
    origin_id: Int | None = Field(
        None,
        description="landmark held fixed, which a measurement must name (default: the "
        "floor's origin landmark when measured, else the first measurement's `from`)",
    )
    origin_landmark: Int | None = Field(
        None,
        description="the draft floor's origin landmark (default: the current map's floor's)",
    )
    landmarks: list[Landmark] | None = Field(
        None,
        max_length=20_000,
        description="the draft floor's landmarks: the origin keeps its position here, "
        "orientations come from here (default: the current map's floor's)",
    )
    rows: list[Int] | None = Field(
        None,
        max_length=20_000,
        description="each measurement's row number, as flags name them (default 1, 2, ...)",
    )


class Residual(BaseModel):
    """How far one measurement misses the solved positions; outliers were left out."""

    from_id: int
    to_id: int
    residual_m: float
    outlier: bool
    suspect: bool = Field(
        False,
        description="an outlier, or one the survey cannot tell apart from an outlier (one "
        "loop through both): check every suspect",
    )
    row: int | None = Field(
        None,
        description="the measurement's row: of the editor's table, or of the sheet (1 is "
        "the first row under the header)",
    )
    flag: Literal["outlier", "suspect", "residual"] | None = Field(
        None,
        description="outlier: left out of the solution; suspect: as likely the wrong one "
        "(one loop through both); residual: misses by more than `residual_limit_m`",
    )
    message: str | None = Field(None, description="why it is flagged, naming the rows to check")


class FloorSurvey(BaseModel):
    """Solved landmark positions of one floor (floor frame, metres) and every residual."""

    origin_id: int | None = Field(description="the landmark held fixed")
    positions: dict[int, tuple[float, float]]
    residuals: list[Residual]
    disconnected: list[int] = Field(
        default_factory=list, description="landmarks no measurement chain links to the origin"
    )
    problems: list[str] = Field(
        default_factory=list,
        description="each problem once, as a save names it (refused unless `force=true`)",
    )
    residual_limit_m: float = Field(0.05, description="residuals above this are flagged")
    sigma_m: float = Field(0.0, description="robust estimate of the measurement noise")


class SheetMeasurement(Measurement):
    """A sheet row: a measurement and the installed orientation of its `to` landmark."""

    orientation: float | None = None
    row: int


class SheetFloor(FloorSurvey):
    measurements: list[SheetMeasurement]


class SheetPreview(BaseModel):
    """The survey of every floor in an uploaded sheet; `version` is set when it was applied."""

    floors: dict[int, SheetFloor]
    version: int | None = None


class SheetProblem(BaseModel):
    """A bad cell or row of a sheet; `row` 1 is the first row under the header (as the
    editor's table numbers measurements), 0 the header row (with `column`) or the file."""

    row: int
    column: str
    message: str
    element: str = Field(description="`row 3, column dx`: where, for display")
    override: bool = Field(False, description="saved past with `force=true` (as `Problem`)")


class PairStatistics(BaseModel):
    """One robot's readings of the offset between two landmarks (robot-assisted survey)."""

    floor: int
    from_id: int
    to_id: int
    robot_id: str
    n: int
    mean_dx: float
    mean_dy: float
    sd_dx: float
    sd_dy: float


class SurveyReadingsView(BaseModel):
    """Offsets robots read between landmarks on one map version (`labfleet map refine`)."""

    map_version: int | None
    pairs: list[PairStatistics]


class MovedLandmarkView(BaseModel):
    """A landmark whose position, implied by the pairs robots read around it, disagrees
    with the map (floor frame, metres)."""

    floor: int
    landmark_id: int
    map_x: float
    map_y: float
    x: float
    y: float
    moved_m: float
    n: int = Field(description="readings behind it")
    robots: list[str]
    neighbours: list[int]


class OffsetSuggestionView(BaseModel):
    """A measured offset between two landmarks that robots read differently, with the
    evidence (n readings, mean, SD, robots)."""

    floor: int
    from_id: int
    to_id: int
    map_dx: float
    map_dy: float
    mean_dx: float
    mean_dy: float
    sd_dx: float
    sd_dy: float
    n: int
    robots: list[str]
    disagreement_m: float


class SurveySuggestions(BaseModel):
    """What the robots' readings suggest for the map; nothing is changed until a map
    editor saves."""

    map_version: int | None
    moved: list[MovedLandmarkView]
    offsets: list[OffsetSuggestionView]
