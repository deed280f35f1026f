"""Linear analyses of the hand-arm vibration models (Wang (2014) Chapter 2).

For every ``hav`` option, bare and (for the bent-arm models) with the air-bladder
glove: natural frequencies and dominant modes (Table 2.3), static deflections
(Table 2.6, section 2.6), DPMI total / finger / palm (Eqs. 2.24-2.30, Figs. 2.7-2.8)
and transmissibility to wrist, elbow and shoulder (Eqs. 2.31-2.37, Figs. 2.9-2.14)
on 2.5-1000 Hz. Writes ``linear_responses.csv`` (long format),
``natural_frequencies.csv``, ``static_deflections.csv``, ``thesis_comparison.csv`` and
PNG plots, and prints the comparison with Tables 2.3 and 2.6.

Run ``python -m hammerstudy.app.reports hand-arm [--out DIR]``.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np
import pandas as pd

from hammerstudy.data import thesis_tables_csv
from hammerstudy.models.hand_arm import HandArmModel

__all__ = ["HAV_OPTIONS", "GLOVE_OPTION", "BENT_ARM_OPTIONS", "frequency_grid_hz", "thesis_table",
           "write_report"]

#: The hand-arm options analysed, in the order of the report.
HAV_OPTIONS = (
    "none",
    "reynolds_soedel_1dof",
    "iso10068_4dof",
    "adewusi_6dof_p50",
    "adewusi_6dof_p75",
)
#: The glove option combined with the bent-arm models.
GLOVE_OPTION = "dong_air_bladder"
BENT_ARM_OPTIONS = ("adewusi_6dof_p50", "adewusi_6dof_p75")


def frequency_grid_hz(low_hz: float = 2.5, high_hz: float = 1000.0, points: int = 400):
    """Log-spaced analysis frequencies [Hz] (the thesis plots 2.5-1000 Hz)."""
    return np.geomspace(low_hz, high_hz, points)


def thesis_table() -> pd.DataFrame:
    """The thesis tables (``hammerstudy/data/thesis_tables.csv``), duplicates dropped."""
    table = pd.read_csv(io.StringIO(thesis_tables_csv()), dtype={"table": str})
    return table.drop_duplicates(subset=["table", "case", "quantity"]).reset_index(drop=True)


def _complex_rows(model_name, glove, quantity, unit, f_hz, values) -> pd.DataFrame:
    return pd.DataFrame(
        {
            "model": model_name,
            "glove": glove,
            "quantity": quantity,
            "unit": unit,
            "frequency_hz": f_hz,
            "magnitude": np.abs(values),
            "phase_deg": np.degrees(np.angle(values)),
            "real": values.real,
            "imag": values.imag,
        }
    )


def linear_responses(cases, f_hz) -> pd.DataFrame:
    """DPMI [N s/m] and transmissibility [-] of every case, long format."""
    frames = []
    for name, glove, model in cases:
        if model.is_bent_arm:
            for part, values in model.dpmi_parts(f_hz).items():
                frames.append(_complex_rows(name, glove, f"dpmi_{part}", "N s/m", f_hz, values))
            for point, values in model.transmissibility(f_hz).items():
                frames.append(
                    _complex_rows(name, glove, f"transmissibility_{point}", "1", f_hz, values)
                )
        else:
            frames.append(_complex_rows(name, glove, "dpmi_total", "N s/m", f_hz, model.dpmi(f_hz)))
    return pd.concat(frames, ignore_index=True)


def natural_frequencies(cases) -> pd.DataFrame:
    rows = []
    for name, glove, model in cases:
        for i, (f, mode) in enumerate(
            zip(model.natural_frequencies_hz(), model.dominant_modes(), strict=True)
        ):
            rows.append(
                {"model": name, "glove": glove, "mode": i + 1, "frequency_hz": f, "dominant": mode}
            )
    return pd.DataFrame(rows)


def static_deflections(cases) -> pd.DataFrame:
    rows = []
    for name, glove, model in cases:
        for push in (50.0, 75.0):
            for segment, value in model.static_segment_deflections_m(push).items():
                rows.append(
                    {
                        "model": name,
                        "glove": glove,
                        "push_n": push,
                        "segment": segment,
                        "deflection_mm": 1e3 * value,
                    }
                )
    return pd.DataFrame(rows)


def thesis_comparison(cases) -> pd.DataFrame:
    """Tables 2.3 and 2.6 of the thesis next to our values, with the error [%]."""
    models = {name: model for name, glove, model in cases if glove == "none"}
    rows = []
    for record in thesis_table().itertuples(index=False):
        if record.table not in ("2.3", "2.6") or record.case not in models:
            continue
        model = models[record.case]
        kind, _, detail = record.quantity.partition(":")
        if kind == "natural_frequency":
            frequencies = dict(
                zip(model.dominant_modes(), model.natural_frequencies_hz(), strict=True)
            )
            ours = frequencies.get(detail, np.nan)
        elif kind.startswith("static_deflection_at_"):
            push = float(kind.removeprefix("static_deflection_at_").removesuffix("N"))
            ours = 1e3 * model.static_deflection_m(push)
        elif kind in ("palm_wrist_deflection", "forearm_deflection"):
            segment = kind.removesuffix("_deflection")
            ours = 1e3 * model.static_segment_deflections_m()[segment]
        else:
            continue
        rows.append(
            {
                "table": record.table,
                "case": record.case,
                "quantity": record.quantity,
                "unit": record.unit,
                "thesis": record.value,
                "ours": ours,
                "error_percent": 100.0 * (ours - record.value) / record.value,
            }
        )
    return pd.DataFrame(rows)


# --------------------------------------------------------------------------- plots
def _plot_dpmi(responses: pd.DataFrame, out: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    paths = []
    for name in BENT_ARM_OPTIONS:
        fig, (ax_mag, ax_phase) = plt.subplots(2, 1, sharex=True, figsize=(7, 6))
        for glove, part, style in (
            ("none", "total", "k-"),
            (GLOVE_OPTION, "total", "r-"),
            ("none", "finger", "b--"),
            ("none", "palm", "g--"),
        ):
            sel = responses[
                (responses.model == name)
                & (responses.glove == glove)
                & (responses.quantity == f"dpmi_{part}")
            ]
            label = f"{'gloved' if glove != 'none' else 'bare'} {part}"
            ax_mag.loglog(sel.frequency_hz, sel.magnitude, style, label=label)
            ax_phase.semilogx(sel.frequency_hz, sel.phase_deg, style, label=label)
        ax_mag.set_ylabel("|DPMI| [N s/m]")
        ax_phase.set_ylabel("phase [deg]")
        ax_phase.set_xlabel("frequency [Hz]")
        ax_mag.set_title(f"z_h-axis DPMI, {name} (cf. Wang (2014) Figs. 2.7-2.8)")
        ax_mag.legend(fontsize=8)
        for ax in (ax_mag, ax_phase):
            ax.grid(True, which="both", alpha=0.3)
        path = out / f"dpmi_{name}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)

    fig, ax = plt.subplots(figsize=(7, 4.5))
    for name in HAV_OPTIONS[1:]:
        sel = responses[
            (responses.model == name)
            & (responses.glove == "none")
            & (responses.quantity == "dpmi_total")
        ]
        ax.loglog(sel.frequency_hz, sel.magnitude, label=name)
    ax.set_xlabel("frequency [Hz]")
    ax.set_ylabel("|DPMI| [N s/m]")
    ax.set_title("z_h-axis DPMI of the hand-arm models (bare hand)")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend(fontsize=8)
    path = out / "dpmi_all_models.png"
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)
    paths.append(path)
    return paths


def _plot_transmissibility(responses: pd.DataFrame, out: Path) -> list[Path]:
    import matplotlib.pyplot as plt

    paths = []
    for name in BENT_ARM_OPTIONS:
        fig, axes = plt.subplots(1, 3, sharey=True, figsize=(12, 4))
        for ax, point in zip(axes, ("wrist", "elbow", "shoulder"), strict=True):
            for glove, style in (("none", "k-"), (GLOVE_OPTION, "r--")):
                sel = responses[
                    (responses.model == name)
                    & (responses.glove == glove)
                    & (responses.quantity == f"transmissibility_{point}")
                ]
                label = "gloved" if glove != "none" else "bare"
                ax.loglog(sel.frequency_hz, sel.magnitude, style, label=label)
            ax.set_title(point)
            ax.set_xlabel("frequency [Hz]")
            ax.grid(True, which="both", alpha=0.3)
        axes[0].set_ylabel("|transmissibility| [-]")
        axes[0].legend(fontsize=8)
        fig.suptitle(f"z_h-axis vibration transmissibility, {name} (cf. Figs. 2.9-2.14)")
        path = out / f"transmissibility_{name}.png"
        fig.tight_layout()
        fig.savefig(path, dpi=120)
        plt.close(fig)
        paths.append(path)
    return paths


def _print_comparison(comparison: pd.DataFrame) -> None:
    for table, title in (("2.3", "natural frequencies [Hz]"), ("2.6", "static deflections [mm]")):
        print(f"\nWang (2014) Table {table}: {title}")
        sel = comparison[comparison.table == table]
        print(f"{'case':<22} {'quantity':<42} {'thesis':>9} {'ours':>9} {'error %':>8}")
        for row in sel.itertuples(index=False):
            print(
                f"{row.case:<22} {row.quantity:<42} {row.thesis:>9.2f} {row.ours:>9.2f} "
                f"{row.error_percent:>8.2f}"
            )


def write_report(cases: list[tuple[str, str, HandArmModel]], out: Path) -> int:
    """Write the linear-analysis tables and plots of ``cases`` ((hav option, glove
    option, model) triples) to ``out`` and print the Table 2.3 / 2.6 comparison."""
    import matplotlib

    matplotlib.use("Agg")

    out.mkdir(parents=True, exist_ok=True)
    f_hz = frequency_grid_hz()
    responses = linear_responses(cases, f_hz)
    tables = {
        "linear_responses.csv": responses,
        "natural_frequencies.csv": natural_frequencies(cases),
        "static_deflections.csv": static_deflections(cases),
        "thesis_comparison.csv": thesis_comparison(cases),
    }
    for filename, frame in tables.items():
        frame.to_csv(out / filename, index=False, quoting=csv.QUOTE_MINIMAL)
    plots = _plot_dpmi(responses, out) + _plot_transmissibility(responses, out)
    _print_comparison(tables["thesis_comparison.csv"])
    print(f"\nwrote {len(tables)} tables and {len(plots)} plots to {out}")
    return 0
