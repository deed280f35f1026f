"""Reports an engineer can read and trust: labels and units, regime markers, verdicts,
clipping, the regime map, conditional indices and exposure verdicts."""

from __future__ import annotations

import math
import re
from importlib import resources
from itertools import product
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from hammerstudy.metrics.exposure import ExposureSettings, exposure_metrics
from hammerstudy.models.validation import quantities
from hammerstudy.report.common import (
    VARIANT_NAMES,
    _group_classes,
    column_label,
    short_label,
    variant_label,
)
from hammerstudy.report.exposure import exposure_lines, exposure_rows, verdict_text
from hammerstudy.report.grid import grid_figure, write_grid_report
from hammerstudy.report.morris import morris_figure, write_morris_report
from hammerstudy.report.regime_map import regime_map_figure, regime_map_lines
from hammerstudy.report.sobol import (
    clip_index,
    convergence_figure,
    sobol_bar_figure,
    sobol_verdict,
    write_sobol_report,
)
from hammerstudy.study.design import Factor, morris_design, sobol_design
from hammerstudy.study.given_data import analyze_pawn, pawn_medians, regime_sensitivity
from hammerstudy.study.runner import run_design
from hammerstudy.study.sensitivity import (
    analyze_morris,
    analyze_sobol,
    convergence,
    ishigami,
    ishigami_evaluate,
    outputs_from_records,
    suggest_n,
)

CONF = Path(str(resources.files("hammerstudy.conf")))  # conf/ (the package, installed)
#: Design factors with declarations, standing in for Ishigami's x1, x2, x3.
KEYS = ("tool.speed_bpm", "tool.mass_body_kg", "workpiece.plastic_damping_ns_per_m")


def _table_headers(text: str) -> list[list[str]]:
    """The header cells of every Markdown table in ``text``."""
    lines = text.splitlines()
    out = []
    for a, b in zip(lines, lines[1:], strict=False):
        if a.startswith("| ") and b.startswith("|---"):
            out.append([c.strip() for c in a.strip("|").split(" | ")])
    return out


def _assert_no_raw_keys(cells) -> None:
    for cell in cells:
        assert not re.search(r"\b(cfg|group)\.\w|_m_s2\b|_bpm\b|_kg\b", cell), cell


def _figure_texts(fig) -> list[str]:
    texts = []
    for ax in fig.axes:
        texts += [ax.get_xlabel(), ax.get_ylabel(), ax.get_title()]
        texts += [t.get_text() for t in ax.get_yticklabels() + ax.get_xticklabels()]
        leg = ax.get_legend()
        if leg is not None:
            texts += [t.get_text() for t in leg.get_texts()]
    return [t for t in texts if t]


def _close(fig) -> None:
    import matplotlib.pyplot as plt

    plt.close(fig)


# --------------------------------------------------------------------------------------
# labels
# --------------------------------------------------------------------------------------
def test_column_labels_from_declarations_and_catalogue():
    assert column_label("cfg.tool.speed_bpm") == "blow rate [bpm]"
    assert column_label("tool.speed_bpm") == "blow rate [bpm]"
    assert column_label("tool.orifice_diameter_m") == "upper orifice diameter [m]"
    assert column_label("cfg.tool.upper_chamber_area_m2") == "upper-chamber cross-section [m²]"
    assert column_label("cfg.hav.push_n") == "net static push force on the handle [N]"
    assert column_label("cfg.hav.masses_kg[0]").endswith("item 1 [kg]")
    assert column_label("cfg.exposure.daily_hours").endswith("[h]")
    assert column_label("handle_acc_hw_rms_m_s2") == "handle a_hw [m/s²]"
    assert column_label("blow_energy_j") == "blow energy [J]"
    assert column_label("group.hav") == "hand-arm model"
    assert column_label("x1") == "x1" and column_label("x1", "rad") == "x1 [rad]"
    assert short_label("cfg.tool.speed_bpm") == "blow rate"


