"""A campaign's junit.xml (a case per run) and report.html: the aggregate verdicts, the
pass rate and each key measurement against each parameter, their histograms and the
worst runs, each linked to its own report."""

from __future__ import annotations

import html
import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from rig.campaign.aggregate import measured_values, passed_expectation
from rig.campaign.expand import SAMPLE_COLUMN, CompiledCampaign
from rig.campaign.results import FINISHED, RunResult
from rig.campaign.spec import EveryRun
from rig.evaluate.measurements import Judgement
from rig.report.pages import IMG_LOADED, STYLE, RunSummary, verdict_table, write_junit

WORST_SHOWN = 10
MAX_CATEGORIES = 12  # more distinct values than this: the parameter is binned
BINS = 8


def _judgements(result: RunResult) -> list[Judgement]:
    if result.metrics is None:
        return []
    return [Judgement.from_json(e) for e in result.metrics.get("expectations") or []]


def write_campaign_junit(
    campaign: CompiledCampaign, results: Sequence[RunResult], *, out: Path
) -> Path:
    """junit.xml: a case per planned run, as ``hilrig fat`` writes one per scenario; a
    run that did not finish is an ``<error>`` saying why."""
    summaries = []
    for r in results:
        metrics = r.metrics if r.status == FINISHED else None
        error = r.error if r.status != FINISHED else (r.marker.error if r.marker else None)
        summaries.append(
            RunSummary(
                name=r.run.run_id,
                folder=out / r.run.run_id,
                passed=metrics is not None and metrics.get("passed") is True,
                judgements=_judgements(r) if metrics is not None else [],
                duration_s=r.marker.wall_s if r.marker else 0.0,
                error=error,
                complete=metrics is not None and metrics.get("complete") is True,
            )
        )
    return write_junit(out / "junit.xml", summaries, suite=campaign.name)


def key_measurements(campaign: CompiledCampaign) -> list[EveryRun]:
    return [e for e in campaign.campaign.expect if isinstance(e, EveryRun)]


def _value(result: RunResult, e: EveryRun) -> float | None:
    """The run's worst value of the expectation's measurement (its largest against a
    maximum, its smallest against a minimum alone; None when not measured)."""
    if result.status != FINISHED or result.metrics is None:
        return None
    values = measured_values(result.metrics, e.measurement)
    if not values or any(v is None for v in values):
        return None
    present = [v for v in values if v is not None]
    return max(present) if e.max is not None else min(present)


def _margin(result: RunResult, e: EveryRun) -> float:
    """How far past its limits a run's value lies (positive: outside); +inf when the
    run has no value (a missing run is the worst of all)."""
    v = _value(result, e)
    if v is None:
        return math.inf
    return max(-math.inf if e.max is None else v - e.max, -math.inf if e.min is None else e.min - v)


def _passed(result: RunResult) -> bool:
    return (
        result.status == FINISHED
        and result.metrics is not None
        and passed_expectation(result.metrics, "run")
    )


def _axis(values: list[Any]) -> tuple[np.ndarray, list[str] | None]:
    """Numbers for a parameter's values: themselves when numeric, else the index of
    each distinct value (returned as the tick labels)."""
    if all(isinstance(v, int | float) and not isinstance(v, bool) for v in values):
        return np.asarray(values, dtype=float), None
    labels = sorted({str(v) for v in values})
    return np.asarray([labels.index(str(v)) for v in values], dtype=float), labels


