"""A gated max-propagation planner: learned costs, and a learned gate that can close a cell exactly.

:mod:`vin_jax.models.mvprop` learns one cost per cell, so a wall is only ever *expensive*: once a
corridor's summed cost exceeds one wall cell's, its fixed point routes the value through the wall
and the plan walks into it (on mazes with paths of hundreds of moves). Here the cost network has
a second head, a propagation gate as in MVProp (Nardelli et al., ICLR 2019), whose nonlinearity
reaches exactly zero:

    g(s) = relu(tanh(z(s)))            in [0, 1): closed where z(s) <= 0
    c(s) = softplus(y(s)) + min_cost    the free-cell cost
    cost(s) = c(s) / g(s)  (open),  +inf  (closed, g(s) = 0)

so a learned wall costs *infinitely* more than any corridor and no path length makes it cheaper.
Propagated in log space to the fixed point, as in mvprop (``u`` = minus the cheapest path cost to
the goal, ``-BIG`` where the goal is unreachable through open cells):

    u_{t+1}(s) = max(u_0(s), -cost(s) + max_{a in 8 moves} u_t(s + a))

and the policy reads the 8 neighbour values, ``logits_a(s) = beta * max((u(s + a) - max_b u(s +
b)) / cost(s), -ADVANTAGE_FLOOR)``: the greedy move is the best neighbour's, as for mvprop; the
advantages are in units of the cell's own cost, so scaling every cost (closing every gate a
little) does not sharpen the policy and training has no reason to close free cells (without
it, it does: the gate becomes a temperature and closes everything); a closed or off-grid
neighbour scores the floor, below every open neighbour that reaches the goal, so a greedy move
never enters a cell the gate closed while one does. Impassability is learned from the input (the gate is
a function of the obstacle channel's 3x3 neighbourhood through the shared 3x3 conv: a property of
the map, not of the goal; :func:`~vin_jax.models.gate_certificate.wall_certificate` checks all 512 neighbourhoods, so a trained
planner can be shown to close every wall on every map), not copied from it; the
gradient reaches the gate through ``c / g`` on every open cell (``d cost / dz = -c (1 - g^2) /
g^2``, growing as the gate closes), and is exactly zero on a closed one. The gradient through the
fixed point is exact (mvprop's custom VJP, down the greedy chains).

Two variants, for ablations (static config, the same parameters):

* ``gate="mask"``: the gate copied from the obstacle channel (a hard mask baseline): every free
  cell open, ``cost = c``.
* ``costs="constant"``: every open cell costs 1 (the learned free-cell costs replaced by a
  constant). With the mask gate the fixed point is then minus the BFS distance exactly, and the
  greedy plan a shortest path.

Speed (issue 28): the fixed point needs about as many iterations as the longest path. One
iteration here is a separable 3x3 max filter (4 shifted maxima, not mvprop's 8-way stack) and
``check_every`` iterations run between convergence tests; the loop stops at the fixed point
(``max_iterations`` caps it).

Rules (issue 39): the config's ``corner_cutting`` and ``move_cost`` say which moves' rule the
propagation plans under (a planner is refused at plan time under any other,
:mod:`vin_jax.planners.rules`). The default, corner cutting with unit moves, is the iteration
above. Otherwise a move out of ``s`` pays its length ``w_a`` (1, or sqrt 2 diagonally under
``"octile"``) times ``cost(s)``, and without corner cutting a diagonal move pays ``w_a`` times the
largest of ``s``'s and its two corner cells' costs (:func:`move_cost_image`): a closed corner
closes the move, and a wall the gate left open makes it expensive, with a gradient to that
corner's gate. With the mask gate and constant costs the fixed point is then minus the exact
shortest-path cost of the rule (tested against :mod:`vin_jax.domains.shortest_path`).
"""

from __future__ import annotations

import dataclasses
import functools

import jax
import jax.numpy as jnp
import numpy as np

