"""What each condition costs a pilot: the ``robust`` suite's table and figure, by severity.

Every non-nominal cell is compared with the nominal cell of the same preset, commanded
speed and density (the same seeds, so the same forests: every condition draws its
perturbation after the forest). Each condition belongs to a family graded by severity
(:mod:`evaluation.conditions`: wind 1-4 m/s, lidar faults light / moderate / heavy,
actuation delay 25 / 50 / 100 ms, model mismatch +-10 / 20 / 30 %, and measured latency on
its own). Per pilot and condition:

- success: the rate over all episodes (an episode that raised is a failure) with its
  Wilson 95% interval, and the change against nominal in percentage points: the paired
  mean of the per-seed success differences over the seeds flown in both cells, with a
  bootstrap 95% interval, the Wilcoxon signed-rank p and the number of pairs n;
- motion time and energy: condition minus nominal on the seeds the pilot finished in both
  cells, paired mean with a bootstrap 95% interval and the Wilcoxon p
  (:func:`evaluation.reporting.statistics.paired_difference`, scipy.stats);
- for the wind family (and its nominal reference), the share of flight time the pilot
  commanded the tilt limit (``tilt_limit_share`` of :mod:`uav_nav_gym.metrics`, pooled
  over the cell's episodes by their steps): how much of the flight a wind left the vehicle
  without authority to spare.

The table (:func:`table_rows`, in ``summary.md`` and on the console) is pilot x condition
x severity, nominal first, then each family by severity; a footnote marks the wind cells
beyond the steady wind the vehicle can hold at all (:func:`steady_wind_limit`, about
3.7 m/s). ``robust.png`` (:func:`severity_figure`) draws success against severity, a panel
per family and a line per pilot with its Wilson 95% band; nominal is severity 0 of every
family, measured latency a point of its own, and the privileged oracle is dashed and
labelled "(privileged)".
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np
from matplotlib.figure import Figure

from evaluation.cells import NOMINAL
from evaluation.conditions import CONDITIONS
from evaluation.plan import PRIVILEGED_PILOTS
from evaluation.reporting import statistics
from evaluation.reporting.plotting import display_name, new_figure, planner_colour, save
from evaluation.store import Row
from uav_nav_gym.config import VehicleConfig

EFFECT_METRICS: tuple[str, ...] = ("motion_time", "energy")
HEADERS: tuple[str, ...] = (
    "pilot",
    "condition",
    "success % [95%]",
    "Δ success pp [95%] (n)",
    "Δ motion time s [95%] (n)",
    "Δ energy [95%] (n)",
    "at tilt limit %",
    "family",
    "severity",
)
NOTE = (
    "Δ = condition minus nominal, paired by seed (the same forests): success over the "
    "seeds flown in both cells, motion time and energy over the seeds the pilot finished "
    "in both; bootstrap 95% intervals, Wilcoxon signed-rank p (scipy.stats). At tilt "
    "limit: share of flight time the pilot commanded the vehicle's tilt limit (wind only)."
)
FAMILIES: tuple[str, ...] = ("wind", "faults", "latency", "latency_measured", "mismatch")
"""The condition families in table order (measured latency beside the graded delays)."""
TILT_FAMILIES: frozenset[str] = frozenset({"wind"})
BEYOND_LIMIT_MARK = "†"


def steady_wind_limit(vehicle: VehicleConfig | None = None) -> float:
    """The strongest steady wind the vehicle can hold station in [m/s]: tilted to its limit
    the rotors' horizontal acceleration is ``g tan(max_tilt)``, and quadratic drag
    ``D v^2`` balances it at ``v = sqrt(g tan(max_tilt) / D)`` (D of the body x axis):
    3.70 m/s for the default vehicle (g = 9.81 m/s^2, 35 deg, D = 0.5 /m)."""
    vehicle = vehicle or VehicleConfig()
    return math.sqrt(vehicle.gravity * math.tan(vehicle.max_tilt) / vehicle.drag[0])


def wind_limit_footnote(vehicle: VehicleConfig | None = None) -> str:
    """The table's footnote on the wind cells beyond :func:`steady_wind_limit`."""
    vehicle = vehicle or VehicleConfig()
    return (
        f"{BEYOND_LIMIT_MARK} Beyond the vehicle's limit: it holds at most "
        f"sqrt(g tan {math.degrees(vehicle.max_tilt):.0f}° / D) = sqrt({vehicle.gravity:g} "
        f"· tan {math.degrees(vehicle.max_tilt):.0f}° / {vehicle.drag[0]:g} /m) = "
        f"{steady_wind_limit(vehicle):.1f} m/s of steady wind (quadratic drag D, tilt limit), "
        "so a wind cell above it measures the vehicle's authority, not the pilot."
    )


