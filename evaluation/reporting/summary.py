"""Aggregates of episodes.csv: per (cell, planner) tables with intervals, paired tests, Table I.

Conventions (also written into summary.json and summary.md):

- rates (success, collision, out of bounds, timeout, error) are over all episodes; an
  episode that raised counts as an error, never as a success; the success rate carries a
  Wilson 95% interval;
- flight metrics (motion time ... minimum clearance) are means over the *successful*
  episodes only (a crash's short flight would flatter the mean), with bootstrap 95%
  intervals; the scores ``spl`` and ``time_score`` are means over all episodes (a failure
  scores 0), ``speed_error`` over the episodes that flew;
- paired differences: for each pair of planners, the mean difference with a bootstrap
  95% interval and the Wilcoxon signed-rank p-value (:mod:`evaluation.reporting.statistics`,
  scipy.stats): flight metrics on the forests of the cell that both finished, the scores
  (SPL, time score) on every forest both flew (a failure scores 0, so a pilot that fails
  more loses score, as SPL intends);
- paired success: for each pair of planners, on the forests both flew, how many only
  one of them reached the goal on, with McNemar's exact p-value (``paired_success``);
- a mean of a score or task figure also counts its undefined (non-finite) values
  (``undefined``), which it leaves out;
- compute time per ``act`` call: the step-weighted mean over all episodes that ran, and
  the largest per-episode 99th percentile (wall clock: it varies between runs and with
  the machine's load, unlike every other figure);
- pilots marked privileged (the ``oracle``) read ground truth: an upper bound, not a
  contender.
"""

from __future__ import annotations

import itertools
import json
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from evaluation.plan import PRIVILEGED_PILOTS
from evaluation.reporting import robustness, statistics
from evaluation.store import Row
from uav_nav_gym.config import PRESET_NAMES_3D

OUTCOMES: tuple[str, ...] = ("success", "collision", "out_of_bounds", "timeout", "error")
FLIGHT_METRICS: tuple[str, ...] = (
    "motion_time",
    "path_length",
    "energy",
    "energy_l2",
    "speed_mean",
    "speed_std",
    "jerk_integral",
    "min_clearance",
)
SCORE_METRICS: tuple[str, ...] = ("spl", "time_score")
"""Means over every episode (a failure scores 0)."""
FLOWN_METRICS: tuple[str, ...] = ("speed_error", "slow_share")
"""Means over every episode that flew (did not raise)."""
TASK_FIGURES: tuple[str, ...] = ("d_star", "tortuosity", "narrowest_gap", "traversability")
"""Properties of the forests themselves (the same for every planner on a seed)."""
PAIRED_METRICS: tuple[str, ...] = ("motion_time", "path_length", "energy", "spl", "time_score")
"""Compared pair by pair: flight metrics where both finished, scores where both flew."""
TABLE_I_METRICS: tuple[str, ...] = ("motion_time", "path_length", "energy")
UNITS: dict[str, str] = {
    "motion_time": "s",
    "path_length": "m",
    "energy": "",
    "spl": "",
    "time_score": "",
    "speed_error": "m/s",
    "slow_share": "",
}
# Bui et al. 2024, Table I (their forest; our `paper` preset rebuilds its parameters).
PAPER_TABLE_I: dict[str, dict[str, float]] = {
    "apf": {"motion_time": 70.8, "path_length": 38.45, "energy": 568.08},
    "mpc": {"motion_time": 33.3, "path_length": 31.27, "energy": 169.93},
}
NOTE = (
    "Rates are over all episodes (an episode that raised is an error, not a success), "
    "success with a Wilson 95% interval. Flight metrics (motion time to minimum "
    "clearance) are means over successful episodes only, with bootstrap 95% intervals; "
    "SPL and time score are means over all episodes (a failure scores 0). Compute time: "
    "step-weighted mean and the worst per-episode p99 of the policy's act() wall time "
    "(machine-dependent; the only figures that differ between reruns). The oracle reads "
    "the true forest (privileged): an upper bound, not a contender."
)


