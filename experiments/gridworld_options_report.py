"""Figures, plan pictures and the summary table of :mod:`experiments.gridworld_options`.

Redraw the figures and the summary of a finished run from its ``results.json`` (no training, no
data; the plan pictures need the models and are not redrawn):

    python -m experiments.gridworld_options_report runs/gridworld_options/ksweep_e6

Several run folders of one experiment (the same data and training settings, run as separate
processes, e.g. one kernel each) are merged into one report in ``--out``: their variants side by
side in the figures and the table, each folder's command listed.

    python -m experiments.gridworld_options_report RUN_A RUN_B --out runs/gridworld_options/merged
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from vin_jax import plotting
from vin_jax.pipelines import common
from vin_jax.pipelines import options as options_pipeline


def figures(results: dict, out_dir: Path) -> None:
    """Figures 9 and 10 (expanding means, as the paper), raw test curves, and the K sweep."""
    v = results["variants"]
    size = results["experiment"]["size"]
    curves = lambda key: {n.removeprefix("options_"): r["curves"][key] for n, r in v.items()}  # noqa: E731
    title = f"{size}x{size}, 8 moves + 16 options"
    held_out = "validation" if results["data"].get("validation") else "test"
    plotting.save(
        plotting.plot_curves(
            curves("train_accuracy"), "training accuracy", title=f"Fig. 9: {title}"
        ),
        out_dir / "fig9_train_accuracy.png",
    )
    plotting.save(
        plotting.plot_curves(curves("test_loss"), f"{held_out} loss", title=f"Fig. 10: {title}"),
        out_dir / "fig10_test_loss.png",
    )
    plotting.save(
        plotting.plot_curves(
            curves("test_loss"), f"{held_out} loss", title=title, expanding_mean=False
        ),
        out_dir / "test_loss_raw.png",
    )
    plotting.save(
        plotting.plot_curves(
            curves("strict_success"),
            f"{held_out} strict success",
            title=title,
            expanding_mean=False,
        ),
        out_dir / "test_success.png",
    )
    sweep = results["sweep"]
    if sweep["flat"] or sweep["options"]:
        plotting.save(sweep_figure(results), out_dir / "sweep_k.png")


def _by_k(runs: dict) -> list[tuple[int, dict]]:
    """A sweep's runs sorted by K (keys are ints in a run, strings once read from JSON)."""
    return sorted(((int(k), r) for k, r in runs.items()), key=lambda kr: kr[0])


def smallest_k(runs: dict, threshold: float) -> int | None:
    """The smallest K of a sweep whose strict success reaches ``threshold`` (None: none does)."""
    return next((k for k, r in _by_k(runs) if r["final"]["strict_success"] >= threshold), None)


def sweep_figure(results: dict):
    """Strict (solid) and loose (dotted) test success against K, flat VIN and metacontroller,
    with the 95% and 99% lines and the smallest K reaching each in the legend."""
    import matplotlib.pyplot as plt

    sweep, size = results["sweep"], results["experiment"]["size"]
    fig, ax = plt.subplots(figsize=(6.4, 4.2))
    for label, runs, marker in (
        ("flat VIN (8 moves, 3x3)", sweep["flat"], "o"),
        (f"metacontroller ({results['experiment']['sweep_kernel']})", sweep["options"], "s"),
    ):
        if not runs:
            continue
        ks, rs = zip(*_by_k(runs), strict=True)
        reach = ", ".join(
            f"{t:.0%} at K={smallest_k(runs, t)}" if smallest_k(runs, t) else f"{t:.0%} not reached"
            for t in (0.95, 0.99)
        )
        strict = [r["final"]["strict_success"] for r in rs]
        (line,) = ax.plot(ks, strict, f"-{marker}", label=f"{label}: {reach}")
        loose = [r["final"]["loose_success"] for r in rs]
        ax.plot(ks, loose, f":{marker}", color=line.get_color(), alpha=0.5, label="_loose")
    for t in (0.95, 0.99):
        ax.axhline(t, color="grey", lw=0.8, ls="--")
    epochs = {r["epochs"] for runs in sweep.values() for r in runs.values()}
    pairs = {r["final"]["pairs"] for runs in sweep.values() for r in runs.values()}
    ax.set_xlabel("K (value-iteration steps)")
    ax.set_ylabel("test success (solid: strict, dotted: loose)")
    ax.set_title(
        f"{size}x{size}: success against K ({'/'.join(map(str, sorted(epochs)))} epochs per point, "
        f"{'/'.join(map(str, sorted(pairs)))} test pairs)",
        fontsize=9,
    )
    ax.grid(alpha=0.3)
    ax.legend(fontsize=7, loc="lower right")
    return fig


plan_pictures = options_pipeline.plan_pictures


