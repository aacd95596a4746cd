"""Randomised closed-loop sweeps: where a controller converges, over the calibrations it meets.

* :class:`Envelope` — an envelope file (distributions over scenario fields on top of a base
  scenario, geometric camera draws, rejection of unrunnable draws); ``Envelope.load(NAME)`` reads
  a built-in scenario's default envelope (``python/uvs/scenarios/envelopes/``).
* :func:`sweep` — run ``n`` accepted draws with every requested controller into a Parquet file
  (resumable; local threads/processes or Ray); :func:`read_results` reads it back.
* :func:`report` — Markdown summary and PNG plots of a results file.

``uvs sweep`` and ``uvs sweep-report`` are the same from the command line (``docs/sweeps.md``).
"""

from uvs.sweep.envelope import Envelope, builtin_envelopes, run_seed, schema_supports
from uvs.sweep.report import report, wilson_interval
from uvs.sweep.run import (
    EVENT_NAMES,
    FAILURE_CAUSES,
    RMS_SUCCESS_PX,
    WALL_CLOCK_COLUMNS,
    failure_causes,
    read_results,
    sweep,
)

__all__ = [
    "EVENT_NAMES",
    "FAILURE_CAUSES",
    "failure_causes",
    "RMS_SUCCESS_PX",
    "WALL_CLOCK_COLUMNS",
    "Envelope",
    "builtin_envelopes",
    "read_results",
    "report",
    "run_seed",
    "schema_supports",
    "sweep",
    "wilson_interval",
]
