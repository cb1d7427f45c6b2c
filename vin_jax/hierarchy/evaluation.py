"""Metrics of the four-rooms hierarchy on held-out pairs.

- :func:`evaluate_hierarchy`: hierarchical rollouts (:func:`vin_jax.hierarchy.controllers.hierarchical_rollout`)
  of a plan (learned, exact, or one level of each) on every pair, with a primitive budget of twice
  the option-level optimum (>= twice the BFS length, the flat VIN's loose budget in
  :mod:`vin_jax.evaluation`: the option-level optimum itself can exceed twice the BFS length).
  Success = the goal is reached within it. Lengths are reported against the BFS optimum and against the option-level
  optimum (the SMDP expert's cost); failures are split by their first cause.
- :func:`metacontroller_accuracy`: the metacontroller's masked choice at the SMDP expert's
  decision states, against its label and its set of optimal options.
- :func:`subcontroller_success`: each sub-controller alone, from each held-out start: reaching one
  of its targets within ``option_cap`` moves (and in exactly the BFS distance).
"""

from __future__ import annotations

import functools

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core import engine
from vin_jax.core.engine import bucket_budget
from vin_jax.core.option_set import TabularOptions, tabular_options
from vin_jax.domains.gridworld import observation
from vin_jax.evaluation import metrics
from vin_jax.hierarchy import controllers as hier
from vin_jax.hierarchy import data as hd
from vin_jax.hierarchy import options as fo
from vin_jax.hierarchy import windows as hw
from vin_jax.hierarchy.train import padded_paths
from vin_jax.models import vin

# Failure causes, in the order a failed rollout is attributed to the first that applies: a blocked
# move; leaving the option's region; no available option; an option stopped by the cap; a
# sub-controller taking more moves than its BFS distance (a detour or a loop); a non-optimal option.
FAILURES = ("hit", "strayed", "stuck", "step_cap", "sub_detour", "wrong_option", "budget")
PLANS = ("learned", "expert_meta", "expert_sub", "expert")


@functools.partial(
    jax.jit,
    static_argnames=(
        "sub_cfg", "meta_cfg", "max_steps", "option_cap", "corner_cutting", "kind_meta", "kind_sub"
    ),
)  # fmt: skip
def _evaluate_chunk(
    sub_params,
    meta_params,
    maps,
    budget,
    *,
    sub_cfg: vin.VINConfig,
    meta_cfg: vin.VINConfig,
    max_steps: int,
    option_cap: int,
    corner_cutting: bool,
    kind_meta: bool,
    kind_sub: bool,
):
    """Jitted: the plans for a chunk of maps (learned or exact levels), their rollouts, and which
    decisions were optimal, had a choice; whether a sub-controller took a detour."""

    def one(m, b):
        model = fo.option_model(m, corner_cutting)
        values = fo.smdp_values(m, corner_cutting, model)
        plan, _ = hier.level_plan(
            sub_params, sub_cfg if kind_sub else None, meta_params, meta_cfg if kind_meta else None,
            m, corner_cutting, model, values,
        )  # fmt: skip
        ro = hier.hierarchical_rollout(
            plan, m.obstacles, m.start, m.goal, max_steps, option_cap, b, corner_cutting
        )
        pos = ro.positions[:-1]
        oc = jnp.maximum(ro.options, 0)
        q = values.q[oc, pos[:, 0], pos[:, 1]]
        optimal = q == values.value[pos[:, 0], pos[:, 1]]
        choices = model.available[:, pos[:, 0], pos[:, 1]].sum(0) > 1
        # Moves of the running option so far against its BFS distance from where it started.
        t = jnp.arange(max_steps)
        began = jax.lax.cummax(jnp.where(ro.choices >= 0, t, 0))
        from_cell = pos[began]
        cost = model.cost[oc, from_cell[:, 0], from_cell[:, 1]]
        detour = jnp.any((ro.options >= 0) & (t - began + 1 > cost))
        chosen = ro.choices >= 0
        return ro, chosen & optimal, chosen & choices, detour

    return jax.vmap(one)(maps, budget)