def _grade(condition: str) -> tuple[str, float, str]:
    """(family, severity, severity label) of a condition name; a name the conditions do
    not know is a family of its own at severity 1."""
    known = CONDITIONS.get(condition)
    if known is None:
        return condition, 1.0, ""
    return known.family, float(known.severity), known.severity_label


def _finite(value: float) -> float | None:
    return float(value) if math.isfinite(value) else None


def _difference(a: Sequence[float], b: Sequence[float]) -> dict[str, Any]:
    if len(a) < 2:
        return {"mean": None, "low": None, "high": None, "p_value": None, "n": len(a)}
    diff = statistics.paired_difference(a, b)
    return {
        "mean": _finite(diff.mean),
        "low": _finite(diff.low),
        "high": _finite(diff.high),
        "p_value": _finite(diff.p_value),
        "n": diff.n,
    }


def _succeeded(row: Row) -> bool:
    return bool(row["success"]) and not row["error"]


def condition_effects(
    rows: Sequence[Row], planners: Sequence[str], cells: Sequence[Mapping[str, Any]]
) -> list[dict[str, Any]]:
    """One entry per (non-nominal cell with a nominal partner in the plan, pilot).

    Args:
        rows: episodes.csv rows of the plan.
        planners: pilots, in table order.
        cells: per cell ``{"name", "preset", "condition", "density", "clutter",
            "target_speed"}`` (:meth:`evaluation.cells.Cell.axes`; ``clutter`` None in 2D).

    Returns:
        Entries ``{cell, nominal_cell, condition, family, severity, severity_label,
        planner, success: {rate, low, high, n}, nominal_success: {...}, success_change,
        motion_time, energy, tilt_limit_share, nominal_tilt_limit_share}``, each change a
        ``{mean, low, high, p_value, n}`` (None where fewer than two pairs); the tilt
        shares are in [0, 1], None where the rows do not carry them.
    """

    def axes(cell: Mapping[str, Any]) -> tuple[Any, ...]:
        return (
            cell["preset"], float(cell["target_speed"]), float(cell["density"]),
            cell.get("clutter"),
        )  # fmt: skip

    nominal = {axes(c): c["name"] for c in cells if c["condition"] == NOMINAL}
    by_key = {(r["planner"], r["cell"], int(r["seed"])): r for r in rows}
    entries = []
    for cell in cells:
        if cell["condition"] == NOMINAL or axes(cell) not in nominal:
            continue
        base = nominal[axes(cell)]
        for planner in planners:
            mine = {s: r for (p, c, s), r in by_key.items() if p == planner and c == cell["name"]}
            ref = {s: r for (p, c, s), r in by_key.items() if p == planner and c == base}
            both = sorted(set(mine) & set(ref))
            finished = [s for s in both if _succeeded(mine[s]) and _succeeded(ref[s])]
            family, severity, label = _grade(cell["condition"])
            entry: dict[str, Any] = {
                "cell": cell["name"],
                "nominal_cell": base,
                "condition": cell["condition"],
                "family": family,
                "severity": severity,
                "severity_label": label,
                "planner": planner,
                "success": _rate(list(mine.values())),
                "nominal_success": _rate(list(ref.values())),
                "success_change": _difference(
                    [100.0 * _succeeded(mine[s]) for s in both],
                    [100.0 * _succeeded(ref[s]) for s in both],
                ),
            }
            for metric in EFFECT_METRICS:
                entry[metric] = _difference(
                    [float(mine[s][metric]) for s in finished],
                    [float(ref[s][metric]) for s in finished],
                )
            entry["tilt_limit_share"] = _time_share(list(mine.values()))
            entry["nominal_tilt_limit_share"] = _time_share(list(ref.values()))
            entries.append(entry)
    return entries