def test_every_declared_parameter_has_words_and_its_unit():
    for group, classes in _group_classes().items():
        assert classes, group
        for cls in classes:
            for name, q in quantities(cls).items():
                key = f"cfg.{group}.{name}"
                label = column_label(key)
                assert label != key and not label.startswith("cfg."), key
                assert len(label) < 100, label
                if q.unit:
                    assert label.endswith("]"), key


def test_variant_names_cover_every_shipped_option():
    assert variant_label("group.hav", "adewusi_6dof_p75") == "6-DOF bent arm, 75 N push"
    assert variant_label("group.hav", "none") == "rigid hand (no hand-arm model)"
    assert variant_label("group.glove", "none") == "bare hand"
    assert variant_label("group.glove", "dong_air_bladder") == "air-bladder glove"
    assert variant_label("group.hav", "my_new_arm") == "my_new_arm"  # unknown: as it is
    for group in ("hav", "glove"):
        for path in (CONF / group).glob("*.yaml"):
            assert path.stem in VARIANT_NAMES[group], path


# --------------------------------------------------------------------------------------
# grid / sweep reports
# --------------------------------------------------------------------------------------
def _sweep_frame() -> pd.DataFrame:
    rows = []
    for k, (hav, speed) in enumerate(product(("adewusi_6dof_p75", "none"),
                                             (1300.0, 1800.0, 2300.0))):
        a_hw = (2.0 if hav == "none" else 4.0) * speed / 1300.0
        regime = "sealed" if (hav, speed) == ("none", 1300.0) else "working"
        rows.append({
            "sample_index": k,
            "status": "ok" if regime == "working" else "weak-regime",
            "regime": regime,
            "orbit": "periodic",
            "group.hav": hav,
            "cfg.tool.speed_bpm": speed,
            "cfg.exposure.daily_hours": 4.0,
            "handle_acc_hw_rms_m_s2": a_hw,
            **exposure_metrics(a_hw, ExposureSettings(daily_hours=4.0, axis_factor=1.0)),
            "blow_energy_j": 3.0 + speed / 1000.0,
            "impact_power_w": (3.0 + speed / 1000.0) * speed / 60.0,
        })
    rows.append({"sample_index": len(rows), "status": "failed", "regime": None, "orbit": None,
                 "group.hav": "none", "cfg.tool.speed_bpm": 2800.0,
                 "cfg.exposure.daily_hours": 4.0})
    return pd.DataFrame(rows)


def test_grid_report_labels_regimes_and_exposure(tmp_path):
    frame = _sweep_frame()
    path = write_grid_report(tmp_path, frame, factors=["cfg.tool.speed_bpm"],
                             metrics=["handle_acc_hw_rms_m_s2", "blow_energy_j"],
                             variant="group.hav", title="sweep")
    text = path.read_text()
    assert "**How to read this report.**" in text
    assert "## handle a_hw [m/s²]" in text and "## blow energy [J]" in text
    assert "blow rate [bpm]" in text
    assert "6-DOF bent arm, 75 N push" in text and "rigid hand (no hand-arm model)" in text
    assert "| failed runs (skipped) | 1 (failed: 1) |" in text
    assert "| runs in weak regimes (plotted, marked) | 1 |" in text
    for header in _table_headers(text):
        _assert_no_raw_keys(header)
    # the regimes and the exposure verdict, per level and variant
    assert "## Regimes" in text and "| sealed | `sealed` | 1 |" in text
    assert "## Exposure: A(8) and the EU values" in text
    verdicts = [ln for ln in text.splitlines() if ln.startswith("- blow rate = ")]
    assert len(verdicts) == 6  # 3 levels × 2 variants (the failed run has no exposure)
    # the sealed run (1300 bpm, rigid hand) is not chipping: no "below the action value"
    sealed = next(ln for ln in verdicts if "1300 bpm · rigid hand" in ln)
    assert "not chipping" in sealed and "regime sealed" in sealed
    assert "A(8)" not in sealed.split(":", 1)[1].split("(")[0] and "below" not in sealed
    working = [ln for ln in verdicts if ln is not sealed]
    assert all("A(8) at 4 h, axis factor 1.0:" in ln for ln in working)
    line = next(ln for ln in working if "1800 bpm · rigid hand" in ln)
    m = exposure_metrics(2.0 * 1800 / 1300, ExposureSettings(daily_hours=4.0, axis_factor=1.0))
    expected = verdict_text(m["a8_m_s2"], m["time_to_action_value_h"],
                            m["time_to_limit_value_h"], 4.0, 1.0)
    assert expected in line and "laboratory-scaled" in line
    assert "below the action value" in text and "above the limit value" in text
    assert (tmp_path / "grid_blow_energy_j__cfg.tool.speed_bpm.png").stat().st_size > 1024


