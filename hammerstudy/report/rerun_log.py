"""Log a run's time series to `Rerun <https://rerun.io>`_ (``.rrd`` file and/or live viewer).

:func:`log_series` takes :attr:`hammerstudy.sim.run.SimulationResult.series` (a
DataFrame indexed by simulated time [s]) and sends every mapped column in bulk with one
``send_columns`` call per entity on the ``sim_time`` timeline (a duration timeline, in
seconds), together with a blueprint that lays the plots out in grouped time-series views:

* **accelerations** — body, striker, bolt, bit [m/s²]
* **hand accelerations** — every ``hand_<coordinate>_acc`` column [m/s² or rad/s²]
* **pressure & orifice** — upper-chamber pressure P_UC [Pa] above orifice opening C_AU [-]
* **forces** — contact, spring, cutting and hand forces [N]
* **positions** — body, striker, bolt, bit and the *absolute* piston position
  (``body_pos_m + piston_pos_rel_m``) [m]

A dedicated :class:`rerun.RecordingStream` is used, so the global recording is never touched.
Written against rerun-sdk 0.41 (``rr.TimeColumn``, ``rr.Scalars``, ``rr.SeriesLines``,
``RecordingStream.set_sinks``); reading back is done with :class:`rerun.chunk.RrdReader`.
"""

from __future__ import annotations

import math
import shutil
import sys
import uuid
from pathlib import Path
from typing import TYPE_CHECKING

if TYPE_CHECKING:
    import pandas as pd

TIMELINE = "sim_time"
"""Name of the Rerun timeline carrying the simulated time (duration, seconds)."""

#: Series column → Rerun entity path. Columns missing from a series are skipped.
ENTITY_MAP: dict[str, str] = {
    # accelerations [m/s²]
    "body_acc_m_s2": "accelerations/body",
    "striker_acc_m_s2": "accelerations/striker",
    "bolt_acc_m_s2": "accelerations/bolt",
    "bit_acc_m_s2": "accelerations/bit",
    # upper-chamber pressure P_UC [Pa] and orifice opening C_AU [-]
    "upper_chamber_pressure_pa": "pressure/upper_chamber",
    "orifice_open_fraction": "orifice/open_fraction",
    # forces [N]
    "striker_bolt_force_n": "forces/striker_bolt",
    "bolt_bit_force_n": "forces/bolt_bit",
    "bolt_body_force_n": "forces/bolt_body",
    "spring_force_n": "forces/spring",
    "cutting_force_n": "forces/cutting",
    "hand_dynamic_force_n": "forces/hand_dynamic",
    # absolute positions [m]
    "body_pos_m": "positions/body",
    "striker_pos_m": "positions/striker",
    "bolt_pos_m": "positions/bolt",
    "bit_pos_m": "positions/bit",
}

#: Derived entity: absolute piston position = body position + piston position relative to the body.
PISTON_ENTITY = "positions/piston"
PISTON_COLUMNS = ("body_pos_m", "piston_pos_rel_m")

#: Hand-arm accelerations ``hand_<c>_acc`` go to ``accelerations/hand/<c>`` (the coordinate
#: names depend on the hand-arm model, so they are matched by this pattern, not listed above).
HAND_ACC_PREFIX, HAND_ACC_SUFFIX = "hand_", "_acc"
HAND_ACC_ENTITY = "accelerations/hand"


def entity_columns(series: pd.DataFrame):
    """The entities :func:`log_series` writes for ``series``: ``{entity_path: values}``
    (numpy float64 arrays, one value per row), in blueprint order."""
    import numpy as np

    out: dict[str, np.ndarray] = {}
    for column, entity in ENTITY_MAP.items():
        if column in series.columns:
            out[entity] = series[column].to_numpy(dtype=np.float64)
    if all(c in series.columns for c in PISTON_COLUMNS):
        body, rel = (series[c].to_numpy(dtype=np.float64) for c in PISTON_COLUMNS)
        out[PISTON_ENTITY] = body + rel
    for column in series.columns:
        if (column.startswith(HAND_ACC_PREFIX) and column.endswith(HAND_ACC_SUFFIX)
                and column not in ENTITY_MAP):
            coord = column[len(HAND_ACC_PREFIX):-len(HAND_ACC_SUFFIX)]
            out[f"{HAND_ACC_ENTITY}/{coord}"] = series[column].to_numpy(dtype=np.float64)
    return out


