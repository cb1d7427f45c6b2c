"""The one hierarchy's parts (the planner is :class:`vin_jax.HierarchyPlanner`).

A hierarchy decomposes the map, gives every option of the decomposition a model from a learned
sub-controller (computed once per map where it does not depend on the goal), plans over the
options' models by value iteration over the decision states (or with a learned metacontroller),
and runs the chosen options on the one rollout engine (:func:`vin_jax.core.engine.tabular_executor`).

- Decompositions: :mod:`~vin_jax.hierarchy.clusters` (any map: fixed-size clusters and their
  entrances, HPA*) and :mod:`~vin_jax.hierarchy.induced` (rooms worlds: options found from the
  map, one per doorway; the report's four rooms are its segment options on 2 x 2 rooms).
- Option models and the abstract value iteration: :mod:`~vin_jax.hierarchy.abstract` (the
  clusters: the gated propagation's fields, a per-map cache, min-plus over the entrances) and
  :mod:`~vin_jax.hierarchy.rooms_plan` (a VIN's moves followed to their end, a per-map cache,
  :func:`~vin_jax.hierarchy.rooms_plan.relax` over the doorways; the four rooms' too, and the
  executor's tabular context).
- Sub-controllers: :mod:`~vin_jax.hierarchy.rooms_controller` (the rooms worlds' shared VIN) and
  :mod:`~vin_jax.hierarchy.controllers` (the four rooms' 9 VINs, the metacontroller, the plan).
- The report's four rooms in its own option numbering (section 2.7):
  :mod:`~vin_jax.hierarchy.options` (its 9 options' model, read off the rooms windows, and the
  SMDP expert), :mod:`~vin_jax.hierarchy.windows`, and their training data, training, evaluation
  and end-to-end fine-tuning (:mod:`~vin_jax.hierarchy.data`, :mod:`~vin_jax.hierarchy.train`,
  :mod:`~vin_jax.hierarchy.evaluation`, :mod:`~vin_jax.hierarchy.end_to_end`,
  :mod:`~vin_jax.hierarchy.cells`); the rooms worlds' evaluation: :mod:`~vin_jax.hierarchy.rooms_eval`.
"""