from vin_jax.core import checks
from vin_jax.core.moves import MOVES, NUM_MOVES, shift
from vin_jax.models import mvprop
from vin_jax.models.common import check_inputs, conv3x3, conv_init
from vin_jax.models.mvprop import BIG, neighbour_values
from vin_jax.models.vin import VINOutput

COST_GAIN = mvprop.COST_GAIN
GATE_GAIN = 3.0  # the gate head's output gain (larger: walls close sooner, free cells too)
# The policy's logits are beta * (q - max q) / cost(s), floored at -beta * ADVANTAGE_FLOOR: a
# closed neighbour (q = -BIG) scores the floor, so a training loss stays bounded (and beta's
# gradient finite) where an optimal neighbour is closed; the argmax is unchanged (the best
# scores 0).
ADVANTAGE_FLOOR = 30.0
GATES = ("learned", "mask")
GATE_INPUTS = ("map", "all")
COSTS = ("learned", "constant")
SCHEDULE_NAMES = ("jacobi", "sweep")
MOVE_COSTS = ("unit", "octile")
DEFAULT_RULE = (True, "unit")


@dataclasses.dataclass(frozen=True)
class GatedPropConfig:
    """Static configuration of the gated max-propagation planner.

    Attributes:
      l_h: hidden channels of the cost network.
      gate: "learned" (the gate head, exactly 0 where it closes a cell) or "mask" (the obstacle
        channel copied: a hard-mask baseline).
      costs: "learned" (``c / g``) or "constant" (1 on every open cell: the ablation).
      gate_input: what the learned gate reads: "map" (the obstacle channel only, through the
        shared 3x3 layer: passability is a property of the map, not of the goal, and a 3x3
        neighbourhood has 512 patterns, so :func:`~vin_jax.models.gate_certificate.wall_certificate` can check every one) or "all"
        (goal and obstacles, as the cost head).
      max_iterations: cap on the propagation's iterations (None: H * W, enough for any map).
      check_every: iterations between two convergence tests.
      schedule: "jacobi" (one 8-move step an iteration) or "sweep" (the step, then directional
        max-plus scans along every row and column); the same fixed point, different speed.
      min_cost: the least free-cell cost (> 0, so the propagation converges).
      corner_cutting: the moves' corner rule the propagation follows (False: a diagonal move
        needs both orthogonal cells open, the grid benchmarks' rule).
      move_cost: "unit" (every move pays the cell's cost) or "octile" (a diagonal move pays
        sqrt 2 times it).
    """

    l_h: int = 16
    gate: str = "learned"
    costs: str = "learned"
    gate_input: str = "map"
    max_iterations: int | None = None
    check_every: int = 8
    schedule: str = "jacobi"
    min_cost: float = 1e-2
    corner_cutting: bool = True
    move_cost: str = "unit"

    def __post_init__(self):
        for name in ("l_h", "check_every"):
            v = getattr(self, name)
            checks.check_int(v, name, 1)
        m = self.max_iterations
        if m is not None and (isinstance(m, bool) or not isinstance(m, int) or m < 1):
            raise ValueError(f"max_iterations: expected None or an int >= 1, got {m!r}")
        if self.gate not in GATES:
            raise ValueError(f"gate: expected one of {GATES}, got {self.gate!r}")
        if self.schedule not in SCHEDULE_NAMES:
            raise ValueError(f"schedule: expected one of {SCHEDULE_NAMES}, got {self.schedule!r}")
        if self.gate_input not in GATE_INPUTS:
            raise ValueError(f"gate_input: expected one of {GATE_INPUTS}, got {self.gate_input!r}")
        if self.costs not in COSTS:
            raise ValueError(f"costs: expected one of {COSTS}, got {self.costs!r}")
        if not (
            isinstance(self.min_cost, (int, float))
            and not isinstance(self.min_cost, bool)
            and self.min_cost > 0
        ):
            raise ValueError(f"min_cost: expected a number > 0, got {self.min_cost!r}")
        checks.check_bool(self.corner_cutting, "corner_cutting")
        checks.check_choice(self.move_cost, "move_cost", MOVE_COSTS)

    @property
    def rule(self) -> tuple[bool, str]:
        """(corner_cutting, move_cost): the moves' rule the propagation plans under."""
        return (self.corner_cutting, self.move_cost)

    @property
    def num_actions(self) -> int:
        return NUM_MOVES

    @property
    def include_agent(self) -> bool:
        return False

    @property
    def in_channels(self) -> int:
        return 2

    @property
    def effective_kernel(self) -> int:
        return 3

    def resolved_k(self, height: int, width: int) -> int:
        """The iteration cap on an H x W map (the propagation stops at its fixed point).

        Args:
          height, width: ints, the map's size in cells.

        Returns:
          int, ``max_iterations``, or ``height * width`` where it is None.
        """
        return self.max_iterations or height * width


