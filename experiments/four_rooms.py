"""The four-rooms hierarchy (paper sections 2.5.2, 2.6-2.8, Figures 1, 11-13) against a flat VIN.

    python -m experiments.four_rooms                     # quick preset (minutes on a laptop CPU)
    python -m experiments.four_rooms --preset paper      # 33x33, 5000 x 10 pairs, 20x20 kernels
    python -m experiments.four_rooms --preset tiny       # about a minute: every step on 9x9 maps
    python -m experiments.four_rooms --meta-kernel 31 --meta-epochs 20 --resume

Builds the data (:mod:`vin_jax.hierarchy.data`), trains the 9 sub-controllers (stacked, vmapped),
then the metacontroller (large kernels, options only), then a flat 8-move VIN on the same pairs
(``training.train``), with per-epoch learning curves on a validation split (held-out layouts and
pairs drawn by the same code, none equal to a training or test layout, ``--val-maps``), and
evaluates hierarchical rollouts once on the held-out test pairs: with both levels
learned, and with one or both levels replaced by the exact experts (to see where failures come
from). Writes under ``runs/four_rooms/<preset>/``: one folder per model (config, metrics,
checkpoints), ``results.json``, ``summary.md`` and the pictures (observation, the
metacontroller's reward and value images, a plan with its option boundaries, a sub-controller's
value image).
"""

from __future__ import annotations

import dataclasses
import json
import logging
import sys
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

