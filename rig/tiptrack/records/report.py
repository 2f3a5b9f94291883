"""The run's report (``report.html``): one self-contained HTML file (no scripts, no external files; plots are
matplotlib PNGs embedded as base64) that an auditor can open anywhere.

Contents: the verdict, the phases (including those that never ran), every measurement with limits and
outcome (with the expanded uncertainty a measurement was judged with), and the plots: Allan deviation, bias and
scale factor against temperature (soak and ramp), calibration residuals, the registration's residuals per pose,
per trial run the trajectory against the reference (the stage's encoders), the error against time with alarm
episodes and the reference's uncertainty budget, the error histogram, and the static accuracy per pose. The plot
data comes from the phases' ``to_report()`` (see docs/production-run.md); a plot whose data is absent says so.
"""

from __future__ import annotations

import base64
import html
import io
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np

from tiptrack.records.atomic import write_atomic

AXES = ("x", "y", "z")
_OUTCOME_COLOURS = {"PASS": "#1a7f37", "MARGINAL": "#9a6700", "INCONCLUSIVE": "#9a6700", "FAIL": "#cf222e", "ERROR": "#cf222e",
                    "ABORTED": "#cf222e", "RUNNING": "#0969da", "NOT_RUN": "#6e7781", "SKIPPED": "#6e7781",
                    "INFO": "#6e7781"}


def _figure_png(draw: Callable[[Any], None], size: tuple[float, float] = (7.0, 3.6)) -> str:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    figure = plt.figure(figsize=size, dpi=96)
    try:
        draw(figure)
        if figure.get_layout_engine() is None:  # a plot that lays itself out (constrained) keeps its own
            figure.tight_layout()
        buffer = io.BytesIO()
        figure.savefig(buffer, format="png")
    finally:
        plt.close(figure)
    return base64.b64encode(buffer.getvalue()).decode()


def _array(value: Any) -> np.ndarray:
    return np.asarray(value if value is not None else [], dtype=float)


def _try_array(value: Any) -> np.ndarray:
    """For deciding what to draw: data that is not numbers counts as none (the plot itself says why)."""
    try:
        return _array(value)
    except (TypeError, ValueError):
        return np.empty(0)


# ------------------------------------------------------------------------------------------------- plots
def _plot_allan(data: dict[str, Any]) -> Callable[[Any], None]:
    def draw(figure: Any) -> None:
        tau = _array(data["tau_s"])
        for column, (key, label, scale, unit) in enumerate((("gyro_adev", "gyro", np.degrees(1.0) * 3600.0, "deg/h"),
                                                             ("accel_adev", "accel", 1e3 / 9.80665, "mg"))):
            ax = figure.add_subplot(1, 2, column + 1)
            values = _array(data.get(key)).reshape(len(tau), -1) if key in data else np.empty((0, 0))
            for i in range(values.shape[1]):
                ax.loglog(tau, values[:, i] * scale, label=AXES[i] if i < 3 else str(i))
            ax.set_xlabel("tau [s]")
            ax.set_ylabel(f"{label} Allan deviation [{unit}]")
            ax.grid(True, which="both", alpha=0.3)
            if values.size:
                ax.legend(fontsize=8)
    return draw


def _plot_thermal(data: dict[str, Any], title: str) -> Callable[[Any], None]:
    panels = (("gyro_bias", "gyro bias [deg/s]", np.degrees(1.0)), ("accel_bias", "accel bias [mg]", 1e3 / 9.80665),
              ("gyro_scale", "gyro scale factor [ppm]", 1e6), ("accel_scale", "accel scale factor [ppm]", 1e6))

    def draw(figure: Any) -> None:
        temperature = _array(data.get("temperature_c"))
        model_t = _array(data.get("model_temperature_c"))
        for index, (key, label, scale) in enumerate(panels):
            ax = figure.add_subplot(2, 2, index + 1)
            values = _array(data.get(key))
            if values.size and temperature.size:
                values = values.reshape(len(temperature), -1)
                for i in range(values.shape[1]):
                    ax.plot(temperature, values[:, i] * scale, ".", ms=3, label=AXES[i] if i < 3 else str(i))
                model = _array(data.get("model_" + key))
                if model.size and model_t.size:
                    model = model.reshape(len(model_t), -1)
                    ax.set_prop_cycle(None)
                    for i in range(model.shape[1]):
                        ax.plot(model_t, model[:, i] * scale, "-", lw=1)
                ax.legend(fontsize=7)
            else:
                ax.text(0.5, 0.5, "no data", ha="center", va="center", transform=ax.transAxes, color="#6e7781")
            ax.set_xlabel("temperature [degC]", fontsize=8)
            ax.set_ylabel(label, fontsize=8)
            ax.tick_params(labelsize=7)
            ax.grid(True, alpha=0.3)
        figure.suptitle(title, fontsize=10)
    return draw