def test_grid_figure_axes_legend_and_weak_regime_marker():
    frame = _sweep_frame()
    ok = frame[frame["status"] != "failed"]
    fig = grid_figure(ok, "handle_acc_hw_rms_m_s2", "cfg.tool.speed_bpm", [], "group.hav")
    ax = fig.axes[0]
    assert ax.get_xlabel() == "blow rate [bpm]"
    assert ax.get_ylabel() == "handle a_hw [m/s²]"
    legend = [t.get_text() for t in ax.get_legend().get_texts()]
    assert "6-DOF bent arm, 75 N push" in legend
    assert "rigid hand (no hand-arm model)" in legend
    assert "sealed regime (1 runs)" in legend
    _assert_no_raw_keys(_figure_texts(fig))
    _close(fig)


def test_grid_report_with_several_variants_and_categorical_axis(tmp_path):
    frame = _sweep_frame()
    frame["group.glove"] = ["none", "dong_air_bladder"] * 3 + ["none"]
    text = write_grid_report(tmp_path, frame, factors=["group.hav"],
                             metrics=["handle_acc_hw_rms_m_s2"],
                             variant=["group.glove"], title="g").read_text()
    assert "air-bladder glove" in text and "bare hand" in text
    fig = grid_figure(frame[frame["status"] != "failed"], "handle_acc_hw_rms_m_s2",
                      "group.hav", [], ["group.glove"])
    ticks = [t.get_text() for t in fig.axes[0].get_xticklabels()]
    assert "6-DOF bent arm, 75 N push" in ticks
    _close(fig)


def test_grid_regime_map_over_two_factors_one_panel_per_variant(tmp_path):
    frame = _sweep_frame()
    frame["cfg.tool.orifice_diameter_m"] = [0.004, 0.005] * 3 + [0.004]
    path = write_grid_report(tmp_path, frame,
                             factors=["cfg.tool.speed_bpm", "cfg.tool.orifice_diameter_m"],
                             metrics=["handle_acc_hw_rms_m_s2"], variant="group.hav",
                             title="g")
    text = path.read_text()
    assert "![regime of each run over blow rate and " in text
    assert (tmp_path / "regime_map.png").read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    # one panel per hand-arm variant, each naming it; the sealed run only on its own
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2)
    for ax, hav in zip(axes, ("adewusi_6dof_p75", "none"), strict=True):
        regime_map_figure(frame[frame["group.hav"] == hav], "cfg.tool.speed_bpm",
                          "cfg.tool.orifice_diameter_m", ax=ax, title=hav)
    legends = [[t.get_text() for t in ax.get_legend().get_texts()] for ax in axes]
    assert not any("sealed" in t for t in legends[0])
    assert any("sealed" in t and "(1)" in t for t in legends[1])
    assert axes[0].get_xlabel() == "blow rate [bpm]"
    _close(fig)
    # one numeric factor only: no map (the line plots mark the regimes)
    one = tmp_path / "one"
    write_grid_report(one, frame, factors=["cfg.tool.speed_bpm"],
                      metrics=["handle_acc_hw_rms_m_s2"], variant="group.hav")
    assert not (one / "regime_map.png").exists()


