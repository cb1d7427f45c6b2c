"""Library pipelines: one ``train_and_evaluate(config, workdir)`` per kind of experiment, as the
flax examples keep ``train.py`` beside a thin ``main.py``. The ``experiments`` package is their
command lines (flags over these configs), presets and reports.

- :mod:`vin_jax.pipelines.gridworld`: the flat planners on random grid worlds
  (:class:`~vin_jax.pipelines.gridworld.GridExperimentConfig`);
- :mod:`vin_jax.pipelines.options`: the options metacontroller;
- :mod:`vin_jax.pipelines.hierarchy`: the four-rooms hierarchy against a flat VIN
  (:class:`~vin_jax.pipelines.hierarchy.HierarchyConfig`);
- :mod:`vin_jax.pipelines.beyond_horizon`: planners trained small, tested on larger maps and
  map families (:class:`~vin_jax.pipelines.beyond_horizon.BeyondHorizonConfig`);
- :mod:`vin_jax.pipelines.long_horizon`: trained planners scored on long paths (mazes to 101x101
  and beyond) with the horizon diagnostic;
- :mod:`vin_jax.pipelines.rooms`: the rooms-world hierarchy of any size;
- :mod:`vin_jax.pipelines.table1`: the VIN paper's Table 1 on its original data
  (:class:`~vin_jax.pipelines.table1.Table1Config`);
- :mod:`vin_jax.pipelines.benchmark`: any planner on the grid benchmark's maps (MovingAI
  ``.map`` / ``.scen``) under a (corner rule, move cost) pair;
- :mod:`vin_jax.pipelines.checks`: the configs' field checks (errors that name the field);
- :mod:`vin_jax.pipelines.common`: the run metadata and the atomic ``results.json``.

Imported explicitly (they draw pictures with matplotlib): ``from vin_jax.pipelines import
gridworld``.
"""