def _plot_residuals(data: dict[str, Any]) -> Callable[[Any], None]:
    def draw(figure: Any) -> None:
        ax = figure.add_subplot(1, 1, 1)
        names = [n for n in data if _try_array(data[n]).size]
        values = [_array(data[n]).ravel() for n in names]
        ax.boxplot(values, showfliers=True)
        ax.set_xticks(range(1, len(names) + 1), names, rotation=20, fontsize=7)
        ax.set_ylabel("residual (units as named)")
        ax.axhline(0.0, color="k", lw=0.5)
        ax.grid(True, alpha=0.3)
    return draw


def _plot_trajectory(data: dict[str, Any], label: str) -> Callable[[Any], None]:
    def draw(figure: Any) -> None:
        tip = _array(data.get("tip_m")).reshape(-1, 3) * 1e3
        truth = _array(data.get("reference_m")).reshape(-1, 3) * 1e3
        ax = figure.add_subplot(1, 2, 1)
        ax.plot(truth[:, 0], truth[:, 1], "k-", lw=1, label="reference (stage encoders)")
        ax.plot(tip[:, 0], tip[:, 1], "-", lw=0.8, color="#0969da", label="fused tip")
        ax.set_xlabel("x [mm]")
        ax.set_ylabel("y [mm]")
        ax.set_aspect("equal", adjustable="datalim")
        ax.legend(fontsize=7)
        ax.grid(True, alpha=0.3)
        ax = figure.add_subplot(1, 2, 2)
        t = _array(data.get("t_s"))
        if t.size == truth.shape[0]:
            ax.plot(t, truth[:, 2], "k-", lw=1, label="reference z")
        if t.size == tip.shape[0]:
            ax.plot(t, tip[:, 2], "-", lw=0.8, color="#0969da", label="fused z")
        ax.set_xlabel("t [s]")
        ax.set_ylabel("z [mm]")
        ax.legend(fontsize=7)
        ax.grid(True, alpha=0.3)
        figure.suptitle(f"trajectory against the reference: {label}", fontsize=10)
    return draw


def _alarm_strip(ax: Any, alarm: Any, t_range: tuple[float, float]) -> None:
    """The integrity alarm as a band on its own strip (red where it is up), readable however short or long."""
    spans = [(float(a), max(float(b) - float(a), 1e-3)) for a, b in (alarm or []) if b is not None]
    spans = [(a, w) for a, w in spans if a + w >= t_range[0] and a <= t_range[1]]
    ax.broken_barh(spans, (0.0, 1.0), color="#cf222e")
    ax.set_xlim(*t_range)
    ax.set_ylim(0.0, 1.0)
    ax.set_yticks([0.5], ["alarm"], fontsize=7)
    up = sum(min(a + w, t_range[1]) - max(a, t_range[0]) for a, w in spans)
    share = up / max(t_range[1] - t_range[0], 1e-9)
    ax.text(0.995, 0.5, f"up {100 * share:.0f} % of this span, {len(spans)} episode(s)", transform=ax.transAxes,
            ha="right", va="center", fontsize=7, color="#1f2328",
            bbox={"facecolor": "white", "alpha": 0.8, "lw": 0})


