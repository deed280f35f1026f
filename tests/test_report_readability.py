"""Reports an engineer can read without a key: the Sobol' report explains every flag
it uses once, near its first use, and PAWN once; the plots show kPa and mm without
offset text and are titled with the study's description; the grid's lines average the
working runs only, with the weak regimes drawn apart."""

from __future__ import annotations

import math
import re
from collections import Counter

import numpy as np
import pandas as pd
import pytest

import hammerstudy.report.grid as grid_module
import hammerstudy.report.morris as morris_module
import hammerstudy.report.regime_map as regime_map_module
import hammerstudy.report.sobol as sobol_module
from hammerstudy.report.common import (
    TITLE_CHARS,
    column_label,
    display_label,
    display_unit,
    plain_axes,
    short_description,
)
from hammerstudy.report.grid import grid_figure, write_grid_report
from hammerstudy.report.morris import morris_figure, write_morris_report
from hammerstudy.report.regime_map import regime_map_figure
from hammerstudy.report.sobol import (
    FLAG_MEANINGS,
    PAWN_HEAD,
    convergence_figure,
    sobol_bar_figure,
    write_sobol_report,
)
from hammerstudy.report.sobol_figures import s2_figure
from hammerstudy.study.design import Factor, morris_design, sobol_design
from hammerstudy.study.sensitivity import analyze_morris, analyze_sobol, convergence, ishigami

#: Factors in m, bpm and kg; the metrics in Pa and m/s².
FACTORS = [Factor("tool.orifice_diameter_m", 0.003, 0.007),
           Factor("tool.speed_bpm", 1300.0, 2600.0),
           Factor("tool.mass_body_kg", 2.0, 3.0)]
METRICS = ("p_uc_max_pa", "handle_acc_hw_rms_m_s2")
DESCRIPTION = ("Which of the orifice diameter, the blow rate and the body mass drive the "
               "upper-chamber pressure\nand the handle vibration at the nominal push force?")
STUDY_ID = "sobol-3f-64"


def _close(fig) -> None:
    import matplotlib.pyplot as plt

    plt.close(fig)


def _unit_square(samples: np.ndarray, factors) -> np.ndarray:
    """The samples mapped to Ishigami's [-π, π]³."""
    return np.column_stack([(samples[:, i] - f.low) / (f.high - f.low) * 2 * math.pi - math.pi
                            for i, f in enumerate(factors)])


@pytest.fixture(scope="module")
def sobol_study():
    """A 64-base-sample Saltelli design (second order) of Ishigami dressed as the tool:
    P_UC max in Pa around 300 kPa and a_hw; the rows as a store frame, sealed below an
    orifice of about 4.4 mm, chaotic (with a 95 % CI that makes P_UC max *noisy*)
    where the body mass is above 2.9 kg."""
    problem, samples, _ = sobol_design(FACTORS, 64, seed=1, calc_second_order=True)
    y = ishigami(_unit_square(samples, FACTORS))
    outputs = {"p_uc_max_pa": 3.0e5 + 2.0e4 * y, "handle_acc_hw_rms_m_s2": 5.0 + 0.3 * y}
    results = analyze_sobol(problem, outputs, seed=1, num_resamples=60, calc_second_order=True)
    # one estimate below -0.05 and one above 1: clipped with †, flagged out of range
    r = results["p_uc_max_pa"]
    table = r.table.copy()
    table.loc["tool.mass_body_kg", "S1"] = -0.08
    table.loc["tool.speed_bpm", "ST"] = 1.2
    results["p_uc_max_pa"] = type(r)(**{**r.__dict__, "table": table})
    conv = {m: convergence(problem, v, [16, 32, 64], seed=1, num_resamples=30,
                           calc_second_order=True) for m, v in outputs.items()}
    frame = pd.DataFrame(samples, columns=[f"cfg.{f.name}" for f in FACTORS])
    frame.insert(0, "sample_index", np.arange(len(frame)))
    working = frame["cfg.tool.orifice_diameter_m"] > 0.0044
    frame["regime"] = np.where(working, "working", "sealed")
    frame["status"] = np.where(working, "ok", "weak-regime")
    chaotic = (frame["cfg.tool.mass_body_kg"] > 2.9).to_numpy()
    frame["orbit"] = np.where(chaotic, "chaotic", "periodic")
    for m, v in outputs.items():
        frame[m] = v
    frame["p_uc_max_pa_ci95"] = np.where(chaotic, 2.0 * np.std(outputs["p_uc_max_pa"]), 0.0)
    frame["handle_acc_hw_rms_m_s2_ci95"] = 0.0
    return problem, samples, results, conv, frame


