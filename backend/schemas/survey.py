"""Survey previews and measurement sheets (paper 3.1: offsets between neighbouring landmarks)."""

from __future__ import annotations

from pydantic import BaseModel, Field

from maps.model import Int, Measurement


class SurveyRequest(BaseModel):
    """Measured offsets of one floor, to solve without saving (the map editor, as you type)."""

    floor: Int
    measurements: list[Measurement] = Field(max_length=20_000)
    origin_id: Int | None = Field(
        None, description="landmark fixed at its current position (default: the floor's origin)"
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
    row: int | None = Field(None, description="sheet row of the measurement (sheets only)")


class FloorSurvey(BaseModel):
    """Solved landmark positions of one floor (floor frame, metres) and every residual."""

    origin_id: int | None = Field(description="the landmark held fixed")
    positions: dict[int, tuple[float, float]]
    residuals: list[Residual]
    disconnected: list[int] = Field(
        default_factory=list, description="landmarks no measurement chain links to the origin"
    )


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
    """A bad cell or row of a sheet; `row` 1 is the header, 0 the whole file."""

    row: int
    column: str
    message: str
    element: str = Field(description="`row 3, column dx`: where, for display")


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