def _plot_error(data: dict[str, Any], label: str, tip_limit_mm: float = 1.0, attitude_limit_deg: float = 1.0
                ) -> Callable[[Any], None]:
    """Error against time in two panels, each at the scale of what it shows: normal running (the scored span,
    linear, with the limit in view) and the coast test (cameras blocked: the error grows a hundredfold, so a log
    scale), each with the alarm as a band on a strip of its own."""
    def draw(figure: Any) -> None:
        t = _array(data.get("t_s"))
        tip = _array(data.get("tip_error_m")) * 1e3
        attitude = _array(data.get("attitude_error_deg"))
        if t.size != tip.size:
            raise ValueError(f"{t.size} times but {tip.size} tip errors")
        scored = data.get("scored_s")
        coast_from = data.get("coast_from_s")
        normal = (float(scored[0]), float(scored[1])) if scored else (float(t[0]), float(t[-1]))
        panels = [("normal running", normal, False)]
        if coast_from is not None and float(coast_from) < float(t[-1]):
            panels.append(("coast test (cameras blocked)", (float(coast_from) - 0.5, float(t[-1])), True))
        figure.set_layout_engine("constrained")
        grid = figure.add_gridspec(2, len(panels), height_ratios=(5, 1))
        for column, (title, (t0, t1), log) in enumerate(panels):
            ax = figure.add_subplot(grid[0, column])
            inside = (t >= t0) & (t <= t1)
            ax.plot(t[inside], tip[inside], lw=0.8, color="#0969da", label="tip error [mm]")
            if attitude.size == t.size:
                ax.plot(t[inside], attitude[inside], lw=0.8, color="#9a6700", label="attitude error [deg]")
            if attitude_limit_deg == tip_limit_mm:
                ax.axhline(tip_limit_mm, color="#cf222e", ls="--", lw=0.8,
                           label=f"RMS limits {tip_limit_mm:g} mm / {attitude_limit_deg:g} deg")
            else:
                ax.axhline(tip_limit_mm, color="#cf222e", ls="--", lw=0.8, label=f"RMS limit {tip_limit_mm:g} mm")
                ax.axhline(attitude_limit_deg, color="#9a6700", ls=":", lw=0.8,
                           label=f"RMS limit {attitude_limit_deg:g} deg")
            if log:
                ax.set_yscale("log")
                ax.axvline(float(coast_from), color="#6e7781", lw=0.8)
            else:
                peak = float(np.nanmax(tip[inside])) if inside.any() else 0.0
                ax.set_ylim(0.0, 1.15 * max(peak, tip_limit_mm, attitude_limit_deg))
            ax.set_xlim(t0, t1)
            ax.set_title(f"{label}: {title}", fontsize=9)
            ax.grid(True, which="both", alpha=0.3)
            ax.tick_params(labelbottom=False)
            ax.legend(fontsize=7, loc="upper left")
            strip = figure.add_subplot(grid[1, column], sharex=ax)
            _alarm_strip(strip, data.get("alarm"), (t0, t1))
            strip.set_xlabel("t [s]")
    return draw


def _plot_budget(data: dict[str, Any], label: str, rms_mm: float | None, limit_mm: float | None
                 ) -> Callable[[Any], None]:
    """The reference's budget of one run: each component's standard uncertainty of the tip (bars), the combined
    and expanded ones; beside it the run's tip RMS with its interval +- U against the limit (ISO 14253-1)."""
    def draw(figure: Any) -> None:
        names = [str(n) for n in data.get("components", [])]
        tip = _array(data.get("tip_mm")) * 1e3  # um
        ax = figure.add_subplot(1, 2, 1)
        rows = names + ["combined (k = 1)", f"expanded U (k = {data.get('k', 2):g})"]
        values = np.concatenate([tip, [float(data.get("combined_tip_mm", np.nan)) * 1e3,
                                       float(data.get("expanded_tip_mm", np.nan)) * 1e3]])
        colours = ["#0969da"] * len(names) + ["#6e7781", "#1f2328"]
        ax.barh(range(len(rows)), values, color=colours)
        ax.set_yticks(range(len(rows)), rows, fontsize=7)
        ax.invert_yaxis()
        ax.set_xlabel("tip uncertainty [um]")
        ax.grid(True, axis="x", alpha=0.3)
        ax = figure.add_subplot(1, 2, 2)
        expanded = float(data.get("expanded_tip_mm", np.nan))
        if rms_mm is not None and np.isfinite(rms_mm):
            ax.errorbar([0], [rms_mm], yerr=[[expanded], [expanded]], fmt="o", color="#0969da", capsize=6,
                        label="tip RMS +- U")
        if limit_mm is not None:
            ax.axhline(limit_mm, color="#cf222e", ls="--", lw=0.8, label=f"limit {limit_mm:g} mm")
        ax.set_xticks([])
        ax.set_ylim(bottom=0.0)
        ax.set_ylabel("tip RMS [mm]")
        ax.legend(fontsize=7)
        ax.grid(True, axis="y", alpha=0.3)
        figure.suptitle(f"the reference's uncertainty: {label}", fontsize=10)
    return draw