@dataclass(frozen=True)
class Column:
    """One column of a summary table: a key of a planner summary, a header, a format."""

    key: str
    header: str
    digits: int = 2
    percent: bool = False
    interval: bool = False


COLUMNS: tuple[Column, ...] = (
    Column("episodes", "episodes", 0),
    Column("success_rate", "success %", 0, percent=True, interval=True),
    Column("collision_rate", "collision %", 0, percent=True),
    Column("out_of_bounds_rate", "out of bounds %", 0, percent=True),
    Column("timeout_rate", "timeout %", 0, percent=True),
    Column("errors", "errors", 0),
    Column("motion_time", "motion time [s]*", 1, interval=True),
    Column("path_length", "path length [m]*", 2, interval=True),
    Column("energy", "energy*", 1, interval=True),
    Column("speed_mean", "speed mean [m/s]*", 2),
    Column("speed_std", "speed std [m/s]*", 2),
    Column("speed_error", "speed error [m/s]", 2),
    Column("slow_share", "below 80% of v [%]", 0, percent=True),
    Column("jerk_integral", "jerk [m²/s⁵]*", 1),
    Column("min_clearance", "min clearance [m]*", 2),
    Column("spl", "SPL", 3, interval=True),
    Column("time_score", "time score", 3, interval=True),
    Column("compute_ms_mean", "compute ms/step", 2),
    Column("compute_ms_p99", "compute p99 ms", 2),
)
"""Table layout shared by summary.md and the console; * marks means over successes."""


def _finite(value: float | None) -> float | None:
    """JSON has no NaN or inf: missing or non-finite figures become null."""
    if value is None or not math.isfinite(value):
        return None
    return float(value)


def _std(values: Sequence[float]) -> float | None:
    finite = [v for v in values if math.isfinite(v)]
    if not finite:
        return None
    mean = sum(finite) / len(finite)
    return math.sqrt(sum((v - mean) ** 2 for v in finite) / len(finite))


def _estimate(values: Sequence[float]) -> dict[str, float | None]:
    """{mean, low, high, std, n, undefined} of the finite values (bootstrap 95% interval);
    ``undefined`` counts the values left out (NaN or inf)."""
    finite = [float(v) for v in values if math.isfinite(float(v))]
    undefined = len(values) - len(finite)
    if not finite:
        return {
            "mean": None,
            "low": None,
            "high": None,
            "std": None,
            "n": 0,
            "undefined": undefined,
        }
    estimate = statistics.mean_interval(finite)
    return {
        "mean": _finite(estimate.mean),
        "low": _finite(estimate.low),
        "high": _finite(estimate.high),
        "std": _finite(_std(finite)),
        "n": len(finite),
        "undefined": undefined,
    }


def planner_summary(rows: Sequence[Row]) -> dict[str, Any]:
    """Aggregates of one planner's rows in one cell (see the module docstring)."""
    n = len(rows)
    summary: dict[str, Any] = {"episodes": n, "seeds": sorted(int(r["seed"]) for r in rows)}
    errors = [r for r in rows if r["error"]]
    summary["errors"] = len(errors)
    for outcome in OUTCOMES:
        count = len(errors) if outcome == "error" else sum(bool(r[outcome]) for r in rows)
        summary[f"{outcome}_rate"] = count / n if n else None
    successes = [r for r in rows if r["success"] and not r["error"]]
    summary["successes"] = len(successes)
    if n:
        wilson = statistics.wilson_interval(len(successes), n)
        summary["success_rate_interval"] = [_finite(wilson.low), _finite(wilson.high)]
    else:
        summary["success_rate_interval"] = [None, None]
    flown = [r for r in rows if not r["error"]]
    groups = {
        **{m: successes for m in FLIGHT_METRICS},
        **{m: rows for m in SCORE_METRICS},
        **{m: flown for m in FLOWN_METRICS},
        **{m: flown for m in TASK_FIGURES},
    }
    estimates: dict[str, dict[str, float | None]] = {}
    for metric, group in groups.items():
        # A raised episode scores 0 on the scores, like any other failure.
        values = [
            0.0 if (metric in SCORE_METRICS and r["error"]) else float(r[metric]) for r in group
        ]
        estimates[metric] = _estimate(values)
        summary[metric] = estimates[metric]["mean"]
        summary[f"{metric}_interval"] = [estimates[metric]["low"], estimates[metric]["high"]]
    summary["estimates"] = estimates
    ran = [r for r in flown if float(r["steps"]) > 0]
    steps = sum(float(r["steps"]) for r in ran)
    summary["compute_ms_mean"] = (
        _finite(sum(float(r["compute_ms_mean"]) * float(r["steps"]) for r in ran) / steps)
        if steps
        else None
    )
    summary["compute_ms_p99"] = (
        _finite(max(float(r["compute_ms_p99"]) for r in ran)) if ran else None
    )
    return summary