import vin_jax
from experiments import checks, cli
from vin_jax import plotting, training
from vin_jax.domains import four_rooms as fr
from vin_jax.domains import gridworld
from vin_jax.hierarchy import controllers as hier
from vin_jax.hierarchy import data as hd
from vin_jax.hierarchy import evaluation as he
from vin_jax.hierarchy import options as fo
from vin_jax.hierarchy import train as ht
from vin_jax.hierarchy import windows as hw
from vin_jax.models import vin
from vin_jax.training import config as training_config

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class FourRoomsExperiment:
    """One run. Every field is a flag (``--field-name``)."""

    size: int = 33  # grid side (odd); the paper: 33
    max_gaps: int = 5  # gaps per wall segment uniform in [0, max]
    maps: int = 5000  # training wall layouts
    test_maps: int = 1000  # held-out layouts (never equal to a training layout)
    val_maps: int | None = 200  # validation layouts for the curves, not train or test (0: on test)
    pairs: int = 10  # (start, goal) pairs per layout (metacontroller, flat VIN, evaluation)
    sub_starts: int = 10  # starts per (layout, option) for the sub-controllers
    sub_k: int | None = None  # sub-controller VI iterations (None: room side + 4)
    sub_l_h: int = 150  # sub-controller VINs' hidden channels
    sub_epochs: int = 10  # sub-controller training epochs
    sub_batch_size: int = 16  # windows per option per step
    sub_lr: float = 1e-2  # sub-controllers' learning rate
    sub_supervision: str = "cells"  # "cells" (the whole room) or "paths" (the BFS paths' states)
    sub_init: str = "moves"  # "moves" (value kernels start as the true moves) or "random"
    meta_kernel: int = 20  # the metacontroller's transition kernel (paper: 20 on 33x33)
    meta_k: int = 10  # metacontroller VI iterations
    meta_l_h: int = 150  # metacontroller VIN's hidden channels
    meta_epochs: int = 10  # metacontroller training epochs
    meta_batch_size: int = 16  # pairs per step
    meta_lr: float = 3e-3  # 1e-2 spikes: 20x20 kernels make the VI operator blow up
    meta_mask_loss: bool = True  # mask unavailable options out of the loss (always in rollouts)
    # "cells" (every cell that has an option path to the goal, labels computed once), "all"
    # (every decision state of a pair) or "path" (the expert's decision states: the paper's samples)
    meta_states: str = "cells"  # the metacontroller's training states: path, all or cells
    # with "cells": weight of a cost-sensitive term, the expected relative regret of the chosen
    # option (hierarchy_train.meta_cells_loss_fn); None: imitation only
    meta_regret_weight: float | None = (
        None  # weight of the cost-sensitive regret loss (cells only; none or 0: off)
    )
    loss: str = "optimal_set"  # "optimal_set" or "label" (see training.TrainConfig)
    option_cap: int | None = None  # moves before an option is stopped (None: the room side x 2)
    flat: bool = True  # train the flat VIN baseline
    flat_k: int | None = None  # None: the paper's rule, floor(diagonal) + 1
    flat_l_h: int = 150  # the flat VIN baseline's hidden channels
    flat_epochs: int = 30  # the flat VIN baseline's epochs
    flat_batch_size: int = 32  # the flat VIN baseline's batch size
    flat_lr: float = 3e-3  # the flat VIN baseline's learning rate
    seed: int = 0  # the only source of randomness (data, init, shuffling)
    test_seed: int | None = None  # draw the test split from another seed (fresh held-out layouts)
    pictures: bool = True  # draw the plan, reward and value pictures
    impl: str = "auto"  # sub-controller / flat VIN implementation

    def __post_init__(self) -> None:
        """Check every field (a ValueError naming it); ``meta_regret_weight`` 0 means None (off)."""
        checks.zero_is_none(self, "meta_regret_weight", "val_maps")
        for name in ("size", "max_gaps"):
            checks.integer(self, name, lo=0)
        # odd size >= 7, max_gaps at most the segment length
        rooms = lambda: fr.FourRoomsConfig(size=self.size, max_gaps=self.max_gaps)  # noqa: E731
        checks.checked(self, rooms, {"size": "size", "max_gaps": "max_gaps"}, "size")
        checks.one_of(self, "sub_supervision", ht.SUPERVISION)
        checks.one_of(self, "sub_init", hier.SUB_INITS)
        checks.one_of(self, "meta_states", ht.META_STATES)
        checks.one_of(self, "loss", training_config.LOSSES)
        checks.one_of(self, "impl", vin.IMPLS)
        for name in ("maps", "test_maps", "pairs", "sub_starts", "sub_l_h", "sub_epochs"):
            checks.integer(self, name)
        for name in ("sub_batch_size", "meta_k", "meta_l_h", "meta_epochs", "meta_batch_size"):
            checks.integer(self, name)
        for name in ("flat_l_h", "flat_epochs", "flat_batch_size"):
            checks.integer(self, name)
        checks.integer(self, "meta_kernel")
        if self.meta_kernel > self.size:  # the metacontroller plans on the whole map
            raise ValueError(
                f"meta_kernel: expected at most the map's side {self.size} (the kernel must fit "
                f"the {self.size}x{self.size} map), got {self.meta_kernel}"
            )
        checks.integer(self, "sub_k", none="the room side + 4")
        checks.integer(self, "option_cap", none="twice the room side")
        checks.integer(self, "flat_k", none="the paper's rule")
        checks.integer(self, "seed", lo=0)
        checks.integer(self, "test_seed", lo=0, none="the train seed")
        checks.integer(self, "val_maps", none="curves on the test split")
        for name in ("sub_lr", "meta_lr", "flat_lr"):
            checks.number(self, name)
        checks.number(self, "meta_regret_weight", none="imitation only")
        for name in ("meta_mask_loss", "flat", "pictures"):
            checks.boolean(self, name)
        if self.meta_regret_weight is not None and self.meta_states != "cells":
            raise ValueError(
                f"meta_regret_weight: needs meta_states 'cells', got {self.meta_states!r}"
            )
        for build, fields in (  # the library's own checks, under these fields' names
            (
                lambda: hier.sub_config(self.size, self.sub_k, self.sub_l_h, self.impl),
                {"k": "sub_k", "l_h": "sub_l_h"},
            ),
            (
                lambda: hier.meta_config(self.meta_kernel, self.meta_k, self.meta_l_h),
                {"kernel_size": "meta_kernel", "k": "meta_k", "l_h": "meta_l_h"},
            ),
            (
                lambda: vin.VINConfig(k=self.flat_k, l_h=self.flat_l_h, include_agent=False),
                {"k": "flat_k", "l_h": "flat_l_h"},
            ),
        ):
            checks.checked(self, build, fields, "size")