def _time_share(rows: Sequence[Row]) -> float | None:
    """The share of flight time at the tilt limit over ``rows``: each episode's
    ``tilt_limit_share`` weighted by its steps; None without a row that carries it (an
    episode that raised, or episodes.csv of an evaluation before the column)."""
    shares, steps = [], []
    for row in rows:
        share, count = row.get("tilt_limit_share"), row.get("steps")
        if row.get("error") or share is None or count is None:
            continue
        if math.isfinite(float(share)) and int(count) > 0:
            shares.append(float(share))
            steps.append(int(count))
    if not steps:
        return None
    return float(np.average(shares, weights=steps))


def _rate(rows: Sequence[Row]) -> dict[str, Any]:
    n = len(rows)
    if n == 0:
        return {"rate": None, "low": None, "high": None, "n": 0}
    interval = statistics.wilson_interval(sum(_succeeded(r) for r in rows), n)
    return {"rate": interval.rate, "low": interval.low, "high": interval.high, "n": n}


# ------------------------------------------------------------------------------ tables
def _number(value: float | None, digits: int) -> str:
    return "—" if value is None else f"{value:+.{digits}f}"


def _change_text(change: Mapping[str, Any], digits: int, with_n: bool) -> str:
    if change["mean"] is None:
        return f"— (n = {change['n']})" if with_n else "—"
    text = (
        f"{_number(change['mean'], digits)} [{_number(change['low'], digits)}, "
        f"{_number(change['high'], digits)}]"
    )
    return f"{text} ({change['n']})" if with_n else text


def _success_text(success: Mapping[str, Any]) -> str:
    if success["rate"] is None:
        return "—"
    return f"{100 * success['rate']:.0f} [{100 * success['low']:.0f}, {100 * success['high']:.0f}]"


def _share_text(share: float | None) -> str:
    return "—" if share is None else f"{100 * share:.0f}"


def _severity_text(family: str, severity: float, label: str) -> str:
    beyond = family == "wind" and severity > steady_wind_limit()
    return f"{label} {BEYOND_LIMIT_MARK}" if beyond else label


def _order(entries: Sequence[Mapping[str, Any]]) -> list[Mapping[str, Any]]:
    """Entries by pilot (first appearance), nominal cell, family (:data:`FAMILIES`, then
    unknown families by name) and severity."""
    pilots = {p: i for i, p in enumerate(dict.fromkeys(e["planner"] for e in entries))}
    bases = {c: i for i, c in enumerate(dict.fromkeys(e["nominal_cell"] for e in entries))}

    def key(entry: Mapping[str, Any]) -> tuple[Any, ...]:
        family = entry.get("family", entry["condition"])
        rank = FAMILIES.index(family) if family in FAMILIES else len(FAMILIES)
        return (
            pilots[entry["planner"]],
            bases[entry["nominal_cell"]],
            rank,
            family,
            float(entry.get("severity", 0.0)),
            entry["condition"],
        )

    return sorted(entries, key=key)