def _max3(u: jax.Array, axis: int) -> jax.Array:
    """The max of ``u`` and its two neighbours along ``axis`` (-BIG off the grid)."""
    n = u.shape[axis]
    pad = [(0, 0)] * u.ndim
    pad[axis] = (1, 1)
    p = jnp.pad(u, pad, constant_values=-BIG)
    take = lambda lo: jax.lax.slice_in_dim(p, lo, lo + n, axis=axis)  # noqa: E731
    return jnp.maximum(jnp.maximum(take(0), take(1)), take(2))


def step(u0: jax.Array, cost: jax.Array, u: jax.Array) -> jax.Array:
    """One iteration: ``max(u0, maxfilter3x3(u) - cost)``.

    The 3x3 window holds the cell itself, which never binds (``u(s) - cost(s) < u(s)``): the
    fixed point is mvprop's 8-move one. A closed cell (``cost >= BIG``) keeps ``u0 = -BIG``.

    Args:
      u0: float32[B, H, W], 0 at the goal, -BIG elsewhere.
      cost: float32[B, H, W] > 0, each cell's cost (``BIG`` where closed).
      u: float32[B, H, W], the current values.

    Returns:
      float32[B, H, W], the next values.
    """
    return jnp.maximum(u0, _max3(_max3(u, -1), -2) - cost)


def _combine(e1, e2):
    """Compose two max-plus maps ``x -> max(a, x + b)``: ``e1`` first, then ``e2``."""
    a1, b1 = e1
    a2, b2 = e2
    return jnp.maximum(a2, a1 + b2), b1 + b2


def sweep(u0: jax.Array, cost: jax.Array, u: jax.Array) -> jax.Array:
    """:func:`step`, then four directional sweeps (east, west, south, north).

    Along each row or column ``x_j = max(u_j, x_{j-1} - cost_j)`` by ``lax.associative_scan``
    over the max-plus semiring, so a value runs down a whole straight corridor in one iteration.
    Same fixed point as :func:`step` (each sweep follows legal straight moves and pays each cell
    entered).

    Args:
      u0: float32[B, H, W], 0 at the goal, -BIG elsewhere.
      cost: float32[B, H, W] > 0, each cell's cost (``BIG`` where closed).
      u: float32[B, H, W], the current values.

    Returns:
      float32[B, H, W], the next values.
    """
    u = step(u0, cost, u)
    b = -cost
    for axis in (-1, -2):
        for reverse in (False, True):
            u = jax.lax.associative_scan(_combine, (u, b), reverse=reverse, axis=u.ndim + axis)[0]
    return u


SCHEDULES = {"jacobi": step, "sweep": sweep}


