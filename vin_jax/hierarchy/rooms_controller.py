"""One sub-controller VIN for every option of every room of a rooms world, and its training.

The sub-controller (report section 2.7: a VIN with 3x3 kernels over the 8 moves) sees a room's
window (:mod:`vin_jax.hierarchy.induced`: goal channel = the option's targets, obstacle channel =
outside its region) and reads 9 Q channels as logits: the 8 moves and ``STOP``, its learned
termination (trained to stop on the targets, to move everywhere else). One parameter set serves
every room (rooms differ only by translation and their doorways) and every option (the targets
say which): rooms worlds of any size reuse it.

Training: imitation of the window BFS expert (:func:`vin_jax.hierarchy.induced.window_expert`) at
every cell of the option's region, one forward pass per window, through
:func:`vin_jax.training.fit` (the loop of every planner here: checkpoints, resume, metrics).
Windows come from rooms worlds of the given configs (:func:`build_windows`), goal windows from
several goals per map.
"""

from __future__ import annotations

import dataclasses
import functools
from pathlib import Path

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core.moves import MOVES
from vin_jax.domains import four_rooms as fr
from vin_jax.domains import rooms as rw
from vin_jax.hierarchy import induced as ind
from vin_jax.keys import ROOMS_FOUR_ROOMS_WINDOWS
from vin_jax.models import vin
from vin_jax.training import losses
from vin_jax.training.config import TrainConfig
from vin_jax.training.loop import TrainResult, TrainState, fit, make_optimizer, make_run_config

NUM_ACTIONS = 9  # 8 moves and STOP


def sub_config(room_size: int = rw.ROOM_SIZE, k: int | None = None, l_h: int = 32) -> vin.VINConfig:
    """The sub-controller VIN: 9 Q channels read as (8 moves, STOP), 3x3 kernels, no agent channel.

    Args:
      room_size: int, the rooms' side n (the windows are n + 4 wide).
      k: int, the value-iteration steps; None (default): n + 5.
      l_h: int, channels of the hidden layer.

    Returns:
      A :class:`~vin_jax.models.vin.VINConfig` with ``l_q = num_actions = 9`` and a direct head.
    """
    return vin.VINConfig(
        k=room_size + 5 if k is None else k,
        l_h=l_h,
        l_q=NUM_ACTIONS,
        num_actions=NUM_ACTIONS,
        kernel_size=3,
        include_agent=False,
        head="direct",
    )


def check_sub_config(config) -> None:
    """Raise ValueError unless ``config`` is a rooms sub-controller VIN (:func:`sub_config`): 9 Q
    channels read as the 8 moves and STOP, no agent channel.

    Args:
      config: the config to check (anything; not a :class:`~vin_jax.models.vin.VINConfig` is a
        ValueError too).
    """
    if (
        not isinstance(config, vin.VINConfig)
        or config.num_actions != NUM_ACTIONS
        or config.l_q != NUM_ACTIONS
        or config.include_agent
    ):
        raise ValueError(
            "sub_config: expected a rooms sub-controller vin.VINConfig (9 Q channels read as "
            f"8 moves + STOP, no agent channel; rooms_controller.sub_config), got {config!r}"
        )


def init_subcontroller(key: jax.Array, config: vin.VINConfig, room_size: int) -> dict:
    """Parameters for windows of ``room_size + 4``; with 3x3 undilated kernels, the value kernels of
    the 8 move channels start as the true moves (``Q_a(s) = 0.9 V(s + move_a)``), the STOP
    channel's at zero.

    Args:
      key: a PRNG key.
      config: the sub-controller's config (:func:`check_sub_config`).
      room_size: int, the rooms' side n.

    Returns:
      dict, ``vin.init``'s parameters (``q_v`` replaced by the move kernels where they apply).
    """
    check_sub_config(config)
    w = room_size + 4
    params = vin.init(key, config, (w, w, 2))
    if config.kernel_size == 3 and config.dilation == 1:
        kernel = np.zeros((3, 3, 1, NUM_ACTIONS), np.float32)
        for a, (dr, dc) in enumerate(MOVES.tolist()):
            kernel[dr + 1, dc + 1, 0, a] = 0.9
        params = dict(params, q_v=jnp.asarray(kernel))
    return params