def table_rows(entries: Sequence[Mapping[str, Any]]) -> list[list[str]]:
    """The table's rows (see :data:`HEADERS`): per pilot its nominal, then every
    condition by family and severity. The tilt-limit share is shown for the wind family
    and, as its severity-0 reference, nominal (when the pilot flew a wind cell)."""
    rows: list[list[str]] = []
    seen: set[tuple[str, str]] = set()
    ordered = _order(entries)
    windy = {(e["planner"], e["nominal_cell"]) for e in ordered if e.get("family") == "wind"}
    for entry in ordered:
        key = (entry["planner"], entry["nominal_cell"])
        if key not in seen:
            seen.add(key)
            share = _share_text(entry.get("nominal_tilt_limit_share")) if key in windy else ""
            rows.append(
                [
                    display_name(entry["planner"]),
                    NOMINAL,
                    _success_text(entry["nominal_success"]),
                    "",
                    "",
                    "",
                    share,
                    NOMINAL,
                    "0",
                ]
            )
        family = entry.get("family", entry["condition"])
        rows.append(
            [
                display_name(entry["planner"]),
                entry["condition"],
                _success_text(entry["success"]),
                _change_text(entry["success_change"], 0, with_n=True),
                _change_text(entry["motion_time"], 1, with_n=True),
                _change_text(entry["energy"], 0, with_n=True),
                _share_text(entry.get("tilt_limit_share")) if family in TILT_FAMILIES else "",
                family,
                _severity_text(
                    family, float(entry.get("severity", 0.0)), entry.get("severity_label", "")
                ),
            ]
        )
    return rows


def footnotes(entries: Sequence[Mapping[str, Any]]) -> list[str]:
    """The table's footnotes: the wind limit, whenever a wind cell is in the table."""
    if any(e.get("family") == "wind" for e in entries):
        return [wind_limit_footnote()]
    return []


def markdown_lines(entries: Sequence[Mapping[str, Any]]) -> list[str]:
    """summary.md's section on the conditions (empty without a non-nominal cell)."""
    if not entries:
        return []
    lines = ["## Conditions against nominal", "", NOTE, ""]
    lines.append("| " + " | ".join(HEADERS) + " |")
    lines.append("|" + "---|" * len(HEADERS))
    lines += ["| " + " | ".join(row) + " |" for row in table_rows(entries)]
    lines.append("")
    for note in footnotes(entries):
        lines += [note, ""]
    return lines


# ------------------------------------------------------------------------------ figure
_AXIS_TITLES: dict[str, str] = {
    "wind": "mean wind [m/s]",
    "faults": "lidar faults",
    "latency": "actuation delay [ms]",
    "mismatch": "model mismatch [± %]",
}
_AXIS_SCALE: dict[str, float] = {"wind": 1.0, "faults": 1.0, "latency": 1000.0, "mismatch": 100.0}


def _rate_arrays(successes: Sequence[Mapping[str, Any]]) -> tuple[np.ndarray, ...]:
    def column(name: str) -> np.ndarray:
        return np.array([np.nan if s[name] is None else 100 * s[name] for s in successes])

    return column("rate"), column("low"), column("high")