def evaluate_hierarchy(
    sub_params,
    sub_cfg: vin.VINConfig,
    meta_params,
    meta_cfg: vin.VINConfig,
    data: hd.MetaData,
    option_cap: int,
    plans: tuple[str, ...] = PLANS,
    corner_cutting: bool = True,
    chunk: int = 256,
) -> dict:
    """Hierarchical rollouts on every pair of ``data`` for each kind of plan in ``plans``, with a
    primitive budget of twice the pair's option-level optimum.

    Args:
      sub_params: the 9 stacked sub-controllers' parameters (unused by "expert_sub", "expert").
      sub_cfg: the sub-controllers' config.
      meta_params: the metacontroller's parameters (unused by "expert_meta", "expert").
      meta_cfg: the metacontroller's config.
      data: the :class:`~vin_jax.hierarchy.data.MetaData` of the held-out pairs.
      option_cap: static int >= 1, moves before a running option is stopped.
      plans: some of :data:`PLANS`: "learned" (both levels learned), "expert_meta" (SMDP expert
        choices, learned sub-controllers), "expert_sub" (learned metacontroller, BFS
        sub-policies), "expert" (both exact); another name is a ValueError.
      corner_cutting: static bool, the moves' corner rule.
      chunk: int, the pairs per jitted call (at most the pairs, rounded up to a multiple of 8).

    Returns:
      dict: plan name -> its :func:`summarize` dict.
    """
    for p in plans:
        if p not in PLANS:
            raise ValueError(f"plans: unknown plan {p!r}; expected some of {PLANS}")
    length = np.asarray(data.path.length)
    cost = np.asarray(data.smdp_cost)
    maps = data.maps
    n = len(length)
    # No chunk larger than the pairs (rounded up to a multiple of 8): a small test set is not
    # padded to hundreds of maps.
    chunk = min(chunk, bucket_budget(n))
    results = {}
    for plan in plans:
        kind_meta = plan in ("learned", "expert_sub")
        kind_sub = plan in ("learned", "expert_meta")
        out = {k: [] for k in ("steps", "reached", "hit", "strayed", "stuck", "capped", "detour")}
        out.update(decisions=[], optimal=[], choices=[], optimal_choices=[], options=[])
        order = np.argsort(length, kind="stable")
        for i in range(0, n, chunk):
            idx = order[i : i + chunk]
            idx_p = np.concatenate([idx, np.repeat(idx[-1:], chunk - len(idx))])
            budget = 2 * cost[idx_p]
            m = jax.tree.map(lambda x, j=idx_p: jnp.asarray(x[j]), maps)
            ro, opt, cho, detour = jax.device_get(
                _evaluate_chunk(
                    sub_params,
                    meta_params,
                    m,
                    jnp.asarray(budget),
                    sub_cfg=sub_cfg,
                    meta_cfg=meta_cfg,
                    max_steps=bucket_budget(int(budget.max())),
                    option_cap=option_cap,
                    corner_cutting=corner_cutting,
                    kind_meta=kind_meta,
                    kind_sub=kind_sub,
                )
            )
            k = len(idx)
            for name in ("steps", "reached", "hit", "strayed", "stuck", "capped"):
                out[name].append(np.asarray(getattr(ro, name))[:k])
            out["detour"].append(detour[:k])
            out["decisions"].append((ro.choices[:k] >= 0).sum(1))
            out["optimal"].append(opt[:k].sum(1))
            out["choices"].append(cho[:k].sum(1))
            out["optimal_choices"].append((opt & cho)[:k].sum(1))
        inv = np.argsort(order)
        res = {k: np.concatenate(v)[inv] for k, v in out.items() if v}
        results[plan] = summarize(res, length, cost)
    return results


def summarize(r: dict, length: np.ndarray, cost: np.ndarray) -> dict:
    """Aggregate per-pair rollout outcomes (see :func:`evaluate_hierarchy`).

    Args:
      r: dict of per-pair NumPy arrays [P]: ``steps``, ``reached``, ``hit``, ``strayed``,
        ``stuck``, ``capped`` (options stopped by the cap), ``detour`` (bool), ``decisions``,
        ``optimal``, ``choices`` and ``optimal_choices`` (counts of decisions).
      length: int[P], each pair's BFS length.
      cost: int[P], each pair's option-level optimal cost (the SMDP expert's).

    Returns:
      dict of floats and ints: ``pairs``, ``success``, ``failures``, ``failure_breakdown`` (counts
      per cause of :data:`FAILURES`, each failure attributed to its first), the length ratios on
      successes (``length_ratio_bfs``, its ``_se``, ``length_ratio_smdp``, ...), the excess over
      the option-level optimum, ``option_accuracy`` (and ``_with_choice``), ``decisions_per_pair``,
      ``capped_options``, ``pairs_with_sub_detour``, ``mean_steps``, ``mean_bfs_length``.
    """
    ok = r["reached"]
    fail = ~ok
    wrong = r["decisions"] > r["optimal"]
    causes = {
        "hit": r["hit"],
        "strayed": r["strayed"] & ~r["hit"],
        "stuck": r["stuck"],
        "step_cap": r["capped"] > 0,
        "sub_detour": r["detour"],
        "wrong_option": wrong,
    }
    seen = np.zeros_like(ok)
    breakdown = {}
    for name in FAILURES[:-1]:
        c = fail & causes[name] & ~seen
        breakdown[name] = int(c.sum())
        seen |= c
    breakdown["budget"] = int((fail & ~seen).sum())
    steps = r["steps"].astype(float)
    mean = lambda x: float(np.mean(x)) if np.size(x) else float("nan")  # noqa: E731
    return {
        "pairs": int(ok.size),
        "success": mean(ok),
        "failures": int(fail.sum()),
        "failure_breakdown": breakdown,
        "length_ratio_bfs": mean(steps[ok] / length[ok]),
        "length_ratio_bfs_se": _standard_error(steps[ok] / length[ok]),
        "length_ratio_smdp": mean(steps[ok] / cost[ok]),
        "length_ratio_bfs_of_means": float(steps[ok].sum() / max(length[ok].sum(), 1)),
        **_excess_over_option_level(steps[ok], length[ok], cost[ok]),
        "smdp_ratio_bfs": mean(cost / length),
        "smdp_ratio_bfs_on_successes": mean(cost[ok] / length[ok]),
        "bfs_length_fraction": mean(r["steps"][ok] == length[ok]),
        "smdp_cost_fraction": mean(r["steps"][ok] == cost[ok]),
        "option_accuracy": float(r["optimal"].sum() / max(r["decisions"].sum(), 1)),
        "option_accuracy_with_choice": float(
            r["optimal_choices"].sum() / max(r["choices"].sum(), 1)
        ),
        "decisions_per_pair": mean(r["decisions"]),
        "capped_options": int(r["capped"].sum()),
        "pairs_with_sub_detour": int(r["detour"].sum()),
        "mean_steps": mean(steps[ok]),
        "mean_bfs_length": mean(length[ok]),
    }


