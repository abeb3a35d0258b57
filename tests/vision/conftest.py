"""Shared fixtures: one OCR engine for the whole session (loading it costs about a second)."""

from __future__ import annotations

import pytest

from robot_agent.vision.ocr import OcrEngine
from robot_agent.vision.panel import PanelReader
from robot_agent.vision.settings import VisionSettings


@pytest.fixture(scope="session")
def ocr_engine() -> OcrEngine:
    engine = OcrEngine()
    engine.warm_up()
    return engine


@pytest.fixture(scope="session")
def panel_reader(ocr_engine: OcrEngine) -> PanelReader:
    return PanelReader(VisionSettings(), engine=ocr_engine)