@pytest.fixture(scope="module")
def sobol_report(sobol_study, tmp_path_factory):
    _, _, results, conv, frame = sobol_study
    out = tmp_path_factory.mktemp("sobol_readable")
    text = write_sobol_report(out, results, convergence=conv, factors=FACTORS, seed=1,
                              frame=frame, title="Sobol' indices", study_id=STUDY_ID,
                              description=DESCRIPTION, conditional_resamples=20).read_text()
    return out, text


# --------------------------------------------------------------------------------------
# (a) the Sobol' report explains every flag it uses, once, where it is first used
# --------------------------------------------------------------------------------------
_LEGEND_ENTRY = re.compile(r"^- \*(.+?)\*: ")


def _tables(lines: list[str]):
    """``(header cells, [(line index, cells), ...])`` of every Markdown table."""
    out = []
    i = 0
    while i < len(lines) - 1:
        if lines[i].startswith("| ") and lines[i + 1].startswith("|---"):
            header = [c.strip() for c in lines[i].strip().strip("|").split(" | ")]
            rows = []
            j = i + 2
            while j < len(lines) and lines[j].startswith("|"):
                rows.append((j, [c.strip() for c in lines[j].strip().strip("|").split(" | ")]))
                j += 1
            out.append((header, rows))
            i = j
        else:
            i += 1
    return out


def _used_flags(text: str, out) -> dict[str, int]:
    """Every flag word and mark the report shows, read off its tables and images (not
    from the legend), with the line of its first use."""
    lines = text.splitlines()
    first: dict[str, int] = {}

    def use(term: str, line: int) -> None:
        first.setdefault(term, line)

    for header, rows in _tables(lines):
        col = {h: k for k, h in enumerate(header)}
        for line, cells in rows:
            if "verdict" in col and "largest CI ±" in col:  # the Verdicts table
                verdict = cells[col["verdict"]]
                use(re.sub(r"about \d+", "about X", verdict), line)
                if "noise share" in col:
                    noise = cells[col["noise share"]]
                    for word, term in (("(noisy)", "noisy"), ("(no CIs)", "no CIs"),
                                       ("n/a", "n/a"), ("unbounded", "unbounded")):
                        if word in noise:
                            use(term, line)
                if "n/a" in (cells[col["largest CI ±"]], cells[col["most influential (ST)"]]):
                    use("n/a", line)
            if "S1 ± CI" in col and "ST ± CI" in col:  # a metric's index table
                for c in (cells[col["S1 ± CI"]], cells[col["ST ± CI"]]):
                    if "†" in c:
                        use("†", line)
                    if "n/a" in c:
                        use("n/a", line)
                for part in filter(None, cells[col["flag"]].split("; ")):
                    use(part.split(": ", 1)[1], line)
            if "noise level" in col:  # a PAWN table
                use("noise level", line)
                if cells[col["flag"]]:
                    use(cells[col["flag"]], line)
                if any("n/a" in c for c in cells):
                    use("n/a", line)
    # the S2 heatmaps write a pair whose CI includes 0 in grey italics
    if (out / "sobol_s2.csv").exists():
        s2 = pd.read_csv(out / "sobol_s2.csv")
        for i, ln in enumerate(lines):
            m = re.search(r"\]\(s2_(.+)\.png\)", ln)
            if m:
                pairs = s2[s2["metric"] == m.group(1)]
                if (pairs["S2"].abs() <= pairs["S2_conf"].abs()).any():
                    use("grey italics", i)
    return first


def _legend(text: str) -> list[tuple[str, int]]:
    return [(m.group(1), i) for i, ln in enumerate(text.splitlines())
            if (m := _LEGEND_ENTRY.match(ln))]


def _check_legend(text: str, out) -> None:
    used = _used_flags(text, out)
    entries = _legend(text)
    counts = Counter(term for term, _ in entries)
    assert set(counts) == set(used), (sorted(counts), sorted(used))
    assert all(n == 1 for n in counts.values()), counts
    lines = text.splitlines()
    for term, at in entries:
        start = used[term]
        assert start < at, term  # under its first use ...
        between = lines[start:at]
        assert not any(ln.startswith("#") for ln in between), term  # ... in the same section