def test_sweep_report_plots_blow_energy_and_impact_power(tmp_path):
    from hammerstudy.app.callbacks import _sweep_report

    frame = _sweep_frame()
    _sweep_report(tmp_path, frame, ["tool.speed_bpm", "hav"])
    text = (tmp_path / "report.md").read_text()
    assert "## blow energy [J]" in text and "## impact power [W]" in text
    assert (tmp_path / "grid_impact_power_w__cfg.tool.speed_bpm.png").exists()
    # only an option group swept: it becomes the axis
    only = tmp_path / "only_hav"
    _sweep_report(only, frame, ["hav"])
    assert "## handle a_hw [m/s²]" in (only / "report.md").read_text()


def test_exposure_rows_and_lines():
    frame = _sweep_frame()
    ex = exposure_rows(frame)
    assert len(ex) == 6 and set(ex["verdict"]) <= {
        "below the action value", "above the action value", "above the limit value",
        "not chipping"}
    assert ex.loc[ex["regime"] == "sealed", "verdict"].tolist() == ["not chipping"]
    # without the stored A(8), from a_hw and the daily hours
    bare = frame.drop(columns=["a8_m_s2", "time_to_action_value_h", "time_to_limit_value_h",
                               "years_to_10pct_blanching"])
    ex2 = exposure_rows(bare)
    assert np.allclose(ex2["a8"], ex["a8"]) and list(ex2["line"]) == list(ex["line"])
    lines = exposure_lines(frame)  # one group per hand-arm model
    assert any(ln.startswith("| 6-DOF bent arm, 75 N push | 3 | 0 | model, axis factor 1.0 |")
               for ln in lines)
    assert any(ln.startswith("- all runs: median working run: A(8) at 4 h") for ln in lines)
    # without variants: all runs, the sealed one counted as not chipping, outside the shares
    lines = exposure_lines(frame.drop(columns=["group.hav"]))
    model = next(ln for ln in lines if ln.startswith("| all runs | 6 | 1 | model, axis"))
    # the five working runs: A(8) 2.0, 2.5, 2.8, 3.9, 5.0 m/s² (a_hw √(4/8)), median 2.83
    assert "| 2.828 | 1.958 – 5.004 | 20 % | 60 % | 20 % |" in model
    assert not any("1.414" in ln for ln in lines)  # the sealed run's A(8): no verdict
    assert exposure_lines(frame.drop(columns=["a8_m_s2", "handle_acc_hw_rms_m_s2"])) == []


# --------------------------------------------------------------------------------------
# Sobol: verdicts, clipping, labels
# --------------------------------------------------------------------------------------
def _ishigami_sobol(n: int, names=("x1", "x2", "x3"), second_order: bool = False, seed=1):
    factors = [Factor(name, -math.pi, math.pi) for name in names]
    problem, samples, rows = sobol_design(factors, n, seed=seed,
                                          calc_second_order=second_order)
    records = run_design(rows, ishigami_evaluate, backend="sequential", progress=False)
    outputs = outputs_from_records(records, ["y"])
    return factors, problem, samples, outputs


def test_small_n_sobol_report_says_not_converged_with_a_sensible_n(tmp_path):
    factors, problem, _, outputs = _ishigami_sobol(8)
    results = analyze_sobol(problem, outputs, seed=1, num_resamples=200)
    r = results["y"]
    h = float(r.table[["S1_conf", "ST_conf"]].abs().to_numpy().max())
    assert h > 0.1
    text = write_sobol_report(tmp_path, results, study_id="ishigami-8", factors=factors,
                              seed=1).read_text()
    m = re.search(r"not converged: raise study\.n to about (\d+)", text)
    assert m, text
    x = int(m.group(1))
    assert x & (x - 1) == 0 and x >= 16  # a power of two above N
    assert x == suggest_n(8, h) and 8 * (h / 0.1) ** 2 <= x < 2 * 8 * (h / 0.1) ** 2 + 16
    assert "**How to read this report.**" in text
    verdicts = pd.read_csv(tmp_path / "sobol_verdicts.csv")
    assert verdicts.loc[0, "suggested_n"] == x and not verdicts.loc[0, "converged"]


def test_suggest_n():
    assert suggest_n(16, 0.4) == 256  # 16 * 16
    assert suggest_n(16, 0.41) == 512
    assert suggest_n(1024, 0.05) == 2048  # converged CIs: the next doubling
    assert suggest_n(8, math.nan) == 16
    with pytest.raises(ValueError):
        suggest_n(0, 0.2)