def paired(rows: Sequence[Row], planners: Sequence[str]) -> dict[str, Any]:
    """Paired comparisons in one cell.

    ``common``: the means on the seeds that *every* planner finished (the fair table,
    since each planner's own success-only means cover different forests). ``pairs``: for
    each pair of planners and metric of :data:`PAIRED_METRICS`, the differences on the
    seeds both finished (flight metrics) or both flew (scores: a failure, or an episode
    that raised, scores 0); ``n`` paired seeds, ``undefined`` of them left out because a
    score was not finite.
    """
    by_key = {(r["planner"], int(r["seed"])): r for r in rows}
    seeds = sorted({int(r["seed"]) for r in rows})

    def finished(planner: str, seed: int) -> bool:
        row = by_key.get((planner, seed))
        return row is not None and bool(row["success"]) and not row["error"]

    def score(planner: str, seed: int, metric: str) -> float:
        row = by_key[(planner, seed)]
        return 0.0 if row["error"] else float(row[metric])

    common = [s for s in seeds if all(finished(p, s) for p in planners)]
    result: dict[str, Any] = {"seeds": common, "planners": {}, "pairs": []}
    for planner in planners:
        result["planners"][planner] = {
            metric: _finite(
                sum(float(by_key[(planner, s)][metric]) for s in common) / len(common)
                if common
                else None
            )
            for metric in TABLE_I_METRICS
        }
    for first, second in itertools.combinations(planners, 2):
        both = [s for s in seeds if finished(first, s) and finished(second, s)]
        flew = [s for s in seeds if (first, s) in by_key and (second, s) in by_key]
        for metric in PAIRED_METRICS:
            if metric in SCORE_METRICS:
                pairs = [(score(first, s, metric), score(second, s, metric)) for s in flew]
            else:
                pairs = [
                    (float(by_key[(first, s)][metric]), float(by_key[(second, s)][metric]))
                    for s in both
                ]
            kept = [(x, y) for x, y in pairs if math.isfinite(x) and math.isfinite(y)]
            a, b = [x for x, _ in kept], [y for _, y in kept]
            entry: dict[str, Any] = {
                "a": first,
                "b": second,
                "metric": metric,
                "n": len(kept),
                "undefined": len(pairs) - len(kept),
                "privileged": [p for p in (first, second) if p in PRIVILEGED_PILOTS],
            }
            if len(kept) >= 2:
                diff = statistics.paired_difference(a, b)
                entry.update(
                    mean=_finite(diff.mean),
                    low=_finite(diff.low),
                    high=_finite(diff.high),
                    p_value=_finite(diff.p_value),
                )
            else:
                entry.update(mean=None, low=None, high=None, p_value=None)
            result["pairs"].append(entry)
    return result


