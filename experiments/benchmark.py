"""The grid path-planning benchmark (Sturtevant 2012, the MovingAI maps) for a planner: every
``.map`` of a folder with its ``.scen`` problems (or ``--queries`` sampled per map in its largest
connected component), under the benchmark's rule by default (no corner cutting, octile costs).

    python -m experiments.benchmark --maps DIR --planner expert
    python -m experiments.benchmark --maps DIR --scen DIR --planner gated32 --corner-cutting \\
        --move-cost unit --out runs/benchmark/gated32

``--corner-cutting`` / ``--no-corner-cutting`` (or ``--corner-cutting true|false``) picks the
corner rule; a planner is refused (one line, before any map is read) under a rule it was not
trained for. Reports per map and per scenario bucket: reached, suboptimality (path cost /
optimal, in the rule's cost), time per query and precompute time
(:mod:`vin_jax.pipelines.benchmark`). Writes ``results.json`` after every map (``--resume``
skips the maps already in it) and ``summary.md`` under ``--out`` (``runs/benchmark/<preset>``).
"""

from __future__ import annotations

import sys
from collections.abc import Sequence
from pathlib import Path

from experiments import cli
from vin_jax.pipelines import benchmark

BenchmarkExperiment = benchmark.BenchmarkConfig

PRESETS = {
    # Every problem of every map.
    "full": BenchmarkExperiment(),
    # Minutes: the first 200 problems of each .scen, 100 sampled queries per map without one.
    "quick": BenchmarkExperiment(scen_limit=200),
}


def run(exp: BenchmarkExperiment, out_dir: Path, resume: bool = False, command: str = "") -> dict:
    """Benchmark the planner (:func:`vin_jax.pipelines.benchmark.run_benchmark`)."""
    results = benchmark.run_benchmark(exp, out_dir, resume, command)
    print(benchmark.summary_markdown(results))
    return results


def _bool_flags(argv: Sequence[str]) -> list[str]:
    """``--no-corner-cutting`` as ``--corner-cutting false``; a bare ``--corner-cutting`` (no
    value after it) as ``--corner-cutting true``."""
    out: list[str] = []
    argv = list(argv)
    for i, a in enumerate(argv):
        if a == "--no-corner-cutting":
            out += ["--corner-cutting", "false"]
        elif a == "--corner-cutting" and (i + 1 == len(argv) or argv[i + 1].startswith("--")):
            out += ["--corner-cutting", "true"]
        else:
            out.append(a)
    return out


def parse_args(argv: Sequence[str] | None = None) -> tuple[BenchmarkExperiment, Path, bool]:
    argv = sys.argv[1:] if argv is None else argv
    return cli.parse_experiment(
        BenchmarkExperiment,
        PRESETS,
        _bool_flags(argv),
        name="benchmark",
        description=__doc__,
        choices={
            "planner": (benchmark.EXPERT, *benchmark.pretrained.names()),
            "move_cost": ("octile", "unit"),
        },
    )


main = cli.experiment_main("experiments.benchmark", parse_args, run)


if __name__ == "__main__":
    sys.exit(cli.entry_point(main)())