def test_verdict_uses_the_convergence_curve():
    """At N = 1024 every CI half-width is below 0.1, so the curve decides: from N = 512
    to N = 1024 no ST moved by more than its CI (checked here on the curve itself), and
    the verdict says converged on that ground. The same indices with x3's ST at
    N = 512 just outside its CI at N = 1024 are not converged, naming x3 only; just
    inside, converged again."""
    factors, problem, _, outputs = _ishigami_sobol(1024)
    r = analyze_sobol(problem, outputs, seed=1, num_resamples=200)["y"]
    assert float(r.table[["S1_conf", "ST_conf"]].abs().to_numpy().max()) < 0.1
    conv = convergence(problem, outputs["y"], [256, 512, 1024], seed=1, num_resamples=100)
    prev = conv[conv["n"] == 512].set_index("factor")
    last = conv[conv["n"] == 1024].set_index("factor")
    assert ((last["ST"] - prev["ST"]).abs() <= last["ST_conf"].abs()).all()
    v = sobol_verdict(r, conv)
    assert v.converged is True and v.suggested_n is None and v.reasons == []
    assert "no ST moved by more than its CI from N = 512 to N = 1024" in v.text
    without = sobol_verdict(r)
    assert without.converged is True
    assert "no convergence curve was computed" in without.text

    def with_x3_moved(share: float) -> pd.DataFrame:
        moved = conv.copy()
        at = (moved["n"] == 512) & (moved["factor"] == "x3")
        moved.loc[at, "ST"] = last.loc["x3", "ST"] + share * abs(last.loc["x3", "ST_conf"])
        return moved

    w = sobol_verdict(r, with_x3_moved(1.01))
    assert w.converged is False and w.suggested_n == 2048
    assert "ST still moves by more than its CI from N = 512 to N = 1024 (x3:" in w.text
    assert len(w.reasons) == 1 and "x1" not in w.reasons[0] and "x2" not in w.reasons[0]
    assert sobol_verdict(r, with_x3_moved(0.99)).converged is True
    everything = conv.copy()
    everything.loc[everything["n"] == 512, "ST"] += 0.5
    assert "still moves" in sobol_verdict(r, everything).text


def _hacked(results, changes):
    r = results["y"]
    table = r.table.copy()
    for (fac, col), value in changes.items():
        table.loc[fac, col] = value
    return {"y": type(r)(**{**r.__dict__, "table": table})}


def test_out_of_range_estimates_clipped_alike_in_chart_and_table(tmp_path):
    factors, problem, _, outputs = _ishigami_sobol(64)
    results = _hacked(analyze_sobol(problem, outputs, seed=1, num_resamples=100),
                      {("x3", "S1"): -0.0123, ("x1", "ST"): 1.2})
    text = write_sobol_report(tmp_path, results, factors=factors, seed=1).read_text()
    assert "0.000†" in text and "1.000†" in text
    assert "x3 S1 = -0.012" in text and "x1 ST = 1.200" in text
    assert "S1: outside" not in text.split("| `x3` |")[1].splitlines()[0]  # -0.012 is in range
    assert "ST: outside [-0.05, 1.05]" in text
    raw = pd.read_csv(tmp_path / "sobol_indices.csv").set_index("factor")
    assert raw.loc["x3", "S1"] == pytest.approx(-0.0123)
    assert "ST_out_of_range" in raw.loc["x1", "flags"]
    fig = sobol_bar_figure(results["y"], "y")
    ax = fig.axes[0]
    widths = [p.get_width() for p in ax.patches]
    assert min(widths) >= 0.0 and max(widths) <= 1.0
    assert ax.get_xlim()[0] == 0.0  # no negative bars
    assert sum(t.get_text() == "†" for t in ax.texts) == 2
    for line in ax.lines:  # error bars cut at 0 and 1 too
        x = np.asarray(line.get_xdata(), dtype=float)
        assert x.size == 0 or (x.min() >= 0.0 and x.max() <= 1.0)
    _close(fig)
    assert clip_index(-0.2) == (0.0, True) and clip_index(0.3) == (0.3, False)