def _plots(campaign: CompiledCampaign, results: Sequence[RunResult], *, out: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    params = [c for c in campaign.columns if c != SAMPLE_COLUMN]
    varied = [c for c in params if len({str(r.run.params.get(c)) for r in results}) > 1]
    keys = key_measurements(campaign)
    passed = np.asarray([_passed(r) for r in results], dtype=float)
    for p, column in enumerate(varied):
        x, labels = _axis([r.run.params.get(column) for r in results])
        fig, axes = plt.subplots(1, 1 + len(keys), figsize=(4.5 * (1 + len(keys)), 3.4))
        axes = np.atleast_1d(axes)
        ax = axes[0]
        distinct = np.unique(x)
        # a value per run (a continuous random axis) is binned; a sweep's few are not
        continuous = labels is None and len(distinct) == len(x) and len(x) > 3
        if len(distinct) <= MAX_CATEGORIES and not continuous:
            centres = distinct
            rates = [passed[x == v].mean() for v in distinct]
            width = 0.8 * (np.min(np.diff(distinct)) if len(distinct) > 1 else 1.0)
        else:
            edges = np.linspace(x.min(), x.max(), BINS + 1)
            index = np.clip(np.digitize(x, edges) - 1, 0, BINS - 1)
            centres = (edges[:-1] + edges[1:]) / 2
            rates = [
                passed[index == b].mean() if np.any(index == b) else np.nan for b in range(BINS)
            ]
            width = 0.8 * (edges[1] - edges[0])
        ax.bar(centres, np.asarray(rates) * 100, width=width, color="#6a6")
        ax.set_ylim(0, 105)
        ax.set_ylabel("runs passed (%)")
        ax.set_xlabel(column)
        if labels is not None:
            ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right", fontsize=7)
        for ax, e in zip(axes[1:], keys, strict=True):
            ys = [_value(r, e) for r in results]
            ok = [y is not None for y in ys]
            xs = x[np.asarray(ok, dtype=bool)]
            vals = np.asarray([y for y in ys if y is not None], dtype=float)
            colours = [
                "#393" if _passed(r) else "#c33" for r, k in zip(results, ok, strict=True) if k
            ]
            ax.scatter(xs, vals, c=colours, s=18)
            for limit in (e.min, e.max):
                if limit is not None:
                    ax.axhline(limit, color="grey", linestyle="--", linewidth=0.8)
            ax.set_xlabel(column)
            ax.set_ylabel(e.measurement, fontsize=8)
            if labels is not None:
                ax.set_xticks(range(len(labels)), labels, rotation=30, ha="right", fontsize=7)
        fig.suptitle(f"against {column} (green: run passed, red: failed)", fontsize=9)
        paths.append(_save(plt, fig, out / f"plot_param_{p}.png"))
    for k, e in enumerate(keys):
        measured = [v for v in (_value(r, e) for r in results) if v is not None]
        if not measured:
            continue
        fig, ax = plt.subplots(figsize=(5.5, 3.2))
        ax.hist(measured, bins=min(20, max(5, len(measured) // 2)), color="#68a")
        for limit in (e.min, e.max):
            if limit is not None:
                ax.axvline(limit, color="red", linestyle="--", linewidth=0.8, label="limit")
        ax.set_xlabel(e.measurement)
        ax.set_ylabel("runs")
        ax.set_title(f"{e.measurement} over {len(measured)} runs", fontsize=9)
        paths.append(_save(plt, fig, out / f"plot_hist_{k}.png"))
    return paths


def _save(plt: Any, fig: Any, path: Path) -> Path:
    fig.tight_layout()
    fig.savefig(path, dpi=80)
    plt.close(fig)
    return path


def _run_row(result: RunResult, columns: Sequence[str], keys: Sequence[EveryRun]) -> str:
    run_id = html.escape(result.run.run_id)
    link = f"<a href='{run_id}/report.html'>{run_id}</a>" if result.status == FINISHED else run_id
    verdict = "PASS" if _passed(result) else "FAIL"
    status = "" if result.status == FINISHED else f" ({result.status})"
    cells = "".join(f"<td>{html.escape(_shown(result.run.params.get(c)))}</td>" for c in columns)
    values = "".join(f"<td class='value'>{_shown(_value(result, e))}</td>" for e in keys)
    note = html.escape(result.error or "")
    return (
        f"<tr class='{verdict.lower()}'><td>{link}</td>{cells}{values}"
        f"<td class='verdict'>{verdict}{status}</td><td>{note}</td></tr>"
    )


def _shown(value: Any) -> str:
    if value is None:
        return "n/a"
    if isinstance(value, float):
        return f"{value:.6g}"
    return str(value)


def _runs_table(
    results: Sequence[RunResult], columns: Sequence[str], keys: Sequence[EveryRun]
) -> str:
    head = "".join(f"<th>{html.escape(c)}</th>" for c in columns) + "".join(
        f"<th>{html.escape(e.measurement)}</th>" for e in keys
    )
    body = "".join(_run_row(r, columns, keys) for r in results)
    return (
        f"<table class='runs'><tr><th>run</th>{head}<th>verdict</th><th>error</th></tr>"
        f"{body}</table>"
    )


def worst_runs(campaign: CompiledCampaign, results: Sequence[RunResult]) -> list[RunResult]:
    """The runs a reader should open first: those that did not finish or failed, then by
    how far the first key measurement lies past (or nearest to) its limit."""
    keys = key_measurements(campaign)

    def badness(r: RunResult) -> tuple[int, int, float]:
        margin = _margin(r, keys[0]) if keys else 0.0
        return (r.status == FINISHED, _passed(r), -margin)

    return sorted(results, key=badness)[:WORST_SHOWN]


def write_campaign_report(
    campaign: CompiledCampaign,
    results: Sequence[RunResult],
    judgements: Sequence[Judgement],
    *,
    out: Path,
    interrupted: bool,
) -> Path:
    plots = _plots(campaign, results, out=out)
    passed = not interrupted and all(j.passed for j in judgements)
    keys = key_measurements(campaign)
    columns = list(campaign.columns)
    finished_n = sum(1 for r in results if r.status == FINISHED)
    passed_n = sum(1 for r in results if _passed(r))
    cut = (
        "<p class='banner fail'>Interrupted: judged on the runs that had finished; "
        "<code>--resume</code> runs the rest.</p>"
        if interrupted
        else ""
    )
    description = html.escape(campaign.campaign.description)
    body = f"""<!doctype html><html><head><meta charset="utf-8">
<title>campaign {html.escape(campaign.name)}</title>{STYLE}</head><body>
<h1>Campaign {html.escape(campaign.name)}</h1><p>{description}</p>
<p class='banner {"pass" if passed else "fail"}'>{"PASSED" if passed else "FAILED"}:
{passed_n} of {len(results)} runs passed, {finished_n} finished</p>{cut}
<p>file: {html.escape(str(campaign.path))}; every run's own report is linked below;
<code>campaign.parquet</code> holds a row per run.</p>
<h2>Verdicts over the runs</h2>
{verdict_table(judgements)}
<h2>Worst runs</h2>
{_runs_table(worst_runs(campaign, results), columns, keys)}
<h2>Plots</h2>
{"".join(f"<p><img src='{p.name}' alt='{p.stem}' {IMG_LOADED}></p>" for p in plots)}
<h2>Every run</h2>
{_runs_table(results, columns, keys)}
</body></html>"""
    path = out / "report.html"
    path.write_text(body, encoding="utf-8")
    return path
