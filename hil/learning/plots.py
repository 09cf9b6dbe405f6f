"""Campaign plots: cost evolution and the best policy's test trajectory beside the PID's."""

from __future__ import annotations

from pathlib import Path
from typing import Any

import matplotlib

matplotlib.use("Agg")
import matplotlib.pyplot as plt  # noqa: E402
import numpy as np  # noqa: E402

from hil.logs import LogError, read_episode  # noqa: E402


def write_campaign_plots(run_dir: Path, summary: dict[str, Any]) -> list[Path]:
    """Write cost.png and trajectory.png into RUN_DIR/plots; returns the files written."""
    out = run_dir / "plots"
    out.mkdir(parents=True, exist_ok=True)
    written = []
    episodes = summary["episodes"]
    fig, ax = plt.subplots(figsize=(7, 4))
    idx = [e["index"] for e in episodes if e.get("cost") is not None]
    ax.plot(idx, [e["cost"] for e in episodes if e.get("cost") is not None], "o-", label="real cost")
    pred = [(e["index"], e["predicted_cost"]) for e in episodes if e.get("predicted_cost") is not None]
    if pred:
        ax.plot(*zip(*pred), "s--", label="predicted cost")
    ax.set_xlabel("episode")
    ax.set_ylabel("summed saturating cost over the training window")
    ax.set_title(f"{summary['scenario']} (seed {summary['seed']}): cost evolution")
    ax.legend()
    ax.grid(True, alpha=0.3)
    fig.tight_layout()
    fig.savefig(out / "cost.png", dpi=100)
    plt.close(fig)
    written.append(out / "cost.png")

    logs = []
    if summary.get("pid") and summary["pid"].get("log"):
        logs.append(("PID", run_dir / summary["pid"]["log"]))
    best = summary.get("pilco_best")
    if best and best.get("test_log"):
        logs.append(("PILCO", run_dir / best["test_log"]))
    else:
        # No policy has a task metric yet: show the latest one tested, labelled as such.
        tested = [e for e in episodes if e.get("test_log")]
        if tested:
            logs.append((f"PILCO policy of episode {tested[-1]['index']} (no success)", run_dir / tested[-1]["test_log"]))
    if logs:
        fig, (a1, a2) = plt.subplots(1, 2, figsize=(11, 4.5))
        for label, path in logs:
            try:
                f = read_episode(path).telemetry_filtered
            except LogError:
                continue
            a1.plot(np.asarray(f["y"]), np.asarray(f["x"]), label=label)
            a2.plot(np.asarray(f["t_s"]), np.asarray(f["z"]), label=label)
        a1.set_xlabel("east y [m]")
        a1.set_ylabel("north x [m]")
        a1.axis("equal")
        a1.legend()
        a1.set_title("test course, plan view")
        a2.set_xlabel("t [s]")
        a2.set_ylabel("depth z [m]")
        a2.invert_yaxis()
        a2.legend()
        a2.set_title("depth")
        fig.tight_layout()
        fig.savefig(out / "trajectory.png", dpi=100)
        plt.close(fig)
        written.append(out / "trajectory.png")
    return written