def success_pairs(rows: Sequence[Row], planners: Sequence[str]) -> list[dict[str, Any]]:
    """For each pair of planners, their successes on the seeds both flew (an episode that
    raised is not a success): ``{a, b, n, only_a, only_b, both, neither, p_value}``."""
    by_key = {(r["planner"], int(r["seed"])): r for r in rows}
    entries = []
    for first, second in itertools.combinations(planners, 2):
        seeds = sorted(s for p, s in by_key if p == first and (second, s) in by_key)
        if not seeds:
            continue
        flags = [
            [bool(by_key[(p, s)]["success"]) and not by_key[(p, s)]["error"] for s in seeds]
            for p in (first, second)
        ]
        test = statistics.paired_success(*flags)
        entries.append(
            {
                "a": first,
                "b": second,
                "n": test.n,
                "only_a": test.only_a,
                "only_b": test.only_b,
                "both": test.both,
                "neither": test.neither,
                "p_value": _finite(test.p_value),
            }
        )
    return entries


def success_pair_text(entry: Mapping[str, Any], summary: Mapping[str, Any]) -> str:
    """ "mpc vs apf on the same 10 forests: only mpc reached the goal on 6, only apf on 1
    (McNemar exact p = 0.125)"."""
    a, b = (planner_label(entry[k], summary) for k in ("a", "b"))
    return (
        f"{a} vs {b} on the same {entry['n']} forests: only {a} reached the goal on "
        f"{entry['only_a']}, only {b} on {entry['only_b']} (McNemar exact p = "
        f"{entry['p_value']:.3g})"
    )


def pair_text(entry: Mapping[str, Any]) -> str:
    """ "mpc - apf motion time: -4.0 s [-4.6, -3.4], p < 1e-6, n = 50" (or "n/a")."""
    label = entry["metric"].replace("_", " ")
    unit = UNITS.get(entry["metric"], "")
    privileged = entry.get("privileged", ())
    a, b = (f"{p} (privileged)" if p in privileged else p for p in (entry["a"], entry["b"]))
    head = f"{a} - {b} {label}"
    if entry.get("undefined"):
        head += f" ({entry['undefined']} undefined left out)"
    if entry["mean"] is None:
        return f"{head}: n/a (n = {entry['n']})"
    return statistics.format_difference(
        head,
        statistics.PairedDifference(
            mean=entry["mean"],
            low=entry["low"] if entry["low"] is not None else math.nan,
            high=entry["high"] if entry["high"] is not None else math.nan,
            p_value=entry["p_value"] if entry["p_value"] is not None else math.nan,
            n=entry["n"],
        ),
        unit,
    )


def table_one(rows: Sequence[Row]) -> dict[str, Any]:
    """Our ``paper``-preset figures beside the paper's Table I, and the MPC/APF ratios.

    With one episode per planner, ours are that episode's figures; ``reached`` says
    whether it reached the goal (if not, the figures are of a failed flight).
    """
    ours: dict[str, dict[str, Any]] = {}
    for planner in dict.fromkeys(r["planner"] for r in rows):
        mine = [r for r in rows if r["planner"] == planner and not r["error"]]
        if not mine:
            ours[planner] = {"reached": False, "outcome": "error", "episodes": 0}
            ours[planner].update(dict.fromkeys(TABLE_I_METRICS))
            continue
        reached = [r for r in mine if r["success"]]
        chosen = reached or mine
        entry: dict[str, Any] = {
            "reached": bool(reached),
            "outcome": _outcome(chosen[0]),
            "episodes": len(mine),
        }
        for metric in TABLE_I_METRICS:
            entry[metric] = _finite(sum(float(r[metric]) for r in chosen) / len(chosen))
        ours[planner] = entry
    ratios: dict[str, dict[str, float | None]] = {"paper": {}, "ours": {}}
    for metric in TABLE_I_METRICS:
        ratios["paper"][metric] = PAPER_TABLE_I["mpc"][metric] / PAPER_TABLE_I["apf"][metric]
        mpc, apf = ours.get("mpc", {}).get(metric), ours.get("apf", {}).get(metric)
        ratios["ours"][metric] = _finite(mpc / apf) if mpc is not None and apf else None
    return {"paper": PAPER_TABLE_I, "ours": ours, "mpc_over_apf": ratios}


def _outcome(row: Mapping[str, Any]) -> str:
    if row["error"]:
        return "error"
    for name in ("success", "collision", "out_of_bounds", "timeout"):
        if row[name]:
            return name
    return "unknown"


