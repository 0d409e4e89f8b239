"""Which varied parameter drives which metric of a sweep (``isp sweep``'s sensitivity).

For each controller and each metric column of runs.csv (``mae_<joint>``,
``rmse_<joint>``, ``max_abs_<joint>``, ``torque_rms_<joint>``, ``pointing_mean``,
``pointing_max``), the varied parameters' columns (every drawn or grid component
with numbers in it) ranked by the magnitude of Spearman's rank correlation with
the metric over the runs that finished (status "ok"). Spearman's rho measures a
monotone relation, not a linear one, so a parameter whose effect saturates or
grows like its square still ranks; ties take average ranks (``scipy.stats.spearmanr``),
and its two-sided p-value is that of the t approximation (fine from about ten runs);
``ci95`` is a percentile bootstrap interval of rho over resamples of the runs.

A parameter column that holds one value over the runs is reported under
``constant`` (nothing to correlate); so is a metric that holds one value (its
entry is then ``{"constant": true}``). Columns that rank alike over the runs,
as the components of one body drawn by one ``scale_uniform`` factor do, are one
entry: ``parameter`` is the first, ``same_as`` lists the others.

This is a one-at-a-time-free screening of a Monte Carlo sweep, not a variance
decomposition: two parameters drawn together (or a grid that moves two keys at
once) share their correlation. Variance-based (Sobol) indices need a sweep
designed for them (Saltelli's sampling) and are not computed here.
"""
from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np

#: A rank correlation is "significant" in the table and the figure below this p-value.
SIGNIFICANCE = 0.05
#: Fewest finished runs for a correlation (below it, rho of three points means nothing).
MIN_RUNS = 5
#: Parameters printed per metric by :func:`sensitivity_table`.
TABLE_TOP = 3
#: Bootstrap resamples of the runs for rho's interval, and the seed they are drawn with
#: (the same resamples for every parameter of a metric: a ranking that holds in most
#: resamples is one to trust).
BOOTSTRAP_RESAMPLES = 500
BOOTSTRAP_SEED = 0
#: The interval's coverage: the 2.5th and 97.5th percentiles of the resampled rho.
BOOTSTRAP_PERCENTILES = (2.5, 97.5)


def _ranks(x: np.ndarray) -> np.ndarray:
    from scipy.stats import rankdata

    return rankdata(x)   # ties: average ranks


def _numeric(values: list[Any]) -> np.ndarray | None:
    """The column as floats; None when some cell is not a finite number."""
    try:
        x = np.array([float(v) for v in values], dtype=float)
    except (TypeError, ValueError):
        return None
    return x if np.all(np.isfinite(x)) else None


def _bootstrap_interval(x: np.ndarray, y: np.ndarray, resamples: np.ndarray
                        ) -> tuple[float | None, float | None]:
    """The BOOTSTRAP_PERCENTILES of Spearman's rho over the resamples of the runs (rows of
    indices); a resample in which x or y holds one value has no rho and is left out."""
    from scipy.stats import rankdata

    rx, ry = rankdata(x[resamples], axis=1), rankdata(y[resamples], axis=1)
    rx -= rx.mean(axis=1, keepdims=True)
    ry -= ry.mean(axis=1, keepdims=True)
    norm = np.sqrt(np.sum(rx * rx, axis=1) * np.sum(ry * ry, axis=1))
    with np.errstate(invalid="ignore", divide="ignore"):
        rho = np.sum(rx * ry, axis=1) / norm
    rho = rho[np.isfinite(rho)]
    if rho.size == 0:
        return None, None
    lo, hi = np.percentile(rho, BOOTSTRAP_PERCENTILES)
    return float(lo), float(hi)