def move_weights(move_cost: str) -> np.ndarray:
    """Each move's length, in the move order of :data:`vin_jax.core.moves.MOVES`.

    A move out of ``s`` pays it times ``cost(s)``.

    Args:
      move_cost: ``"unit"`` (every move 1) or ``"octile"`` (a diagonal move sqrt 2).

    Returns:
      float32[8] (NumPy).
    """
    diagonal = np.abs(MOVES).sum(-1) == 2
    return np.where(diagonal & (move_cost == "octile"), np.sqrt(2.0), 1.0).astype(np.float32)


def move_cost_image(cost: jax.Array, corner_cutting: bool, move_cost: str) -> jax.Array:
    """What each move out of each cell pays, ``>= BIG`` where it is closed.

    A move out of ``s`` pays its length ``w_a`` (:func:`move_weights`) times ``cost(s)``. Without
    corner cutting a diagonal move passes its two corner cells, so it pays ``w_a`` times the
    largest of the three cells' costs: a closed corner (``BIG``, or off the grid) closes the
    move, and an expensive corner (a wall the gate left open) makes it expensive, with the
    gradient reaching that corner's gate (a hard legality mask would give it none).

    Args:
      cost: float32[B, H, W] > 0, each cell's cost (``BIG`` where closed).
      corner_cutting: static bool, the moves' corner rule.
      move_cost: static, ``"unit"`` or ``"octile"``.

    Returns:
      float32[B, H, W, 8], move ``a`` of :data:`vin_jax.core.moves.MOVES` on the last axis.
    """
    w = move_weights(move_cost)
    out = []
    for a, (dr, dc) in enumerate(MOVES.tolist()):
        c = cost
        if not corner_cutting and dr != 0 and dc != 0:
            c = jnp.maximum(c, jnp.maximum(shift(cost, dr, 0, BIG), shift(cost, 0, dc, BIG)))
        out.append(c * w[a] if w[a] != 1.0 else c)
    return jnp.stack(out, axis=-1)


def rule_q(u: jax.Array, cost: jax.Array, corner_cutting: bool, move_cost: str) -> jax.Array:
    """``u(s + a)`` minus what move ``a`` pays (:func:`move_cost_image`), -BIG where it is closed.

    Args:
      u: float32[B, H, W], the values.
      cost: float32[B, H, W] > 0, each cell's cost (``BIG`` where closed).
      corner_cutting: static bool, the moves' corner rule.
      move_cost: static, ``"unit"`` or ``"octile"``.

    Returns:
      float32[B, H, W, 8].
    """
    paid = move_cost_image(cost, corner_cutting, move_cost)
    return jnp.where(paid >= BIG, -BIG, neighbour_values(u) - paid)


def _rule_step(corner_cutting: bool, move_cost: str, schedule: str):
    """The iteration ``(u0, paid, u) -> u'`` of ``schedule`` under the rule: :func:`step` or
    :func:`sweep` on ``cost`` for (corner cutting, unit), else the 8-move step on ``paid`` (the
    :func:`move_cost_image`; then, for ``"sweep"``, the straight scans, which follow cardinal
    moves: of length 1, and legal, under every rule)."""
    if (corner_cutting, move_cost) == DEFAULT_RULE:
        return SCHEDULES[schedule]

    def general(u0, paid, u):
        return jnp.maximum(u0, jnp.max(neighbour_values(u) - paid, axis=-1))

    if schedule == "jacobi":
        return general

    def scanned(u0, paid, u):
        u = general(u0, paid, u)
        b = -paid[..., 0]  # a cardinal move pays cost(s)
        for axis in (-1, -2):
            for reverse in (False, True):
                u = jax.lax.associative_scan(_combine, (u, b), reverse=reverse, axis=u.ndim + axis)[
                    0
                ]
        return u

    return scanned


