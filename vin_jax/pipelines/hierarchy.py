"""The four-rooms hierarchy against a flat VIN, end to end (paper sections 2.5.2, 2.6-2.8):
:func:`train_and_evaluate` builds the data (:mod:`vin_jax.hierarchy.data`), trains the 9
sub-controllers (stacked, vmapped), then the metacontroller (large kernels, options only), then a
flat 8-move VIN on the same pairs, with per-epoch learning curves on a validation split (held-out
layouts, none equal to a training or test layout), and evaluates hierarchical rollouts once on the
held-out test pairs: both levels learned, and one or both levels replaced by the exact experts.

    results = train_and_evaluate(HierarchyConfig(size=9, maps=6, ...), "runs/four_rooms/mine")

Writes into ``workdir``: one folder per model (config, metrics, checkpoints), ``results.json``
and the pictures (observation, the metacontroller's reward and value images, a plan with its
option boundaries, a sub-controller's value image). ``experiments.four_rooms`` is its command
line, presets and report.
"""

from __future__ import annotations

import dataclasses
import logging
import time
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax import plotting, runs, training
from vin_jax.domains import four_rooms as fr
from vin_jax.domains import gridworld
from vin_jax.hierarchy import controllers as hier
from vin_jax.hierarchy import data as hd
from vin_jax.hierarchy import end_to_end as e2e
from vin_jax.hierarchy import evaluation as he
from vin_jax.hierarchy import options as fo
from vin_jax.hierarchy import train as ht
from vin_jax.hierarchy import windows as hw
from vin_jax.models import vin
from vin_jax.pipelines import checks, common
from vin_jax.training import config as training_config

log = logging.getLogger(__name__)


@dataclasses.dataclass(frozen=True)
class HierarchyConfig:
    """One four-rooms run: the data, both levels of the hierarchy and the flat VIN baseline
    (``experiments.four_rooms`` makes every field a flag, ``--field-name``)."""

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
    # End-to-end fine-tuning of both levels together (vin_jax.hierarchy.end_to_end) after the
    # separate trainings, scored beside them: its epochs (0: off)
    e2e_epochs: int = 0
    e2e_lr: float = 1e-3  # the end-to-end fine-tuning's learning rate
    e2e_batch_size: int = 16  # (map, goal) pairs per end-to-end step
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
        for name in ("flat_l_h", "flat_epochs", "flat_batch_size", "e2e_batch_size"):
            checks.integer(self, name)
        checks.integer(self, "e2e_epochs", lo=0)
        if self.e2e_epochs and self.loss not in e2e.KINDS:
            raise ValueError(
                f"loss: end-to-end fine-tuning needs one of {e2e.KINDS}, got {self.loss!r}"
            )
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
        for name in ("sub_lr", "meta_lr", "flat_lr", "e2e_lr"):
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


def configs(exp: HierarchyConfig):
    """The sub-controller, metacontroller and flat model configs and their TrainConfigs.

    Args:
      exp: the :class:`HierarchyConfig`.

    Returns:
      ``((sub, sub_train), (meta, meta_train), (flat, flat_train))``: each a model config and its
      :class:`vin_jax.training.TrainConfig` (the flat VIN's with ``eval_pairs=300``).
    """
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


def e2e_train_config(exp: HierarchyConfig) -> training.TrainConfig:
    """The end-to-end fine-tuning's TrainConfig (the ``e2e_*`` fields; the run's loss and seed).

    Args:
      exp: the :class:`HierarchyConfig` (``e2e_epochs`` >= 1).

    Returns:
      A :class:`vin_jax.training.TrainConfig`.
    """
    return training.TrainConfig(
        learning_rate=exp.e2e_lr,
        batch_size=exp.e2e_batch_size,
        epochs=exp.e2e_epochs,
        loss=exp.loss,
        seed=exp.seed,
    )


