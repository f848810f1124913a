"""Tables, CSVs and plots of an evaluation, computed from its per-episode records alone.

The layout follows the paper's Tables I and II (teaching effort, success rate, path length per
task). Everything but the timing columns of `summary.csv` depends only on the records, so the same
seeds give byte-identical `summary.json`, `table1.md` and `table2.md`.
"""

from __future__ import annotations

import csv
import json
from collections import Counter
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from blind_engine.loop.episode import teaching_effort

#: the paper's Tables I and II (teaching effort, success rate, path length in rad), per task
PAPER: dict[str, dict[str, tuple[float | None, float, float]]] = {
    "box": {
        "blind": (2.57, 0.90, 18.17),
        "grid_gto": (5.26, 0.76, 18.63),
        "graph_cartesian": (8.52, 0.72, 18.36),
        "grid_cartesian": (6.85, 0.70, 19.38),
        "pblind": (4.16, 0.84, 18.99),
        "rblind": (15.23, 0.43, 19.00),
        "trajopt": (None, 0.46, 12.23),
    },
    "stove": {
        "blind": (6.86, 0.72, 16.55),
        "grid_gto": (8.19, 0.65, 18.13),
        "graph_cartesian": (9.36, 0.64, 25.28),
        "grid_cartesian": (12.21, 0.55, 20.01),
        "pblind": (9.30, 0.60, 17.45),
        "rblind": (18.85, 0.21, 26.90),
        "trajopt": (None, 0.22, 12.34),
    },
}

#: methods without a critic in the loop: teaching effort is not defined for them (paper: n/a)
NO_CRITIC: frozenset[str] = frozenset({"trajopt"})

#: rows of the paper's tables: (section heading or None, row label, method name)
TABLE1_ROWS: tuple[tuple[str | None, str, str], ...] = (
    ("Guided TrajOpt", "Graph (BLIND)", "blind"),
    (None, "Grid", "grid_gto"),
    ("Cartesian Planner", "Graph", "graph_cartesian"),
    (None, "Grid ([9]-ext.)", "grid_cartesian"),
)
TABLE2_ROWS: tuple[tuple[str | None, str, str], ...] = (
    (None, "BLIND", "blind"),
    (None, "PBLIND", "pblind"),
    (None, "RBLIND", "rblind"),
    (None, "TRAJOPT", "trajopt"),
    (None, "BLIND, paper's likelihood", "blind_paper"),
)

Record = Mapping[str, Any]

#: how the tables name each experience-graph protocol (`clients.eval_plan.GRAPH_PROTOCOLS`)
GRAPH_PROTOCOL_NOTES: dict[str, str] = {
    "run": "one per world and run, planned from the run's own seed",
    "shared": "one per world, shared by its runs and methods",
}


def _mean(values: Sequence[float]) -> float | None:
    return float(np.mean(values)) if values else None


def episode_effort(record: Record) -> float | None:
    """Candidates shown until approval; a failure counts at the record's query budget."""
    if record["method"] in NO_CRITIC:
        return None
    shown = record["teaching_effort"] or 0
    return float(teaching_effort(record["success"], shown, record["budget"]))


def summarise(records: Sequence[Record]) -> dict[str, dict[str, dict[str, float | int | None]]]:
    """`{task: {method: {"episodes", "teaching_effort", "success_rate", "path_length",
    "targets_met"}}}`.

    Path length is the mean joint-space length of approved trajectories (None when none was);
    targets_met is the share of the candidates shown that met every guidance target (None for a
    method without targets).
    """
    groups: dict[str, dict[str, list[Record]]] = {}
    for rec in sorted(records, key=lambda r: (r["task"], r["method"], r["variation"], r["run"])):
        groups.setdefault(rec["task"], {}).setdefault(rec["method"], []).append(rec)
    out: dict[str, dict[str, dict[str, float | int | None]]] = {}
    for task, by_method in groups.items():
        out[task] = {}
        for method, recs in by_method.items():
            efforts = [e for e in map(episode_effort, recs) if e is not None]
            out[task][method] = {
                "episodes": len(recs),
                "teaching_effort": _mean(efforts),
                "success_rate": float(np.mean([bool(r["success"]) for r in recs])),
                "path_length": _mean([float(r["path_length"]) for r in recs if r["success"]]),
                "targets_met": _mean(
                    [
                        float(all(it["targets_met"]))
                        for r in recs
                        for it in r.get("iterations", ())
                        if it.get("targets_met")
                    ]
                ),
            }
    return out


def _cell(value: float | None, paper: float | None, digits: int) -> str:
    ours = "n/a" if value is None else f"{value:.{digits}f}"
    return ours if paper is None else f"{ours} ({paper:.{digits}f})"