def fixed_point(
    u0: jax.Array,
    cost: jax.Array,
    max_iterations: int,
    check_every: int = 8,
    schedule: str = "jacobi",
    corner_cutting: bool = True,
    move_cost: str = "unit",
) -> tuple[jax.Array, jax.Array]:
    """``schedule``'s iteration from ``u0`` to its fixed point, under a moves' rule.

    Tested every ``check_every`` iterations (so the count is a multiple of it, or the cap).

    Args:
      u0: float32[B, H, W], 0 at the goal, -BIG elsewhere.
      cost: float32[B, H, W] > 0, each cell's cost (``BIG`` where closed).
      max_iterations: static int, the cap on the iterations.
      check_every: static int >= 1, iterations between two convergence tests.
      schedule: static, ``"jacobi"`` (:func:`step`) or ``"sweep"`` (:func:`sweep`).
      corner_cutting: static bool, the moves' corner rule.
      move_cost: static, ``"unit"`` or ``"octile"``.

    Returns:
      ``(u* float32[B, H, W], iterations int32[])``.
    """
    step = _rule_step(corner_cutting, move_cost, schedule)
    if (corner_cutting, move_cost) != DEFAULT_RULE:
        cost = move_cost_image(cost, corner_cutting, move_cost)

    def cond(carry):
        u, prev, t = carry
        return (t < max_iterations) & jnp.any(u != prev)

    def body(carry):
        u, _, t = carry
        k = jnp.minimum(check_every, max_iterations - t)
        v = jax.lax.fori_loop(0, k - 1, lambda _, x: step(u0, cost, x), u)
        return step(u0, cost, v), v, t + k

    u1 = step(u0, cost, u0)
    u, _, t = jax.lax.while_loop(cond, body, (u1, u0, jnp.int32(1)))
    return u, t


@functools.partial(jax.custom_vjp, nondiff_argnums=(2, 3, 4, 5, 6))
def propagate(
    u0: jax.Array,
    cost: jax.Array,
    max_iterations: int,
    check_every: int = 8,
    schedule: str = "jacobi",
    corner_cutting: bool = True,
    move_cost: str = "unit",
) -> jax.Array:
    """The fixed point of ``u <- max(u0, max over moves a of u(s + a) - paid(s, a))``.

    ``paid`` is the :func:`move_cost_image` of ``cost`` under the rule (for corner cutting and
    unit moves simply ``cost(s)``). Differentiable in ``cost`` exactly (mvprop's VJP down the
    greedy chains, then through what each cell's greedy move pays), not in u0.

    Args:
      u0: float32[B, H, W], 0 at the goal, -BIG elsewhere.
      cost: float32[B, H, W] > 0, ``BIG`` on a closed cell.
      max_iterations: static int, the cap on the iterations.
      check_every: static int >= 1, iterations between two convergence tests.
      schedule: static, ``"jacobi"`` or ``"sweep"``.
      corner_cutting: static bool, the moves' corner rule.
      move_cost: static, ``"unit"`` or ``"octile"``.

    Returns:
      float32[B, H, W], u*: minus the cheapest path cost to the goal (-BIG where unreachable).
    """
    return fixed_point(u0, cost, max_iterations, check_every, schedule, corner_cutting, move_cost)[
        0
    ]


def _propagate_fwd(u0, cost, max_iterations, check_every, schedule, corner_cutting, move_cost):
    u = fixed_point(u0, cost, max_iterations, check_every, schedule, corner_cutting, move_cost)[0]
    q = rule_q(u, cost, corner_cutting, move_cost)
    has_parent = jnp.max(q, axis=-1) > u0
    parent = jnp.where(has_parent, jnp.argmax(q, axis=-1), -1)
    return u, (parent, jnp.zeros_like(u0), cost)


def _propagate_bwd(max_iterations, check_every, schedule, corner_cutting, move_cost, res, g):
    parent, zeros, cost = res
    # mvprop's VJP: minus each cell's cotangent summed down the greedy chains (0 at a cell
    # without a parent), the cotangent of what the cell's greedy move pays.
    d_u0, d_paid = mvprop.propagate_bwd(max_iterations, (parent, zeros), g)
    if (corner_cutting, move_cost) == DEFAULT_RULE:
        return d_u0, d_paid
    chosen = jax.nn.one_hot(parent, NUM_MOVES, dtype=d_paid.dtype) * d_paid[..., None]
    _, pull = jax.vjp(lambda c: move_cost_image(c, corner_cutting, move_cost), cost)
    return d_u0, pull(chosen)[0]


