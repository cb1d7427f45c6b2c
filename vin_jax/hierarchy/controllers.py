"""The four-rooms hierarchy (paper sections 2.7-2.8, Figure 1): sub-controllers, metacontroller, rollout.

- Sub-controllers: one VIN per option (3x3 kernels, 8 primitive moves, no agent channel), each
  with its own parameters; the 9 parameter sets are stacked on a leading axis and vmapped. Each
  plans on its option's window (:mod:`vin_jax.hierarchy.windows`: the goal channel marks the option's
  targets, the obstacle channel everything outside its region); one forward pass gives its move
  at every cell of the room. Their value kernels start as the true moves
  (:func:`init_subcontrollers`), which makes them learn in a few epochs what a random start
  needs dozens for (the goal option, with its point target, the most).
- Metacontroller: a VIN over options only: 9 Q channels read directly as 9 logits, large
  transition kernels (paper: 20 x 20 on 33 x 33, meant to reach a room's gaps from its cells; a
  room is 15 cells wide, so 31 x 31 reaches all of them), attention at the agent's cell,
  unavailable options masked. Its input is the 2-channel
  observation (goal, obstacles): the SMDP expert's choice depends only on the cell, the walls and
  the goal, so one pass gives the choice at every decision state. Its parameters are
  ``vin.init``'s; :func:`meta_apply` equals ``vin.apply`` but runs large kernels' value iteration
  with FFTs (:func:`vin_jax.models.fast_vi.fft_value_iteration`), much cheaper than ``lax.conv`` for kernels this large.
- :func:`hierarchical_rollout`: the metacontroller picks an available option, its sub-controller
  moves until it terminates, repeat (the executor of :mod:`vin_jax.core.engine` with the
  plan as the options' context, :func:`four_rooms_executor`). An option terminates on one of its target cells (the paper:
  "a state with maximal value", which for a trained sub-controller are its targets; here they are
  read from the map, so a bad value image cannot end an option early), at the goal, or after
  ``option_cap`` moves (counted).
  The rollout ends at the goal, on a hit (a blocked move), when the agent leaves the running
  option's region (``strayed``), when no option is available (``stuck``), or when the budget runs
  out.

A :class:`Plan` holds everything a rollout reads (the metacontroller's logits and the
sub-controllers' moves at every cell); :func:`learned_plan` and :func:`expert_plan` build one, and
their fields can be mixed to test one learned level with the other exact.
"""

from __future__ import annotations

import dataclasses
from typing import NamedTuple

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core import checks, engine
from vin_jax.core.moves import MOVES
from vin_jax.domains import four_rooms as fr
from vin_jax.domains.gridworld import observation
from vin_jax.hierarchy import options as fo
from vin_jax.hierarchy import windows as hw
from vin_jax.models import vin
from vin_jax.models.fast_vi import fft_value_iteration  # noqa: F401  (part of this module's API)

NEG = -1e9  # the logit of a masked option (finite: no NaN when everything is masked)


def sub_config(size: int, k: int | None = None, l_h: int = 32, impl: str = "auto") -> vin.VINConfig:
    """A sub-controller VIN for ``size x size`` maps (3x3 kernels, 8 moves, no agent channel).

    Args:
      size: int, the grid's size (H = W).
      k: int, the value-iteration steps; None (default): the room side + 4 (``size // 2 + 4``).
      l_h: int, channels of the hidden layer.
      impl: the VIN implementation, ``"auto"``, ``"fast"`` or ``"reference"``
        (:class:`vin_jax.models.vin.VINConfig`).

    Returns:
      A :class:`~vin_jax.models.vin.VINConfig` with ``l_q = num_actions = 8`` and a direct head.
    """
    return vin.VINConfig(
        k=k if k is not None else size // 2 + 4,
        l_h=l_h,
        l_q=8,
        num_actions=8,
        kernel_size=3,
        include_agent=False,
        head="direct",
        impl=impl,
    )


def meta_config(kernel_size: int = 20, k: int = 10, l_h: int = 32) -> vin.VINConfig:
    """The metacontroller VIN: 9 options read directly from 9 Q channels.

    Args:
      kernel_size: int, the transition kernel's side (paper: 20 on 33 x 33 maps).
      k: int, the value-iteration steps.
      l_h: int, channels of the hidden layer.

    Returns:
      A :class:`~vin_jax.models.vin.VINConfig` with ``l_q = num_actions = 9``, a direct head and
      no agent channel.
    """
    return vin.VINConfig(
        k=k,
        l_h=l_h,
        l_q=fo.NUM_FOUR_ROOMS_OPTIONS,
        num_actions=fo.NUM_FOUR_ROOMS_OPTIONS,
        kernel_size=kernel_size,
        include_agent=False,
        head="direct",
        impl="auto",
    )