def render_table(
    title: str,
    rows: Sequence[tuple[str | None, str, str]],
    summary: Mapping[str, Mapping[str, Mapping[str, Any]]],
    tasks: Sequence[str],
    notes: Sequence[str],
) -> str:
    """A markdown table in the paper's layout: effort, success and path length per task, and
    how faithfully the candidates followed their guidance."""
    metrics = (("teaching_effort", "Teaching effort", 2, 0), ("success_rate", "Success rate", 2, 1))
    metrics += (("path_length", "Path length (rad)", 2, 2), ("targets_met", "Targets met", 2, None))
    header = ["", *(f"{name} {task.title()}" for _, name, _, _ in metrics for task in tasks)]
    lines = [f"# {title}", "", "| " + " | ".join(header) + " |"]
    lines.append("|" + "---|" * len(header))
    for section, label, method in rows:
        if section is not None:
            lines.append(f"| **{section}** |" + " |" * (len(header) - 1))
        cells = [label]
        for key, _, digits, column in metrics:
            for task in tasks:
                stats = summary.get(task, {}).get(method)
                paper = PAPER.get(task, {}).get(method)
                ref = None if paper is None or column is None else paper[column]
                if stats is None:
                    cells.append("–" if ref is None else f"– ({ref:.{digits}f})")
                else:
                    cells.append(_cell(stats[key], ref, digits))
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join([*lines, "", *notes, ""])


def table_notes(
    summary: Mapping[str, Mapping[str, Mapping[str, Any]]], records: Sequence[Record]
) -> list[str]:
    """Footnotes: how each figure is counted, episodes per cell, features and budget used."""
    episodes = sorted({s["episodes"] for by_m in summary.values() for s in by_m.values()})
    features = sorted({str(r["features"]) for r in records})
    budgets = sorted({int(r["budget"]) for r in records})
    protocols = sorted({r.get("graphs", "shared") for r in records})
    notes = [
        "Teaching effort: candidates shown until approval; a failed episode is counted at the "
        f"query budget ({', '.join(map(str, budgets))}). Success rate: share of episodes whose "
        "trajectory the oracle approved (TRAJOPT: whose one trajectory is safe). Path length: "
        "mean joint-space length of approved trajectories. Targets met: share of the candidates "
        "shown whose motion met every guidance target (the paper reports none).",
        f"Episodes per cell: {', '.join(map(str, episodes))}. Features: {', '.join(features)}. "
        f"Experience graphs: {'; '.join(GRAPH_PROTOCOL_NOTES[p] for p in protocols)}. "
        "The paper's figures are in parentheses.",
    ]
    fallbacks = Counter(r["task"] for r in records if r.get("fallback"))
    if fallbacks:
        notes.append(
            "Graph methods' episodes on the workspace grid, in worlds where no G_exp could be "
            "planned: " + ", ".join(f"{task} {n}" for task, n in sorted(fallbacks.items())) + "."
        )
    return notes


def render_diagnostics(records: Sequence[Record]) -> str:
    """Per task and method: how episodes ended, and what the last rejected candidates hit."""
    lines = ["# Why episodes ended as they did", ""]
    lines += ["| task | method | episodes | statuses | contacts of last candidates (episodes) |"]
    lines += ["|---|---|---|---|---|"]
    groups: dict[tuple[str, str], list[Record]] = {}
    for rec in records:
        groups.setdefault((rec["task"], rec["method"]), []).append(rec)
    for (task, method), recs in sorted(groups.items()):
        statuses = Counter(r["status"] for r in recs)
        contacts = Counter(
            c
            for r in recs
            if not r["success"] and r["iterations"]
            for c in r["iterations"][-1].get("contacts", ())
        )
        lines.append(
            f"| {task} | {method} | {len(recs)} | "
            + "; ".join(f"{k} ({n})" for k, n in statuses.most_common())
            + " | "
            + "; ".join(f"{k} ({n})" for k, n in contacts.most_common(4))
            + " |"
        )
    return "\n".join([*lines, ""])


def _timings(recs: Sequence[Record], key: str) -> list[float]:
    return [float(it[key]) for r in recs for it in r["iterations"] if it.get(key) is not None]