def rank_parameters(params: dict[str, list[Any]], metric: list[Any]) -> dict[str, Any]:
    """The parameters ranked by |Spearman rho| with one metric.

    Parameters
    ----------
    params : parameter column name -> its values over the runs (numbers; a column
        with anything else is left out and named under ``not_numeric``).
    metric : the metric's values over the same runs (finite numbers).

    Returns
    -------
    ``{"n": runs, "ranking": [{"parameter", "spearman", "p_value", "ci95", "same_as"},
    ...],
    "constant": [parameter, ...], "not_numeric": [...]}``, the ranking by |rho|
    descending; ``{"n": runs, "constant": true}`` for a metric of one value, and
    ``{"n": runs, "too_few_runs": true}`` below :data:`MIN_RUNS`.
    """
    from scipy.stats import spearmanr

    y = np.asarray(metric, dtype=float)
    n = int(y.size)
    if n < MIN_RUNS:
        return {"n": n, "too_few_runs": True}
    if np.ptp(y) == 0:
        return {"n": n, "constant": True}
    resamples = np.random.default_rng(BOOTSTRAP_SEED).integers(0, n, (BOOTSTRAP_RESAMPLES, n))
    constant, not_numeric, groups = [], [], []
    seen: dict[bytes, dict[str, Any]] = {}
    for name, values in params.items():
        x = _numeric(values)
        if x is None:
            not_numeric.append(name)
            continue
        if np.ptp(x) == 0:
            constant.append(name)
            continue
        ranks = _ranks(x)
        key = ranks.tobytes()
        if key in seen:   # ranks alike: one factor drew them (or a grid moved them together)
            seen[key]["same_as"].append(name)
            continue
        rho, p = spearmanr(x, y)
        lo, hi = _bootstrap_interval(x, y, resamples)
        entry = {"parameter": name, "spearman": float(rho), "p_value": float(p),
                 "ci95": [lo, hi], "same_as": []}
        seen[key] = entry
        groups.append(entry)
    groups.sort(key=lambda e: -abs(e["spearman"]))
    return {"n": n, "ranking": groups, "constant": constant, "not_numeric": not_numeric}


def sensitivity(records: list[dict[str, Any]], controllers: tuple[str, ...],
                parameters: list[str], metrics: tuple[str, ...]) -> dict[str, Any]:
    """``{controller: {metric: rank_parameters(...)}}`` over each controller's finished runs.

    ``parameters``: the varied columns of runs.csv; ``metrics``: its metric columns.
    """
    out: dict[str, Any] = {}
    for controller in controllers:
        ok = [r for r in records if r["controller"] == controller and r["status"] == "ok"]
        out[controller] = {}
        for metric in metrics:
            rows = [r for r in ok if r.get(metric) is not None
                    and math.isfinite(float(r[metric]))]
            out[controller][metric] = rank_parameters(
                {p: [r.get(p) for r in rows] for p in parameters}, [r[metric] for r in rows])
    return out


def _label(entry: dict[str, Any]) -> str:
    """The entry's columns: ``gimbal.inertia.{6,7,8}`` for components of one key that rank
    alike (one body's factor), else the first with a count of the others."""
    names = [entry["parameter"], *entry["same_as"]]
    if len(names) == 1:
        return names[0]
    prefixes = {n.rpartition(".")[0] for n in names}
    if len(prefixes) == 1 and all(n.rpartition(".")[2].isdigit() for n in names):
        return f"{prefixes.pop()}.{{{','.join(n.rpartition('.')[2] for n in names)}}}"
    return f"{names[0]} (+{len(names) - 1} alike)"


def sensitivity_table(result: dict[str, Any], top: int = TABLE_TOP) -> str:
    """A short text table: per controller and metric, the ``top`` parameters by |rho|
    (``*``: p < SIGNIFICANCE)."""
    lines = [f"sensitivity (Spearman rho over finished runs; * p < {SIGNIFICANCE:g}):"]
    for controller, metrics in result.items():
        lines.append(f"  {controller}:")
        width = max((len(m) for m in metrics), default=0)
        for metric, ranked in metrics.items():
            if ranked.get("too_few_runs"):
                text = f"too few runs ({ranked['n']})"
            elif ranked.get("constant") is True:
                text = "constant over the runs"
            elif not ranked["ranking"]:
                text = "no varied parameter changes over the runs"
            else:
                text = ", ".join(
                    f"{_label(e)} {e['spearman']:+.2f}"
                    + ("*" if e["p_value"] < SIGNIFICANCE else "")
                    for e in ranked["ranking"][:top])
            lines.append(f"    {metric:<{width}}  {text}")
    return "\n".join(lines)