def _excess_over_option_level(steps, length, cost, worst: float = 0.01) -> dict:
    """Where the length ratio's excess over the option-level optimum comes from, on solved pairs:
    how many pairs are longer / shorter than the option-level cost (not a lower bound: learned
    sub-controllers need not end where the option model's do), the excess
    ``mean((steps - cost) / length)``, and the part of it from the worst ``worst`` fraction of
    pairs (whether a few large detours or many small ones make it)."""
    n = steps.size
    excess = (steps - cost) / np.maximum(length, 1)
    k = max(int(np.ceil(worst * n)), 1) if n else 0
    return {
        "pairs_longer_than_option_level": int((steps > cost).sum()),
        "pairs_shorter_than_option_level": int((steps < cost).sum()),
        "ratio_excess_over_option_level": float(excess.sum() / n) if n else float("nan"),
        "ratio_excess_from_worst_1pct": float(np.sort(excess)[::-1][:k].sum() / n)
        if n
        else float("nan"),
    }


def _standard_error(x: np.ndarray) -> float:
    """The standard error of the mean of ``x`` (NaN for fewer than 2 values)."""
    return float(np.std(x, ddof=1) / np.sqrt(x.size)) if x.size > 1 else float("nan")


@functools.partial(jax.jit, static_argnames=("config",))
def _masked_greedy(params, obstacles, goal, positions, available, *, config: vin.VINConfig):
    """int32[B, S]: the metacontroller's greedy available option at S cells of each of B maps."""
    obs = jax.vmap(lambda o, g: observation(o, g, g, False))(obstacles, goal)
    logits = hier.meta_apply(params, obs, config).policy_logits
    b = jnp.arange(obstacles.shape[0])[:, None]
    lg = jnp.where(available, logits[b, positions[..., 0], positions[..., 1]], hier.NEG)
    return jnp.argmax(lg, -1)


def metacontroller_accuracy(params, config: vin.VINConfig, data: hd.MetaData, chunk=512) -> dict:
    """The masked greedy option at the SMDP expert's decision states: == label, in the optimal set;
    the same over decision states with more than one available option, and split into the pairs'
    starts and the later decision states (where an option ended: gaps).

    Args:
      params: the metacontroller's parameters.
      config: its config.
      data: the :class:`~vin_jax.hierarchy.data.MetaData` (its ``path`` samples are scored).
      chunk: int, the pairs per jitted call (at most the pairs, rounded up to a multiple of 8).

    Returns:
      dict: ``decision_states``, ``label_accuracy``, ``optimal_accuracy``, ``states_with_choice``,
      ``optimal_accuracy_with_choice``, ``start_states``, ``optimal_accuracy_start``,
      ``later_states``, ``optimal_accuracy_later`` (an accuracy over no state is 1.0).
    """
    arrays, (avail,) = padded_paths(data.path, data.path_available)
    obstacles = np.asarray(data.path.obstacles)

    n = len(arrays["map"])
    chunk = min(chunk, bucket_budget(n))  # no padding beyond the states (a multiple of 8)
    picks = []
    for i in range(0, n, chunk):
        idx = np.minimum(np.arange(i, i + chunk), n - 1)
        a = _masked_greedy(
            params,
            obstacles[arrays["map"][idx]],
            arrays["goal"][idx],
            arrays["position"][idx],
            avail[idx],
            config=config,
        )
        picks.append(np.asarray(a)[: min(chunk, n - i)])
    a = np.concatenate(picks)
    mask = arrays["mask"]
    in_opt = np.take_along_axis(arrays["optimal"], a[..., None], -1)[..., 0]
    choice = mask & (avail.sum(-1) > 1)
    start = np.zeros_like(mask)
    start[:, 0] = mask[:, 0]
    later = mask & ~start
    return {
        "decision_states": int(mask.sum()),
        "label_accuracy": float((a == arrays["label"])[mask].mean()),
        "optimal_accuracy": float(in_opt[mask].mean()),
        "states_with_choice": int(choice.sum()),
        "optimal_accuracy_with_choice": float(in_opt[choice].mean()) if choice.any() else 1.0,
        "start_states": int(start.sum()),
        "optimal_accuracy_start": float(in_opt[start].mean()) if start.any() else 1.0,
        "later_states": int(later.sum()),
        "optimal_accuracy_later": float(in_opt[later].mean()) if later.any() else 1.0,
    }