def check_meta_config(config: vin.VINConfig) -> None:
    """Raise ValueError unless ``config`` is a metacontroller VIN (:func:`meta_config`): 9 Q
    channels read directly as the 9 options' logits, no agent channel, no dilation.

    Args:
      config: the config to check (anything; not a :class:`~vin_jax.models.vin.VINConfig` is a
        ValueError too).
    """
    if not isinstance(config, vin.VINConfig):
        raise ValueError(f"config: expected a vin.VINConfig, got {type(config).__name__}")
    if config.num_actions != fo.NUM_FOUR_ROOMS_OPTIONS or config.resolved_head != "direct":
        raise ValueError(
            f"config: the metacontroller reads 9 Q channels as its logits (l_q = num_actions = 9, "
            f"head 'direct'), got l_q={config.l_q}, num_actions={config.num_actions}, "
            f"head={config.resolved_head!r}"
        )
    if config.include_agent or config.dilation != 1:
        raise ValueError("config: the metacontroller takes no agent channel and no dilation")


# ---------------------------------------------------------------------------------------------
# Models.


def meta_apply(params: dict, obs: jax.Array, config: vin.VINConfig) -> vin.VINOutput:
    """The metacontroller: ``vin.apply`` with FFT value iteration for kernels over 7x7.

    Args:
      params: the metacontroller's parameters (``vin.init``'s).
      obs: float32[B, H, W, 2], the (goal, obstacles) observations.
      config: the metacontroller's config (:func:`check_meta_config`).

    Returns:
      A :class:`~vin_jax.models.vin.VINOutput`: ``policy_logits`` float32[B, H, W, 9], the options'
      logits at every cell, and ``value`` float32[B, H, W]; ``logits`` are read at cell (0, 0)
      (use ``policy_logits``).
    """
    check_meta_config(config)
    # impl "fast": fast_vi's stencils up to 7x7, its FFT value iteration for larger kernels.
    fast = dataclasses.replace(config, impl="fast")
    return vin.apply(params, obs, jnp.zeros((obs.shape[0], 2), jnp.int32), fast)


SUB_INITS = ("moves", "random")


def move_kernels(config: vin.VINConfig, discount: float = 0.9) -> jax.Array:
    """The value kernels of the true moves: Q channel a reads ``discount x V`` at the cell that
    move a reaches.

    Args:
      config: the sub-controller's config (unused: the kernel is 3x3 over the 8 moves).
      discount: float, the weight of the reached cell's value.

    Returns:
      float32[3, 3, 1, 8].
    """
    kernel = np.zeros((3, 3, 1, 8), np.float32)
    for a, (dr, dc) in enumerate(MOVES.tolist()):
        kernel[dr + 1, dc + 1, 0, a] = discount
    return jnp.asarray(kernel)


def init_subcontrollers(
    key: jax.Array, config: vin.VINConfig, size: int, init: str = "moves"
) -> dict:
    """Nine stacked parameter sets (leading axis: the option) for ``size x size`` maps.

    Args:
      key: a PRNG key.
      config: the sub-controllers' config (:func:`sub_config`).
      size: int, the grid's size (the windows are ``window_size(size)`` wide).
      init: "random" (``vin.init``), or "moves" (default): the value kernels start as the true
        deterministic moves, ``Q_a(s) = 0.9 V(s + move_a)`` (the paper's f_P "can simply encode the
        deterministic movements"; needs 3x3 undilated kernels with ``l_q = 8``); the reward layers
        start random and everything is trained. Another value is a ValueError.

    Returns:
      dict, ``vin.init``'s parameters with a leading axis of 9 on every leaf.
    """
    if init not in SUB_INITS:
        raise ValueError(f"init: expected one of {SUB_INITS}, got {init!r}")
    if init == "moves" and (config.kernel_size != 3 or config.l_q != 8 or config.dilation != 1):
        raise ValueError("init: 'moves' needs 3x3 undilated kernels with l_q = 8 (one per move)")
    w = hw.window_size(size)
    keys = jax.random.split(key, fo.NUM_FOUR_ROOMS_OPTIONS)
    params = [vin.init(k, config, (w, w, 2)) for k in keys]
    if init == "moves":
        params = [dict(p, q_v=move_kernels(config)) for p in params]
    return jax.tree.map(lambda *x: jnp.stack(x), *params)