def window_logits(params: dict, config: vin.VINConfig, obs: jax.Array) -> jax.Array:
    """The sub-controller's logits at every cell of a batch of windows (any leading axes).

    Args:
      params: the sub-controller's parameters.
      config: its config.
      obs: float32[..., w, w, 2], the (targets, outside) window observations.

    Returns:
      float32[..., w, w, 9], the logits of the 8 moves and STOP.
    """
    lead = obs.shape[:-3]
    flat = obs.reshape((-1,) + obs.shape[-3:])
    out = vin.apply(params, flat, jnp.zeros((flat.shape[0], 2), jnp.int32), config)
    return out.policy_logits.reshape(lead + out.policy_logits.shape[1:])


def sub_actions(params: dict, config: vin.VINConfig, win: ind.RoomWindows) -> jax.Array:
    """The sub-controller's greedy action (move or STOP) in every window of one map.

    Args:
      params: the sub-controller's parameters.
      config: its config.
      win: the map's :class:`~vin_jax.hierarchy.induced.RoomWindows` (RC rooms, K slots).

    Returns:
      int32[RC, K, w, w], actions 0..7 (moves) or 8 (STOP); -1 outside the room's region.
    """
    logits = window_logits(params, config, ind.sub_observation(win))
    act = jnp.argmax(logits, -1).astype(jnp.int32)
    return jnp.where(win.region[:, None], act, -1)


# ---------------------------------------------------------------------------------------------
# Training windows.


@dataclasses.dataclass(frozen=True)
class WindowDataConfig:
    """Where the training windows come from.

    Attributes:
      worlds: (rows, cols, max_doors) of the rooms worlds sampled (each at most 3 x 3 rooms).
      four_rooms_maps: maps of the report's four-rooms generator (0-5 gaps per wall) added.
      maps_per_world: maps sampled per entry of ``worlds``.
      goals_per_map: goals per map (each gives one goal-option window).
      room_size, door_slots: the options' shape (mode "door"; segment windows are included too
        with ``segment_windows``).
      segment_windows: also train on the report's "nearest doorway of a wall" windows.
      seed: map i of world j uses ``fold_in(fold_in(key(seed), j), i)``.
    """

    worlds: tuple[tuple[int, int, int], ...] = ((3, 3, 3), (2, 2, 3))
    four_rooms_maps: int = 100
    maps_per_world: int = 100
    goals_per_map: int = 4
    room_size: int = rw.ROOM_SIZE
    door_slots: int = 5
    segment_windows: bool = True
    seed: int = 0


@functools.partial(jax.jit, static_argnames=("spec", "corner_cutting"))
def _map_windows(obstacles, goals, *, spec: ind.OptionSpec, corner_cutting: bool):
    """Windows of one map: door/segment windows from the first goal, goal windows of all."""

    def one(goal):
        win = ind.room_windows(obstacles, goal, spec)
        ex = ind.window_expert(win, corner_cutting)
        outside = jnp.broadcast_to(~win.region[:, None], win.targets.shape)
        return win.exists, outside, win.targets, ex.labels, ex.optimal

    return jax.vmap(one)(goals)


def _select(exists, outside, targets, labels, optimal, goal_slot: int):
    """Host: the existing windows; door windows from goal 0, goal windows from every goal."""
    ex = np.asarray(exists).copy()  # [G, RC, K]
    ex[1:, :, :goal_slot] = False
    idx = np.nonzero(ex)
    return (
        np.asarray(outside)[idx],
        np.asarray(targets)[idx],
        np.asarray(labels)[idx].astype(np.int8),
        np.asarray(optimal)[idx],
    )


