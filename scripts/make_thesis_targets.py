"""Write ``studies/thesis_targets.csv``: Wang (2014) Tables 4.3-4.14 as
calibration targets (``docs/studies.md``, "Calibration"), and
``studies/lab_targets.csv``: the laboratory measurements (Tables 4.3-4.5,
mean of trials 2 and 3, 1830 bpm, 78 N push) with the thesis's nominal tool values.

One row per thesis value of the tables a calibration uses: its group (the table, or
``nominal`` for the nominal case of Tables 4.3-4.5), a case name unique over the file
(``<table>:<case>``), the overrides that make the case from the nominal configuration
(absolute values, as ``python -m hammerstudy.app.reports chapter4`` runs them), our
metric, the thesis value, a weight and the table's nominal case as the reference of the
direction check. Rows no reading of the thesis's equations reproduces (1300 bpm, see
docs/model.md) get weight 0.25, the others 1.

    python scripts/make_thesis_targets.py
"""

from __future__ import annotations

import csv
from importlib import resources
from pathlib import Path

from omegaconf import OmegaConf

from hammerstudy.app.compose import compose
from hammerstudy.app.reports import chapter4_spec
from hammerstudy.report.chapter4 import _metric_name, _nominal_case, case_overrides, thesis_rows

TABLES = ("4.5", "4.6", "4.7", "4.8", "4.9", "4.10", "4.12", "4.13", "4.14")
OUT = Path(str(resources.files("hammerstudy.studies").joinpath("thesis_targets.csv")))
LAB_OUT = OUT.with_name("lab_targets.csv")
#: The laboratory case: the 6-DOF bent arm at the measured 78 N push.
LAB_OVERRIDES = "hav=adewusi_6dof_p75 hav.push_n=78"
#: Lab quantities: the two r.m.s. values the goal names (the peaks, one sample each and
#: scattered over the trials, are not fitted).
LAB_WEIGHTS = {"handle_acc_rms": 1.0, "handle_acc_hw_rms": 1.0}
#: The thesis's nominal tool values that a handle must leave in place (Tables 4.6, 4.13).
TOOL_VALUES = {("4.6", "orifice_diameter_factor=1.00"): ("p_uc_max", "p_uc_min", "bit_acc_rms"),
               ("4.13", "speed_bpm=1830"): ("cutting_force_peak", "bit_acc_peak_down")}


def main() -> None:
    spec = chapter4_spec()
    configs = {"": compose([]), "glove": compose(["glove=dong_air_bladder"])}

    def nominal(key: str) -> float:
        return float(OmegaConf.select(configs["glove" if key.startswith("glove.") else ""],
                                      key))

    rows = []
    for row in thesis_rows(TABLES):
        overrides = case_overrides(row.table, row.case, nominal, spec)
        if overrides is None:
            continue
        if row.table == "4.5":  # the hand-arm comparison: its nominal case only
            if row.case != "adewusi_6dof_p75":
                continue
            group, reference = "nominal", ""
        else:
            group = row.table
            reference = f"{row.table}:{_nominal_case(row.table, spec)}"
        known = any(k == row.table or k in row.case for k in spec.known_disagreements)
        weight = 0.25 if known and row.table not in ("4.9", "4.10", "4.12") else 1.0
        rows.append({
            "group": group, "case": f"{row.table}:{row.case}",
            "overrides": " ".join(overrides), "metric": _metric_name(row.quantity),
            "value": repr(row.value), "weight": weight,
            "reference": reference if reference != f"{row.table}:{row.case}" else "",
        })
    _write(OUT, rows)
    _write(LAB_OUT, lab_rows())


def lab_rows() -> list[dict]:
    """The laboratory values (group ``lab``) and the nominal tool values (group
    ``tool``) a flexible handle is fitted to."""
    rows = []
    for row in thesis_rows(("4.3", "4.4", "4.5")):
        if row.case == "lab_mean_trials_2_3" and row.quantity in LAB_WEIGHTS:
            rows.append({"group": "lab", "case": "lab_1830bpm_78N",
                         "overrides": LAB_OVERRIDES, "metric": _metric_name(row.quantity),
                         "value": repr(row.value), "weight": LAB_WEIGHTS[row.quantity],
                         "reference": ""})
    for (table, case), quantities in TOOL_VALUES.items():
        for row in thesis_rows((table,)):
            if row.case == case and row.quantity in quantities:
                rows.append({"group": "tool", "case": "nominal_tool",
                             "overrides": "hav=adewusi_6dof_p75",
                             "metric": _metric_name(row.quantity), "value": repr(row.value),
                             "weight": 1.0, "reference": ""})
    return rows


def _write(path: Path, rows: list[dict]) -> None:
    with path.open("w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=list(rows[0]))
        writer.writeheader()
        writer.writerows(rows)
    print(f"wrote {len(rows)} targets to {path}")


if __name__ == "__main__":
    main()
