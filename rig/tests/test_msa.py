"""Gauge R&R (tiptrack.analysis.msa): the ANOVA against statsmodels, the variance components against known ones
over seeded draws, the AIAG MSA 4th ed. example, the pooling rule, the refusals and `tiptrack msa analyse`."""

from __future__ import annotations

import csv
import json
import math
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from statsmodels.formula.api import ols
from statsmodels.stats.anova import anova_lm
from typer.testing import CliRunner

from tiptrack.analysis.msa import (
    Observation,
    Study,
    acceptance,
    anova,
    anova_gauge_rr,
    build_study,
    range_figures,
    range_gauge_rr,
    tolerance_from,
)
from tiptrack.analysis.msa_constants import d2, d2_star_single, range_constants
from tiptrack.analysis.msa_csv import read_observations
from tiptrack.cli import app
from tiptrack.errors import InputError

# AIAG MSA 4th ed., the worked gauge R&R study: appraiser -> trials -> parts 1..10
AIAG = {
    "A": [[0.29, -0.56, 1.34, 0.47, -0.80, 0.02, 0.59, -0.31, 2.26, -1.36],
          [0.41, -0.68, 1.17, 0.50, -0.92, -0.11, 0.75, -0.20, 1.99, -1.25],
          [0.64, -0.58, 1.27, 0.64, -0.84, -0.21, 0.66, -0.17, 2.01, -1.31]],
    "B": [[0.08, -0.47, 1.19, 0.01, -0.56, -0.20, 0.47, -0.63, 1.80, -1.68],
          [0.25, -1.22, 0.94, 1.03, -1.20, 0.22, 0.55, 0.08, 2.12, -1.62],
          [0.07, -0.68, 1.34, 0.20, -1.28, 0.06, 0.83, -0.34, 2.19, -1.50]],
    "C": [[0.04, -1.38, 0.88, 0.14, -1.46, -0.29, 0.02, -0.46, 1.77, -1.49],
          [-0.11, -1.13, 1.09, 0.20, -1.07, -0.67, 0.01, -0.56, 1.45, -1.77],
          [-0.15, -0.96, 0.67, 0.11, -1.45, -0.49, 0.21, -0.49, 1.87, -2.16]],
}


def aiag_observations() -> list[Observation]:
    return [Observation(f"P{p + 1:02d}", station, str(t + 1), v) for station, trials in AIAG.items()
            for t, values in enumerate(trials) for p, v in enumerate(values)]


def synthetic(rng: np.random.Generator, sigmas: dict[str, float], parts: int = 10, appraisers: int = 3,
              trials: int = 3) -> Study:
    """y = 5 + P_i + O_j + PO_ij + e_ijk with normal effects of the given sigmas (PV, AV, INT, EV)."""
    y = (5.0 + rng.normal(0, sigmas["PV"], (parts, 1, 1)) + rng.normal(0, sigmas["AV"], (1, appraisers, 1))
         + rng.normal(0, sigmas["INT"], (parts, appraisers, 1)) + rng.normal(0, sigmas["EV"],
                                                                             (parts, appraisers, trials)))
    return Study(tuple(f"U{i:02d}" for i in range(parts)), tuple(f"S{j}" for j in range(appraisers)),
                 tuple(str(k + 1) for k in range(trials)), y)


def frame(study: Study) -> pd.DataFrame:
    return pd.DataFrame([{"unit": u, "station": s, "repeat": t, "value": study.values[i, j, k]}
                         for i, u in enumerate(study.parts) for j, s in enumerate(study.appraisers)
                         for k, t in enumerate(study.trials)])