def build_windows(config: WindowDataConfig, corner_cutting: bool = True) -> dict:
    """The training windows: door (and segment) windows from each map's first goal, goal windows
    from every goal.

    Args:
      config: the :class:`WindowDataConfig` (its worlds of at most 3 x 3 rooms; four-rooms maps
        only with 15 x 15 rooms).
      corner_cutting: bool, the moves' corner rule of the maps and the window expert.

    Returns:
      dict of NumPy arrays over N windows: ``outside`` and ``targets`` bool[N, w, w], ``label``
      int8[N, w, w] (-1: not scored) and ``optimal`` bool[N, w, w, 9].
    """
    parts = []
    key = jax.random.key(config.seed)
    sources = []
    for j, (rows, cols, doors) in enumerate(config.worlds):
        if rows > 3 or cols > 3:
            raise ValueError(f"worlds: train on at most 3 x 3 rooms, got {rows} x {cols}")
        cfg = rw.RoomsConfig(rows, cols, config.room_size, doors, corner_cutting)
        keys = jax.random.split(jax.random.fold_in(key, j), config.maps_per_world)
        maps = jax.vmap(lambda k, c=cfg: rw.generate(k, c))(keys)
        sources.append((rows, cols, np.asarray(maps.obstacles), np.asarray(maps.room)))
    if config.four_rooms_maps:
        if config.room_size != 15:
            raise ValueError("four_rooms_maps: the report's four rooms have 15 x 15 rooms")
        keys = jax.random.split(
            jax.random.fold_in(key, ROOMS_FOUR_ROOMS_WINDOWS), config.four_rooms_maps
        )
        fmaps = jax.vmap(lambda k: fr.generate(k, fr.FourRoomsConfig(33, 5, corner_cutting)))(keys)
        room = rw.base_layout(2, 2, 15)[1]
        sources.append(
            (2, 2, np.asarray(fmaps.obstacles), np.broadcast_to(room, (len(keys), 33, 33)))
        )
    modes = ("door", "segment") if config.segment_windows else ("door",)
    rng = np.random.default_rng(config.seed)
    for rows, cols, obstacles, room in sources:
        for mode in modes:
            spec = ind.OptionSpec(rows, cols, config.room_size, mode, config.door_slots)
            for ob, rm in zip(obstacles, room, strict=True):
                cells = np.argwhere(rm > 0)
                goals = cells[rng.choice(len(cells), config.goals_per_map, replace=False)]
                out = _map_windows(
                    jnp.asarray(ob), jnp.asarray(goals, jnp.int32), spec=spec,
                    corner_cutting=corner_cutting,
                )  # fmt: skip
                parts.append(_select(*out, goal_slot=spec.goal_slot))
    outside, targets, label, optimal = (np.concatenate(x) for x in zip(*parts, strict=True))
    return {"outside": outside, "targets": targets, "label": label, "optimal": optimal}


def sub_loss_fn(config: vin.VINConfig, kind: str = "label"):
    """The sub-controller's loss over every scored cell of a batch of windows.

    Args:
      config: the sub-controller's config.
      kind: the imitation loss, as :func:`vin_jax.training.losses.action_loss`.

    Returns:
      ``loss(params, windows, idx) -> (loss, accuracy)`` (float32[] each), with ``windows``
      :func:`build_windows`' dict and ``idx`` int32[B] the batch's windows.
    """

    def loss(params, windows, idx):
        obs = jnp.stack([windows["targets"][idx], windows["outside"][idx]], -1).astype(jnp.float32)
        logits = window_logits(params, config, obs)
        label = windows["label"][idx].astype(jnp.int32)
        b = label.shape[0]
        return losses.masked_loss(
            logits.reshape(b, -1, NUM_ACTIONS),
            label.reshape(b, -1),
            windows["optimal"][idx].reshape(b, -1, NUM_ACTIONS),
            (label >= 0).reshape(b, -1),
            kind,
        )

    return loss


def train_subcontroller(
    config: vin.VINConfig,
    train_config: TrainConfig,
    windows: dict,
    room_size: int = rw.ROOM_SIZE,
    run_dir: str | Path | None = None,
    resume: bool = False,
    progress: bool = True,
    extra_config: dict | None = None,
) -> TrainResult:
    """Train the shared sub-controller on ``windows`` through :func:`vin_jax.training.fit`.

    Args:
      config: the sub-controller's config (:func:`check_sub_config`).
      train_config: the :class:`~vin_jax.training.config.TrainConfig`.
      windows: :func:`build_windows`' dict.
      room_size: int, the rooms' side n (windows n + 4 wide).
      run_dir: the run folder (None: nothing written, no resume).
      resume: continue from the latest checkpoint in ``run_dir``.
      progress: log progress at INFO level.
      extra_config: further keys of the run's ``config.json``; None: none.

    Returns:
      The :class:`~vin_jax.training.loop.TrainResult` (``params``, ``metrics``, ``run_dir``).
    """
    check_sub_config(config)
    n = len(windows["label"])
    bs = train_config.batch_size
    steps = max(n // bs, 1)
    optimizer = make_optimizer(train_config, steps * train_config.epochs)
    params = init_subcontroller(jax.random.key(train_config.seed), config, room_size)
    state = TrainState(params, optimizer.init(params), jnp.int32(0))

    def batches(epoch: int, i: int) -> np.ndarray:
        perm = np.random.default_rng([train_config.seed, epoch]).permutation(n)
        return np.resize(perm, steps * bs)[i * bs : (i + 1) * bs].astype(np.int32)

    return fit(
        state,
        sub_loss_fn(config, train_config.loss),
        optimizer,
        batches,
        steps,
        train_config,
        inputs=lambda: windows,
        run_dir=run_dir,
        run_config=make_run_config(config, train_config, {"windows": n, **(extra_config or {})}),
        resume=resume,
        progress=progress,
        name="rooms sub-controller",
    )