propagate.defvjp(_propagate_fwd, _propagate_bwd)


def init(key: jax.Array, config: GatedPropConfig, obs_shape: tuple[int, int, int]) -> dict:
    """Parameters for observations of shape ``obs_shape``.

    Args:
      key: a JAX PRNG key.
      config: the :class:`GatedPropConfig`.
      obs_shape: (H, W, 2), the observation's shape without the batch axis (goal, obstacles).

    Returns:
      The parameter dict: ``h``, ``cost`` and ``gate`` (``kernel``, ``bias``) and ``beta``
      (float32[]); the same for every variant.
    """
    h, w, c = obs_shape
    check_inputs(config, jnp.zeros((1, h, w, c), jnp.float32), jnp.zeros((1, 2), jnp.int32))
    k1, k2, k3 = jax.random.split(key, 3)
    return {
        "h": {"kernel": conv_init(k1, (3, 3, c, config.l_h)), "bias": jnp.zeros(config.l_h)},
        "cost": {
            "kernel": conv_init(k2, (1, 1, config.l_h, 1)) * (0.1 / COST_GAIN),
            "bias": jnp.full((1,), 0.5413, jnp.float32),  # softplus(0.5413) = 1
        },
        "gate": {
            "kernel": conv_init(k3, (1, 1, config.l_h, 1)) * (0.1 / GATE_GAIN),
            "bias": jnp.full((1,), 1.5, jnp.float32),  # tanh(1.5) = 0.91: every cell open
        },
        "beta": jnp.zeros((), jnp.float32) + 0.5413,
    }


def _hidden(params: dict, obs: jax.Array) -> jax.Array:
    return jax.nn.relu(conv3x3(obs, params["h"]["kernel"]) + params["h"]["bias"])


def _heads(params: dict, obs: jax.Array, config: GatedPropConfig) -> tuple[jax.Array, jax.Array]:
    """(y, z) float32[B, H, W]: the cost and gate heads' pre-activations."""
    hid = _hidden(params, obs)
    y = COST_GAIN * jnp.einsum("bhwc,c->bhw", hid, params["cost"]["kernel"][0, 0, :, 0])
    if config.gate_input == "map":  # the same layer with the goal channel blanked
        hid = _hidden(params, obs * jnp.array([0.0, 1.0], obs.dtype))
    z = GATE_GAIN * jnp.einsum("bhwc,c->bhw", hid, params["gate"]["kernel"][0, 0, :, 0])
    return y + params["cost"]["bias"][0], z + params["gate"]["bias"][0]


def gate_image(params: dict, obs: jax.Array, config: GatedPropConfig) -> jax.Array:
    """The propagation gate (0: the cell is closed).

    Args:
      params: the parameters of :func:`init`.
      obs: float32[B, H, W, 2], the observations (goal, obstacles).
      config: the :class:`GatedPropConfig` (``gate="mask"``: 1 on free cells, 0 on obstacles).

    Returns:
      float32[B, H, W] in [0, 1].
    """
    if config.gate == "mask":
        return 1.0 - (obs[..., 1] > 0).astype(jnp.float32)
    return jax.nn.relu(jnp.tanh(_heads(params, obs, config)[1]))