def test_sobol_legend_explains_every_used_flag_once_near_its_first_use(sobol_report):
    out, text = sobol_report
    used = _used_flags(text, out)
    # the design makes the report use these (so the test checks something)
    assert {"†", "outside [-0.05, 1.05]", "CI ± > 0.1", "CI includes 0", "noisy",
            "not converged: raise study.n to about X", "noise level",
            "grey italics"} <= set(used)
    _check_legend(text, out)
    meanings = dict(FLAG_MEANINGS)
    for term in ("†", "CI ± > 0.1", "outside [-0.05, 1.05]"):
        assert f"- *{term}*: {meanings[term]}." in text
    assert "*noisy*: more than 5 % of the metric's variance" in text
    # no flag explanation is left in the reading guide
    guide = text.split("**How to read this report.**", 1)[1].split("\n", 1)[0]
    assert "too few runs to read the index" not in guide and "†" not in guide


def test_sobol_pawn_is_explained_once(sobol_report):
    _, text = sobol_report
    sections = text.count("### Conditional sensitivity: working runs only (PAWN)")
    assert sections == len(METRICS)  # a conditional section per metric ...
    assert text.count(PAWN_HEAD) == 1  # ... and one explanation of the method
    assert text.count("Kolmogorov-Smirnov distance between the metric's distribution") == 1
    assert text.count("- *noise level*:") == 1
    # the explanation comes with the first section, the others point to it
    first, rest = text.split("### Conditional sensitivity", 2)[1:]
    assert PAWN_HEAD in first and PAWN_HEAD not in rest
    assert "(the method is explained under *P_UC max [Pa]*)" in rest
    assert re.search(r"PAWN over the \d+ working runs of 512; noise level about 0\.\d\d", rest)


def test_sobol_legend_without_rows(sobol_study, tmp_path):
    """Without the rows: no noise share, no PAWN, and the legend lists only what the
    tables show."""
    _, _, results, _, _ = sobol_study
    text = write_sobol_report(tmp_path, {"handle_acc_hw_rms_m_s2":
                                         results["handle_acc_hw_rms_m_s2"]},
                              factors=FACTORS, seed=1).read_text()
    _check_legend(text, tmp_path)
    assert "noisy" not in text and "noise level" not in text and PAWN_HEAD not in text


# --------------------------------------------------------------------------------------
# (b) kPa and mm on the axes, no offset text
# --------------------------------------------------------------------------------------
def _drawn(fig):
    fig.canvas.draw()
    return fig


def _assert_no_offset(fig) -> None:
    for ax in fig.axes:
        for axis in (ax.xaxis, ax.yaxis):
            assert axis.get_offset_text().get_text() == "", (ax.get_title(), axis)
            for t in axis.get_ticklabels(which="both"):
                assert not re.search(r"10\^|\d[eE][+-]?\d|times", t.get_text()), t.get_text()


def test_display_units():
    assert display_unit("Pa") == ("kPa", 1e-3)
    assert display_unit("m") == ("mm", 1e3)
    assert display_unit("m^2") == ("mm²", 1e6) and display_unit("m²") == ("mm²", 1e6)
    assert display_unit("m/s²") == ("m/s²", 1.0) and display_unit("N s/m") == ("N s/m", 1.0)
    assert display_unit("") == ("", 1.0)
    assert display_label("p_uc_max_pa") == "P_UC max [kPa]"
    assert display_label("cfg.tool.orifice_diameter_m") == "upper orifice diameter [mm]"
    assert display_label("cfg.tool.leak_area_m2").endswith("[mm²]")
    assert display_label("x1", "m") == "x1 [mm]" and display_label("tool.speed_bpm").endswith(
        "[bpm]")


def _pressure_grid() -> pd.DataFrame:
    """P_UC max (about 101.3 kPa: matplotlib would write "+1.013e5") over the orifice
    diameter in m and the leak area in m², log-spaced."""
    rows = []
    for d in (0.004, 0.0045, 0.005):
        for leak in (1e-9, 1e-8, 1e-7, 1e-6):
            rows.append({"status": "ok", "regime": "working", "cfg.tool.orifice_diameter_m": d,
                         "cfg.tool.leak_area_m2": leak,
                         "p_uc_max_pa": 101_325.0 + 2.0e4 * d + 1.0e8 * leak})
    return pd.DataFrame(rows)