PRESETS = {
    "quick": FourRoomsExperiment(
        maps=200,
        test_maps=50,
        val_maps=50,
        sub_l_h=32,
        sub_epochs=8,
        meta_l_h=32,
        meta_epochs=5,
        flat_l_h=32,
        flat_epochs=8,
    ),
    "paper": FourRoomsExperiment(test_maps=5000, flat_epochs=30),
    # Seconds on a CPU: every step of run() on 9x9 four-rooms maps (the tests run it end to end).
    "tiny": FourRoomsExperiment(
        size=9,
        max_gaps=2,
        maps=6,
        test_maps=6,  # as maps: the splits share one compiled data generator
        val_maps=3,
        pairs=2,
        sub_starts=2,
        sub_l_h=8,
        sub_epochs=1,
        sub_batch_size=4,
        meta_kernel=5,
        meta_k=3,
        meta_l_h=8,
        meta_epochs=1,
        meta_batch_size=4,
        flat_l_h=8,
        flat_epochs=1,
        flat_batch_size=4,
        impl="reference",  # compiles faster than the fast paths
    ),
}


def configs(exp: FourRoomsExperiment):
    """(sub-controller, metacontroller, flat) model configs and their TrainConfigs."""
    sub = hier.sub_config(exp.size, exp.sub_k, exp.sub_l_h, exp.impl)
    meta = hier.meta_config(exp.meta_kernel, exp.meta_k, exp.meta_l_h)
    flat = vin.VINConfig(k=exp.flat_k, l_h=exp.flat_l_h, include_agent=False, impl=exp.impl)

    def tc(batch, epochs, lr, eval_pairs=0):
        return training.TrainConfig(
            learning_rate=lr,
            batch_size=batch,
            epochs=epochs,
            loss=exp.loss,
            seed=exp.seed,
            eval_pairs=eval_pairs,
        )

    return (
        (sub, tc(exp.sub_batch_size, exp.sub_epochs, exp.sub_lr)),
        (meta, tc(exp.meta_batch_size, exp.meta_epochs, exp.meta_lr)),
        (flat, tc(exp.flat_batch_size, exp.flat_epochs, exp.flat_lr, eval_pairs=300)),
    )