def test_sobol_figures_and_tables_name_factors_in_words(tmp_path):
    factors, problem, _, outputs = _ishigami_sobol(32, names=KEYS)
    outputs = {"handle_acc_hw_rms_m_s2": outputs["y"]}
    results = analyze_sobol(problem, outputs, seed=1, num_resamples=100)
    conv = {"handle_acc_hw_rms_m_s2": convergence(problem, outputs["handle_acc_hw_rms_m_s2"],
                                                  [8, 16, 32], seed=1, num_resamples=50)}
    text = write_sobol_report(tmp_path, results, convergence=conv, factors=factors,
                              seed=1).read_text()
    assert "## handle a_hw [m/s²]" in text
    assert "| blow rate [bpm] | `tool.speed_bpm` |" in text
    # the factor table has its units filled from the declarations
    assert "| blow rate | `tool.speed_bpm` | n |" in text and "| bpm |" in text
    for header in _table_headers(text):
        _assert_no_raw_keys(header)
    r = results["handle_acc_hw_rms_m_s2"]
    bar = sobol_bar_figure(r, "handle_acc_hw_rms_m_s2")
    ticks = [t.get_text() for t in bar.axes[0].get_yticklabels()]
    assert set(ticks) == {"blow rate [bpm]", "tool-body mass [kg]",
                          "plastic-zone damping [N s/m]"}
    assert "handle a_hw" in bar.axes[0].get_xlabel()
    _assert_no_raw_keys(_figure_texts(bar))
    _close(bar)
    cf = convergence_figure(conv["handle_acc_hw_rms_m_s2"], "handle_acc_hw_rms_m_s2", 0.95,
                            top=2)
    legend = [t.get_text() for t in cf.axes[0].get_legend().get_texts()]
    assert "blow rate [bpm]" in legend or "tool-body mass [kg]" in legend
    assert "other factors (no band)" in legend
    assert len(cf.axes[0].collections) == 2  # bands for the top 2 factors only
    _assert_no_raw_keys(_figure_texts(cf))
    _close(cf)


# --------------------------------------------------------------------------------------
# regime map and conditional indices
# --------------------------------------------------------------------------------------
def _regime_frame(samples, outputs, threshold: float) -> pd.DataFrame:
    """Design rows whose regime depends on x1 only: sealed where x1 < threshold."""
    frame = pd.DataFrame(samples, columns=["x1", "x2", "x3"])
    frame.insert(0, "sample_index", np.arange(len(frame)))
    working = frame["x1"] >= threshold
    frame["regime"] = np.where(working, "working", "sealed")
    frame["status"] = np.where(working, "ok", "weak-regime")
    frame["orbit"] = np.where(working, "periodic", "quasi_periodic")
    frame["y"] = outputs["y"]
    return frame


def test_regime_map_names_the_driving_factor(tmp_path):
    factors, problem, samples, outputs = _ishigami_sobol(64)
    frame = _regime_frame(samples, outputs, threshold=-1.0)
    results = analyze_sobol(problem, outputs, seed=1, num_resamples=100)
    text = write_sobol_report(tmp_path, results, factors=factors, seed=1, frame=frame,
                              conditional_resamples=30).read_text()
    assert "## Regime map" in text
    assert "| sealed | `sealed` |" in text and "| quasi-periodic | `quasi_periodic` |" in text
    driver = next(ln for ln in text.splitlines() if ln.startswith("**The regime is driven by**"))
    assert "x1" in driver and "x2" not in driver and "x3" not in driver
    rows = {ln.split(" | ")[2]: ln for ln in text.splitlines() if ln.startswith("| ")
            and "KS" not in ln and ln.count("|") == 9}
    assert "drives the regime (other regimes at lower values)" in rows["`x1`"]
    assert "drives" not in rows["`x2`"] and "drives" not in rows["`x3`"]
    assert (tmp_path / "regime_map.png").stat().st_size > 1024
    rs = pd.read_csv(tmp_path / "regime_sensitivity.csv", index_col="factor")
    assert rs["ks"].idxmax() == "x1" and {"p_value", "cvm", "factor_label"} <= set(rs.columns)
    # the conditional indices beside the Saltelli ones
    assert "### Conditional sensitivity: working runs only (PAWN)" in text
    assert "SALib.analyze.pawn" in text and "ST ± CI (Saltelli" in text
    assert "fewer than 50" not in text
    pawn = pd.read_csv(tmp_path / "pawn_working.csv")
    assert set(pawn["factor"]) == {"x1", "x2", "x3"}
    # exposure: none without a_hw or A(8) in the rows
    assert "## Exposure" not in text