def blueprint():
    """The default layout: a grid of grouped time-series views, all on ``sim_time``."""
    import rerun.blueprint as rrb

    return rrb.Blueprint(
        rrb.Grid(
            rrb.TimeSeriesView(
                name="accelerations", origin="/accelerations",
                contents=["+ $origin/**", f"- /{HAND_ACC_ENTITY}/**"],
            ),
            rrb.TimeSeriesView(name="hand accelerations", origin=f"/{HAND_ACC_ENTITY}"),
            rrb.Vertical(
                rrb.TimeSeriesView(name="upper-chamber pressure P_UC", origin="/pressure"),
                rrb.TimeSeriesView(name="orifice opening C_AU", origin="/orifice"),
                name="pressure & orifice",
            ),
            rrb.TimeSeriesView(name="forces", origin="/forces"),
            rrb.TimeSeriesView(name="positions", origin="/positions"),
            grid_columns=2,
        ),
        collapse_panels=False,
    )


def _viewer_executable() -> str | None:
    """Path of the ``rerun`` viewer binary: on PATH, else next to the running interpreter
    (an un-activated venv)."""
    found = shutil.which("rerun")
    if found:
        return found
    for name in ("rerun", "rerun.exe"):
        candidate = Path(sys.executable).parent / name
        if candidate.is_file():
            return str(candidate)
    return None


def _decimate(series: pd.DataFrame, max_rows: int | None) -> pd.DataFrame:
    if max_rows is None or len(series) <= max_rows:
        return series
    if max_rows < 1:
        raise ValueError(f"max_rows must be >= 1, got {max_rows}")
    return series.iloc[:: math.ceil(len(series) / max_rows)]


def log_series(
    series: pd.DataFrame,
    *,
    path: Path | str | None,
    spawn: bool = False,
    application_id: str = "hammerstudy",
    recording_name: str = "run",
    max_rows: int | None = None,
) -> Path | None:
    """Send a run's time series to Rerun.

    Parameters
    ----------
    series
        DataFrame indexed by simulated time [s] (``SimulationResult.series``); the columns in
        :data:`ENTITY_MAP` (plus the derived piston position and hand accelerations) are logged,
        others are ignored.
    path
        ``.rrd`` file to write (parent directories are created), or ``None`` for no file.
    spawn
        Also spawn (or connect to) a native Rerun viewer and stream the recording to it.
        Raises :class:`RuntimeError` if the ``rerun`` viewer binary can't be found.
    application_id, recording_name
        Rerun application id (blueprints are keyed on it) and the recording's display name.
    max_rows
        If set, decimate the series by a constant stride to at most this many rows.

    Returns
    -------
    The written ``.rrd`` path, or ``None`` if ``path`` is ``None``.
    """
    import numpy as np
    import rerun as rr

    if path is None and not spawn:
        raise ValueError("log_series needs a path to save to and/or spawn=True")
    if len(series) == 0:
        raise ValueError("log_series: the series is empty")
    executable = None
    if spawn:
        executable = _viewer_executable()
        if executable is None:
            raise RuntimeError(
                "rerun=spawn: the Rerun viewer executable `rerun` was not found on PATH or next "
                f"to {sys.executable}. Install it with `pip install rerun-sdk`, or use rerun=save "
                "and open the .rrd later with `rerun <file>.rrd`."
            )

    series = _decimate(series, max_rows)
    entities = entity_columns(series)
    if not entities:
        raise ValueError(
            "log_series: none of the series' columns are in ENTITY_MAP; "
            f"columns: {list(series.columns)}"
        )

    rec = rr.RecordingStream(application_id, recording_id=uuid.uuid4())
    sinks = []
    if path is not None:
        path = Path(path)
        path.parent.mkdir(parents=True, exist_ok=True)
        sinks.append(rr.FileSink(str(path)))
    if spawn:
        try:
            rr.spawn(connect=False, executable_path=executable, recording=rec)
        except Exception as exc:  # the binary exists but failed to start (e.g. no display)
            raise RuntimeError(f"rerun=spawn: could not start the Rerun viewer ({executable}): "
                               f"{exc}") from exc
        sinks.append(rr.GrpcSink())
    rec.set_sinks(*sinks, default_blueprint=blueprint())
    rec.send_recording_name(recording_name)

    times = rr.TimeColumn(TIMELINE, duration=np.asarray(series.index, dtype=np.float64))
    for entity, values in entities.items():
        rec.log(entity, rr.SeriesLines(names=entity.rsplit("/", 1)[-1]), static=True)
        rec.send_columns(entity, indexes=[times], columns=rr.Scalars.columns(scalars=values))
    rec.flush()
    rec.disconnect()
    return path
