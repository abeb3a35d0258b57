"""Robot-assisted survey on the RRC: the offsets robots read between landmarks, aggregated
per map version, landmark pair and robot (maps.refine; issue 21).

Soft state kept in memory on the hub's owner task: a restart starts counting again, which
only costs evidence. `labfleet map refine` and the map editor read it through
`GET /api/v1/map/survey/readings`; nothing here changes the map.
"""

from __future__ import annotations

from maps.refine import PairBook, PairReading
from robot_agent import protocol as p

MAX_VERSIONS = 5  # readings of older map versions are dropped


class SurveyBook:
    """Pair statistics per map version."""

    def __init__(self) -> None:
        self.books: dict[int, PairBook] = {}

    def add(self, robot_id: str, message: p.SurveyReadings) -> None:
        """Count one robot's batch of readings."""
        book = self.books.get(message.map_version)
        if book is None:
            book = self.books[message.map_version] = PairBook()
            for old in sorted(self.books)[:-MAX_VERSIONS]:
                del self.books[old]
        book.add_all(
            robot_id,
            (PairReading(r.floor, r.from_id, r.to_id, r.dx, r.dy) for r in message.readings),
        )

    def rows(self, version: int) -> list[dict[str, object]]:
        """Each (floor, pair, robot)'s n, mean and SD on map `version`."""
        book = self.books.get(version)
        return book.rows() if book is not None else []