def test_conditional_section_warns_when_few_working_rows(tmp_path):
    factors, problem, samples, outputs = _ishigami_sobol(64)
    frame = _regime_frame(samples, outputs, threshold=2.4)  # ~12 % working
    results = analyze_sobol(problem, outputs, seed=1, num_resamples=100)
    n_working = int((frame["regime"] == "working").sum())
    assert 20 <= n_working < 50
    text = write_sobol_report(tmp_path, results, factors=factors, seed=1, frame=frame,
                              conditional_resamples=30).read_text()
    assert f"**Only {n_working} working runs (fewer than 50)" in text
    few = _regime_frame(samples, outputs, threshold=3.0)
    text = write_sobol_report(tmp_path / "few", results, factors=factors, seed=1, frame=few,
                              conditional_resamples=30).read_text()
    assert "too few for conditional indices" in text


def test_regime_map_when_every_run_works(tmp_path):
    frame = pd.DataFrame({"x": np.linspace(0, 1, 20), "regime": "working", "status": "ok"})
    lines = regime_map_lines(tmp_path, frame, ["x"])
    assert any("reached the working cycle: no factor changes the regime" in ln for ln in lines)


def test_regime_sensitivity_and_pawn_helpers():
    rng = np.random.default_rng(3)
    X = rng.uniform(-math.pi, math.pi, (300, 3))
    rs = regime_sensitivity(X, X[:, 0] > 0.5, num_permutations=199)
    assert rs.index[0] == "x1" and rs.loc["x1", "ks"] > 0.9 and rs.loc["x1", "p_value"] < 0.01
    assert rs.loc["x2", "p_value"] > 0.01 and rs.loc["x3", "p_value"] > 0.01
    # block-wise permutations need equal blocks
    with pytest.raises(ValueError, match="same size"):
        regime_sensitivity(X, X[:, 0] > 0, clusters=np.r_[np.zeros(100), np.ones(200)])
    from SALib.analyze import pawn

    y = ishigami(X)
    problem = {"num_vars": 3, "names": ["a", "b", "c"], "bounds": [[0, 1]] * 3}
    assert np.allclose(pawn.analyze(problem, X, y, S=8)["median"], pawn_medians(X, y, 8))
    res = analyze_pawn(X, y, num_resamples=30, num_permutations=20)
    assert list(res.table.index[:2]) == ["x2", "x1"]  # Ishigami: x2, then x1
    assert res.table.loc["x2", "PAWN"] > res.table.loc["x2", "noise"]
    assert (res.table["PAWN_conf"] > 0).all()


@pytest.mark.parametrize("n_rows", [90, 104, 135, 149, 160])
def test_pawn_runs_at_every_row_count(n_rows):
    """90-104 working rows gave 6 slides, 135-149 gave 9, where SALib's slide edges
    (``np.arange(0, 1 + 1/S, 1/S)``) round past 1 and its quantiles fail: a Sobol study
    at N = 16 stored its 176 rows and then failed in its report. The slides counted
    for them are five and eight; an explicit 9 is refused in one line."""
    rng = np.random.default_rng(n_rows)
    X = rng.uniform(-math.pi, math.pi, (n_rows, 3))
    res = analyze_pawn(X, ishigami(X), num_resamples=5, num_permutations=3)
    assert np.isfinite(res.table["PAWN"]).all()
    assert res.slides == {90: 5, 104: 5, 135: 8, 149: 8, 160: 10}[n_rows]
    with pytest.raises(ValueError, match="slides = 9 is not allowed"):
        analyze_pawn(X, ishigami(X), slides=9, num_resamples=5, num_permutations=3)