def summarize(
    rows: Sequence[Row],
    planners: Sequence[str],
    cells: Sequence[Mapping[str, Any]],
    run: Mapping[str, Any],
) -> dict[str, Any]:
    """The content of summary.json: only the rows of this plan's planners and cells.

    Args:
        cells: per cell, ``{"name", "preset", "condition", "density", "clutter",
            "target_speed"}`` (:meth:`evaluation.cells.Cell.axes`; ``clutter`` None in 2D).
    """
    summary: dict[str, Any] = {
        "note": NOTE,
        "run": dict(run),
        "privileged": [p for p in planners if p in PRIVILEGED_PILOTS],
        "cells": {},
        "cell_axes": {},
        "paired": {},
        "paired_success": {},
    }
    for cell in cells:
        name = cell["name"]
        summary["cell_axes"][name] = {k: v for k, v in cell.items() if k != "name"}
        cell_rows = [r for r in rows if r["cell"] == name and r["planner"] in planners]
        summary["cells"][name] = {
            planner: planner_summary([r for r in cell_rows if r["planner"] == planner])
            for planner in planners
        }
        seeds = {int(r["seed"]) for r in cell_rows}
        summary["paired_success"][name] = success_pairs(cell_rows, planners)
        # A planner without a single success (or one that only raised) would leave no
        # common forest at all, so it is left out of the pairing and named as such.
        contenders = [p for p in planners if summary["cells"][name][p]["successes"]]
        if len(contenders) > 1 and len(seeds) > 1:
            summary["paired"][name] = paired(cell_rows, contenders)
            summary["paired"][name]["excluded"] = [p for p in planners if p not in contenders]
    paper_cells = [
        c["name"]
        for c in cells
        if c["preset"] == "paper" and c["condition"] == "nominal" and c["target_speed"] == 1.0
    ]
    if paper_cells:
        summary["table_i"] = table_one(
            [r for r in rows if r["cell"] == paper_cells[0] and r["planner"] in planners]
        )
    # Conditions against nominal (the robust suite), when the plan has both.
    effects = robustness.condition_effects(
        [r for r in rows if r["planner"] in planners], planners, cells
    )
    if effects:
        summary["conditions"] = effects
    return summary


# ------------------------------------------------------------------------------ writing
def format_value(value: Any, column: Column) -> str:
    """A table cell; missing values (no successful episode, say) are an em dash."""
    if value is None or (isinstance(value, float) and not math.isfinite(value)):
        return "—"
    if column.percent:
        return f"{100 * value:.{column.digits}f}"
    if column.digits == 0:
        return f"{value:.0f}"
    return f"{value:.{column.digits}f}"


def format_cell(stats: Mapping[str, Any], column: Column) -> str:
    """``format_value`` of a planner summary's entry, with its 95% interval if it has one
    (``value [low, high]``) and the count of undefined values its mean left out, if any
    (``value [low, high] (2 undefined)``)."""
    text = format_value(stats.get(column.key), column)
    undefined = stats.get("estimates", {}).get(column.key, {}).get("undefined")
    suffix = f" ({undefined} undefined)" if undefined else ""
    interval = stats.get(f"{column.key}_interval") if column.interval else None
    if text == "—" or not interval or interval[0] is None or interval[1] is None:
        return text + suffix
    low, high = (format_value(v, column) for v in interval)
    return f"{text} [{low}, {high}]{suffix}"


def planner_label(name: str, summary: Mapping[str, Any]) -> str:
    """A planner's column header; privileged pilots are marked as such."""
    return f"{name} (privileged)" if name in summary.get("privileged", ()) else name


def is_grid(summary: Mapping[str, Any]) -> bool:
    """Whether the cells sweep speed or density within a preset and condition (then a
    compact grid reads best)."""
    sweeps: dict[tuple[str, str], set[tuple[float, float]]] = {}
    for a in summary["cell_axes"].values():
        sweeps.setdefault((a["preset"], a["condition"]), set()).add(
            (a["density"], a.get("clutter"), a["target_speed"])
        )
    return any(len(combos) > 1 for combos in sweeps.values())