def test_grid_and_regime_map_axes_in_kpa_and_mm_without_offset():
    frame = _pressure_grid()
    fig = _drawn(grid_figure(frame, "p_uc_max_pa", "cfg.tool.orifice_diameter_m",
                             ["cfg.tool.leak_area_m2"]))
    ax = fig.axes[0]
    assert ax.get_xlabel() == "upper orifice diameter [mm]"
    assert ax.get_ylabel() == "P_UC max [kPa]"
    line = ax.get_lines()[0]
    assert np.allclose(line.get_xdata(), [4.0, 4.5, 5.0])  # mm
    sel = frame[frame["cfg.tool.leak_area_m2"] == 1e-9]
    assert np.allclose(line.get_ydata(), sel["p_uc_max_pa"] / 1e3)  # kPa
    assert "= 1e-09 m²" not in " ".join(t.get_text() for t in ax.get_legend().get_texts())
    _assert_no_offset(fig)
    _close(fig)
    # a log axis in mm² is labelled with plain numbers, not 10⁻³
    fig = _drawn(grid_figure(frame, "p_uc_max_pa", "cfg.tool.leak_area_m2",
                             ["cfg.tool.orifice_diameter_m"]))
    ax = fig.axes[0]
    assert ax.get_xscale() == "log" and ax.get_xlabel().endswith("[mm²]")
    labels = [t.get_text() for t in ax.get_xticklabels() if t.get_text()]
    assert labels and "0.001" in labels and "1" in labels
    _assert_no_offset(fig)
    _close(fig)
    # the regime map over a pressure and a length
    rng = np.random.default_rng(2)
    rmap = pd.DataFrame({"cfg.tool.orifice_diameter_m": rng.uniform(0.004, 0.006, 30),
                         "cfg.tool.atmospheric_pressure_pa": rng.uniform(101_000, 101_600, 30)})
    rmap["regime"] = np.where(rmap["cfg.tool.orifice_diameter_m"] > 0.0045, "working", "sealed")
    fig = _drawn(regime_map_figure(rmap, "cfg.tool.orifice_diameter_m",
                                   "cfg.tool.atmospheric_pressure_pa"))
    ax = fig.axes[0]
    assert ax.get_xlabel() == "upper orifice diameter [mm]"
    assert ax.get_ylabel() == "atmospheric pressure [kPa]"
    xy = np.vstack([c.get_offsets() for c in ax.collections])
    assert xy[:, 0].min() >= 4.0 and xy[:, 0].max() <= 6.0
    assert xy[:, 1].min() >= 101.0 and xy[:, 1].max() <= 101.6
    _assert_no_offset(fig)
    _close(fig)


def test_sobol_and_morris_figures_in_kpa_and_mm_without_offset(sobol_study):
    _, _, results, conv, _ = sobol_study
    r = results["p_uc_max_pa"]
    figs = [sobol_bar_figure(r, "p_uc_max_pa"), s2_figure(r, "p_uc_max_pa"),
            convergence_figure(conv["p_uc_max_pa"], "p_uc_max_pa", 0.95)]
    for fig in figs:
        _drawn(fig)
        _assert_no_offset(fig)
        assert "P_UC max [kPa]" in fig.axes[0].get_title()
    ticks = [t.get_text() for t in figs[0].axes[0].get_yticklabels()]
    assert "upper orifice diameter [mm]" in ticks and not any(t.endswith("[m]") for t in ticks)
    legend = [t.get_text() for t in figs[2].axes[0].get_legend().get_texts()]
    assert "upper orifice diameter [mm]" in legend
    # the CI half-width axis is logarithmic and labelled 0.1, 0.2, ..., not 10⁻¹
    ax2 = figs[2].axes[1]
    assert ax2.get_yscale() == "log"
    assert any(t.get_text() == "0.1" for t in ax2.get_yticklabels(which="both"))
    for fig in figs:
        _close(fig)
    # Morris: mu* and sigma in kPa
    problem, samples, _ = morris_design(FACTORS, trajectories=8, levels=4, seed=3)
    y = 3.0e5 + 2.0e4 * ishigami(_unit_square(samples, FACTORS))
    df = analyze_morris(problem, samples, {"p_uc_max_pa": y}, num_resamples=30,
                        seed=3)["p_uc_max_pa"]
    fig = _drawn(morris_figure(df, "p_uc_max_pa"))
    ax, ax2 = fig.axes
    assert ax.get_xlabel().startswith("mu* of P_UC max [kPa]")
    assert ax2.get_xlabel() == "mu* [kPa]" and ax2.get_ylabel().startswith("sigma [kPa]")
    widths = sorted(p.get_width() for p in ax.patches)
    assert np.allclose(widths, sorted(df["mu_star"] / 1e3))
    _assert_no_offset(fig)
    _close(fig)


