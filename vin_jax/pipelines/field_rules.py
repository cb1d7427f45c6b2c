"""A long-horizon planner for the grid benchmarks' rules (the ``field_rules`` experiment's
pipeline): octile move costs, no corner cutting (issue 39).

The gated propagation (:mod:`vin_jax.models.gated_prop`) under the rule ``(corner_cutting,
move_cost)`` of its config: a move pays its length (1, or sqrt 2 diagonally) times the learned
cost of the cell it leaves, and without corner cutting a diagonal move pays the largest of its
cell's and its two corner cells' costs (a closed corner closes it). It starts from the shipped
``init`` planner's parameters (trained with corner cutting and unit moves), keeps the ``frozen``
groups as they are (by default the hidden layer and the gate: the init's gate, whose closing of
walls :func:`~vin_jax.models.gated_prop.wall_certificate` checks, is kept; fine-tuning it opened
walls that the rule's data never shows) and imitates the exact
shortest-path expert of the rule (:mod:`vin_jax.domains.shortest_path`) on the beyond-horizon
training mix at ``train_size`` (:func:`vin_jax.pipelines.beyond_horizon.build_training`, every
pair relabelled by :func:`vin_jax.data.families.with_rule`). The start (the init's parameters
under the new rule, no training) and the fine-tuned parameters are both scored on the
validation split (full rollouts: reached, mean and worst path cost over the optimum) and by the
wall certificate under the rule; the fine-tuned one is kept unless the start is strictly better
(fewer wall patterns a plan might enter, then more reached, then the mean and worst cost), then scored once on the held-out test sets (random
maps at every ``test_sizes``, the families at ``family_test_size``) and by the wall certificate
under the rule. ``ship`` writes it into :mod:`vin_jax.pretrained` with those figures and its rule.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

import numpy as np

import vin_jax
from vin_jax import pretrained, training
from vin_jax.data import datasets, views
from vin_jax.data import families as family_data
from vin_jax.domains import shortest_path
from vin_jax.evaluation import metrics
from vin_jax.models import gate_certificate, gated_prop
from vin_jax.pipelines import beyond_horizon, checks
from vin_jax.pipelines.common import num, pct, run_metadata, write_results
from vin_jax.training import config as training_config

log = logging.getLogger(__name__)

FROZEN_GROUPS = ("h", "gate", "cost", "beta")  # the gated propagation's parameter groups


@dataclasses.dataclass(frozen=True)
class FieldRulesConfig:
    """One run. Every field is a flag (``--field-name``)."""

    init: str = "gated32"  # the shipped gated planner to start from
    corner_cutting: bool = False  # the rule trained for (the benchmarks': no corner cutting)
    move_cost: str = "octile"  # "unit" or "octile"
    train_size: int = 32  # training maps are train_size x train_size (at most 32)
    train_sources: tuple[str, ...] = ("random", "mixture")
    maps: int = 1000  # training layouts per source
    val_maps: int = 100  # validation layouts per source (the choice; not train or test)
    pairs: int = 8  # (start, goal) pairs per layout
    density: float = 0.2  # random maps: at most density * H * W obstacles
    test_sizes: tuple[int, ...] = (64, 128)  # random-obstacle test map sizes
    test_maps: int = 200  # held-out layouts per test set (one pair each)
    test_families: tuple[str, ...] = beyond_horizon.FAMILY_NAMES
    family_test_size: int = 64
    epochs: int = 2
    batch_size: int = 32
    learning_rate: float = 1e-4  # peak (Adam, cosine decay), chosen on validation (RESULTS.md)
    loss: str = "optimal_set"
    frozen: tuple[str, ...] = ("h", "gate")  # parameter groups kept as the init's (its gate)
    seed: int = 0
    ship: str = ""  # a pretrained name to ship the kept planner under ("": none)
    ship_folder: str = ""  # where ("": the package's vin_jax/pretrained/)

    def __post_init__(self) -> None:
        """Check every field (a ValueError naming it)."""
        checks.one_of(self, "init", tuple(pretrained.names()))
        checks.boolean(self, "corner_cutting")
        checks.one_of(self, "move_cost", shortest_path.MOVE_COSTS)
        checks.subset(self, "train_sources", beyond_horizon.SOURCES)
        checks.subset(self, "test_families", beyond_horizon.FAMILY_NAMES, empty_ok=True)
        checks.one_of(self, "loss", training_config.LOSSES)
        checks.integer(self, "train_size", lo=8, hi=32)
        checks.integer(self, "family_test_size", lo=8)
        for name in ("maps", "val_maps", "pairs", "test_maps", "epochs", "batch_size"):
            checks.integer(self, name)
        checks.integer(self, "seed", lo=0)
        checks.integers(self, "test_sizes", lo=3, distinct=True)
        checks.number(self, "learning_rate")
        checks.subset(self, "frozen", FROZEN_GROUPS, empty_ok=True)
        if not (isinstance(self.density, float | int) and 0 <= self.density < 1):
            raise ValueError(f"density: expected a number in [0, 1), got {self.density!r}")
        if self.ship and not self.ship.replace("_", "").isalnum():
            raise ValueError(f"ship: expected letters, digits and _, got {self.ship!r}")
        if self.ship_folder and not Path(self.ship_folder).is_dir():  # before any training
            raise ValueError(f"ship_folder: expected an existing folder, got {self.ship_folder!r}")

    @property
    def rule(self) -> tuple[bool, str]:
        return (self.corner_cutting, self.move_cost)


def _source_config(exp: FieldRulesConfig) -> beyond_horizon.BeyondHorizonConfig:
    return beyond_horizon.BeyondHorizonConfig(
        planners=("gated",), pretrained=(), train_size=exp.train_size,
        train_sources=exp.train_sources, maps=exp.maps, val_maps=exp.val_maps, pairs=exp.pairs,
        density=exp.density, test_sizes=exp.test_sizes, test_maps=exp.test_maps,
        test_families=exp.test_families, family_test_size=exp.family_test_size, seed=exp.seed,
    )  # fmt: skip


def optimal_costs(ds: datasets.Dataset, move_cost: str) -> np.ndarray:
    """Each pair's optimal path cost: the cost of its expert path in ``ds``.

    Summed as exact counts, ``ones + roots * sqrt 2``.

    Args:
      ds: a :class:`~vin_jax.data.datasets.Dataset` labelled by the exact expert of ``move_cost``.
      move_cost: ``"unit"`` or ``"octile"``.

    Returns:
      float64[P], each pair's optimal cost.
    """
    counts = shortest_path.move_costs(move_cost)[np.asarray(ds.label)]  # int[S, 2]
    pair = np.asarray(ds.sample_pair)
    ones, roots = (np.bincount(pair, counts[:, k], ds.num_pairs) for k in (0, 1))
    return ones + roots * np.sqrt(2.0)


def score(planner, ds: datasets.Dataset, rule: tuple[bool, str]) -> dict:
    """Full rollouts of ``planner`` under ``rule`` on every pair of ``ds`` (labelled under it).

    Args:
      planner: any planner :func:`vin_jax.plan` takes.
      ds: the :class:`~vin_jax.data.datasets.Dataset` to score on.
      rule: ``(corner_cutting, move_cost)``, the moves' rule.

    Returns:
      dict: ``pairs``, ``reached`` (fraction), ``hits`` (obstacle hits), ``suboptimality`` (mean
      path cost / optimal over the reached pairs), ``worst`` (the largest; None if none reached)
      and ``mean_optimal_cost``.
    """
    corner_cutting, move_cost = rule
    obstacles = np.asarray(ds.obstacles)[np.asarray(ds.pair_map)]
    r = vin_jax.plan(
        planner, obstacles, start=np.asarray(ds.start), goal=np.asarray(ds.goal),
        corner_cutting=corner_cutting, move_cost=move_cost,
    )  # fmt: skip
    cost = metrics.path_cost(r.path, r.steps, move_cost)
    opt = optimal_costs(ds, move_cost)
    ratio = cost[r.reached] / opt[r.reached]
    return {
        "pairs": int(ds.num_pairs),
        "reached": float(r.reached.mean()),
        "hits": int(r.hit.sum()),
        "suboptimality": metrics.suboptimality(r.reached, cost, opt),
        "worst": float(ratio.max()) if ratio.size else None,
        "mean_optimal_cost": float(opt.mean()),
    }


def _rank(v: dict, certificate: dict) -> tuple:
    """The validation order (smaller is better): wall patterns a plan might enter (the wall
    certificate under the rule), then fewer reached, then the mean and the worst path cost over
    the optimum."""
    return (certificate["walls_enterable"], -v["reached"], v["suboptimality"], v["worst"])


def train_and_evaluate(
    exp: FieldRulesConfig, workdir: str | Path, resume: bool = False, command: str = ""
) -> dict:
    """Build the data, fine-tune, choose on validation, score once on the test sets; write results.

    Writes ``results.json`` and ``summary.md`` in ``workdir`` (and ships, with ``exp.ship``).

    Args:
      exp: the :class:`FieldRulesConfig`.
      workdir: the output folder; the training run's folder is ``workdir/gated``.
      resume: resume the training from its checkpoints.
      command: the command line, stored in the results' metadata.

    Returns:
      The results dict (as ``results.json``): run metadata, ``experiment``, ``data``,
      ``validation`` (per candidate), ``kept`` (``"init"`` or ``"fine_tuned"``), ``tests`` (per
      test set, as :func:`score`), ``wall_certificate`` (and ``shipped`` when shipped).
    """
    checks.config_of(exp, FieldRulesConfig)
    out_dir = Path(workdir)
    out_dir.mkdir(parents=True, exist_ok=True)
    t0 = time.perf_counter()
    source = _source_config(exp)
    train, val = beyond_horizon.build_training(source)
    layouts = beyond_horizon.layouts(train) | beyond_horizon.layouts(val)
    tests = beyond_horizon.build_tests(source, layouts)
    train, val = (family_data.with_rule(d, *exp.rule) for d in (train, val))
    tests = {k: family_data.with_rule(d, *exp.rule) for k, d in tests.items()}
    log.info(
        "data: %d train pairs, %d validation pairs under the rule (%.0fs)",
        train.num_pairs, val.num_pairs, time.perf_counter() - t0,
    )  # fmt: skip
    start = pretrained.load(exp.init)
    if not isinstance(start.model_config, gated_prop.GatedPropConfig):
        raise ValueError(f"init: {exp.init!r} is not a gated propagation planner")
    cfg = dataclasses.replace(
        start.model_config, corner_cutting=exp.corner_cutting, move_cost=exp.move_cost
    )
    tc = training.TrainConfig(
        learning_rate=exp.learning_rate, batch_size=exp.batch_size, epochs=exp.epochs,
        loss=exp.loss, seed=exp.seed, eval_pairs=0,
    )  # fmt: skip
    res = training.train(
        cfg, tc, train, None, run_dir=out_dir / "gated", resume=resume,
        corner_cutting=exp.corner_cutting, init_params=start.params, frozen=exp.frozen,
        extra_config={"train_size": exp.train_size, "init": exp.init,
                      "rule": list(exp.rule)},
    )  # fmt: skip
    candidates = {
        "init": vin_jax.Planner(cfg, start.params),
        "fine_tuned": vin_jax.Planner(cfg, res.params),
    }
    validation = {k: score(p, val, exp.rule) for k, p in candidates.items()}
    certificates = {
        k: gate_certificate.wall_certificate(p.params, cfg) for k, p in candidates.items()
    }
    for k in candidates:
        validation[k]["walls_enterable"] = certificates[k]["walls_enterable"]
    rank = {k: _rank(validation[k], certificates[k]) for k in candidates}
    kept = "init" if rank["init"] < rank["fine_tuned"] else "fine_tuned"
    planner = candidates[kept]
    results = {
        **run_metadata(command),
        "experiment": dataclasses.asdict(exp),
        "data": {"train": views.summary(train), "validation": views.summary(val)},
        "train_seconds": res.seconds,
        "curves": {k: [m.get(k) for m in res.metrics] for k in ("loss", "train_accuracy")},
        "validation": validation,
        "kept": kept,
        "tests": {name: score(planner, ds, exp.rule) for name, ds in tests.items()},
        "wall_certificate": certificates[kept],
    }
    write_results(out_dir, results)
    if exp.ship:
        ship(exp, planner, results, Path(exp.ship_folder) if exp.ship_folder else None)
        write_results(out_dir, results)
    (out_dir / "summary.md").write_text(summary_markdown(results))
    return results


def ship(exp: FieldRulesConfig, planner, results: dict, folder: Path | None) -> None:
    """Write ``planner`` as ``exp.ship`` with its rule, validation choice and test figures.

    Adds ``shipped`` (the path written) to ``results``.

    Args:
      exp: the :class:`FieldRulesConfig` (``ship``: the pretrained name).
      planner: the kept :class:`vin_jax.Planner`.
      results: :func:`train_and_evaluate`'s results dict (updated in place).
      folder: where to write it; None: the package's ``vin_jax/pretrained/``.
    """
    metadata = {
        "trained_by": results["command"],
        "date": results["date"],
        "machine": results["machine"],
        "init": exp.init,
        "rules": [[exp.corner_cutting, exp.move_cost]],
        "train_data": {"train_size": exp.train_size, "corner_cutting": exp.corner_cutting,
                       "move_cost": exp.move_cost, "sources": list(exp.train_sources)},
        "kept": results["kept"],
        "validation": results["validation"],
        "heldout": {"seed": exp.seed, "tests": results["tests"]},
        "wall_certificate": results["wall_certificate"],
    }  # fmt: skip
    size = exp.train_size
    kw = {} if folder is None else {"folder": folder}
    out = pretrained.save(planner, exp.ship, (size, size), metadata, **kw)
    log.info("shipped %s", out)
    results["shipped"] = str(out)


def summary_markdown(results: dict) -> str:
    """The validation choice, then one row per test set.

    Args:
      results: :func:`train_and_evaluate`'s results dict.

    Returns:
      str, the Markdown of ``summary.md``.
    """
    exp = results["experiment"]
    lines = [
        f"# field_rules: corner_cutting={exp['corner_cutting']}, move_cost={exp['move_cost']}",
        "",
        f"{results['command']} ({results['machine']}, {results['date']})",
        "",
        "| split | planner | pairs | reached | hits | cost / optimal | worst |",
        "|---|---|---|---|---|---|---|",
    ]
    rows = [("validation", k, v) for k, v in results["validation"].items()]
    rows += [(name, results["kept"], v) for name, v in results["tests"].items()]
    for split, name, v in rows:
        lines.append(
            f"| {split} | {name} | {v['pairs']} | {pct(v['reached'])} | {v['hits']} | "
            f"{num(v['suboptimality'])} | {num(v['worst'])} |"
        )
    cert = results["wall_certificate"]
    lines += ["", f"kept: {results['kept']}; wall certificate: {cert}", ""]
    return "\n".join(lines)