def grid_rows(
    summary: Mapping[str, Any], key: str, column: Column
) -> tuple[list[str], list[list[str]]]:
    """(headers, rows) of one figure per (cell, planner): a row per cell (its axes), a
    column per planner; the preset and condition columns appear only when they vary."""
    planners = list(next(iter(summary["cells"].values()), {}))
    axes = summary["cell_axes"]
    varying = [
        name for name in ("preset", "condition") if len({a[name] for a in axes.values()}) > 1
    ]
    clutter = any(a.get("clutter") is not None for a in axes.values())
    shares = ["3D share"] if clutter else []
    headers = [*varying, "trees/m²", *shares, "v [m/s]"]
    headers += [planner_label(p, summary) for p in planners]
    rows = []
    for name, by_planner in summary["cells"].items():
        cell = axes[name]
        row = [str(cell[v]) for v in varying]
        row.append(f"{cell['density']:g}")
        if clutter:
            share = cell.get("clutter")
            row.append("—" if share is None else f"{share:g}")
        row.append(f"{cell['target_speed']:g}")
        row += [format_cell(by_planner[p], column) for p in planners]
        rows.append(row)
    return headers, rows


def table_one_rows(table: Mapping[str, Any]) -> list[list[str]]:
    """Rows (metric, APF paper, APF ours, MPC paper, MPC ours, ratio paper, ratio ours)."""
    labels = {
        "motion_time": "motion time [s]",
        "path_length": "path length [m]",
        "energy": "energy",
    }
    ours = table["ours"]
    out: list[list[str]] = []
    for metric in TABLE_I_METRICS:
        cells = [labels[metric]]
        for planner in ("apf", "mpc"):
            cells.append(f"{table['paper'][planner][metric]:g}")
            value = ours.get(planner, {}).get(metric)
            mark = "" if ours.get(planner, {}).get("reached", True) else " †"
            cells.append("—" if value is None else f"{value:.2f}{mark}")
        ratio = table["mpc_over_apf"]
        cells.append(f"{ratio['paper'][metric]:.2f}")
        reached = all(ours.get(p, {}).get("reached", True) for p in ("apf", "mpc"))
        ours_ratio = ratio["ours"][metric]
        mark = "" if reached else " †"
        cells.append("—" if ours_ratio is None else f"{ours_ratio:.2f}{mark}")
        out.append(cells)
    return out


TABLE_I_HEADERS = (
    "",
    "APF paper",
    "APF ours",
    "MPC paper",
    "MPC ours",
    "MPC/APF paper",
    "MPC/APF ours",
)


def _markdown_table(headers: Sequence[str], rows: Sequence[Sequence[str]]) -> list[str]:
    lines = ["| " + " | ".join(headers) + " |", "|" + "---|" * len(headers)]
    lines += ["| " + " | ".join(row) + " |" for row in rows]
    return lines


