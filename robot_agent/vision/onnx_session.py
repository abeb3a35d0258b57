"""How the vision code opens its ONNX models: onnxruntime on the CPU, quietly, no spin-wait."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import onnxruntime


def open_session(path: Path, threads: int | None = None) -> onnxruntime.InferenceSession:
    """An onnxruntime CPU session for `path`; `threads` caps its intra-op threads.

    Its threads do not spin-wait after a run: the detector's and the recogniser's sessions
    run one after the other, and each would otherwise keep both cores busy while the other
    runs (a photograph took 102 instead of 79 ms).
    """
    import onnxruntime as ort  # heavy import, only when a model is loaded

    options = ort.SessionOptions()
    if threads is not None:
        options.intra_op_num_threads = threads
    options.log_severity_level = 3
    options.add_session_config_entry("session.intra_op.allow_spinning", "0")
    return ort.InferenceSession(str(path), options, providers=["CPUExecutionProvider"])
