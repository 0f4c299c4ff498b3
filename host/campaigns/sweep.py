"""``impctl sweep``: one scenario over seeds and a grid of isotropic stiffness and damping, one
row per run, on every core or a Dask cluster (host/campaigns/campaign.py), with a summary table
and a plot."""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
from impctl.protocol.codec import CommandError
from impctl.reference.scenarios import SCENARIOS

from ..rig.experiments import RunOptions, run
from . import campaign

SWEEPABLE = tuple(SCENARIOS)
"""Scenarios whose command a sweep may give another stiffness and damping."""
ROW_KEYS = ("scenario", "engine", "rate_hz", "seed", "k_n_per_m", "b_ns_per_m",
            "final_error_m", "min_clearance_m", "collisions", "time_to_target_s",
            "peak_speed_mps", "contact_force_n", "expected_force_n", "force_error",
            "max_deviation_from_float_m", "overruns", "error")


def _one(item: tuple) -> dict:
    """One work item: (scenario, seed, k or None, b or None, rate, engine, duration, exact)
    -> its row. A stiffness the firmware built for the rate refuses is a row with ``error``."""
    scenario, seed, k, b, rate, engine, duration, exact = item
    row = {"scenario": scenario, "engine": engine, "rate_hz": rate, "seed": seed,
           "k_n_per_m": k, "b_ns_per_m": b}
    try:
        r = run(RunOptions(scenario, seed, rate, engine, duration,
                           None if k is None else np.eye(3) * k, b, exact=exact))
    except CommandError as e:
        return {**row, "error": str(e)}
    return {**row, **{key: r.get(key) for key in ROW_KEYS if key not in row}}


def items(scenario: str, seeds: list[int], ks: list[float | None], bs: list[float | None],
          rate_hz: int, engine: str, duration_s: float | None,
          exact: bool = False) -> list[tuple]:
    """The runs of a sweep, in the order of its rows: stiffness, then damping, then seed."""
    return [(scenario, s, k, b, rate_hz, engine, duration_s, exact) for k in ks for b in bs
            for s in seeds]


def sweep(scenario: str, seeds: list[int], ks: list[float | None], bs: list[float | None],
          rate_hz: int = 50, engine: str = "rig", duration_s: float | None = None,
          workers: int | None = None, scheduler: str | None = None, progress=None,
          exact: bool = False) -> dict:
    """Every run of the sweep (rows in item order, the same for any workers) and a summary
    per (stiffness, damping): worst and median of final error, clearance, float deviation;
    ``exact``: the rig's exact lockstep (``Rig.exact``) for every run."""
    if scenario not in SWEEPABLE:
        raise ValueError(f"sweep: scenario {scenario!r} is not one of {', '.join(SWEEPABLE)}")
    try:
        rows, interrupted = campaign.run(
            _one, items(scenario, seeds, ks, bs, rate_hz, engine, duration_s, exact),
            workers, scheduler, progress), False
    except campaign.Interrupted as stop:  # Ctrl-C: the rows that finished
        rows, interrupted = stop.done, True
    return {"scenario": scenario, "engine": engine, "rate_hz": rate_hz, "seeds": seeds,
            "exact": exact, "rows": rows, "summary": summary(rows), "interrupted": interrupted}


def summary(rows: list[dict]) -> list[dict]:
    """Per (k, b): runs, refused, worst final error, collisions, least clearance, largest
    deviation from the float twin, overruns."""
    out = []
    for k, b in dict.fromkeys((r["k_n_per_m"], r["b_ns_per_m"]) for r in rows):
        group = [r for r in rows if r["k_n_per_m"] == k and r["b_ns_per_m"] == b]
        ok = [r for r in group if not r.get("error")]

        def worst(key: str, fn=max, runs=ok):
            vals = [r[key] for r in runs if r.get(key) is not None]
            return fn(vals) if vals else None

        out.append({"k_n_per_m": k, "b_ns_per_m": b, "runs": len(group),
                    "refused": len(group) - len(ok), "final_error_max_m": worst("final_error_m"),
                    "collisions": sum(r.get("collisions") or 0 for r in ok),
                    "min_clearance_m": worst("min_clearance_m", min),
                    "float_deviation_max_m": worst("max_deviation_from_float_m"),
                    "force_error_max": worst("force_error"),
                    "overruns": sum(r.get("overruns") or 0 for r in ok)})
    return out