# One option run alone: a table of its moves that ends on its targets and may start anywhere
# else, so a rollout of it ends (stuck, nothing to start) on the first target it reaches.
_ALONE = engine.Executor(tabular_options(1), num_primitives=0)


@functools.partial(jax.jit, static_argnames=("config", "option_cap"))
def _sub_rollouts(
    params, obstacles, targets, start, maps, *, config: vin.VINConfig, option_cap: int
):
    """Jitted: one sub-controller's greedy moves on its windows (obstacles, targets bool[M, w, w]),
    and its rollouts alone from ``start`` int32[P, 2] on windows ``maps`` int32[P]:
    ``(steps int32[P], success bool[P])``, and its moves int32[M, w, w]."""
    obs = hw.sub_observation(obstacles, targets)
    out = vin.apply(params, obs, jnp.zeros((obs.shape[0], 2), jnp.int32), config)
    act = jnp.argmax(out.policy_logits, -1).astype(jnp.int32)

    def one(a, o, t, s):
        ctx = TabularOptions(~t[None], a[None], t[None])
        never = jnp.array([-1, -1], jnp.int32)  # no goal: the rollout ends on a target
        tr = engine.rollout(lambda *_: jnp.int32(0), o, s, never, option_cap, _ALONE, ctx)
        return tr.steps, t[tr.positions[-1, 0], tr.positions[-1, 1]] & ~tr.hit

    return jax.vmap(one)(act[maps], obstacles[maps], targets[maps], start), act


def subcontroller_success(params, config: vin.VINConfig, data: hd.SubData, option_cap: int) -> list:
    """Each sub-controller alone on ``data``'s pairs, from each held-out start.

    Args:
      params: the 9 stacked sub-controllers' parameters (leading axis 9).
      config: the sub-controllers' config.
      data: the :class:`~vin_jax.hierarchy.data.SubData` of the held-out windows.
      option_cap: static int, the moves a rollout may take.

    Returns:
      list of 9 dicts, one per option: ``option`` (its name), ``pairs``, ``success`` (a target
      within ``option_cap`` moves, no hit), ``strict_success`` (in exactly the BFS distance) and
      ``state_accuracy`` (the greedy move optimal at the samples' states).
    """
    res = []
    p_max = max(ds.num_pairs for ds in data.datasets)
    for o, ds in enumerate(data.datasets):
        p = jax.tree.map(lambda x, oo=o: x[oo], params)
        obst, targ = jnp.asarray(data.obstacles[o]), jnp.asarray(data.targets[o])
        pad = np.resize(np.arange(ds.num_pairs), p_max)  # one shape for every option
        start, maps = np.asarray(ds.start)[pad], np.asarray(ds.pair_map)[pad]
        (steps, ok), act = _sub_rollouts(
            p, obst, targ, start, maps, config=config, option_cap=option_cap
        )
        k = ds.num_pairs
        steps, ok, act = np.asarray(steps)[:k], np.asarray(ok)[:k], np.asarray(act)
        pair = np.asarray(ds.sample_pair)
        pos = np.asarray(ds.position)
        a = act[np.asarray(ds.pair_map)[pair], pos[:, 0], pos[:, 1]]
        res.append(
            {
                "option": fo.OPTION_NAMES[o],
                "pairs": int(k),
                "success": float(ok.mean()),
                "strict_success": float(metrics.strict(ok, steps, np.asarray(ds.length)).mean()),
                "state_accuracy": float(np.asarray(ds.optimal)[np.arange(len(a)), a].mean()),
            }
        )
    return res