def summary_markdown(results: dict) -> str:
    exp = results["experiment"]
    d = results["data"]
    lines = [
        f"# Grid world {exp['size']}x{exp['size']} with 16 length-2 options: "
        f"{exp['maps']}x{exp['pairs']} train pairs, {d['test']['pairs']} test pairs",
        "",
        f"{results['date']}, {results['machine']}, jax {results['jax']}. Command: "
        f"`{results['command']}`",
        "",
        f"Expert (test pairs): {d['test_options']['decisions_per_step']:.2f} decisions per primitive step, "
        f"{d['test_options']['option_label_fraction']:.1%} of the labels are options.",
        "",
        "| variant | K | strict success | loose success | strict, paths 16+ | options chosen | decisions / step | "
        "optimal-action acc. | test loss | final train acc. | epochs | train time |",
        "|---|---|---|---|---|---|---|---|---|---|---|---|",
    ]
    for name, v in results["variants"].items():
        lines.append(_row(name, v))
    sweep = results["sweep"]
    if sweep["flat"] or sweep["options"]:
        lines += [
            "",
            f"K sweep (flat VIN: 8 moves, 3x3; metacontroller: {exp['sweep_kernel']}), same test set:",
            "",
            "| model | K | strict success | loose success | strict, paths 16+ | options chosen | decisions / step | "
            "optimal-action acc. | test loss | final train acc. | epochs | train time |",
            "|---|---|---|---|---|---|---|---|---|---|---|---|",
        ]
        for kind in ("flat", "options"):
            for _, run in _by_k(sweep[kind]):
                lines.append(_row(kind, run))
    return "\n".join(lines) + "\n"


def _row(name: str, v: dict) -> str:
    f = v["final"]
    long = f["strict_by_length"].get("16+", {})
    long_s = f"{long['strict_success']:.2%} ({long['pairs']})" if long.get("pairs") else "-"
    opt = f"{f['option_fraction']:.1%}" if "option_fraction" in f else "-"
    dps = f"{f['decisions_per_step']:.3f}" if "decisions_per_step" in f else "-"
    acc = v["curves"]["train_accuracy"][-1] if v["curves"]["train_accuracy"] else float("nan")
    return (
        f"| {name} | {v['k']} | {f['strict_success']:.2%} | {f['loose_success']:.2%} | {long_s} | "
        f"{opt} | {dps} | {f['optimal_accuracy']:.2%} | {f['test_loss']:.3f} | {acc:.2%} | {v['epochs']} | "
        f"{v['train_seconds'] / 60:.1f} min |"
    )


# The experiment's fields that may differ between merged runs (they choose which models run).
_PER_RUN = ("kernels", "sweep_k", "sweep_kernel", "sweep_epochs", "pictures", "cache_dir")


def merge(results: list[dict], names: list[str]) -> dict:
    """One results dict of several runs of one experiment (``names``: their folders, for the
    errors): the variants and sweep points of all, the commands listed. Raises ValueError when
    the runs differ in data or training settings, or share a variant."""
    base = results[0]
    same = {k: v for k, v in base["experiment"].items() if k not in _PER_RUN}
    out = {**base, "variants": {}, "sweep": {"flat": {}, "options": {}}, "merged_from": []}
    for name, r in zip(names, results, strict=True):
        exp = {k: v for k, v in r["experiment"].items() if k not in _PER_RUN}
        diff = sorted(k for k in same.keys() | exp.keys() if same.get(k) != exp.get(k))
        if diff or r["data"] != base["data"]:
            what = ", ".join(diff) if diff else "their data"
            raise ValueError(
                f"run_dir: {name} is another experiment than {names[0]} ({what} differ); "
                "merge only runs of the same data and training settings"
            )
        for key, row in r["variants"].items():
            if key in out["variants"]:
                raise ValueError(f"run_dir: {name} has {key} again; merge each variant once")
            out["variants"][key] = row
        for kind in ("flat", "options"):
            out["sweep"][kind].update(r["sweep"][kind])
        out["merged_from"].append({"run_dir": name, "command": r["command"], "date": r["date"]})
    out["experiment"] = {
        **base["experiment"],
        "kernels": [k.removeprefix("options_") for k in out["variants"]],
    }
    out["command"] = " ; ".join(m["command"] for m in out["merged_from"])
    return out


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    p.add_argument(
        "run_dirs", type=Path, nargs="+", metavar="run_dir",
        help="options run folders (each holds results.json)",
    )  # fmt: skip
    p.add_argument("--out", type=Path, help="the merged report's folder (needed with 2+ runs)")
    args = p.parse_args(argv)
    results = []
    for run_dir in args.run_dirs:
        path = run_dir / "results.json"
        if not path.is_file():
            p.error(f"run_dir: {run_dir} has no results.json; pass a gridworld_options run folder")
        r = json.loads(path.read_text())
        if "variants" not in r or "sweep" not in r:
            p.error(f"run_dir: {path} is not a gridworld_options results file")
        results.append(r)
    if len(results) > 1 and args.out is None:
        p.error("--out: expected the merged report's folder when merging several run folders")
    if args.out is not None and args.out in args.run_dirs:
        p.error(f"--out: {args.out} is one of the run folders; expected a folder of its own")
    try:
        merged = merge(results, [str(d) for d in args.run_dirs])
    except ValueError as e:
        p.error(str(e))
    out = args.out or args.run_dirs[0]
    out.mkdir(parents=True, exist_ok=True)
    figures(merged, out)
    (out / "summary.md").write_text(summary_markdown(merged))
    if len(results) > 1:
        common.write_results(out, merged)
    print(f"{out}: figures and summary.md {'merged' if len(results) > 1 else 'redrawn'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
