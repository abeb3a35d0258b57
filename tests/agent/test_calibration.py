"""`labfleet calibrate camera-arm` (issue 21 item 6): recover a known transform from noisy
pairs, refuse what cannot be trusted, write the robot's settings file."""

from __future__ import annotations

import json
import math
import os
import pathlib
import subprocess
import sys

import numpy as np
import pytest

from labfleet_cli.main import main
from robot_agent.calibration import CalibrationError, fit_camera_to_arm, write_settings
from robot_agent.vision.settings import VisionSettings

ROOT = pathlib.Path(__file__).resolve().parents[2]


def known_transform() -> np.ndarray:
    """A camera 20 cm ahead, 50 cm right, 1 m up, looking ahead, turned 3 deg about z."""
    a = math.radians(3.0)
    turn = np.array([[math.cos(a), -math.sin(a), 0], [math.sin(a), math.cos(a), 0], [0, 0, 1]])
    optical = np.array([[0.0, 0.0, 1.0], [-1.0, 0.0, 0.0], [0.0, -1.0, 0.0]])
    t = np.eye(4)
    t[:3, :3] = turn @ optical
    t[:3, 3] = (0.20, -0.50, 1.00)
    return t


def pairs(n: int, noise_m: float, seed: int = 4) -> tuple[np.ndarray, np.ndarray]:
    rng = np.random.default_rng(seed)
    camera = rng.uniform([-0.3, -0.3, 0.5], [0.3, 0.3, 0.9], size=(n, 3))
    t = known_transform()
    arm = camera @ t[:3, :3].T + t[:3, 3] + rng.normal(0.0, noise_m, size=(n, 3))
    return camera, arm


def write_csv(path: pathlib.Path, camera: np.ndarray, arm: np.ndarray) -> pathlib.Path:
    lines = ["cam_x,cam_y,cam_z,arm_x,arm_y,arm_z"]
    lines += [",".join(f"{v:.6f}" for v in (*c, *a)) for c, a in zip(camera, arm, strict=True)]
    path.write_text("\n".join(lines) + "\n")
    return path


def angle_between(r1: np.ndarray, r2: np.ndarray) -> float:
    cos = (np.trace(r1.T @ r2) - 1.0) / 2.0
    return math.degrees(math.acos(max(-1.0, min(1.0, cos))))


def test_eight_noisy_pairs_recover_the_transform_within_2_mm_and_0_2_degrees() -> None:
    camera, arm = pairs(8, noise_m=0.001)
    fit = fit_camera_to_arm(camera, arm)
    truth = known_transform()
    assert np.linalg.norm(fit.transform[:3, 3] - truth[:3, 3]) < 0.002
    assert angle_between(fit.transform[:3, :3], truth[:3, :3]) < 0.2
    assert len(fit.residuals) == 8 and fit.rms_m < 0.003


def test_three_pairs_are_refused() -> None:
    camera, arm = pairs(3, noise_m=0.0)
    with pytest.raises(CalibrationError, match=r"3 pair\(s\): .* at least 4 pairs"):
        fit_camera_to_arm(camera, arm)


def test_collinear_pairs_are_refused_even_with_noise() -> None:
    rng = np.random.default_rng(1)
    along = np.linspace(0.0, 0.5, 6)[:, None] * np.array([[1.0, 0.5, 0.2]])
    camera = along + np.array([0.0, 0.0, 0.6]) + rng.normal(0.0, 0.0005, size=(6, 3))
    t = known_transform()
    arm = camera @ t[:3, :3].T + t[:3, 3]
    with pytest.raises(CalibrationError, match="collinear"):
        fit_camera_to_arm(camera, arm)


def test_a_wrong_pair_pushes_the_rms_over_the_threshold_and_is_named() -> None:
    camera, arm = pairs(8, noise_m=0.0005)
    arm[5] += (0.03, 0.0, 0.0)  # recorded 3 cm off
    with pytest.raises(CalibrationError, match=r"RMS residual .* above 3\.0 mm .*pair 6"):
        fit_camera_to_arm(camera, arm)


def test_the_settings_file_keeps_other_lines_and_is_what_the_vision_reads(
    tmp_path: pathlib.Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    settings = tmp_path / "robot.env"
    settings.write_text("LABFLEET_AGENT_ROBOT_ID=1A\nLABFLEET_VISION_CAMERA_TO_ARM=[[old]]\n")
    write_settings(settings, known_transform())
    lines = settings.read_text().splitlines()
    assert lines[0] == "LABFLEET_AGENT_ROBOT_ID=1A" and len(lines) == 2
    name, _, value = lines[1].partition("=")
    monkeypatch.setenv(name, value)
    read = VisionSettings().camera_to_arm_matrix()
    assert np.allclose(read, known_transform(), atol=1e-6)


def test_cli_prints_residuals_and_rms_and_writes_the_settings(
    tmp_path: pathlib.Path, capsys: pytest.CaptureFixture[str]
) -> None:
    camera, arm = pairs(8, noise_m=0.001)
    points = write_csv(tmp_path / "pairs.csv", camera, arm)
    settings = tmp_path / "robot.env"
    code = main(["calibrate", "camera-arm", str(points), "--settings", str(settings)])
    out = capsys.readouterr().out
    assert code == 0
    assert [line.split(":")[0] for line in out.splitlines()[:8]] == [
        f"pair {k}" for k in range(1, 9)
    ]
    assert "RMS " in out and "over 8 pairs" in out
    matrix = json.loads(settings.read_text().strip().partition("=")[2])
    assert np.allclose(matrix, known_transform(), atol=0.003)


def test_cli_refuses_three_pairs_with_a_clear_message_and_writes_nothing(
    tmp_path: pathlib.Path,
) -> None:
    camera, arm = pairs(3, noise_m=0.0)
    points = write_csv(tmp_path / "pairs.csv", camera, arm)
    settings = tmp_path / "robot.env"
    done = subprocess.run(
        [
            sys.executable,
            "-m",
            "labfleet_cli.main",
            "calibrate",
            "camera-arm",
            str(points),
            "--settings",
            str(settings),
        ],
        capture_output=True,
        text=True,
        cwd=ROOT,
        env={**os.environ, "PYTHONPATH": str(ROOT)},
        timeout=60,
    )
    assert done.returncode == 1
    assert "refused: 3 pair(s): a camera-arm calibration needs at least 4 pairs" in done.stderr
    assert not settings.exists()