def cost_image(params: dict, obs: jax.Array, config: GatedPropConfig) -> jax.Array:
    """The cost of entering each cell, ``BIG`` where the gate closes it.

    Args:
      params: the parameters of :func:`init`.
      obs: float32[B, H, W, 2], the observations (goal, obstacles).
      config: the :class:`GatedPropConfig`.

    Returns:
      float32[B, H, W] > 0.
    """
    y, _ = _heads(params, obs, config)
    g = gate_image(params, obs, config)
    open_ = g > 0
    if config.costs == "constant":
        c = jnp.ones_like(y)
    else:
        c = jax.nn.softplus(y) + config.min_cost
        if config.gate == "learned":
            c = c / jnp.where(open_, g, 1.0)
    return jnp.where(open_, jnp.minimum(c, BIG), BIG)


def _initial_values(obs: jax.Array) -> jax.Array:
    return jnp.where(obs[..., 0] > 0, 0.0, -BIG)


def apply(params: dict, obs: jax.Array, position: jax.Array, config: GatedPropConfig) -> VINOutput:
    """Plan on a batch of observations.

    Args:
      params: the parameters of :func:`init`.
      obs: float32[B, H, W, 2], the observations (goal, obstacles).
      position: int32[B, 2], the agents' cells (clamped to the map under jit).
      config: the :class:`GatedPropConfig` the parameters were made for.

    Returns:
      A :class:`~vin_jax.models.vin.VINOutput`: ``value`` float32[B, H, W] = u* (minus the
      learned path cost to the goal, -BIG where unreachable), ``q`` float32[B, H, W, 8] = the 8
      neighbour values (under another rule, minus what each move pays), ``policy_logits`` =
      beta * max((q - max q) / cost, -ADVANTAGE_FLOOR) at every cell, ``logits`` float32[B, 8]
      at the agent's cell, ``reward`` float32[B, H, W] = minus the cost image (-BIG on closed
      cells).
    """
    check_inputs(config, obs, position)
    b, h, w, _ = obs.shape
    cost = cost_image(params, obs, config)
    u = propagate(
        _initial_values(obs), cost, config.resolved_k(h, w), config.check_every, config.schedule,
        config.corner_cutting, config.move_cost,
    )  # fmt: skip
    # Under the default rule q is the neighbour values (every move pays the same cost(s));
    # under another rule each move's own cost and legality enter: u(s + a) - w_a cost(s).
    q = neighbour_values(u) if config.rule == DEFAULT_RULE else rule_q(u, cost, *config.rule)
    best = jax.lax.stop_gradient(jnp.max(q, axis=-1, keepdims=True))
    # In units of the cell's own cost: scaling every cost (or closing every gate a little) no
    # longer sharpens the policy, so training cannot use the gate as a temperature.
    advantage = (q - best) / cost[..., None]
    policy = jax.nn.softplus(params["beta"]) * jnp.maximum(advantage, -ADVANTAGE_FLOOR)
    r = jnp.clip(position[:, 0], 0, h - 1)
    c = jnp.clip(position[:, 1], 0, w - 1)
    logits = policy[jnp.arange(b), r, c]
    return VINOutput(logits=logits, policy_logits=policy, q=q, value=u, reward=-cost)


def iterations(params: dict, obs: jax.Array, config: GatedPropConfig) -> np.ndarray:
    """The iterations the propagation took to its fixed point on ``obs`` (a diagnostic).

    Args:
      params: the parameters of :func:`init`.
      obs: float32[B, H, W, 2], the observations (goal, obstacles).
      config: the :class:`GatedPropConfig`.

    Returns:
      int32[] (NumPy), the iterations for the whole batch.
    """
    h, w = obs.shape[1:3]
    cost = cost_image(params, obs, config)
    u0 = _initial_values(obs)
    k = config.resolved_k(h, w)
    return np.asarray(
        fixed_point(u0, cost, k, config.check_every, config.schedule, *config.rule)[1]
    )


__all__ = [
    "GatedPropConfig",
    "apply",
    "cost_image",
    "fixed_point",
    "move_cost_image",
    "move_weights",
    "rule_q",
    "gate_image",
    "init",
    "iterations",
    "propagate",
    "step",
    "sweep",
]
