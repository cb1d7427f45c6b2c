"""Plans and rollouts of the induced rooms hierarchy on many (map, goal, start) rows, and the
figures of merit (reached, length ratio, exactly shortest, decisions and early terminations per
pair, plan cost).

- :func:`hierarchy_plans`: the plans of U (map, goal) rows, jitted: one sub-controller pass over
  every (room, slot) window (or the BFS expert's window policies), then the semi-MDP's value
  iteration (:func:`vin_jax.hierarchy.rooms_plan.smdp_plan`).
- :func:`hierarchy_rollouts`: the engine's rollouts of B rows from their plans.
- :func:`evaluate`: both over N rows in chunks, with per-row outcomes as NumPy arrays.
"""

from __future__ import annotations

import functools
import time

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core import engine
from vin_jax.domains import bfs
from vin_jax.hierarchy import induced as ind
from vin_jax.hierarchy import rooms_controller as rc
from vin_jax.hierarchy import rooms_plan as rp


@functools.partial(jax.jit, static_argnames=("config", "spec", "corner_cutting"))
def hierarchy_plans(
    params, obstacles, goal, *, config, spec: ind.OptionSpec, corner_cutting: bool = True
) -> rp.RoomsPlan:
    """The plans of U (map, goal) rows: one sub-controller pass over every (room, slot) window
    of each row, then the semi-MDP's value iteration (:func:`~vin_jax.hierarchy.rooms_plan.smdp_plan`).

    Args:
      params: the sub-controller's parameters (not read when ``config`` is None).
      config: static, the sub-controller's config
        (:func:`~vin_jax.hierarchy.rooms_controller.sub_actions`); None plans with the BFS
        expert's window policies (the exact option-level optimum).
      obstacles: bool[U, H, W].
      goal: int32[U, 2], room cells.
      spec: static, the option shape.
      corner_cutting: static, the corner rule of the moves.

    Returns:
      The :class:`~vin_jax.hierarchy.rooms_plan.RoomsPlan` of each row (leading axis U).
    """

    def one(ob, g):
        win = ind.room_windows(ob, g, spec)
        if config is None:
            actions = ind.expert_actions(win, corner_cutting)
        else:
            actions = rc.sub_actions(params, config, win)
        return rp.smdp_plan(actions, win, g, spec, corner_cutting)

    return jax.vmap(one)(obstacles, goal)


@functools.partial(jax.jit, static_argnames=("spec", "executor", "max_steps"))
def hierarchy_rollouts(plans, obstacles, start, goal, budget, *, spec, executor, max_steps):
    """Engine rollouts of B rows, each following its plan's choice.

    Args:
      plans: :class:`~vin_jax.hierarchy.rooms_plan.RoomsPlan` with leading axis B
        (:func:`hierarchy_plans`).
      obstacles: bool[B, H, W].
      start, goal: int32[B, 2].
      budget: int32[B], each at most ``max_steps``.
      spec: static, the option shape.
      executor: static, the options' executor (:func:`~vin_jax.hierarchy.rooms_plan.rooms_executor`).
      max_steps: static, the rollouts' length (:func:`vin_jax.core.engine.bucket_budget`).

    Returns:
      The :class:`~vin_jax.core.engine.Trace` with leading axis B.
    """
    ctx = jax.vmap(lambda p: rp.rollout_context(p, spec))(plans)

    def policy(obs, positions, goals):
        return rp.plan_choice(plans, positions)

    return engine.batched_rollout(policy, obstacles, start, goal, max_steps, executor, ctx, budget)


def early_terminations(trace: engine.Trace, room: np.ndarray, goal: np.ndarray) -> np.ndarray:
    """Options that ended before a doorway or the goal (their sub-controller's STOP or the cap:
    ``trace.capped`` says how many were caps): the decisions after the first one taken at a room
    cell.

    Args:
      trace: the :class:`~vin_jax.core.engine.Trace` of B rollouts (leading axis B).
      room: int[H, W], > 0 on room cells (:func:`~vin_jax.hierarchy.induced.geometry`'s room).
      goal: int[B, 2], the rows' goals (not read).

    Returns:
      int[B], each rollout's early terminations.
    """
    pos = np.asarray(trace.positions)[:, :-1]
    decided = np.asarray(trace.choices) >= 0
    decided[:, 0] = False
    at_room = room[pos[..., 0], pos[..., 1]] > 0
    return (decided & at_room).sum(-1)