def test_plain_axes_removes_an_offset():
    import matplotlib.pyplot as plt

    fig, ax = plt.subplots()
    ax.plot([1.0e6, 1.0e6 + 1.0], [0.0, 1.0])
    fig.canvas.draw()
    assert ax.xaxis.get_offset_text().get_text() != ""  # matplotlib's default
    plain_axes(fig)
    fig.canvas.draw()
    assert ax.xaxis.get_offset_text().get_text() == ""
    _close(fig)


# --------------------------------------------------------------------------------------
# (c) every plot is titled with the study's description
# --------------------------------------------------------------------------------------
def test_short_description():
    short = short_description(DESCRIPTION)
    assert len(short) <= TITLE_CHARS and short.endswith("…") and "\n" not in short
    assert short.startswith("Which of the orifice diameter, the blow rate")
    assert short_description("  a short\n question ") == "a short question"
    assert short_description("") == ""


def _record_titles(monkeypatch, *modules) -> list[tuple[str, str, list[str]]]:
    """Wrap ``save_figure`` in the report modules: ``(file name, figure title, other
    figure texts)`` of every plot written."""
    seen = []
    for module in modules:
        original = module.save_figure

        def spy(fig, path, _original=original):
            sup = fig._suptitle.get_text() if fig._suptitle is not None else ""
            seen.append((path.name, sup, [t.get_text() for t in fig.texts]))
            return _original(fig, path)

        monkeypatch.setattr(module, "save_figure", spy)
    return seen


def _assert_titled(seen, pngs) -> None:
    assert {name for name, _, _ in seen} == set(pngs)
    short = short_description(DESCRIPTION)
    for name, sup, texts in seen:
        assert sup == short, name
        assert STUDY_ID not in sup, name  # the id is not the title ...
        assert f"study {STUDY_ID}" in texts, name  # ... but small print below


def test_sobol_plots_are_titled_with_the_description(sobol_study, tmp_path, monkeypatch):
    _, _, results, conv, frame = sobol_study
    seen = _record_titles(monkeypatch, sobol_module, regime_map_module)
    path = write_sobol_report(tmp_path, results, convergence=conv, factors=FACTORS, seed=1,
                              frame=frame, title="Sobol' indices", study_id=STUDY_ID,
                              description=DESCRIPTION, conditional_resamples=10)
    _assert_titled(seen, [p.name for p in tmp_path.glob("*.png")])
    assert len(seen) == 7  # bars, S2, convergence per metric, and the regime map
    text = path.read_text()
    assert " ".join(DESCRIPTION.split()) in text  # in full under the title


def test_grid_and_morris_plots_are_titled_with_the_description(tmp_path, monkeypatch):
    frame = _weak_grid()
    seen = _record_titles(monkeypatch, grid_module)
    write_grid_report(tmp_path / "grid", frame, factors=["cfg.tool.speed_bpm", "cfg.hav.push_n"],
                      metrics=["p_uc_max_pa"], title="Grid study grid-1", study_id=STUDY_ID,
                      description=DESCRIPTION)
    _assert_titled(seen, [p.name for p in (tmp_path / "grid").glob("*.png")])
    assert any(name == "regime_map.png" for name, _, _ in seen)
    seen.clear()
    seen = _record_titles(monkeypatch, morris_module)
    problem, samples, _ = morris_design(FACTORS, trajectories=6, levels=4, seed=3)
    y = ishigami(_unit_square(samples, FACTORS))
    results = analyze_morris(problem, samples, {"p_uc_max_pa": 3e5 + 2e4 * y},
                             num_resamples=20, seed=3)
    write_morris_report(tmp_path / "morris", results, factors=FACTORS, study_id=STUDY_ID,
                        description=DESCRIPTION)
    _assert_titled(seen, ["morris_p_uc_max_pa.png"])