def test_anova_matches_statsmodels_with_and_without_the_interaction() -> None:
    study = synthetic(np.random.default_rng(11), {"PV": 1.0, "AV": 0.3, "INT": 0.2, "EV": 0.15})
    table = anova(study, pooling_alpha=1.0)
    reference = anova_lm(ols("value ~ C(unit) * C(station)", data=frame(study)).fit())
    names = {"part": "C(unit)", "appraiser": "C(station)", "part x appraiser": "C(unit):C(station)",
             "repeatability": "Residual"}
    error_ms = table.row("repeatability").ms
    inter_ms = table.row("part x appraiser").ms
    for source, label in names.items():
        row = table.row(source)
        assert row.ss == pytest.approx(reference.loc[label, "sum_sq"], rel=1e-10)
        assert row.df == reference.loc[label, "df"]
    # statsmodels tests every term against the residual; AIAG tests part and appraiser against the interaction
    for source in ("part", "appraiser"):
        assert table.row(source).f == pytest.approx(reference.loc[names[source], "F"] * error_ms / inter_ms,
                                                    rel=1e-9)
    assert table.row("part x appraiser").f == pytest.approx(reference.loc["C(unit):C(station)", "F"], rel=1e-9)
    assert table.row("part x appraiser").p == pytest.approx(reference.loc["C(unit):C(station)", "PR(>F)"],
                                                            rel=1e-6)
    assert table.row("total").ss == pytest.approx(float(reference["sum_sq"].sum()), rel=1e-10)

    additive = synthetic(np.random.default_rng(12), {"PV": 1.0, "AV": 0.3, "INT": 0.0, "EV": 0.15})
    pooled = anova(additive, pooling_alpha=0.0)
    assert pooled.pooled
    reduced = anova_lm(ols("value ~ C(unit) + C(station)", data=frame(additive)).fit())
    for source, label in (("part", "C(unit)"), ("appraiser", "C(station)"), ("repeatability", "Residual")):
        row = pooled.row(source, reduced=True)
        assert row.ss == pytest.approx(reduced.loc[label, "sum_sq"], rel=1e-10)
        assert row.df == reduced.loc[label, "df"]
        if source != "repeatability":
            assert row.f == pytest.approx(reduced.loc[label, "F"], rel=1e-9)
            assert row.p == pytest.approx(reduced.loc[label, "PR(>F)"], rel=1e-6, abs=1e-300)


def test_variance_components_recover_the_known_ones_over_seeded_draws() -> None:
    sigmas = {"PV": 1.0, "AV": 0.3, "INT": 0.2, "EV": 0.15}
    rng = np.random.default_rng(2024)
    draws = 200
    estimates = {name: np.empty(draws) for name in sigmas}
    for n in range(draws):
        study = synthetic(rng, sigmas)
        result = anova_gauge_rr(study, anova(study, pooling_alpha=1.0))
        for name in sigmas:
            estimates[name][n] = result.component(name).variance
    for name, sigma in sigmas.items():
        values = estimates[name]
        standard_error = values.std(ddof=1) / math.sqrt(draws)
        # the EMS estimators are unbiased; setting the rare negative estimates to 0 adds a bias far below one SE
        assert abs(values.mean() - sigma**2) < 4.0 * standard_error, (name, values.mean(), sigma**2,
                                                                      standard_error)


def test_aiag_example_anova() -> None:
    study = build_study(aiag_observations())
    table = anova(study)
    assert table.pooled  # the manual's interaction F = 0.434: pooled
    printed = {"part": (88.3619, 9, 492.29), "appraiser": (3.1673, 2, 79.41), "part x appraiser": (0.3590, 18, 0.434)}
    for source, (ss, df, f) in printed.items():
        row = table.row(source)
        assert row.ss == pytest.approx(ss, abs=5e-5) and row.df == df and row.f == pytest.approx(f, abs=5e-3)
    assert table.row("repeatability").ss == pytest.approx(2.7589, abs=5e-5)
    assert table.row("total").ss == pytest.approx(94.6471, abs=5e-5)
    result = anova_gauge_rr(study, table)
    # the manual's variance estimates: tau^2 (repeatability), nu^2 (appraiser), omega^2 (interaction), part
    for name, variance in (("EV", 0.039973), ("AV", 0.051455), ("INT", 0.0), ("GRR", 0.09143), ("PV", 1.086446)):
        assert result.component(name).variance == pytest.approx(variance, abs=5e-6)
    assert result.ndc == 4  # floor(1.41 x 1.04233 / 0.30237)