def option_cap(exp: FourRoomsExperiment) -> int:
    """Moves before an option is stopped: ``option_cap``, default twice the room side."""
    return exp.option_cap or 2 * (exp.size // 2)


def pictures(sub_params, sub_cfg, meta_params, meta_cfg, test: hd.MetaData, cap, out_dir, res):
    """Figures 11-13 and 1 and a sub-controller's value image, for a test pair with >= 3 options."""
    decisions = np.bincount(np.asarray(test.path.sample_pair), minlength=test.path.num_pairs)
    i = int(np.argmax(decisions * 1000 + np.asarray(test.path.length)))
    fmap = jax.tree.map(lambda x: jnp.asarray(x[i]), test.maps)
    obstacles, start, goal = (np.asarray(x) for x in (fmap.obstacles, fmap.start, fmap.goal))
    plan = jax.jit(hier.learned_plan, static_argnums=(1, 3))(
        sub_params, sub_cfg, meta_params, meta_cfg, fmap
    )
    length = int(test.path.length[i])
    ro = jax.jit(
        lambda p, m: hier.hierarchical_rollout(p, m.obstacles, m.start, m.goal, 4 * length, cap)
    )(plan, fmap)
    steps = int(ro.steps)
    pos = np.asarray(ro.positions)[: steps + 1]
    bounds = np.flatnonzero(np.asarray(ro.decisions)[:steps])
    chosen = [fo.OPTION_NAMES[int(o)] for o in np.asarray(ro.options)[bounds]]
    obs = gridworld.observation(fmap.obstacles, fmap.goal, fmap.goal, False)[None]
    out = jax.jit(hier.meta_apply, static_argnums=2)(meta_params, obs, meta_cfg)
    marks = {"agent": start, "goal": goal}
    first = int(np.asarray(ro.options)[0]) if steps else fo.GOAL_OPTION
    win = jax.jit(hw.option_windows)(fmap)
    sub_obs = hw.sub_observation(win.obstacles, win.targets)[:, None]
    sub_out = jax.jit(hier.sub_apply, static_argnums=2)(sub_params, sub_obs, sub_cfg)
    origin = np.asarray(win.origin[first])
    title = (
        f"hierarchical plan: {steps} moves (BFS {length}, option-level "
        f"{int(test.smdp_cost[i])})\n" + " > ".join(chosen)
    )
    return [
        plotting.save(
            plotting.plot_observation(obstacles, start, goal, title="observation (Figure 11)"),
            out_dir / "observation.png",
        ),
        plotting.save(
            plotting.plot_image(
                out.reward[0], obstacles, title="metacontroller reward R (Figure 12)", marks=marks
            ),
            out_dir / "meta_reward.png",
        ),
        plotting.save(
            plotting.plot_image(
                out.value[0], obstacles, title="metacontroller value V (Figure 13)", marks=marks
            ),
            out_dir / "meta_value.png",
        ),
        plotting.save(
            plotting.plot_plan(obstacles, pos, start, goal, title=title, boundaries=bounds),
            out_dir / "plan.png",
        ),
        plotting.save(
            plotting.plot_image(
                sub_out.value[first, 0],
                np.asarray(win.obstacles[first]),
                title=f"sub-controller {fo.OPTION_NAMES[first]}: value V (window)",
                marks={"agent": start - origin},
            ),
            out_dir / "sub_value.png",
        ),
    ]


def run(exp: FourRoomsExperiment, out_dir: Path, resume: bool = False, command: str = "") -> dict:
    """Build the data, train both levels and the flat VIN, evaluate, write results and pictures."""
    out_dir.mkdir(parents=True, exist_ok=True)
    rooms = fr.FourRoomsConfig(size=exp.size, max_gaps=exp.max_gaps)
    data_cfg = hd.DataConfig(rooms, exp.maps, exp.test_maps, exp.pairs, exp.sub_starts, exp.seed)
    t0 = time.perf_counter()
    data = hd.build(data_cfg, test_seed=exp.test_seed, val_maps=exp.val_maps)
    data_s = time.perf_counter() - t0
    train, test, val = data.train, data.test, data.validation
    log.info(
        "data: %d train pairs, %s validation pairs, %d test pairs, sub-controller pairs per "
        "option %s (%.0fs)",
        train.meta.path.num_pairs,
        "no" if val is None else val.meta.path.num_pairs,
        test.meta.path.num_pairs,
        [d.num_pairs for d in train.sub.datasets],
        data_s,
    )
    (sub_cfg, sub_tc), (meta_cfg, meta_tc), (flat_cfg, flat_tc) = configs(exp)
    cap = option_cap(exp)
    curves_split = "test" if val is None else "validation"
    extra = {"data": dataclasses.asdict(data_cfg), "val_maps": exp.val_maps}
    results = {
        **cli.run_metadata(command),
        "experiment": dataclasses.asdict(exp),
        "data_seconds": data_s,
        "option_cap": cap,
        "curves_split": curves_split,
        "data": {
            "train_pairs": train.meta.path.num_pairs,
            "validation_pairs": None if val is None else val.meta.path.num_pairs,
            "test_pairs": test.meta.path.num_pairs,
        },
    }

    def sub_curve(params, _epoch):  # the 9 sub-controllers' mean success on the validation split
        rows = he.subcontroller_success(params, sub_cfg, val.sub, cap)
        return {k: float(np.mean([r[k] for r in rows])) for k in ("success", "state_accuracy")}

    def meta_curve(params, _epoch):  # the metacontroller at the validation decision states
        m = he.metacontroller_accuracy(params, meta_cfg, val.meta)
        return {k: m[k] for k in ("label_accuracy", "optimal_accuracy")}

    # Without a validation split the two levels get no per-epoch curve (the test split is read
    # once, by the final evaluation); the flat VIN's curve is then on the test split.
    level_extra = {**extra, "curves_split": None if val is None else "validation"}

    t = time.perf_counter()
    sub = ht.train_subcontrollers(
        sub_cfg,
        sub_tc,
        train.sub,
        exp.sub_supervision,
        exp.sub_init,
        out_dir / "sub",
        resume,
        extra_config=level_extra,
        evaluate=None if val is None else sub_curve,
    )
    sub_s = time.perf_counter() - t
    t = time.perf_counter()
    meta = ht.train_metacontroller(
        meta_cfg, meta_tc, train.meta, exp.meta_mask_loss, exp.meta_states, out_dir / "meta",
        resume, extra_config=level_extra, corner_cutting=rooms.corner_cutting,
        regret_weight=exp.meta_regret_weight, evaluate=None if val is None else meta_curve,
    )  # fmt: skip
    meta_s = time.perf_counter() - t
    results["train_seconds"] = {"sub": sub_s, "meta": meta_s}
    results["subcontrollers"] = he.subcontroller_success(sub.params, sub_cfg, test.sub, cap)
    results["metacontroller"] = he.metacontroller_accuracy(meta.params, meta_cfg, test.meta)
    t = time.perf_counter()
    results["hierarchy"] = he.evaluate_hierarchy(
        sub.params, sub_cfg, meta.params, meta_cfg, test.meta, cap
    )
    results["eval_seconds"] = time.perf_counter() - t
    results["curves"] = {"sub_loss": [m["loss"] for m in sub.metrics],
                         "meta_loss": [m["loss"] for m in meta.metrics]}  # fmt: skip
    if val is not None:
        results["curves"]["sub_success"] = [m.get("success") for m in sub.metrics]
        results["curves"]["meta_optimal_accuracy"] = [
            m.get("optimal_accuracy") for m in meta.metrics
        ]

    if exp.flat:
        flat = vin_jax.train_and_evaluate(
            flat_cfg, flat_tc, train.flat, test.flat, run_dir=out_dir / "flat", resume=resume,
            corner_cutting=rooms.corner_cutting, extra_config=extra,
            validation_ds=None if val is None else val.flat,
        )  # fmt: skip
        results["train_seconds"]["flat"] = flat.train_seconds
        results["flat"] = {**flat.final, "k": flat_cfg.resolved_k(exp.size, exp.size)}
        results["curves"]["flat_loss"] = [m["loss"] for m in flat.metrics]
        results["curves"]["flat_strict_success"] = [m.get("strict_success") for m in flat.metrics]

    if exp.pictures:
        pictures(sub.params, sub_cfg, meta.params, meta_cfg, test.meta, cap, out_dir, results)
    (out_dir / "results.json").write_text(json.dumps(results, indent=2, default=float))
    (out_dir / "summary.md").write_text(summary_markdown(results))
    print(summary_markdown(results))
    return results


def _pct(x) -> str:
    return f"{100 * x:.2f}%"


def _validation_line(r: dict) -> list[str]:
    """The summary's note on the validation split (none for a run without one)."""
    pairs = r.get("data", {}).get("validation_pairs")
    if not pairs:
        return []
    return [
        f"Learning curves on a validation split ({r['experiment']['val_maps']} layouts, {pairs} "
        "pairs, none equal to a training or test layout); the held-out test pairs below are read "
        "once, by the final evaluation.",
        "",
    ]


def summary_markdown(r: dict) -> str:
    """The summary of ``results.json``: targets, hierarchical rollouts, the flat VIN."""
    exp = r["experiment"]
    h = r["hierarchy"]
    learned = h["learned"]
    lines = [
        f"# Four rooms {exp['size']}x{exp['size']}: {exp['maps']}x{exp['pairs']} train pairs, "
        f"{learned['pairs']} held-out pairs ({r['date']}, {r['machine']})",
        "",
        f"Metacontroller: {exp['meta_kernel']}x{exp['meta_kernel']} kernels, K={exp['meta_k']}, "
        f"l_h={exp['meta_l_h']}; sub-controllers: 3x3, K={exp['sub_k'] or exp['size'] // 2 + 4}, "
        f"l_h={exp['sub_l_h']}; option cap {r['option_cap']} moves; budget 2 x the option-level optimum.",
        "",
        *_validation_line(r),
        "## Targets",
        "",
        f"- success >= 99% on held-out pairs: **{_pct(learned['success'])}** "
        f"({'met' if learned['success'] >= 0.99 else 'not met'})",
        f"- mean primitive length <= 1.05 x BFS (mean over solved pairs of length / BFS "
        f"length): **{learned['length_ratio_bfs']:.4f}** "
        f"(standard error {learned.get('length_ratio_bfs_se', float('nan')):.4f}) "
        f"({'met' if learned['length_ratio_bfs'] <= 1.05 else 'not met'}); the option-level "
        f"optimum's own ratio: {h['expert']['length_ratio_bfs']:.4f} (all pairs), "
        f"{learned['smdp_ratio_bfs_on_successes']:.4f} (on the pairs the hierarchy solved). "
        f"Total moves / total BFS moves: {learned['length_ratio_bfs_of_means']:.4f} (option-level "
        f"optimum: {h['expert']['length_ratio_bfs_of_means']:.4f}).",
        "- against the option-level optimum, pair by pair: "
        f"{learned.get('pairs_longer_than_option_level', '-')} solved pairs longer, "
        f"{learned.get('pairs_shorter_than_option_level', '-')} shorter; excess of the ratio "
        f"{learned.get('ratio_excess_over_option_level', float('nan')):+.4f}, of which "
        f"{learned.get('ratio_excess_from_worst_1pct', float('nan')):+.4f} from the worst 1% "
        "of pairs.",
        "",
        "## Hierarchical rollouts",
        "",
        "| plan | success | length / BFS | length / option-level | = BFS length | option acc. "
        "| option acc. (>1 choice) | decisions | failures: hit / strayed / stuck / cap / sub "
        "detour / wrong option / budget |",
        "|---|---|---|---|---|---|---|---|---|",
    ]
    names = {
        "learned": "learned meta + learned subs",
        "expert_meta": "expert meta + learned subs",
        "expert_sub": "learned meta + BFS subs",
        "expert": "expert meta + BFS subs",
    }
    for key, v in h.items():
        f = v["failure_breakdown"]
        lines.append(
            f"| {names[key]} | {_pct(v['success'])} | {v['length_ratio_bfs']:.4f} | "
            f"{v['length_ratio_smdp']:.4f} | {_pct(v['bfs_length_fraction'])} | "
            f"{_pct(v['option_accuracy'])} | {_pct(v['option_accuracy_with_choice'])} | "
            f"{v['decisions_per_pair']:.2f} | " + " / ".join(str(f[k]) for k in he.FAILURES) + " |"
        )
    m = r["metacontroller"]
    lines += [
        "",
        f"Metacontroller at the expert's decision states ({m['decision_states']}): label "
        f"{_pct(m['label_accuracy'])}, optimal option {_pct(m['optimal_accuracy'])}; with more "
        f"than one available option ({m['states_with_choice']}): "
        f"{_pct(m['optimal_accuracy_with_choice'])}; at the pairs' starts ({m['start_states']}): "
        f"{_pct(m['optimal_accuracy_start'])}, at later decision states ({m['later_states']}): "
        f"{_pct(m['optimal_accuracy_later'])}.",
        "",
        "| sub-controller | held-out starts | reaches a target | in BFS distance | state acc. |",
        "|---|---|---|---|---|",
    ]
    for s in r["subcontrollers"]:
        lines.append(
            f"| {s['option']} | {s['pairs']} | {_pct(s['success'])} | "
            f"{_pct(s['strict_success'])} | {_pct(s['state_accuracy'])} |"
        )
    ts = r["train_seconds"]
    lines += ["", "## Flat VIN on the same pairs", ""]
    if "flat" in r:
        f = r["flat"]
        lines += [
            f"Flat VIN (3x3, 8 moves, K={f['k']}, l_h={exp['flat_l_h']}): loose success (goal "
            f"within 2 x BFS) {_pct(f['loose_success'])}, strict (exactly BFS) "
            f"{_pct(f['strict_success'])}, length / BFS {f['length_ratio']:.4f}; hierarchy: "
            f"{_pct(learned['success'])} and {_pct(learned['bfs_length_fraction'] * learned['success'])}.",
            "",
            f"Training time (wall clock, shared CPU): sub-controllers {ts['sub'] / 60:.1f} min + "
            f"metacontroller {ts['meta'] / 60:.1f} min vs flat VIN {ts['flat'] / 60:.1f} min.",
        ]
    else:
        lines.append("(not trained: --flat false)")
    return "\n".join(lines) + "\n"


def parse_args(argv: list[str] | None = None) -> tuple[FourRoomsExperiment, Path, bool]:
    return cli.parse_experiment(
        FourRoomsExperiment,
        PRESETS,
        argv,
        name="four_rooms",
        description=__doc__,
        choices={
            "sub_supervision": ht.SUPERVISION,
            "sub_init": hier.SUB_INITS,
            "meta_states": ht.META_STATES,
            "loss": training_config.LOSSES,
            "impl": vin.IMPLS,
        },
    )


main = cli.experiment_main("experiments.four_rooms", parse_args, run)


if __name__ == "__main__":
    sys.exit(cli.entry_point(main)())
