"""Survey solver: eq. 2 chains, least squares on loops, named outliers (3.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from maps.model import Measurement
from maps.survey import SurveyError, landmark_orientation, solve_survey


def test_chain_is_equation_2() -> None:
    # X_{n+1} = X_n + dX_n from origin (1, 2): 1 -> 2 -> 3
    measurements = [
        Measurement(from_id=1, to_id=2, dx=2.0, dy=0.5),
        Measurement(from_id=2, to_id=3, dx=-0.5, dy=1.5),
    ]
    result = solve_survey({1: 0.0, 2: 90.0, 3: -90.0}, measurements, 1, (1.0, 2.0))
    assert result.positions[1] == pytest.approx((1.0, 2.0))
    assert result.positions[2] == pytest.approx((3.0, 2.5))
    assert result.positions[3] == pytest.approx((2.5, 4.0))
    assert [r for _, r in result.residuals] == pytest.approx([0.0, 0.0])
    assert result.outliers == []
    assert result.orientations == {1: 0.0, 2: 90.0, 3: -90.0}


def test_orientation_against_the_reference_angle() -> None:
    # eq. 3 with the floor reference turned by 90 degrees
    assert landmark_orientation(180.0, 90.0) == 90.0
    assert landmark_orientation(-90.0, 180.0) == 90.0
    assert landmark_orientation(0.0, 0.0) == 0.0


def test_loop_misclosure_is_shared_by_least_squares() -> None:
    # A triangle 1 -> 2 -> 3 -> 1 that misses closing by 3 cm in x: each leg takes 1 cm.
    measurements = [
        Measurement(from_id=1, to_id=2, dx=2.01, dy=0.0),
        Measurement(from_id=2, to_id=3, dx=0.01, dy=2.0),
        Measurement(from_id=3, to_id=1, dx=-2.0 + 0.01, dy=-2.0),
    ]
    result = solve_survey({}, measurements, 1)
    assert result.positions[2] == pytest.approx((2.0, 0.0))
    assert result.positions[3] == pytest.approx((2.0, 2.0))
    assert [r for _, r in result.residuals] == pytest.approx([0.01, 0.01, 0.01])


def _grid(rng: np.random.Generator, width: int, height: int, noise: float):
    truth = {
        1 + i * height + j: (2.0 * i + rng.normal(0, 0.2), 2.0 * j + rng.normal(0, 0.2))
        for i in range(width)
        for j in range(height)
    }
    measurements = []
    for i in range(width):
        for j in range(height):
            a = 1 + i * height + j
            ends = ([1 + (i + 1) * height + j] if i + 1 < width else []) + (
                [a + 1] if j + 1 < height else []
            )
            for b in ends:
                measurements.append(
                    Measurement(
                        from_id=a,
                        to_id=b,
                        dx=truth[b][0] - truth[a][0] + rng.normal(0, noise),
                        dy=truth[b][1] - truth[a][1] + rng.normal(0, noise),
                    )
                )
    return truth, measurements


def test_recovers_positions_within_the_noise_and_names_the_bad_measurement() -> None:
    rng = np.random.default_rng(7)
    truth, measurements = _grid(rng, 10, 11, noise=0.01)
    assert len(measurements) == 199
    bad = 83
    measurements[bad] = measurements[bad].model_copy(update={"dy": measurements[bad].dy + 0.3})
    measurements.append(
        Measurement(
            from_id=1, to_id=12, dx=truth[12][0] - truth[1][0], dy=truth[12][1] - truth[1][1]
        )
    )
    result = solve_survey({}, measurements, 1, truth[1])
    assert result.outliers == [measurements[bad]]
    worst = max(math.dist(result.positions[k], truth[k]) for k in truth)
    # Errors grow like a random walk away from the origin: ~1 cm * sqrt(path length).
    assert worst < 0.01 * math.sqrt(20) * 3
    assert 0.004 < result.sigma_m < 0.02
    residual = dict((id(m), r) for m, r in result.residuals)[id(measurements[bad])]
    assert residual == pytest.approx(0.3, abs=0.05)


def test_disconnected_landmarks_are_reported() -> None:
    measurements = [
        Measurement(from_id=1, to_id=2, dx=1.0, dy=0.0),
        Measurement(from_id=5, to_id=6, dx=1.0, dy=0.0),
    ]
    result = solve_survey({7: 0.0}, measurements, 1)
    assert set(result.positions) == {1, 2}
    assert result.disconnected == [5, 6, 7]


def test_unknown_origin_is_an_error() -> None:
    with pytest.raises(SurveyError, match="origin landmark 9"):
        solve_survey({1: 0.0}, [], 9)


def test_result_as_map_landmarks() -> None:
    result = solve_survey({1: 0.0, 2: 180.0}, [Measurement(from_id=1, to_id=2, dx=1.5, dy=0)], 1)
    landmarks = result.landmarks(height=2.6)
    assert [(lm.id, lm.x, lm.y, lm.orientation, lm.height) for lm in landmarks] == [
        (1, 0.0, 0.0, 0.0, 2.6),
        (2, 1.5, 0.0, 180.0, 2.6),
    ]