def evaluate(
    params,
    config,
    obstacles: np.ndarray,
    start: np.ndarray,
    goal: np.ndarray,
    spec: ind.OptionSpec,
    *,
    option_cap: int = 64,
    corner_cutting: bool = True,
    chunk: int = 64,
) -> dict:
    """Per-row outcomes of the hierarchy on N rows, one plan per row, budget twice the BFS
    length, ``chunk`` rows per jitted call (the last chunk padded with the last row).

    Args:
      params: the sub-controller's parameters (not read when ``config`` is None).
      config: the sub-controller's config; None: the BFS expert's window policies.
      obstacles: bool[N, H, W].
      start: int[N, 2].
      goal: int[N, 2], room cells.
      spec: the static option shape.
      option_cap: int >= 1, moves before a running option is stopped.
      corner_cutting: the corner rule of the moves (and of the BFS lengths).
      chunk: rows per call.

    Returns:
      A dict of NumPy arrays [N]: ``reached`` (bool), ``steps``, ``length`` (BFS, int32),
      ``decisions``, ``early`` (early terminations), ``capped``, ``sweeps`` (value-iteration
      sweeps of the plan), and ``seconds`` (float, wall time of the plans and rollouts after a
      warm-up chunk).
    """
    obstacles, start, goal = np.asarray(obstacles), np.asarray(start, np.int32), np.asarray(goal)
    goal = goal.astype(np.int32)
    dist, _ = bfs.goal_maps(obstacles, goal, corner_cutting)
    length = dist[np.arange(len(start)), start[:, 0], start[:, 1]].astype(np.int32)
    n = len(start)
    max_steps = engine.bucket_budget(2 * int(length.max()))
    executor = rp.rooms_executor(spec.mode, spec.door_slots, option_cap, corner_cutting)
    room = np.asarray(ind.geometry(spec)[2])
    out = {k: np.zeros(n, np.int64) for k in ("steps", "decisions", "early", "capped", "sweeps")}
    out["reached"] = np.zeros(n, bool)
    seconds = 0.0
    for warm, i in [(True, 0)] + [(False, i) for i in range(0, n, chunk)]:
        idx = np.minimum(np.arange(i, i + chunk), n - 1)
        t0 = time.perf_counter()
        plans = hierarchy_plans(
            params, jnp.asarray(obstacles[idx]), jnp.asarray(goal[idx]), config=config, spec=spec,
            corner_cutting=corner_cutting,
        )  # fmt: skip
        tr = hierarchy_rollouts(
            plans, jnp.asarray(obstacles[idx]), jnp.asarray(start[idx]), jnp.asarray(goal[idx]),
            jnp.asarray(2 * length[idx]), spec=spec, executor=executor, max_steps=max_steps,
        )  # fmt: skip
        tr, sweeps = jax.device_get((tr, plans.sweeps))
        if warm:
            continue
        seconds += time.perf_counter() - t0
        m = min(chunk, n - i)
        rows = idx[:m]
        out["reached"][rows] = np.asarray(tr.reached)[:m]
        out["steps"][rows] = np.asarray(tr.steps)[:m]
        out["decisions"][rows] = np.asarray(tr.decisions)[:m]
        out["capped"][rows] = np.asarray(tr.capped)[:m]
        out["early"][rows] = early_terminations(tr, room, goal[idx])[:m]
        out["sweeps"][rows] = np.asarray(sweeps)[:m]
    out["length"] = length
    out["seconds"] = seconds
    return out


def summarize(r: dict) -> dict:
    """Reached, mean length ratio and exactly-shortest over the reached rows, per-pair means.

    Args:
      r: :func:`evaluate`'s outcomes (a row counts as reached within twice its BFS length).

    Returns:
      A dict of floats (``pairs``: int): ``reached`` (fraction of rows), ``length_ratio`` and
      ``shortest`` (mean steps / BFS length and fraction exactly shortest over the reached rows;
      NaN when none is), ``shortest_of_all`` (fraction of all rows), ``decisions_per_pair``,
      ``early_per_pair``, ``early_pairs`` (fraction with an early termination),
      ``capped_per_pair``, ``sweeps_per_plan`` and ``seconds_per_pair``.
    """
    reached = r["reached"] & (r["steps"] <= 2 * r["length"])
    ratio = r["steps"][reached] / np.maximum(r["length"][reached], 1)
    n = len(reached)
    return {
        "pairs": int(n),
        "reached": float(reached.mean()),
        "length_ratio": float(ratio.mean()) if len(ratio) else float("nan"),
        "shortest": float((ratio == 1).mean()) if len(ratio) else float("nan"),
        "shortest_of_all": float(((r["steps"] == r["length"]) & reached).mean()),
        "decisions_per_pair": float(np.mean(r["decisions"])),
        "early_per_pair": float(np.mean(r["early"])),
        "early_pairs": float(np.mean(r["early"] > 0)),
        "capped_per_pair": float(np.mean(r["capped"])),
        "sweeps_per_plan": float(np.mean(r["sweeps"])),
        "seconds_per_pair": float(r["seconds"] / max(n, 1)),
    }