def _plot_pose_errors(errors_mm: Any, rejected: Any, title: str, ylabel: str) -> Callable[[Any], None]:
    """Per pose the x, y, z of an error vector and its length (the registration's residuals, the static
    accuracy's errors); rejected poses marked."""
    def draw(figure: Any) -> None:
        e = _array(errors_mm).reshape(-1, 3)
        k = np.arange(1, e.shape[0] + 1)
        ax = figure.add_subplot(1, 1, 1)
        for i, (axis, colour) in enumerate(zip(AXES, ("#cf222e", "#1a7f37", "#0969da"))):
            ax.plot(k, e[:, i] * 1e3, ".", color=colour, label=axis)
        ax.plot(k, np.linalg.norm(e, axis=1) * 1e3, "k_", ms=10, label="length")
        for r in np.asarray(rejected if rejected is not None else [], dtype=int):
            ax.axvspan(r + 0.5, r + 1.5, color="#9a6700", alpha=0.2)
        if rejected:
            ax.plot([], [], color="#9a6700", alpha=0.3, lw=6, label="rejected pose")
        ax.set_xlabel("pose")
        ax.set_ylabel(ylabel)
        ax.legend(fontsize=7, ncol=5)
        ax.grid(True, alpha=0.3)
        ax.set_title(title, fontsize=10)
    return draw


def _plot_histogram(series: dict[str, np.ndarray]) -> Callable[[Any], None]:
    def draw(figure: Any) -> None:
        ax = figure.add_subplot(1, 1, 1)
        for label, values in series.items():
            ax.hist(values * 1e3, bins=50, histtype="step", label=label)
        ax.axvline(1.0, color="k", ls="--", lw=0.7)
        ax.set_xlabel("tip error [mm]")
        ax.set_ylabel("samples")
        ax.legend(fontsize=7)
        ax.grid(True, alpha=0.3)
    return draw


# ------------------------------------------------------------------------------------------------- html
def _section_plot(title: str, draw: Callable[[Any], None] | None, missing: str,
                  size: tuple[float, float] = (7.0, 3.6)) -> str:
    heading = f"<h3>{html.escape(title)}</h3>"
    if draw is None:
        return f'{heading}<p class="nodata">No data: {html.escape(missing)}</p>'
    try:
        png = _figure_png(draw, size)
    except Exception as error:  # noqa: BLE001 - a bad plot must not lose the report; say why instead
        return f'{heading}<p class="nodata">Plot failed: {html.escape(type(error).__name__)}: {html.escape(str(error))}</p>'
    return f'{heading}<img alt="{html.escape(title)}" src="data:image/png;base64,{png}">'


def _badge(outcome: str) -> str:
    colour = _OUTCOME_COLOURS.get(outcome, "#6e7781")
    return f'<span class="badge" style="background:{colour}">{html.escape(outcome)}</span>'


def _fmt(value: Any) -> str:
    if value is None:
        return ""
    if isinstance(value, float):
        return f"{value:.6g}"
    return html.escape(str(value))


