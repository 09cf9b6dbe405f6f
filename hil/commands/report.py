"""``hil report RUN_DIR|LOG.mcap [-o OUT.html]``: one self-contained HTML report of a campaign or a dive.

Plotting is imported when a report is written, not for ``--help``.

A campaign's report: its settings and recipe, the PID / PILCO / paper table, every dive's cost
(flown and predicted) and task metric, and the campaign's plots. A dive's: ``hil.logs.report``,
plus for a policy dive of a campaign its flown cost beside the cost the model predicted.
"""

from __future__ import annotations

import base64
import json
from pathlib import Path
from typing import Any

import click


def dive_html(log_path: Path) -> str:
    """The report of one dive's log (``hil review LOG --report`` and ``hil report LOG``)."""
    from hil.logs import read_episode
    from hil.logs.report import dive_report

    log = read_episode(log_path)
    return dive_report(log, _policy_section(log))


def _policy_section(log: Any) -> list[tuple[str, str]]:
    """Predicted against flown cost, for a campaign's policy dive (its metadata names the prediction)."""
    from hil.logs.report import table

    predicted = log.metadata.get("predicted_cost")
    if predicted is None or not log.metadata.get("scenario"):
        return []
    from hil.learning.dataset import episode_data, flown_cost
    from hil.learning.spec import learning_spec
    from hil.safety.config import load_envelope, tightened_by
    from hil.scenario import load_scenario

    try:
        scenario = load_scenario(log.metadata["scenario"])
        spec = learning_spec(scenario, tightened_by(load_envelope(), scenario.envelope))
        flown = flown_cost(episode_data(log.path, spec, smooth=False), spec, aborted=bool(log.results.get("aborted")))
    except Exception as exc:  # a report shows what it can; the reason stands in the table
        flown = f"not computed: {type(exc).__name__}: {exc}"
    return [("Policy: predicted against flown cost", table([
        ("policy", log.metadata.get("policy_hash")), ("predicted cost (model)", predicted),
        ("flown cost (this dive)", flown), ("horizon, steps", log.metadata.get("horizon"))]))]


def campaign_html(run_dir: Path) -> str:
    """The report of a campaign's run directory (its ``summary.json`` and ``campaign.json``)."""
    from hil.learning.runstate import RunState
    from hil.logs.report import image, page, table

    state = RunState.open(run_dir)
    summary_path = run_dir / "summary.json"
    summary = json.loads(summary_path.read_text()) if summary_path.exists() else None
    metric = summary["metric"] if summary else state.settings.scenario
    episodes = state.episodes
    settings = state.settings.as_dict()
    recipe = settings.pop("recipe")
    sections = [("Campaign", table(list(settings.items()))), ("Recipe", table(list(recipe.items())))]
    if summary:
        paper, pid, best = summary.get("paper") or {}, summary.get("pid") or {}, summary.get("pilco_best") or {}
        sections.append(("PID / PILCO / paper", table([
            ("PID", pid.get(metric), paper.get("pid")), ("PILCO (best tested policy)", best.get(metric), paper.get("pilco")),
            ("first successful episode", summary.get("first_success_episode"), paper.get("episodes"))],
            ("", f"ours ({metric})", "paper"))))
    columns = ("index", "controller", "cost", "predicted_cost", "breach_probability", metric, "success", "test_aborted",
               "aborted", "train_seconds")
    sections.append((f"Dives ({len(episodes)})", table([[e.get(c) for c in columns] for e in episodes], columns)))
    sections.append(("Plots", "\n".join([image(_cost_figure(episodes), "cost evolution"),
                                         image(_metric_figure(episodes, metric, (summary or {}).get("pid")), "task metric"),
                                         *(_png_file(p) for p in sorted((run_dir / "plots").glob("*.png"))
                                           if p.name != "cost.png")])))  # its cost is in the first figure
    return page(f"Campaign {run_dir.name}: {state.settings.scenario}, seed {state.settings.seed}", sections)


def _cost_figure(episodes: list[dict[str, Any]]) -> str:
    from hil.logs.report import new_figure, png

    fig, (ax,) = new_figure(1)
    idx = [e["index"] for e in episodes]
    ax.plot(idx, [e.get("cost") for e in episodes], "o-", label="flown cost")
    pred = [(e["index"], e["predicted_cost"]) for e in episodes if e.get("predicted_cost") is not None]
    if pred:
        ax.plot(*zip(*pred), "s--", label="predicted cost")
    ax.set_xlabel("dive")
    ax.set_ylabel("cost over the training horizon")
    ax.legend()
    fig.suptitle("Cost evolution")
    return png(fig)


def _metric_figure(episodes: list[dict[str, Any]], metric: str, pid: dict[str, Any] | None) -> str:
    from hil.logs.report import new_figure, png

    fig, (ax,) = new_figure(1)
    tested = [(e["index"], e[metric]) for e in episodes if e.get(metric) is not None]
    if tested:
        ax.plot(*zip(*tested), "o", label="policy test")
    if pid and pid.get(metric) is not None:
        ax.axhline(pid[metric], color="tab:green", label="PID")
    ax.set_xlabel("dive")
    ax.set_ylabel(metric)
    if tested or (pid and pid.get(metric) is not None):
        ax.legend()
    fig.suptitle(f"Every policy test's {metric}")
    return png(fig)


def _png_file(path: Path) -> str:
    from hil.logs.report import image

    return image("data:image/png;base64," + base64.b64encode(path.read_bytes()).decode("ascii"), path.stem)


@click.command("report")
@click.argument("target", type=click.Path(exists=True, path_type=Path), metavar="RUN_DIR|LOG.mcap")
@click.option("-o", "--output", type=click.Path(dir_okay=False, path_type=Path), default=None,
              help="Where to write [default: RUN_DIR/report.html, or LOG.html beside the log].")
def report_command(target: Path, output: Path | None) -> None:
    """Write a self-contained HTML report of a campaign (RUN_DIR) or a dive (LOG.mcap)."""
    if target.is_dir():
        html, default = campaign_html(target), target / "report.html"
    else:
        html, default = dive_html(target), target.with_suffix(".html")
    out = output or default
    out.write_text(html, encoding="utf-8")
    click.echo(f"report: {out} ({len(html) // 1024} KiB)")