def plot_sensitivity(result: dict[str, Any], joints: tuple[str, ...], title: str,
                     path: Path) -> Path:
    """sensitivity.png: a tornado per metric (one panel each, a row per kind of metric and
    a column per joint, the pointing error last): each parameter's Spearman rho per
    controller, the parameters by their largest |rho|, faint bars for p >= SIGNIFICANCE."""
    from ..results.plots import _pyplot, _save

    plt = _pyplot()
    controllers = list(result)
    metrics = list(next(iter(result.values()))) if result else []
    per_joint = [m for m in metrics if any(m.endswith(f"_{j}") for j in joints)]
    others = [m for m in metrics if m not in per_joint]
    kinds = list(dict.fromkeys(m[:m.rfind("_")] for m in per_joint))
    ncols = max(len(joints), len(others), 1)
    layout = [[f"{kind}_{j}" for j in joints] for kind in kinds] + [others]
    names = sorted({e["parameter"] for c in controllers for m in metrics
                    for e in result[c][m].get("ranking", [])})
    height = 0.35 * max(len(names), 2) + 1.0
    fig, axes = plt.subplots(len(layout), ncols, figsize=(4.2 * ncols, height * len(layout)),
                             squeeze=False)
    colors = plt.rcParams["axes.prop_cycle"].by_key()["color"]
    for row, panel_metrics in zip(axes, layout):
        for ax in row[len(panel_metrics):]:
            ax.set_visible(False)
        for ax, metric in zip(row, panel_metrics):
            _tornado(ax, result, controllers, metric, colors)
    handles = [plt.Rectangle((0, 0), 1, 1, color=colors[k % len(colors)])
               for k in range(len(controllers))]
    fig.legend(handles, controllers, loc="upper left", fontsize=8)
    fig.suptitle(title)
    fig.tight_layout(rect=(0, 0, 0.92, 0.97))
    return _save(fig, path)


def _tornado(ax, result, controllers, metric, colors) -> None:
    entries = {c: {e["parameter"]: e for e in result[c][metric].get("ranking", [])}
               for c in controllers}
    strength = {}
    for c in controllers:
        for name, e in entries[c].items():
            strength[name] = max(strength.get(name, 0.0), abs(e["spearman"]))
    order = sorted(strength, key=lambda name: strength[name])   # largest on top
    height = 0.8 / max(len(controllers), 1)
    for k, c in enumerate(controllers):
        for i, name in enumerate(order):
            e = entries[c].get(name)
            if e is None:
                continue
            faint = e["p_value"] >= SIGNIFICANCE
            ax.barh(i + (k - (len(controllers) - 1) / 2) * height, e["spearman"], height,
                    color=colors[k % len(colors)], alpha=0.35 if faint else 1.0)
    labels = []
    for name in order:
        e = next(entries[c][name] for c in controllers if name in entries[c])
        labels.append(_label(e))
    ax.set_yticks(range(len(order)), labels, fontsize=7)
    ax.set_xlim(-1, 1)
    ax.axvline(0, color="black", linewidth=0.8)
    ax.set_xlabel("Spearman rho")
    ax.grid(True, axis="x", alpha=0.3)
    if not order:
        states = {c: result[c][metric] for c in controllers}
        why = "constant" if all(s.get("constant") is True for s in states.values()) else \
            "no varied parameter"
        ax.text(0, 0.5, why, ha="center", va="center", transform=ax.get_yaxis_transform())
    ax.set_title(metric, fontsize=9)