def collect_plot_data(phase_data: dict[str, dict[str, Any]]) -> dict[str, Any]:
    """Merge the phases' ``to_report()`` dicts (later phases win on a clash)."""
    merged: dict[str, Any] = {}
    for data in phase_data.values():
        merged.update(data.get("report") or {})
    return merged


_SEVERITY = {"FAIL": 0, "ERROR": 0, "ABORTED": 0, "MARGINAL": 1, "INCONCLUSIVE": 1, "PASS": 2}
_VERDICT_TEXT = {"PASS": "PASS", "FAIL": "FAIL", "INCONCLUSIVE": "INCONCLUSIVE", "ERROR": "ERROR: the run could not finish",
                 "ABORTED": "ABORTED"}


def limit_use(m: dict[str, Any]) -> tuple[float | None, float | None]:
    """How much of its tolerance a judged measurement uses, with its uncertainty (ISO 14253-1: the value +- U
    must lie inside the limits): (share of the limit used, margin left in the measurement's unit). A two-sided
    limit counts from the middle of the band; a high limit from zero; a low limit as low / (value - U). None
    where it does not apply (a check that is true or false, no number)."""
    value = m.get("value")
    if isinstance(value, bool) or not isinstance(value, (int, float)) or not np.isfinite(value):
        return None, None
    u = float(m.get("uncertainty") or 0.0)
    low, high = m.get("low"), m.get("high")
    if low is not None and high is not None:
        half, middle = 0.5 * (float(high) - float(low)), 0.5 * (float(high) + float(low))
        margin = half - abs(float(value) - middle) - u
        return ((abs(float(value) - middle) + u) / half if half > 0 else None), margin
    if high is not None:
        margin = float(high) - float(value) - u
        return ((float(value) + u) / float(high) if float(high) > 0 else None), margin
    if low is not None:
        margin = float(value) - u - float(low)
        lowest = float(value) - u
        return ((float(low) / lowest) if lowest > 0 and float(low) > 0 else None), margin
    return None, None


