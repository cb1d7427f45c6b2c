"""``vin_jax.plan_fn`` inside one's own ``lax.scan`` (the jit and vmap cases are in the
conformance kit, :func:`vin_jax.testing.check_planner`)."""

import jax
import numpy as np

import vin_jax
from vin_jax import testing


def test_plan_fn_runs_inside_a_users_scan_and_equals_plan():
    rows = testing.random_rows(jax.random.key(4), (8, 8), n=12)
    obstacles, start, goal = (x.reshape(3, 4, *x.shape[1:]) for x in rows)
    f = vin_jax.plan_fn(vin_jax.BFSPlanner(), max_steps=24)

    def body(total, xs):
        o, s, g = xs
        r = f(o, start=s, goal=g)
        return total + r.steps.sum(), r.reached

    total, reached = jax.jit(lambda xs: jax.lax.scan(body, 0, xs))((obstacles, start, goal))
    host = vin_jax.plan(vin_jax.BFSPlanner(), rows[0], start=rows[1], goal=rows[2], budget=24)
    assert int(total) == int(host.steps.sum()) == int(host.length.sum())
    np.testing.assert_array_equal(np.asarray(reached).reshape(-1), host.reached)