def markdown(summary: Mapping[str, Any]) -> str:
    """summary.md: the tables of summary.json for people."""
    run = summary["run"]
    presets = {a["preset"] for a in summary["cell_axes"].values()}
    worlds = " and ".join(
        name
        for name, flown in (
            ("UAVForest-v0", bool(presets - set(PRESET_NAMES_3D))),
            ("UAVForest3D-v0", bool(presets & set(PRESET_NAMES_3D))),
        )
        if flown
    )
    lines = [
        f"# {worlds or 'UAVForest-v0'} evaluation",
        "",
        f"Suite `{run.get('suite', 'custom')}`. Planners: {', '.join(run['planners'])}. "
        f"Cells: {len(summary['cells'])}. Seeds {run['seed']} .. "
        f"{run['seed'] + run['episodes'] - 1} ({run.get('seed_range', 'unnamed')} range, "
        "uav_nav_gym.seeding) in each seeded cell (every planner on the "
        f"same seeds); one episode, seed {run['seed']}, on fixed-forest presets.",
        "",
        summary["note"],
        "",
        *[line for note in run.get("notes", ()) for line in (f"Note: {note}", "")],
    ]
    if is_grid(summary):
        for key, title in (
            ("success_rate", "Success % [Wilson 95%]"),
            ("spl", "SPL"),
            ("speed_error", "Speed error [m/s]"),
            ("slow_share", "Share of the flight below 80% of the commanded speed [%]"),
        ):
            column = next(c for c in COLUMNS if c.key == key)
            headers, rows = grid_rows(summary, key, column)
            lines += [f"## {title}, per cell", ""]
            lines += _markdown_table(headers, rows)
            lines.append("")
    for name, planners in summary["cells"].items():
        axes = summary["cell_axes"][name]
        share = axes.get("clutter")
        share_text = "" if share is None else f", {share:g} share of 3D obstacles"
        lines += [
            f"## Cell `{name}` (preset {axes['preset']}, {axes['condition']}, "
            f"{axes['density']:g} trees/m²{share_text}, {axes['target_speed']:g} m/s)",
            "",
        ]
        rows = [
            [c.header] + [format_cell(stats, c) for stats in planners.values()] for c in COLUMNS
        ]
        lines += _markdown_table(["metric", *(planner_label(p, summary) for p in planners)], rows)
        lines += ["", "\\* mean over successful episodes; [low, high]: 95% interval.", ""]
        if name in summary["paired"]:
            pair = summary["paired"][name]
            excluded = (
                f" ({', '.join(pair['excluded'])}: no successful episode, left out)"
                if pair["excluded"]
                else ""
            )
            lines += [
                f"Paired: on the {len(pair['seeds'])} forests that every planner finished"
                f"{excluded}:",
                "",
            ]
            paired_rows = [
                [planner_label(p, summary)]
                + [format_value(v.get(m), Column(m, m, 2)) for m in TABLE_I_METRICS]
                for p, v in pair["planners"].items()
            ]
            lines += _markdown_table(
                ["planner", "motion time [s]", "path length [m]", "energy"], paired_rows
            )
            lines += ["", "Paired differences (forests both finished; bootstrap 95% interval, "
                      "Wilcoxon signed-rank p):", ""]  # fmt: skip
            lines += [f"- {pair_text(entry)}" for entry in pair["pairs"]]
            lines.append("")
        success = summary.get("paired_success", {}).get(name, [])
        if success:
            lines += ["Paired success (forests both flew):", ""]
            lines += [f"- {success_pair_text(entry, summary)}" for entry in success]
            lines.append("")
    if "table_i" in summary:
        lines += [
            "## The paper's Table I beside our `paper` preset",
            "",
            "Bui et al. 2024, Table I, against one episode per planner on our rebuild of their "
            "forest (`paper` preset). † = that episode did not reach the goal (its figures are "
            "of the failed flight).",
            "",
        ]
        lines += _markdown_table(TABLE_I_HEADERS, table_one_rows(summary["table_i"]))
        ours = summary["table_i"]["ours"]
        outcomes = ", ".join(f"{name}: {entry['outcome']}" for name, entry in ours.items())
        lines += ["", f"Outcomes on the paper preset: {outcomes or 'none recorded'}.", ""]
        others = [
            f"{name} {entry['motion_time']:.1f} s / {entry['path_length']:.2f} m / "
            f"{entry['energy']:.2f}{'' if entry['reached'] else ' †'}"
            for name, entry in ours.items()
            if name not in PAPER_TABLE_I and entry["motion_time"] is not None
        ]
        if others:
            lines += [
                f"Not in the paper, same forest (time / length / energy): {'; '.join(others)}.",
                "",
            ]
    lines += robustness.markdown_lines(summary.get("conditions", []))
    return "\n".join(lines)


def write(summary: Mapping[str, Any], out_dir: Path) -> tuple[Path, Path]:
    """Write summary.json and summary.md; returns their paths."""
    json_path, md_path = out_dir / "summary.json", out_dir / "summary.md"
    json_path.write_text(json.dumps(summary, indent=2, allow_nan=False) + "\n")
    md_path.write_text(markdown(summary))
    return json_path, md_path