def _judged(measurements: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """The measurements with a verdict of their own (an outcome other than INFO)."""
    return [m for m in measurements if m.get("outcome") not in (None, "INFO")]


def _severity(m: dict[str, Any]) -> int:
    return _SEVERITY.get(str(m["outcome"]), 1)


def key_figures(measurements: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """Every judged measurement, failed and marginal ones first, then by the share of the limit used, largest
    first."""
    judged = [{**m, **dict(zip(("used", "margin"), limit_use(m)))} for m in _judged(measurements)]
    return sorted(judged, key=lambda m: (_severity(m), -(m["used"] if m["used"] is not None else -1.0)))


def _limit_text(m: dict[str, Any]) -> str:
    low, high, unit = m.get("low"), m.get("high"), m.get("unit") or ""
    if low is not None and high is not None:
        return f"{_fmt(low)} .. {_fmt(high)} {html.escape(unit)}"
    if high is not None:
        return f"&le; {_fmt(high)} {html.escape(unit)}"
    if low is not None:
        return f"&ge; {_fmt(low)} {html.escape(unit)}"
    return "true" if isinstance(m.get("value"), bool) else ""


def _use_bar(used: float | None, outcome: str) -> str:
    if used is None:
        return ""
    width = max(0.0, min(used, 1.2)) / 1.2 * 100
    colour = _OUTCOME_COLOURS.get(outcome, "#6e7781")
    return (f'<span class="bar"><span style="width:{width:.0f}%;background:{colour}"></span>'
            f'<i style="left:{100 / 1.2:.1f}%"></i></span> {100 * used:.0f} %')


def _key_figures_html(measurements: list[dict[str, Any]]) -> str:
    rows = key_figures(measurements)
    if not rows:
        return "<h2>Key figures</h2><p class='nodata'>No judged measurement in this run.</p>"
    out = ["<h2>Key figures against their limits</h2>",
           "<p class='hint'>Every judged measurement, failed and marginal first, then by the share of its limit used "
           "(the value with its expanded uncertainty U; the tick marks the limit).</p>",
           "<table class='key'><tr><th>measurement</th><th>value &plusmn; U</th><th>limit</th><th>margin</th>"
           "<th>limit used</th><th>outcome</th></tr>"]
    for m in rows:
        value = m.get("value")
        u = m.get("uncertainty")
        shown = _fmt(value) + (f" &plusmn; {_fmt(u)}" if u else "") + f" {html.escape(m.get('unit') or '')}"
        margin = "" if m["margin"] is None else f"{_fmt(m['margin'])} {html.escape(m.get('unit') or '')}"
        out.append(f"<tr class='o-{html.escape(str(m['outcome']))}'><td>{_fmt(m['name'])}</td><td>{shown}</td>"
                   f"<td>{_limit_text(m)}</td><td>{margin}</td><td>{_use_bar(m['used'], str(m['outcome']))}</td>"
                   f"<td>{_badge(str(m['outcome']))}</td></tr>")
    out.append("</table>")
    return "".join(out)


def _verdict_html(record: dict[str, Any]) -> str:
    outcome = str(record["outcome"])
    colour = _OUTCOME_COLOURS.get(outcome, "#6e7781")
    judged = _judged(record["measurements"])
    failed = sum(_severity(m) == 0 for m in judged)
    marginal = sum(_severity(m) == 1 for m in judged)
    summary = (f"{len(judged)} judged measurements: {failed} failed, {marginal} marginal or inconclusive, "
               f"{len(judged) - failed - marginal} passed")
    reason = f'<p class="reason">{html.escape(record["reason"])}</p>' if record.get("reason") else ""
    return (f'<div class="verdict" style="border-color:{colour}"><div class="big" style="background:{colour}">'
            f'{html.escape(_VERDICT_TEXT.get(outcome, outcome))}</div><div><div class="serial">'
            f'{html.escape(record["tool_serial"])}</div><div>{html.escape(summary)}</div>{reason}</div></div>')


def render_report(record: dict[str, Any], phase_data: dict[str, dict[str, Any]]) -> str:
    """The page a quality engineer reads: the verdict, each judged figure against its limit (failed and marginal
    first), the phases, the plots at the scale of what they show, then the full table and the configuration
    (both folded; printing unfolds them)."""
    plots = collect_plot_data(phase_data)
    parts: list[str] = []
    parts.append(f"<h1>TipTrack production run: {html.escape(record['tool_serial'])}</h1>")
    parts.append(_verdict_html(record))
    software = record.get("software", {})
    station = record.get("station", {})
    facts = [("tool serial", record["tool_serial"]), ("operator", record["operator"]),
             ("station", station.get("name")), ("software", f"{software.get('version')} ({software.get('git_commit')})"),
             ("started", record["timestamps"].get("started")), ("ended", record["timestamps"].get("ended")),
             ("attempts", len(record.get("attempts", [])))]
    trace = record.get("traceability") or {}
    limits = record.get("limits") or {}
    facts += [(key.replace("_", " "), trace.get(key)) for key in ("part_number", "revision", "batch", "slot",
                                                                   "station_id", "fixture_id") if key in trace]
    if limits:
        facts.append(("limits", f"{limits.get('version')} (sha256 {str(limits.get('sha256'))[:12]}, "
                                f"{limits.get('path')})"))
    for instrument, certificate in (trace.get("calibration_due") or {}).items():
        facts.append((f"{instrument} calibration", f"{certificate.get('certificate')}, due {certificate.get('due')}"))
    parts.append(_key_figures_html(record["measurements"]))

    parts.append("<h2>Phases</h2><table><tr><th>phase</th><th>outcome</th><th>start</th><th>end</th>"
                 "<th>run time [s]</th><th>note</th></tr>")
    for p in record["phases"]:
        parts.append(f"<tr><td>{_fmt(p['name'])}</td><td>{_badge(p['outcome'])}</td><td>{_fmt(p.get('start'))}</td>"
                     f"<td>{_fmt(p.get('end'))}</td><td>{_fmt(p.get('run_time_s'))}</td>"
                     f"<td>{_fmt(p.get('reason'))}</td></tr>")
    parts.append("</table>")
    parts.append("<h2>Run</h2><table class='facts'>" + "".join(f"<tr><th>{k}</th><td>{_fmt(v)}</td></tr>"
                                                             for k, v in facts) + "</table>")
    parts.append("<h2>IMU calibration</h2>")
    allan = plots.get("allan")
    parts.append(_section_plot("Allan deviation", _plot_allan(allan) if allan and "tau_s" in allan else None,
                               "no static IMU recording in this run"))
    for key, title in (("thermal_soak", "Bias and scale factor against temperature: soak"),
                       ("thermal_ramp", "Bias and scale factor against temperature: ramp"),
                       ("thermal_cycle", "Bias and scale factor against temperature: thermal cycle")):
        data = plots.get(key)
        parts.append(_section_plot(title, _plot_thermal(data, title) if data else None,
                                   f"the {key.split('_')[1]} test did not run or produced no estimates",
                                   size=(7.0, 5.0)))
    residuals = plots.get("calibration_residuals")
    parts.append(_section_plot("Calibration residuals",
                               _plot_residuals(residuals) if isinstance(residuals, dict) and any(_try_array(v).size for v in residuals.values())
                               else None, "no calibration residuals in this run"))

    parts.append("<h2>The accuracy reference</h2>")
    registration = plots.get("registration")
    parts.append(_section_plot("Registration: tip residual per pose",
                               _plot_pose_errors(registration.get("tip_residual_mm"), registration.get("rejected"),
                                                 "registration: measured - model tip per pose", "residual [um]")
                               if isinstance(registration, dict) and _try_array(registration.get("tip_residual_mm")).size
                               else None, "the registration did not run"))
    static = plots.get("static_accuracy")
    parts.append(_section_plot("Static accuracy: error per pose",
                               _plot_pose_errors(static.get("errors_mm"), None,
                                                 "static accuracy: tracker - reference tip per visit", "error [um]")
                               if isinstance(static, dict) and _try_array(static.get("errors_mm")).size else None,
                               "the static accuracy phase did not run (select it with --phases)"))

    parts.append("<h2>Accuracy trial</h2>")
    trajectories = {k.split("/", 1)[1] if "/" in k else "trial": v for k, v in plots.items()
                    if k == "trajectory" or k.startswith("trajectory/")}
    errors = {k.split("/", 1)[1] if "/" in k else "trial": v for k, v in plots.items()
              if k == "error" or k.startswith("error/")}
    if not trajectories:
        parts.append(_section_plot("Trajectory against the reference", None, "the accuracy trial did not run"))
    for label, data in trajectories.items():
        parts.append(_section_plot(f"Trajectory against the reference: {label}", _plot_trajectory(data, label), ""))
    if not errors:
        parts.append(_section_plot("Error against time, with alarm episodes", None, "the accuracy trial did not run"))
    measured = {m["name"]: m for m in record["measurements"]}

    def limit(name: str, default: float) -> float:
        high = measured.get(name, {}).get("high")
        return float(high) if isinstance(high, (int, float)) else default

    for label, data in errors.items():
        parts.append(_section_plot(f"Error against time: {label}",
                                   _plot_error(data, label, limit(f"trial.{label}.tip_rms", 1.0),
                                               limit(f"trial.{label}.attitude_rms", 1.0)), "", size=(9.0, 3.8)))
    for key, data in plots.items():
        if not key.startswith("budget/") or not isinstance(data, dict):
            continue
        label = key.split("/", 1)[1]
        tip = measured.get(f"trial.{label}.tip_rms", {})
        rms = tip.get("value") if isinstance(tip.get("value"), (int, float)) else None
        parts.append(_section_plot(f"Uncertainty budget of the reference: {label}",
                                   _plot_budget(data, label, rms, tip.get("high")), "", size=(8.0, 3.6)))
    histogram = {label: _try_array(d.get("tip_error_m")) for label, d in errors.items()
                 if isinstance(d, dict) and _try_array(d.get("tip_error_m")).size}
    parts.append(_section_plot("Tip error histogram", _plot_histogram(histogram) if histogram else None,
                               "no tip-error series in this run"))

    parts.append("<h2>All measurements</h2><details><summary>the full table: "
                 f"{len(record['measurements'])} measurements</summary>")
    parts.append("<table><tr><th>phase</th><th>measurement</th><th>value</th><th>U (k = 2)</th>"
                 "<th>unit</th><th>low</th><th>high</th><th>marginal</th><th>outcome</th></tr>")
    for m in record["measurements"]:
        parts.append(f"<tr><td>{_fmt(m.get('phase'))}</td><td>{_fmt(m['name'])}</td><td>{_fmt(m.get('value'))}</td>"
                     f"<td>{_fmt(m.get('uncertainty'))}</td><td>{_fmt(m.get('unit'))}</td><td>{_fmt(m.get('low'))}</td>"
                     f"<td>{_fmt(m.get('high'))}</td><td>{_fmt(m.get('marginal'))}</td><td>{_badge(m['outcome'])}</td>"
                     "</tr>")
    if not record["measurements"]:
        parts.append("<tr><td colspan='9'>no measurements</td></tr>")
    parts.append("</table></details>")
    parts.append("<h2>Appendix: configuration</h2><details><summary>the station as this run opened it</summary><pre>"
                 + html.escape(_pretty(station)) + "</pre></details>")
    body = "\n".join(parts)
    return (
        "<!DOCTYPE html>\n<html lang='en'><head><meta charset='utf-8'>"
        "<meta name='viewport' content='width=device-width, initial-scale=1'>"
        f"<title>TipTrack {html.escape(record['tool_serial'])}: {html.escape(record['outcome'])}</title>"
        f"<style>{_STYLE}</style></head><body>\n{body}\n</body></html>\n"
    )


_STYLE = (
    "body{font-family:system-ui,sans-serif;margin:2em;max-width:1100px;color:#1f2328}"
    "table{border-collapse:collapse;margin:0.5em 0 1.5em}td,th{border:1px solid #d0d7de;padding:3px 8px;"
    "font-size:13px;text-align:left}.badge{color:#fff;border-radius:4px;padding:1px 6px;font-size:0.8em}"
    ".nodata{color:#6e7781;font-style:italic;border:1px dashed #d0d7de;padding:1em}img{max-width:100%}"
    ".reason{color:#cf222e}pre{background:#f6f8fa;padding:1em;font-size:12px;overflow:auto}"
    ".verdict{display:flex;gap:1.2em;align-items:center;border:3px solid;border-radius:8px;padding:0.8em;"
    "margin:0.5em 0 1em}.verdict .big{color:#fff;font-size:2.6em;font-weight:700;padding:0.2em 0.6em;"
    "border-radius:6px}.verdict .serial{font-size:1.3em;font-weight:600}.hint{color:#6e7781;font-size:0.85em}"
    ".bar{display:inline-block;position:relative;width:90px;height:9px;background:#eaeef2;border-radius:2px;"
    "vertical-align:middle}.bar span{position:absolute;left:0;top:0;bottom:0;border-radius:2px}"
    ".bar i{position:absolute;top:-2px;bottom:-2px;width:1px;background:#1f2328}"
    "tr.o-FAIL td,tr.o-ERROR td{background:#ffebe9}tr.o-MARGINAL td,tr.o-INCONCLUSIVE td{background:#fff8c5}"
    "summary{cursor:pointer;color:#0969da}"
    "*{-webkit-print-color-adjust:exact;print-color-adjust:exact}"
    "@media print{body{margin:0;max-width:none}summary{display:none}"
    "details::details-content{content-visibility:visible;display:block}details>*{display:block}"
    "img,tr,.verdict{break-inside:avoid}h2,h3{break-after:avoid}}"
)


def _pretty(value: Any) -> str:
    import json

    return json.dumps(value, indent=2, default=str)


def write_report(path: Path, record: dict[str, Any], phase_data: dict[str, dict[str, Any]]) -> None:
    write_atomic(path, render_report(record, phase_data))
