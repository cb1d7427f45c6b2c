"""The paper's Figure 5 from finished grid-world runs: test strict success as training goes.

    python -m experiments.gridworld_figure5 runs/gridworld/paper_vin8/vin8 \\
        runs/gridworld/paper_variants/vin8_curriculum runs/gridworld/paper_cnn_h1024/cnn \\
        --out runs/gridworld/figure5.png

Each argument is one variant's run folder (``config.json`` and ``metrics.jsonl``, as
``experiments.gridworld`` writes them). The x axis is passes over the training states, not epochs:
a VIN epoch is one pass, a CNN epoch of ``--cnn-epoch-samples`` states a fraction of one, so runs
with different epoch sizes line up. Each curve's points are its per-epoch test rollouts (the
number of test pairs is in its label; runs may use different subsets). With ``--expanding-mean``
the curves are the paper's expanding means over epochs instead of the raw points; the x axis is
logarithmic unless ``--no-log-x``.
"""

from __future__ import annotations

import argparse
import json
from pathlib import Path
from typing import NamedTuple

import numpy as np
from matplotlib.backend_bases import FigureCanvasBase

from experiments import checks, cli
from vin_jax import plotting


class Curve(NamedTuple):
    label: str
    passes: np.ndarray  # float[E], training passes at the end of each epoch
    strict: np.ndarray  # float[E], test strict success after each epoch
    eval_pairs: int


def variant_label(config: dict) -> str:
    """A short name from a run's config: model, A_bar or head, loss, curriculum."""
    model, train = config["model"], config["train"]
    if model["type"] == "CNNConfig":
        name = f"CNN ({model['mlp_hidden']}-wide head)"
    else:
        name = f"VIN, A_bar = {model['l_q']}"
        if model["head"] != "direct":
            name += f", {model['head']} head"
    if train.get("loss") == "optimal_set":
        name += ", optimal-set loss"
    if train.get("curriculum"):
        name += ", curriculum"
    return name


def load_run(run_dir: str | Path) -> Curve:
    """One variant's learning curve; a clear error if the folder is not a finished-epoch run."""
    run_dir = Path(run_dir)
    cfg_path, metrics_path = run_dir / "config.json", run_dir / "metrics.jsonl"
    for p in (cfg_path, metrics_path):
        if not p.is_file():
            raise FileNotFoundError(
                f"run_dir: {run_dir} has no {p.name}; expected a variant folder written by "
                "experiments.gridworld (e.g. runs/gridworld/quick/vin8)"
            )
    config = json.loads(cfg_path.read_text())
    rows = [json.loads(line) for line in metrics_path.read_text().splitlines() if line.strip()]
    rows = [r for r in rows if r.get("strict_success") is not None]
    if not rows:
        raise ValueError(f"run_dir: {metrics_path} has no epoch with a test evaluation")
    total = config.get("train_samples")
    per_epoch = config["train"].get("epoch_samples") or total
    if not total:
        raise ValueError(f"run_dir: {cfg_path} has no train_samples")
    epochs = np.array([r["epoch"] for r in rows], float)
    return Curve(
        label=variant_label(config),
        passes=epochs * per_epoch / total,
        strict=np.array([r["strict_success"] for r in rows], float),
        eval_pairs=int(rows[-1].get("pairs", 0)),
    )


def figure(curves: list[Curve], expanding_mean: bool = False, title: str = "", log_x: bool = True):
    """Figure 5: each curve's test strict success against passes over the training states."""
    labels = [f"{c.label} [{c.eval_pairs} test pairs]" for c in curves]
    if len(set(labels)) != len(labels):
        labels = [f"{lab} ({i + 1})" for i, lab in enumerate(labels)]
    fig = plotting.plot_curves(
        {lab: c.strict for lab, c in zip(labels, curves, strict=True)},
        "test strict success",
        title=title or "Fig. 5: test success during training",
        xlabel="passes over the training states",
        expanding_mean=expanding_mean,
        x={lab: c.passes for lab, c in zip(labels, curves, strict=True)},
    )
    ax = fig.axes[0]
    fig.set_size_inches(7, 4.5)
    if log_x:
        ax.set_xscale("log")
    ax.legend(fontsize=8, loc="upper center", bbox_to_anchor=(0.5, -0.2))  # below, off the curves
    return fig


def check_out(out: Path) -> str | None:
    """Why ``--out`` cannot be written as a figure (None if it can): an image suffix matplotlib
    writes, not an existing folder."""
    formats = FigureCanvasBase.get_supported_filetypes()
    if out.is_dir():
        return f"--out: {out} is a folder; expected an image file such as {out / 'figure5.png'}"
    if out.suffix.lstrip(".").lower() not in formats:
        return f"--out: expected a file ending in one of {sorted(formats)}, got {str(out)!r}"
    return None


def main(argv: list[str] | None = None) -> list[Curve]:
    """Parse the flags, draw the figure from the run folders, write it; returns the curves."""
    cli.setup_logging()
    p = argparse.ArgumentParser(description=__doc__.split("\n\n")[0], allow_abbrev=False)
    p.add_argument("runs", nargs="+", help="variant run folders (config.json + metrics.jsonl)")
    p.add_argument("--out", default="runs/gridworld/figure5.png", help="the PNG to write")
    p.add_argument("--expanding-mean", action="store_true", help="the paper's expanding mean")
    p.add_argument("--title", default="")
    p.add_argument(
        "--log-x", action=argparse.BooleanOptionalAction, default=True,
        help="passes on a log scale (CNN epochs are a fraction of a pass)",
    )  # fmt: skip
    opts = p.parse_args(argv)
    err = check_out(Path(opts.out))
    if err:
        p.error(err)
    curves = []
    for r in opts.runs:  # every folder read (small files) before anything is drawn
        err = checks.run_folder_error(Path(r), ("config.json", "metrics.jsonl"))
        if err:
            p.error(err)
        try:
            curves.append(load_run(r))
        except (OSError, ValueError, KeyError, TypeError) as e:
            p.error(f"run_dir: {r}: {e}" if not str(e).startswith("run_dir:") else str(e))
    path = plotting.save(figure(curves, opts.expanding_mean, opts.title, opts.log_x), opts.out)
    for c in curves:
        print(
            f"{c.label}: {len(c.strict)} epochs, {c.passes[-1]:.2f} passes, final strict "
            f"{100 * c.strict[-1]:.1f}% ({c.eval_pairs} test pairs), best {100 * c.strict.max():.1f}%"
        )
    print(f"wrote {path}")
    return curves


if __name__ == "__main__":
    main()