def option_cap(exp: HierarchyConfig) -> int:
    """Moves before an option is stopped: ``option_cap``, default twice the room side.

    Args:
      exp: the :class:`HierarchyConfig`.

    Returns:
      int, ``exp.option_cap`` or ``2 * (size // 2)``.
    """
    return exp.option_cap or 2 * (exp.size // 2)


def pictures(sub_params, sub_cfg, meta_params, meta_cfg, test: hd.MetaData, cap, out_dir, res):
    """Figures 11-13 and 1 and a sub-controller's value image, for a test pair with >= 3 options.

    Args:
      sub_params: the 9 sub-controllers' stacked parameters.
      sub_cfg: their model config.
      meta_params: the metacontroller's parameters.
      meta_cfg: its model config.
      test: the test split's :class:`vin_jax.hierarchy.data.MetaData`.
      cap: int, the moves before an option is stopped (:func:`option_cap`).
      out_dir: the folder of the PNGs.
      res: the results dict (unused).

    Returns:
      list of :class:`pathlib.Path`, the PNGs written (observation, meta reward and value, plan,
      sub-controller value).
    """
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
    bounds = np.flatnonzero(np.asarray(ro.choices)[:steps] >= 0)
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


def end_to_end(
    exp: HierarchyConfig,
    sub_params,
    meta_params,
    train: hd.MetaData,
    test: hd.MetaData,
    val: hd.MetaData | None,
    cap: int,
    run_dir: Path,
    resume: bool = False,
    extra: dict | None = None,
) -> dict:
    """Fine-tune the separately trained levels together and score both hierarchies the same way.

    Fine-tuned by :func:`vin_jax.hierarchy.end_to_end.finetune` on the training pairs: a per-epoch
    curve and the before/after rollouts on the validation pairs (where settings are chosen), the
    fine-tuned hierarchy's rollouts once on the test pairs.

    Args:
      exp: the :class:`HierarchyConfig` (the ``e2e_*`` fields).
      sub_params: the trained sub-controllers' parameters.
      meta_params: the trained metacontroller's parameters.
      train: the training split's :class:`vin_jax.hierarchy.data.MetaData`.
      test: the test split's.
      val: the validation split's; None: no curve and no ``validation`` entry.
      cap: int, the moves before an option is stopped.
      run_dir: the fine-tuning's run folder.
      resume: continue from its checkpoints.
      extra: extra entries for the run's config; None: none.

    Returns:
      ``{"train_seconds", "curves", "validation": {"separate", "end_to_end"}, "test"}`` (rollout
      summaries as :func:`vin_jax.hierarchy.evaluation.evaluate_hierarchy`'s).
    """
    (sub_cfg, _), (meta_cfg, _), _ = configs(exp)
    cc = exp_rooms(exp).corner_cutting

    def score(params, data):
        return he.evaluate_hierarchy(
            params["sub"], sub_cfg, params["meta"], meta_cfg, data, cap, ("learned",), cc
        )["learned"]

    def curve(params, _epoch):  # the fine-tuned hierarchy on the validation pairs
        s = score(params, val)
        return {k: s[k] for k in ("success", "length_ratio_bfs", "bfs_length_fraction")}

    res = e2e.finetune(
        sub_params, sub_cfg, meta_params, meta_cfg, e2e_train_config(exp), train, run_dir,
        resume, extra_config=extra, corner_cutting=cc, evaluate=None if val is None else curve,
    )  # fmt: skip
    out = {
        "train_seconds": res.seconds,
        "curves": {"loss": [m["loss"] for m in res.metrics]},
        "test": score(res.params, test),
    }
    if val is not None:
        for k in ("success", "length_ratio_bfs", "bfs_length_fraction"):
            out["curves"][k] = [m.get(k) for m in res.metrics]
        out["validation"] = {
            "separate": score({"sub": sub_params, "meta": meta_params}, val),
            "end_to_end": score(res.params, val),
        }
    return out


def exp_rooms(exp: HierarchyConfig) -> fr.FourRoomsConfig:
    """The run's four-rooms generator.

    Args:
      exp: the :class:`HierarchyConfig` (``size``, ``max_gaps``).

    Returns:
      A :class:`~vin_jax.domains.four_rooms.FourRoomsConfig`.
    """
    return fr.FourRoomsConfig(size=exp.size, max_gaps=exp.max_gaps)


def train_and_evaluate(
    exp: HierarchyConfig, workdir: str | Path, *, resume: bool = False, command: str = ""
) -> dict:
    """Build the data, train both levels and the flat VIN, evaluate.

    Writes ``results.json`` and the pictures in ``workdir``.

    Args:
      exp: the :class:`HierarchyConfig`.
      workdir: the output folder; a run folder per model under it.
      resume: continue killed trainings from their checkpoints.
      command: the command line, recorded in the results.

    Returns:
      The results dict (as ``results.json``): run metadata, ``experiment``, ``data``,
      ``subcontrollers``, ``metacontroller``, ``hierarchy``, ``curves``, ``train_seconds``, and
      ``end_to_end`` and ``flat`` when run.
    """
    checks.config_of(exp, HierarchyConfig)
    out_dir = Path(workdir)
    out_dir.mkdir(parents=True, exist_ok=True)
    rooms = exp_rooms(exp)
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
        **common.run_metadata(command),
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
    meta = ht.train_metacontroller(
        meta_cfg, meta_tc, train.meta, exp.meta_mask_loss, exp.meta_states, out_dir / "meta",
        resume, extra_config=level_extra, corner_cutting=rooms.corner_cutting,
        regret_weight=exp.meta_regret_weight, evaluate=None if val is None else meta_curve,
    )  # fmt: skip
    results["train_seconds"] = {"sub": sub.seconds, "meta": meta.seconds}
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

    if exp.e2e_epochs:
        results["end_to_end"] = end_to_end(
            exp, sub.params, meta.params, train.meta, test.meta,
            None if val is None else val.meta, cap, out_dir / "e2e", resume, level_extra,
        )  # fmt: skip
        results["train_seconds"]["end_to_end"] = results["end_to_end"]["train_seconds"]

    if exp.flat:
        flat = runs.train_and_evaluate(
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
    common.write_results(out_dir, results)
    return results


__all__ = [
    "HierarchyConfig",
    "configs",
    "e2e_train_config",
    "end_to_end",
    "option_cap",
    "pictures",
    "train_and_evaluate",
]