def sub_apply(params: dict, obs: jax.Array, config: vin.VINConfig) -> vin.VINOutput:
    """The 9 sub-controllers on their windows.

    Args:
      params: the stacked parameters of :func:`init_subcontrollers` (leading axis 9).
      obs: float32[9, B, w, w, 2], each option's window observations (:func:`sub_observation`).
      config: the sub-controllers' config.

    Returns:
      A :class:`~vin_jax.models.vin.VINOutput` with leading axes [9, B] (``policy_logits``
      float32[9, B, w, w, 8], ``value`` float32[9, B, w, w], ...).
    """
    pos = jnp.zeros(obs.shape[1:2] + (2,), jnp.int32)
    return jax.vmap(lambda p, o: vin.apply(p, o, pos, config))(params, obs)


# ---------------------------------------------------------------------------------------------
# Plans.


class Plan(NamedTuple):
    """What a hierarchical rollout reads on one map (add a leading batch axis under vmap): the
    metacontroller's logits and the options in the tabular form of the one executor
    (:func:`vin_jax.core.engine.tabular_executor`; ``initiation``, ``policy``, ``termination``
    and ``region`` name the fields it reads).

    Attributes:
      meta_logits: float32[H, W, 9], the metacontroller's option logits at every cell.
      sub_actions: int32[9, H, W], each sub-controller's move (-1 outside its region).
      targets: bool[9, H, W], each option's termination cells.
      available: bool[9, H, W], where each option may be started.
      regions: bool[9, H, W], where each option may move.
    """

    meta_logits: jax.Array
    sub_actions: jax.Array
    targets: jax.Array
    available: jax.Array
    regions: jax.Array

    @property
    def initiation(self) -> jax.Array:
        return self.available

    @property
    def policy(self) -> jax.Array:
        return self.sub_actions

    @property
    def termination(self) -> jax.Array:
        return self.targets

    @property
    def region(self) -> jax.Array:
        return self.regions


def sub_action_maps(params: dict, config: vin.VINConfig, fmap: fr.FourRoomsMap) -> jax.Array:
    """Each learned sub-controller's greedy move on the full grid.

    Args:
      params: the stacked sub-controller parameters (leading axis 9).
      config: the sub-controllers' config.
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map).

    Returns:
      int32[9, H, W], the argmax move of each option's sub-controller, -1 outside its region.
    """
    win = hw.option_windows(fmap)
    out = sub_apply(params, hw.sub_observation(win.obstacles, win.targets)[:, None], config)
    act = jnp.where(win.obstacles, -1, jnp.argmax(out.policy_logits[:, 0], axis=-1))
    return jax.vmap(lambda a, o: hw.paste(a, o, fmap.size, -1))(act.astype(jnp.int32), win.origin)


def level_plan(
    sub_params,
    sub_cfg: vin.VINConfig | None,
    meta_params,
    meta_cfg: vin.VINConfig | None,
    fmap: fr.FourRoomsMap,
    corner_cutting: bool = True,
    model: fo.OptionModel | None = None,
    smdp: fo.SMDPValues | None = None,
) -> tuple[Plan, jax.Array]:
    """The plan on one map with each level learned or exact, and the metacontroller's value image.

    A level whose config is None is exact: the SMDP expert's option (logit 1, others 0; value
    minus the option-level cost-to-go) or the BFS sub-policies.

    Args:
      sub_params: the stacked sub-controller parameters (unused when ``sub_cfg`` is None).
      sub_cfg: the sub-controllers' config; None: the BFS sub-policies.
      meta_params: the metacontroller's parameters (unused when ``meta_cfg`` is None).
      meta_cfg: the metacontroller's config; None: the SMDP expert.
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map).
      corner_cutting: static bool, the moves' corner rule.
      model: the map's ``option_model`` when the caller has it already; None: computed here.
      smdp: the map's ``smdp_values`` when the caller has them already; None: computed here
        (read only for the exact metacontroller).

    Returns:
      ``(plan, value)``: the :class:`Plan` and float32[H, W], the metacontroller's value image
      (exact: minus the option-level cost-to-go, -inf where there is no option path).
    """
    model = fo.option_model(fmap, corner_cutting) if model is None else model
    if meta_cfg is None:
        smdp = fo.smdp_values(fmap, corner_cutting, model) if smdp is None else smdp
        logits = jax.nn.one_hot(smdp.label, fo.NUM_FOUR_ROOMS_OPTIONS)  # label -1: all zero
        value = jnp.where(smdp.value < fo.UNREACHABLE, -smdp.value.astype(jnp.float32), -jnp.inf)
    else:
        obs = observation(fmap.obstacles, fmap.goal, fmap.goal, False)[None]
        out = meta_apply(meta_params, obs, meta_cfg)
        logits, value = out.policy_logits[0], out.value[0]
    sub = model.labels if sub_cfg is None else sub_action_maps(sub_params, sub_cfg, fmap)
    return Plan(logits, sub, model.targets, model.available, model.regions), value