# --------------------------------------------------------------------------------------
# Morris
# --------------------------------------------------------------------------------------
def test_morris_report_units_and_regime_map(tmp_path):
    factors = [Factor(n, -math.pi, math.pi) for n in KEYS]
    problem, samples, rows = morris_design(factors, trajectories=20, levels=4, seed=3)
    records = run_design(rows, ishigami_evaluate, backend="sequential", progress=False)
    y = outputs_from_records(records, ["y"])["y"]
    results = analyze_morris(problem, samples, {"handle_acc_hw_rms_m_s2": y},
                             num_resamples=100, seed=3)
    frame = pd.DataFrame(samples, columns=[f"cfg.{k}" for k in KEYS])
    frame.insert(0, "sample_index", np.arange(len(frame)))
    working = frame["cfg.tool.speed_bpm"] > -1.0
    frame["regime"] = np.where(working, "working", "multi_impact")
    frame["status"] = np.where(working, "ok", "weak-regime")
    frame["handle_acc_hw_rms_m_s2"] = np.abs(y) + 1.0
    frame["cfg.exposure.daily_hours"] = 2.0
    text = write_morris_report(tmp_path, results, factors=factors, levels=4, trajectories=20,
                               seed=3, n_runs=len(rows), frame=frame).read_text()
    assert "**How to read this report.**" in text and "Δ = p / (2 (p − 1))" in text
    assert "mu* ± CI [m/s²]" in text and "sigma [m/s²]" in text
    assert "| blow rate [bpm] | `tool.speed_bpm` |" in text
    assert "## Regime map" in text and "multi-impact" in text
    assert "## Exposure: A(8) and the EU values" in text and "A(8) at 2 h, axis factor 1.0:" in text
    for header in _table_headers(text):
        _assert_no_raw_keys(header)
    fig = morris_figure(results["handle_acc_hw_rms_m_s2"], "handle_acc_hw_rms_m_s2")
    assert "[m/s²]" in fig.axes[0].get_xlabel() and "[m/s²]" in fig.axes[1].get_ylabel()
    assert any(t.get_text().endswith(". blow rate [bpm]") for t in fig.axes[0].get_yticklabels())
    assert fig.axes[0].get_xlim()[0] == 0.0
    _assert_no_raw_keys(_figure_texts(fig))
    _close(fig)


def test_borderline_rows_are_counted_per_orbit_label_and_dotted_on_the_map():
    """regime_share_lines gives each orbit label's borderline rows and the share in one
    sentence; the regime map dots them and names their number and share in its legend."""
    from hammerstudy.report.common import regime_share_lines

    frame = pd.DataFrame({
        "status": ["ok"] * 4 + ["weak-regime", "failed"],
        "regime": ["working"] * 4 + ["sealed", None],
        "orbit": ["periodic", "periodic", "chaotic", "quasi_periodic", "neutral", None],
        "orbit_borderline": [False, True, True, False, True, None],
        "x": [0.0, 1.0, 2.0, 3.0, 4.0, 5.0], "y": [1.0, 0.0, 1.0, 0.0, 1.0, 0.0]})
    text = "\n".join(regime_share_lines(frame))
    assert "| borderline |" in text
    assert re.search(r"`periodic` \| 2 \| 33 % \| 1 \|", text)
    assert re.search(r"`quasi_periodic` \| 1 \| 17 % \| 0 \|", text)
    assert "Borderline labels: 3 of 6 rows (50 %)" in text
    fig = regime_map_figure(frame, "x", "y")
    labels = [t.get_text() for t in fig.axes[0].get_legend().get_texts()]
    assert "borderline label (3 runs, 50 %)" in labels
    assert "| borderline |" not in "\n".join(regime_share_lines(
        frame.drop(columns="orbit_borderline")))  # an older store: no column, no claim
