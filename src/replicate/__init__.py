"""Open replication of "Learning-based Foot-Shape-Aware Foothold Selection for Quadrupedal Robots".

One module per concept of the paper; conventions (axes, cells, frames, NaN, mirroring, units, the
label scale) in ``docs/conventions.md``, the design in ``docs/design.md``, the deviations from the
paper in ``docs/deviations.md``:

- :mod:`replicate.foot`: the foot-sole model (eqs. 5, 8), presets and the foot registry.
- :mod:`replicate.maps`: map geometry: cells, positions, mirroring.
- :mod:`replicate.cost`: the analytic terrain cost (eqs. 6, 7), smoothing and selection (eqs. 1, 2).
- :mod:`replicate.kinematics`: ANYmal C's legs: model, workspace, collision, cost (J_K, eqs. 3, 4).
- :mod:`replicate.terrain`: terrain primitives, the example patch, the world map.
- :mod:`replicate.labels`: the label scale, eq. 9's J_CNN spec and its quantisation.
- :mod:`replicate.dataset`: the labelled dataset (Sec. IV-B): synthesis and calibration.
- :mod:`replicate.shards`: the dataset on disk: shards, splits, memory maps.
- :mod:`replicate.rebalance`: Algorithm 1, SEI (eq. 10), class weights (eq. 12).
- :mod:`replicate.model`: the foot-conditioned network (Fig. 5).
- :mod:`replicate.checkpoint`: checkpoint format, save/load, model from checkpoint.
- :mod:`replicate.train`: training (eq. 11, Table II), single process or torchrun; its parts
  (configuration, batches, loss, distributed run) in :mod:`replicate.training`.
- :mod:`replicate.evaluate`: class metrics, per-foot RMSE (eq. 13), regret, offline planners.
- :mod:`replicate.planner`: the CNN, oracle and baseline planners behind one interface.
- :mod:`replicate.backends`: how the CNN planner's network runs (below planner and export).
- :mod:`replicate.export`: ``best.onnx`` (the network with its class table), checked current.
- :mod:`replicate.plots`: figures: shared helpers and colours, foot, dataset, network, platform.
- :mod:`replicate.sim`: PyBullet: world, feet, robot, mapping, gait, metrics, walk, experiment.
- :mod:`replicate.paper`: the paper's published numbers, each cited.
- :mod:`replicate.results`: ``results.md`` and the README's numbers, from ``results.json``.
- :mod:`replicate.profiles`: every size of every run, one frozen dataclass per profile.
- :mod:`replicate.paths`: where things live (project root, data, figures, runs, reference).
- :mod:`replicate.storage`: atomic writes, JSON, run metadata.
- :mod:`replicate.environ`: process-environment helpers (one thread, exit with the parent).
- :mod:`replicate.progress`: progress bars for notebooks, terminals and CI logs.
- :mod:`replicate.pipeline`: runs the notebooks in order with papermill.
"""

__version__ = "0.1.0"