def learned_plan(sub_params, sub_cfg, meta_params, meta_cfg, fmap: fr.FourRoomsMap) -> Plan:
    """The plan of the learned sub-controllers and metacontroller on one map.

    Args:
      sub_params: the stacked sub-controller parameters (leading axis 9).
      sub_cfg: the sub-controllers' config.
      meta_params: the metacontroller's parameters.
      meta_cfg: the metacontroller's config.
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map).

    Returns:
      The :class:`Plan` (as :func:`level_plan`, corner cutting allowed).
    """
    return level_plan(sub_params, sub_cfg, meta_params, meta_cfg, fmap)[0]


def expert_plan(fmap: fr.FourRoomsMap, corner_cutting: bool = True) -> Plan:
    """The exact plan: the SMDP expert's option (logit 1, others 0) and BFS sub-policies.

    Args:
      fmap: a :class:`~vin_jax.domains.four_rooms.FourRoomsMap` (one map).
      corner_cutting: static bool, the moves' corner rule.

    Returns:
      The :class:`Plan`.
    """
    return level_plan(None, None, None, None, fmap, corner_cutting)[0]


# ---------------------------------------------------------------------------------------------
# The rollout: the one executor of the hierarchies, with the plan as the options' context.


def four_rooms_executor(option_cap: int, corner_cutting: bool = True) -> engine.Executor:
    """The executor of the hierarchy (context: a :class:`Plan`): the one tabular executor
    (:func:`vin_jax.core.engine.tabular_executor`) over the 9 options, no primitive moves; an
    option runs its sub-controller's moves until one of its targets, or ``option_cap`` moves
    (counted as capped); leaving its region ends the rollout (strayed).

    Args:
      option_cap: int >= 1, moves before a running option is stopped.
      corner_cutting: the corner rule of the moves.

    Returns:
      The :class:`~vin_jax.core.engine.Executor`.
    """
    checks.check_int(option_cap, "option_cap", 1)
    return engine.tabular_executor(
        fo.NUM_FOUR_ROOMS_OPTIONS, option_cap, fo.OPTION_NAMES, corner_cutting, strays=True
    )


def meta_choice(plan: Plan, position: jax.Array) -> jax.Array:
    """The metacontroller's greedy option at ``position`` among the available ones.

    Args:
      plan: the map's :class:`Plan`.
      position: int32[2], the (row, col) of the decision.

    Returns:
      int32[], the available option of highest logit (option 0 when none is available).
    """
    r, c = position[0], position[1]
    logits = jnp.where(plan.available[:, r, c], plan.meta_logits[r, c], NEG)
    return jnp.argmax(logits).astype(jnp.int32)


def hierarchical_rollout(
    plan: Plan,
    obstacles: jax.Array,
    start: jax.Array,
    goal: jax.Array,
    max_steps: int,
    option_cap: int,
    budget: jax.Array | None = None,
    corner_cutting: bool = True,
) -> engine.Trace:
    """Run the hierarchy for at most ``max_steps`` primitive moves.

    The metacontroller picks the available option of highest logit (:func:`meta_choice`), its
    sub-controller moves until it terminates, repeat (:func:`four_rooms_executor`).

    Args:
      plan: the map's :class:`Plan`.
      obstacles: bool[H, W].
      start: int32[2], the (row, col) start.
      goal: int32[2], the (row, col) goal.
      max_steps: static int, the primitive moves of the rollout's scan.
      option_cap: static int >= 1, moves before a running option is stopped.
      budget: int32[], traced, <= ``max_steps``: the moves allowed; None: ``max_steps``.
      corner_cutting: static bool, the moves' corner rule.

    Returns:
      The engine's :class:`~vin_jax.core.engine.Trace` (``choices >= 0`` where an option was
      chosen, ``decisions`` the options chosen, ``strayed``, ``stuck``, ``capped``).
    """
    executor = four_rooms_executor(option_cap, corner_cutting)
    policy = lambda obstacles, position, goal: meta_choice(plan, position)  # noqa: E731
    return engine.rollout(policy, obstacles, start, goal, max_steps, executor, plan, budget)