def test_aiag_example_average_and_range() -> None:
    study = build_study(aiag_observations())
    figures = range_figures(study)
    assert figures.appraiser_ranges == pytest.approx((0.184, 0.513, 0.328), abs=1e-9)
    assert figures.r_bar_bar == pytest.approx(0.3417, abs=5e-5)
    assert figures.x_diff == pytest.approx(0.4447, abs=5e-5)
    assert figures.r_part == pytest.approx(3.511, abs=5e-4)
    limits = tolerance_from(study, tolerance=8.0)
    result = range_gauge_rr(study, limits)
    # printed with the 4-decimal K constants: EV 0.20188, AV 0.22963, GRR 0.30575, PV 1.10456, TV 1.14610
    for name, sigma in (("EV", 0.2019), ("AV", 0.2297), ("GRR", 0.3058), ("PV", 1.1046), ("TV", 1.1461)):
        assert result.component(name).sigma == pytest.approx(sigma, abs=2e-4)
    assert result.component("GRR").percent_study_variation == pytest.approx(26.7, abs=0.05)
    assert result.ndc == 5
    assert acceptance(result.component("GRR").percent_study_variation) == "conditionally acceptable"


def test_range_constants_are_the_printed_ones() -> None:
    assert d2(2) == pytest.approx(2 / math.sqrt(math.pi), rel=1e-9)
    assert d2_star_single(2) == pytest.approx(math.sqrt(2), rel=1e-4)
    k3 = {2: 0.7071, 3: 0.5231, 4: 0.4467, 5: 0.4030, 6: 0.3742, 7: 0.3534, 8: 0.3375, 9: 0.3249, 10: 0.3146}
    for parts, printed in k3.items():
        assert 1 / d2_star_single(parts) == pytest.approx(printed, abs=1.5e-4)
    constants = range_constants(3, 2, 10)
    assert (constants.k1, constants.k2) == pytest.approx((0.5908, 0.7071), abs=1e-4)
    assert range_constants(2, 3, 2).k1 == pytest.approx(0.8862, abs=1e-4)


def test_pooling_rule_follows_the_interaction_p_value() -> None:
    additive = synthetic(np.random.default_rng(5), {"PV": 1.0, "AV": 0.3, "INT": 0.0, "EV": 0.2})
    full = anova(additive, pooling_alpha=1.0)
    p_interaction = full.row("part x appraiser").p
    assert p_interaction is not None
    assert anova(additive, pooling_alpha=p_interaction * 0.999).pooled
    assert not anova(additive, pooling_alpha=p_interaction).pooled  # pooled only when p > alpha
    interacting = synthetic(np.random.default_rng(6), {"PV": 1.0, "AV": 0.3, "INT": 0.5, "EV": 0.1})
    table = anova(interacting)
    assert not table.pooled and table.row("part x appraiser").p < 0.25
    assert anova_gauge_rr(interacting, table).component("INT").variance > 0
    pooled = anova_gauge_rr(additive, anova(additive, pooling_alpha=0.0))
    assert pooled.component("INT").variance == 0.0
    error, interaction = full.row("repeatability"), full.row("part x appraiser")
    assert pooled.component("EV").variance == pytest.approx((error.ss + interaction.ss) / (error.df + interaction.df),
                                                            rel=1e-12)


def test_negative_estimates_are_set_to_zero() -> None:
    study = synthetic(np.random.default_rng(3), {"PV": 1.0, "AV": 0.0, "INT": 0.0, "EV": 0.2})
    study.values[:, :, :] -= study.values.mean(axis=(0, 2), keepdims=True) - study.values.mean()  # no appraiser
    result = anova_gauge_rr(study, anova(study, pooling_alpha=1.0))
    assert result.component("AV").variance == 0.0
    assert result.component("GRR").variance == pytest.approx(result.component("EV").variance
                                                             + result.component("INT").variance)


