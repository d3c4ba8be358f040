"""The rsl-rl log writer of WBC training: TensorBoard events plus a small CSV training curve.

rsl-rl's :class:`~rsl_rl.utils.logger.Logger` builds it from ``cfg["logger"]`` (``class_name``
this class) and calls :meth:`CurveWriter.add_scalar` for every metric of every iteration. Every
scalar goes to TensorBoard; the ones whose tag starts with a prefix in :data:`CURVE_PREFIXES`
also go into ``curve.csv`` (one row per iteration, one column per tag), written on every flush.
An existing ``curve.csv`` in the log directory is read back, so a resumed run extends it.
"""

from __future__ import annotations

import csv
import math
from pathlib import Path

from rsl_rl.utils.log_writer import LogWriter
from torch.utils.tensorboard import SummaryWriter

CURVE_PREFIXES = ("Train/", "Eval/", "Tracking/", "Curriculum/", "Episode/", "Loss/learning_rate", "Perf/total_fps")
CURVE_FILE = "curve.csv"


class CurveWriter(LogWriter):
    """See the module docstring."""

    def __init__(self, log_dir: str, flush_secs: int = 10) -> None:
        self.log_dir = Path(log_dir)
        self.tb = SummaryWriter(log_dir=str(log_dir), flush_secs=flush_secs)
        self.rows: dict[int, dict[str, float]] = {}
        path = self.log_dir / CURVE_FILE
        if path.is_file():
            with path.open() as f:
                for row in csv.DictReader(f):
                    it = int(row.pop("iteration"))
                    self.rows[it] = {k: float(v) for k, v in row.items() if v not in ("", None)}

    def add_scalar(self, tag: str, scalar_value: float, global_step: int) -> None:
        value = float(scalar_value)
        self.tb.add_scalar(tag, value, global_step)
        if tag.startswith(CURVE_PREFIXES) and not tag.endswith("/time") and math.isfinite(value):
            self.rows.setdefault(int(global_step), {})[tag] = value

    def flush(self) -> Path:
        """Write ``curve.csv`` (all rows so far) and flush TensorBoard; returns the CSV path."""
        self.tb.flush()
        tags = sorted({t for row in self.rows.values() for t in row})
        path = self.log_dir / CURVE_FILE
        with path.open("w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["iteration", *tags])
            for it in sorted(self.rows):
                row = self.rows[it]
                w.writerow([it, *(f"{row[t]:.6g}" if t in row else "" for t in tags)])
        return path

    def stop(self) -> None:  # called by rsl-rl at the end of every learn(); keep the writer open
        self.flush()