def write_csvs(records: Sequence[Record], summary: Mapping[str, Any], out: Path) -> None:
    """`episodes.csv` (one row per episode) and `summary.csv` (one row per task and method)."""
    ordered = sorted(records, key=lambda r: (r["task"], r["method"], r["variation"], r["run"]))
    columns = ["task", "method", "variation", "run", "seed", "features", "success", "status"]
    columns += ["teaching_effort", "path_length", "wall_time", "prepare_time"]
    with open(out / "episodes.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow([*columns, "iterations"])
        for r in ordered:
            writer.writerow([r[c] for c in columns] + [len(r["iterations"])])
    with open(out / "summary.csv", "w", newline="") as f:
        writer = csv.writer(f)
        writer.writerow(
            [
                *("task", "method", "episodes", "teaching_effort", "success_rate"),
                *("path_length", "targets_met", "median_episode_s", "median_iteration_s"),
            ]
        )
        for task, by_method in summary.items():
            for method, stats in by_method.items():
                recs = [r for r in ordered if r["task"] == task and r["method"] == method]
                iteration = _timings(recs, "total")
                writer.writerow(
                    [
                        *(task, method, *stats.values()),
                        float(np.median([r["wall_time"] for r in recs])),
                        float(np.median(iteration)) if iteration else None,
                    ]
                )


def plot_effort_success(
    summary: Mapping[str, Mapping[str, Mapping[str, Any]]],
    methods: Sequence[str],
    tasks: Sequence[str],
    path: Path,
) -> None:
    """Bars of teaching effort and success rate per method and task, the paper's as markers."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(1, 2, figsize=(11, 4))
    width = 0.8 / max(len(tasks), 1)
    x = np.arange(len(methods))
    for ax, (key, column, label) in zip(
        axes,
        (("teaching_effort", 0, "teaching effort (candidates)"), ("success_rate", 1, "success")),
        strict=True,
    ):
        for i, task in enumerate(tasks):
            stats = summary.get(task, {})
            ours = [stats.get(m, {}).get(key) for m in methods]
            paper = [(PAPER.get(task, {}).get(m) or (None,) * 3)[column] for m in methods]
            xs = x + (i - (len(tasks) - 1) / 2) * width
            ax.bar(xs, [np.nan if v is None else v for v in ours], width, label=task)
            ax.scatter(
                xs,
                [np.nan if v is None else v for v in paper],
                color="k",
                marker="_",
                s=200,
                zorder=3,
                label="paper" if i == 0 else None,
            )
        ax.set_xticks(x, methods, rotation=30, ha="right")
        ax.set_ylabel(label)
        ax.grid(axis="y", alpha=0.3)
    axes[1].set_ylim(0.0, 1.05)
    axes[0].legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def reward_episode(records: Sequence[Record], task: str) -> Record | None:
    """The BLIND episode of a task whose learned reward to plot: the approved one that took the
    most critiques (else any), first by variation and run on ties."""
    candidates = [r for r in records if r["task"] == task and "reward_graph" in r]
    if not candidates:
        return None
    return min(
        candidates,
        key=lambda r: (not r["success"], -len(r["iterations"]), r["variation"], r["run"]),
    )


def plot_reward(record: Record, path: Path) -> None:
    """The task model's edges coloured by the learned reward (w . phi, or the segment
    likelihood's expected log P(good)), top and side views, with
    the last guidance path in black."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    graph = record["reward_graph"]
    pos = np.asarray(graph["positions"])
    src, dst = np.asarray(graph["src"]), np.asarray(graph["dst"])
    reward = np.asarray(graph["reward"])
    last = record["iterations"][-1]["path"]
    limit = float(np.max(np.abs(reward))) or 1.0
    fig, axes = plt.subplots(1, 2, figsize=(11, 5))
    for ax, (i, j, name) in zip(axes, ((0, 1, "top (x, y)"), (0, 2, "side (x, z)")), strict=True):
        segments = np.stack([pos[src][:, [i, j]], pos[dst][:, [i, j]]], axis=1)
        lines = LineCollection(segments, array=reward, cmap="RdYlGn", linewidths=1.2, alpha=0.8)
        lines.set_clim(-limit, limit)
        ax.add_collection(lines)
        ax.plot(pos[last, i], pos[last, j], "k-", lw=2.5, label="last guidance path")
        ax.scatter(pos[:, i], pos[:, j], s=6, c="0.3", zorder=3)
        for node, marker, label in ((graph["start"], "o", "start"), (graph["goal"], "*", "goal")):
            ax.scatter(
                pos[node, i], pos[node, j], s=120, marker=marker, c="b", zorder=4, label=label
            )
        ax.set_xlabel("xyz"[i] + " (m)")
        ax.set_ylabel("xyz"[j] + " (m)")
        ax.set_title(name)
        ax.set_aspect("equal", adjustable="datalim")
        ax.autoscale_view()
    fig.colorbar(lines, ax=axes, label="learned reward of each edge")
    axes[0].legend(loc="best", fontsize=8)
    verdict = "approved" if record["success"] else "failed"
    fig.suptitle(
        f"{record['task']} variation {record['variation']} run {record['run']}: BLIND, "
        f"{len(record['iterations'])} candidates, {verdict}, features {record['features']}"
    )
    fig.savefig(path, dpi=110)
    plt.close(fig)


def write_report(
    records: Sequence[Record], tasks: Sequence[str], methods: Sequence[str], out: Path
) -> dict:
    """Write summary.json, the tables, diagnostics.md, CSVs and plots; return the summary."""
    out.mkdir(parents=True, exist_ok=True)
    summary = summarise(records)
    (out / "summary.json").write_text(json.dumps(summary, indent=2, sort_keys=True) + "\n")
    notes = table_notes(summary, records)
    (out / "table1.md").write_text(
        render_table(
            "Table I: effect of task model and motion planner", TABLE1_ROWS, summary, tasks, notes
        )
    )
    (out / "table2.md").write_text(
        render_table("Table II: effect of human guidance", TABLE2_ROWS, summary, tasks, notes)
    )
    (out / "diagnostics.md").write_text(render_diagnostics(records))
    write_csvs(records, summary, out)
    plot_effort_success(summary, methods, tasks, out / "effort_success.png")
    for task in tasks:
        record = reward_episode(records, task)
        if record is not None:
            plot_reward(record, out / f"reward_{task}.png")
    return summary
