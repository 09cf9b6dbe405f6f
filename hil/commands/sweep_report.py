"""A sweep's results: one row per campaign, one per scenario and grid value; JSON, CSV and plots."""

from __future__ import annotations

import csv
import json
from pathlib import Path
from typing import Any

import numpy as np

CAMPAIGN_COLUMNS = ("scenario", "grid", "seed", "status", "metric", "pid", "pilco_best", "first_success_episode",
                    "train_s_per_iteration", "run_dir")


def campaign_row(job: dict[str, Any], summary: dict[str, Any] | None, status: str) -> dict[str, Any]:
    """What one campaign gave, from its own ``summary.json``."""
    row: dict[str, Any] = {"scenario": job["scenario"], "grid": job["grid_label"], "seed": job["seed"],
                           "status": status, "run_dir": job["run_dir"]}
    if summary is None:
        return {**row, "metric": None, "pid": None, "pilco_best": None, "first_success_episode": None,
                "train_s_per_iteration": None, "paper": None}
    metric = summary["metric"]
    train = [e["train_seconds"] for e in summary["episodes"] if e.get("train_seconds")]
    return {**row, "metric": metric, "pid": (summary.get("pid") or {}).get(metric),
            "pilco_best": (summary.get("pilco_best") or {}).get(metric),
            "first_success_episode": summary.get("first_success_episode"),
            "train_s_per_iteration": float(np.median(train)) if train else None, "paper": summary.get("paper")}


def spread(values: list[Any]) -> dict[str, Any] | None:
    """median, min, max and n of the values that exist (None when none does)."""
    v = [float(x) for x in values if x is not None]
    if not v:
        return None
    return {"median": float(np.median(v)), "min": min(v), "max": max(v), "n": len(v)}


def group_rows(rows: list[dict[str, Any]]) -> list[dict[str, Any]]:
    """One row per scenario and grid value: median [min, max] of each figure over the seeds."""
    groups: dict[tuple[str, str], list[dict[str, Any]]] = {}
    for r in rows:
        groups.setdefault((r["scenario"], r["grid"]), []).append(r)
    out = []
    for (scenario, grid), rs in groups.items():
        done = [r for r in rs if r["status"] == "done"]
        paper = next((r["paper"] for r in done if r.get("paper")), None) or {}
        out.append({"scenario": scenario, "grid": grid, "campaigns": len(rs), "done": len(done),
                    "metric": next((r["metric"] for r in done), None),
                    "pilco_best": spread([r["pilco_best"] for r in done]), "pid": spread([r["pid"] for r in done]),
                    "first_success_episode": spread([r["first_success_episode"] for r in done]),
                    "successful": sum(r["first_success_episode"] is not None for r in done),
                    "train_s_per_iteration": spread([r["train_s_per_iteration"] for r in done]),
                    "paper_pid": paper.get("pid"), "paper_pilco": paper.get("pilco")})
    return out


def fmt(s: dict[str, Any] | None) -> str:
    """``median [min, max]``."""
    return "-" if s is None else f"{s['median']:.3g} [{s['min']:.3g}, {s['max']:.3g}]"


def write(out: Path, rows: list[dict[str, Any]], groups: list[dict[str, Any]], meta: dict[str, Any]) -> list[Path]:
    """``sweep.json``, ``sweep.csv`` and one plot per scenario in ``out``; the files written."""
    (out / "sweep.json").write_text(json.dumps({**meta, "campaigns": rows, "groups": groups}, indent=1))
    with (out / "sweep.csv").open("w", newline="") as fh:
        writer = csv.DictWriter(fh, CAMPAIGN_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        writer.writerows(rows)
    return [out / "sweep.json", out / "sweep.csv", *plot(out, rows)]


def plot(out: Path, rows: list[dict[str, Any]]) -> list[Path]:
    """Per scenario: the task metric of PILCO's best test and of the PID against the grid value (or the seed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    paths = []
    for scenario in sorted({r["scenario"] for r in rows}):
        rs = [r for r in rows if r["scenario"] == scenario and r["status"] == "done"]
        if not rs:
            continue
        grids = sorted({r["grid"] for r in rs})
        by_grid = len(grids) > 1
        labels = grids if by_grid else sorted({str(r["seed"]) for r in rs})
        fig, ax = plt.subplots(figsize=(6, 4))
        for who, marker in (("pilco_best", "o"), ("pid", "x")):
            xs, ys = [], []
            for r in rs:
                if r[who] is not None:
                    xs.append(labels.index(r["grid"] if by_grid else str(r["seed"])))
                    ys.append(r[who])
            ax.plot(xs, ys, marker, label="PILCO best test" if who == "pilco_best" else "PID")
        ax.set_xticks(range(len(labels)), labels, rotation=20)
        ax.set_xlabel("grid value" if by_grid else "seed")
        ax.set_ylabel(rs[0]["metric"] or "metric")
        ax.set_title(f"{scenario}: {rs[0]['metric']}")
        ax.legend()
        fig.tight_layout()
        path = out / f"sweep-{scenario}.png"
        fig.savefig(path, dpi=100)
        plt.close(fig)
        paths.append(path)
    return paths