# --------------------------------------------------------------------------------------
# (d) the grid's mean line is the working runs', the weak regimes drawn apart
# --------------------------------------------------------------------------------------
def _weak_grid() -> pd.DataFrame:
    """Three push forces (repeats) at each of four blow rates: at 1300 bpm one run is
    sealed, at 2600 bpm every run is sealed; the sealed runs' pressure is far lower."""
    rows = []
    for speed in (1300.0, 1733.0, 2167.0, 2600.0):
        for push in (50.0, 75.0, 100.0):
            sealed = speed == 2600.0 or (speed == 1300.0 and push == 100.0)
            p = 3.0e5 + 40.0 * speed + 200.0 * push - (1.5e5 if sealed else 0.0)
            rows.append({"status": "weak-regime" if sealed else "ok",
                         "regime": "sealed" if sealed else "working", "orbit": "periodic",
                         "cfg.tool.speed_bpm": speed, "cfg.hav.push_n": push,
                         "p_uc_max_pa": p})
    return pd.DataFrame(rows)


def _working_mean(frame: pd.DataFrame) -> pd.Series:
    """The mean P_UC max of the working runs per blow rate, in kPa, NaN without any."""
    speeds = sorted(frame["cfg.tool.speed_bpm"].unique())
    working = frame[frame["regime"] == "working"]
    return working.groupby("cfg.tool.speed_bpm")["p_uc_max_pa"].mean().reindex(speeds) / 1e3


@pytest.mark.parametrize("mode", ["band", "lines"])
def test_grid_mean_line_averages_the_working_runs_only(mode):
    frame = _weak_grid()
    expected = _working_mean(frame)
    others = ["cfg.hav.push_n"] if mode == "band" else []
    fig = grid_figure(frame, "p_uc_max_pa", "cfg.tool.speed_bpm", others, None, mode)
    ax = fig.axes[0]
    lines = [ln for ln in ax.get_lines() if not ln.get_label().startswith("_")]
    assert len(lines) == 1
    x, y = np.asarray(lines[0].get_xdata(), float), np.asarray(lines[0].get_ydata(), float)
    assert np.allclose(x, expected.index)
    # the working runs' mean, and a gap where every run is sealed: no line through them
    assert np.allclose(y[:3], expected.to_numpy()[:3])
    assert np.isnan(y[3]) and np.isnan(expected.iloc[3])
    all_rows = frame.groupby("cfg.tool.speed_bpm")["p_uc_max_pa"].mean() / 1e3
    assert not np.isclose(y[0], all_rows.iloc[0])  # the mixed mean would be lower
    # the weak-regime runs are drawn apart, each where it is, with a legend entry
    weak = frame[frame["status"] == "weak-regime"]
    points = np.vstack([c.get_offsets() for c in ax.collections if c.get_label().startswith(
        "sealed")])
    assert sorted(map(tuple, points.round(6))) == sorted(zip(
        weak["cfg.tool.speed_bpm"], (weak["p_uc_max_pa"] / 1e3).round(6), strict=True))
    legend = ax.get_legend()
    texts = [t.get_text() for t in legend.get_texts()]
    assert f"sealed regime ({len(weak)} runs)" in texts
    assert "working runs only" in legend.get_title().get_text()
    _close(fig)


def test_grid_report_tables_and_csv_give_the_working_mean(tmp_path):
    frame = _weak_grid()
    expected = _working_mean(frame)
    text = write_grid_report(tmp_path, frame, factors=["cfg.tool.speed_bpm"],
                             metrics=["p_uc_max_pa"], title="g").read_text()
    table = text.split("Table: P_UC max [Pa] by blow rate", 1)[1]
    assert "of the working runs only" in table.splitlines()[0]
    row = next(ln for ln in table.splitlines() if ln.startswith("| 1300 |"))
    assert row == f"| 1300 | {1e3 * expected.iloc[0]:.4g} |"
    assert "| 2600 | no working run |" in table
    csv = pd.read_csv(tmp_path / "grid_summary.csv").set_index("level")
    assert np.allclose(csv["mean_working"].iloc[:3] / 1e3, expected.iloc[:3])
    assert math.isnan(csv.loc[2600.0, "mean_working"])
    assert list(csv["n_working"]) == [2, 3, 3, 0] and list(csv["n_weak"]) == [1, 0, 0, 3]
    assert list(csv["n"]) == [3, 3, 3, 3]  # every plotted run, as before