def severity_figure(entries: Sequence[Mapping[str, Any]], planners: Sequence[str]) -> Figure:
    """Success [%] against severity: a panel per condition family (wind, faults, latency,
    mismatch, then any other), a line per pilot with its Wilson 95% band; nominal is
    severity 0 of every panel, measured latency a lone diamond right of the graded delays,
    wind beyond :func:`steady_wind_limit` shaded. Privileged pilots are dashed and
    labelled "(privileged)"."""
    present = list(dict.fromkeys(e.get("family", e["condition"]) for e in _order(entries)))
    panels = [f for f in present if f != "latency_measured"]
    if "latency_measured" in present and "latency" not in panels:
        panels.append("latency")  # measured latency alone still gets the latency panel
    fig = new_figure(3.4 * len(panels) + 0.6, 3.8)
    axes = np.atleast_1d(fig.subplots(1, len(panels), sharey=True))
    shown = [p for p in planners if any(e["planner"] == p for e in entries)]
    n_cells = sorted({int(e["success"]["n"]) for e in entries if e["success"]["n"]})
    for ax, family in zip(axes, panels, strict=True):
        mine_family = [e for e in entries if e.get("family", e["condition"]) == family]
        scale = _AXIS_SCALE.get(family, 1.0)
        xs_all = sorted({float(e.get("severity", 1.0)) * scale for e in mine_family})
        measured = [e for e in entries if e.get("family") == "latency_measured"]
        measured_x = (max(xs_all, default=0.0) * 1.3 or 1.0) if family == "latency" else None
        span = max([*xs_all, measured_x or 0.0, 1.0])
        for index, planner in enumerate(shown):
            colour = planner_colour(planner, planners)
            dashed = planner in PRIVILEGED_PILOTS
            offset = (index - (len(shown) - 1) / 2) * 0.012 * span
            mine = [e for e in mine_family if e["planner"] == planner]
            reference = next((e for e in entries if e["planner"] == planner), None)
            if reference is None:
                continue
            points = [(0.0, reference["nominal_success"])]
            points += [(float(e.get("severity", 1.0)) * scale, e["success"]) for e in mine]
            points.sort(key=lambda point: point[0])
            x = np.array([point[0] for point in points]) + offset
            rate, low, high = _rate_arrays([point[1] for point in points])
            ax.fill_between(x, low, high, color=colour, alpha=0.15, linewidth=0)
            ax.plot(x, rate, "--" if dashed else "-", marker="o", color=colour, markersize=4,
                    label=display_name(planner))  # fmt: skip
            if measured_x is not None:
                ours = [e["success"] for e in measured if e["planner"] == planner]
                if ours:
                    m_rate, m_low, m_high = _rate_arrays(ours)
                    ax.errorbar([measured_x + offset], m_rate,
                                yerr=[m_rate - m_low, m_high - m_rate], fmt="D",
                                color=colour, capsize=3, markersize=5)  # fmt: skip
        ticks = [0.0, *xs_all]
        labels = [NOMINAL]
        named = {
            float(e.get("severity", 1.0)) * scale: e.get("severity_label", "") for e in mine_family
        }
        for value in xs_all:
            text = named.get(value, "")
            labels.append(text if family == "faults" and text else f"{value:g}")
        if measured_x is not None and measured:
            ticks.append(measured_x)
            labels.append("measured")
            # Measured latency is no point on the delay axis: a rule sets it apart.
            ax.axvline((max(xs_all, default=0.0) + measured_x) / 2, color="grey",
                       linestyle=":", linewidth=0.8)  # fmt: skip
        ax.set_xticks(ticks)
        ax.set_xticklabels(labels, fontsize=8, rotation=30 if family == "faults" else 0)
        ax.set_xlabel(_AXIS_TITLES.get(family, family))
        if family == "wind":
            limit = steady_wind_limit()
            if max(xs_all, default=0.0) > limit:
                ax.axvspan(limit, span * 1.08, color="grey", alpha=0.15, linewidth=0)
                ax.text(limit, 52, f"beyond the {limit:.1f} m/s it can hold ", fontsize=7,
                        color="dimgrey", rotation=90, ha="right", va="center")  # fmt: skip
            ax.set_xlim(-0.06 * span, span * 1.08)
        ax.set_title(family.replace("_", " "), fontsize=10)
        ax.grid(alpha=0.3)
    axes[0].set_ylim(-2, 105)
    axes[0].set_ylabel("success [%] (Wilson 95% band)")
    axes[0].legend(fontsize=8, loc="lower left")
    per_cell = f"n = {n_cells[0]}" if len(n_cells) == 1 else f"n = {n_cells}"
    fig.suptitle(
        f"Success against severity, every pilot on the same forests ({per_cell} a cell)",
        fontsize=11,
    )
    return fig


def figure(entries: Sequence[Mapping[str, Any]], planners: Sequence[str], path: Path) -> Path:
    """Write ``robust.png``, the :func:`severity_figure`; returns ``path``."""
    return save(severity_figure(entries, planners), path)