def format_summary(r: dict) -> str:
    def mm(v):
        return "–" if v is None else f"{v * 1e3:.2f}"

    lines = [f"impctl sweep {r['scenario']} ({r['engine']}, {r['rate_hz']} Hz, seeds "
             f"{', '.join(map(str, r['seeds']))})",
             "  K (N/m)  b (N·s/m)  runs  refused  final max (mm)  collisions  clearance min "
             "(mm)  float dev max (mm)  overruns"]
    for s in r["summary"]:
        k = "as is" if s["k_n_per_m"] is None else f"{s['k_n_per_m']:g}"
        b = "as is" if s["b_ns_per_m"] is None else f"{s['b_ns_per_m']:g}"
        lines.append(f"  {k:>7}  {b:>9}  {s['runs']:4d}  {s['refused']:7d}  "
                     f"{mm(s['final_error_max_m']):>14}  {s['collisions']:10d}  "
                     f"{mm(s['min_clearance_m']):>18}  {mm(s['float_deviation_max_m']):>18}  "
                     f"{s['overruns']:8d}")
    return "\n".join(lines)


def write(r: dict, out: Path) -> list[Path]:
    """rows.jsonl (one JSON row per run), rows.csv, summary.json and sweep.png into ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    paths = [out / "rows.jsonl", out / "rows.csv", out / "summary.json", out / "sweep.png"]
    paths[0].write_text("".join(json.dumps(row) + "\n" for row in r["rows"]))
    with paths[1].open("w", newline="") as f:
        w = csv.DictWriter(f, fieldnames=ROW_KEYS, extrasaction="ignore")
        w.writeheader()
        w.writerows(r["rows"])
    paths[2].write_text(json.dumps({k: v for k, v in r.items() if k != "rows"}, indent=1))
    plot(r, paths[3])
    return paths


def plot(r: dict, path: Path) -> Path:
    """Final error and deviation from the float twin per run, grouped by (K, b)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..reports.figures import save_with_legend

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    groups = r["summary"]
    for gi, s in enumerate(groups):
        runs = [row for row in r["rows"] if row["k_n_per_m"] == s["k_n_per_m"]
                and row["b_ns_per_m"] == s["b_ns_per_m"] and not row.get("error")]
        label = (f"K {s['k_n_per_m']:g}" if s["k_n_per_m"] is not None else "K as is") + \
            (f", b {s['b_ns_per_m']:g}" if s["b_ns_per_m"] is not None else "")
        for ax, key in zip(axes, ("final_error_m", "max_deviation_from_float_m"), strict=True):
            ys = [row[key] * 1e3 for row in runs if row.get(key) is not None]
            ax.scatter([gi] * len(ys), ys, label=label if key == "final_error_m" else None)
    for ax, title in zip(axes, ("final error (mm)", "deviation from the float twin (mm)"),
                         strict=True):
        ax.set_title(title)
        ax.set_xticks(range(len(groups)))
        ax.set_xticklabels([("as is" if s["k_n_per_m"] is None else f"{s['k_n_per_m']:g}")
                            + ("" if s["b_ns_per_m"] is None else f"/{s['b_ns_per_m']:g}")
                            for s in groups], rotation=30)
        ax.set_xlabel("K (N/m) / b (N·s/m)")
        ax.grid(alpha=0.3)
    axes[0].set_title(f"{r['scenario']}, {len(r['rows'])} runs at {r['rate_hz']} Hz: final "
                      "error (mm)")
    handles = axes[0].get_legend_handles_labels()[0]
    return save_with_legend(fig, handles, path, dpi=120, top=0.9)