# --------------------------------------------------------------------------------------
# (d) the Sobol' report opens with a one-screen summary; plot titles say what they show
# --------------------------------------------------------------------------------------
def test_sobol_report_opens_with_a_one_screen_summary(sobol_study, tmp_path):
    """Before the reading guide and the details: per metric its verdict and top factors,
    the regime shares and the exposure verdict, in one screen (at most 40 lines)."""
    _, _, results, conv, frame = sobol_study
    frame = frame.assign(**{"cfg.exposure.daily_hours": 4.0})
    text = write_sobol_report(tmp_path, results, convergence=conv, factors=FACTORS, seed=1,
                              frame=frame, title="Sobol' indices", study_id=STUDY_ID,
                              description=DESCRIPTION, conditional_resamples=10).read_text()
    summary = text[text.index("## Summary"):text.index("**How to read this report.**")]
    assert text.index("## Summary") < text.index("## Verdicts")
    assert len(summary.strip().splitlines()) <= 40
    for m in METRICS:
        row = next(ln for ln in summary.splitlines() if ln.startswith(f"| {column_label(m)} |"))
        assert ("converged" in row or "not converged" in row) and row.count(",") >= 2, row
    assert "Regimes: working cycle" in summary and "sealed" in summary
    assert "| model, axis factor 1.0 |" in summary
    assert "| laboratory-scaled, axis factor 1.7 |" in summary
    assert "Median working run: A(8) at 4 h, axis factor 1.0:" in summary
    assert "run(s) not chipping (sealed:" in summary and "Validation:" in summary


def test_ecdf_plot_names_its_metric_and_its_legend_covers_no_curve(tmp_path, monkeypatch):
    import hammerstudy.report.uncertainty as uncertainty_module

    figures = []

    def keep(fig, path):
        figures.append(fig)
        return path

    monkeypatch.setattr(uncertainty_module, "save_figure", keep)
    values = np.linspace(1.0, 9.0, 200)
    titles = []
    for metric in ("a8_m_s2", "handle_acc_hw_rms_m_s2"):
        uncertainty_module._ecdf_figure(values, metric, tmp_path / "x.png", 0.95, STUDY_ID)
        fig = figures[-1]
        ax = fig.axes[0]
        titles.append(ax.get_title())
        assert ax.get_title().startswith(display_label(metric).split(" [")[0])
        assert "200 rows" in ax.get_title()
        fig.canvas.draw()
        legend = ax.get_legend().get_window_extent()
        assert legend.y1 < ax.get_window_extent().y0  # below the axes, off every curve
        assert f"uncertainty study {STUDY_ID}" in [t.get_text() for t in fig.texts]
        _close(fig)
    assert titles[0] != titles[1]


def test_pareto_plot_title_says_what_it_shows():
    from types import SimpleNamespace

    from hammerstudy.report.search import _plot_title

    spec = SimpleNamespace(objectives=[SimpleNamespace(metric="handle_acc_hw_rms_m_s2"),
                                       SimpleNamespace(metric="blow_energy_j")],
                           description=DESCRIPTION)
    title = _plot_title(SimpleNamespace(study_file=spec, study_id="opt-1"), 160, 12)
    first, second = title.split("\n")
    assert first == ("Pareto front of handle a_hw and blow energy: 12 of 160 trials "
                     "(study opt-1)")
    assert second == short_description(DESCRIPTION)


@pytest.mark.parametrize(("value", "half_width", "text"), [
    (3.40712, 0.05863, "3.407 ± 0.059"),     # the optimize report's "3.407 ± 0.05863"
    (1755.3, 23.4, "1755 ± 23"),
    (483007.0, 1234.0, "483000 ± 1200"),
    (0.4911, 0.0152, "0.491 ± 0.015"),
    (2.0, 0.0996, "2.00 ± 0.10"),            # rounds up to 0.10: still two digits
    (-3.2, 0.11, "-3.20 ± 0.11"),
    (7.0, 0.0, "7"),                         # no interval: the value alone
    (5.123, math.nan, "5.123"),
    (math.nan, 0.1, "n/a"),
])
def test_a_value_is_rounded_to_its_uncertainty(value, half_width, text):
    from hammerstudy.report.common import fmt_pm

    assert fmt_pm(value, half_width) == text