def test_refusals() -> None:
    observations = aiag_observations()
    with pytest.raises(InputError, match=r"unit 'P03' at station 'B' has no repeat '2'"):
        build_study([o for o in observations if (o.part, o.appraiser, o.trial) != ("P03", "B", "2")])
    with pytest.raises(InputError, match="appears twice"):
        build_study(observations + observations[:1])
    with pytest.raises(InputError, match="at least 2 stations"):
        build_study([o for o in observations if o.appraiser == "A"])
    with pytest.raises(InputError, match="not a finite number"):
        build_study(observations[1:] + [Observation("P01", "A", "1", float("nan"))])
    study = build_study(observations)
    with pytest.raises(InputError, match="not both"):
        tolerance_from(study, tolerance=1.0, low=0.0)
    with pytest.raises(InputError, match="must exceed"):
        tolerance_from(study, low=1.0, high=0.5)
    with pytest.raises(InputError, match="not inside the one-sided limit"):
        tolerance_from(study, high=-5.0)
    with pytest.raises(InputError, match="positive"):
        tolerance_from(study, tolerance=0.0)
    one_sided = tolerance_from(study, high=4.0)
    assert one_sided is not None
    assert one_sided.width == pytest.approx(2 * (4.0 - study.values.mean()))


def _write_tidy(path: Path, observations: list[Observation], name: str = "tip_error") -> Path:
    with path.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["unit", "station", "repeat", "measurement", "value"])
        writer.writerow(["P01", "A", "1", "other", "1.0"])
        for o in observations:
            writer.writerow([o.part, o.appraiser, o.trial, name, repr(o.value)])
    return path


def test_csv_refusals(tmp_path: Path) -> None:
    tidy = _write_tidy(tmp_path / "study.csv", aiag_observations())
    with pytest.raises(InputError, match="the file has: other, tip_error"):
        read_observations(tidy, "missing")
    bad = tmp_path / "bad.csv"
    bad.write_text("unit,station,measurement,value\nP01,A,x,1\n")
    with pytest.raises(InputError, match="missing columns repeat"):
        read_observations(bad, "x")
    text = tmp_path / "text.csv"
    text.write_text("unit,station,repeat,measurement,value\nP01,A,1,x,abc\n")
    with pytest.raises(InputError, match=r"line 2, column value"):
        read_observations(text, "x")


def test_export_shape_maps_serial_station_and_run_order(tmp_path: Path) -> None:
    path = tmp_path / "export.csv"
    with path.open("w", newline="") as stream:
        writer = csv.writer(stream)
        writer.writerow(["run_id", "serial", "station", "started", "name", "value", "unit"])
        for n, o in enumerate(reversed(aiag_observations())):
            writer.writerow([f"run{n:03d}", o.part, o.appraiser, f"2025-01-01T00:00:0{o.trial}+00:00", "tip_error",
                             repr(o.value), "mm"])
    study = build_study(read_observations(path, "tip_error"))
    assert study.values == pytest.approx(build_study(aiag_observations()).values)


def test_msa_analyse_command(tmp_path: Path) -> None:
    tidy = _write_tidy(tmp_path / "study.csv", aiag_observations())
    result = CliRunner().invoke(app, ["msa", "analyse", "--csv", str(tidy), "--measurement", "tip_error",
                                      "--low", "-4", "--high", "4", "--json", str(tmp_path / "out" / "msa.json"),
                                      "--plots", str(tmp_path / "plots")], catch_exceptions=False)
    assert result.exit_code == 0, result.output
    assert "interaction pooled" in result.output and "conditionally acceptable" in result.output
    document = json.loads((tmp_path / "out" / "msa.json").read_text())
    assert document["interaction_pooled"] and document["results"][1]["ndc"] == 5
    assert document["results"][0]["tolerance"]["width"] == 8.0
    for chart in ("tip_error-components.png", "tip_error-by-unit.png", "tip_error-range.png"):
        assert (tmp_path / "plots" / chart).read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    missing = CliRunner().invoke(app, ["msa", "analyse", "--csv", str(tidy), "--measurement", "tip_error",
                                       "--tolerance", "1", "--low", "0"])
    assert missing.exit_code != 0 and "not both" in str(missing.exception)
