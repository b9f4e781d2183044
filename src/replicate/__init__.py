"""Open replication of "Learning-based Foot-Shape-Aware Foothold Selection for Quadrupedal Robots".

One module per concept of the paper (see ``../shared/design.md``):

- :mod:`replicate.foot`: the polynomial foot-sole model (eqs. 5, 8) and the foot registry.
- :mod:`replicate.cost`: the analytic terrain cost (eqs. 6, 7), smoothing and selection
  (eqs. 1, 2, 9).
- :mod:`replicate.kinematics`: ANYmal C's legs, workspace margin, collisions, J_K (eqs. 3, 4).
- :mod:`replicate.maps`, :mod:`replicate.terrain`: map geometry; terrain primitives, the world map.
- :mod:`replicate.dataset`, :mod:`replicate.shards`: the labelled dataset (Sec. IV-B) on disk.
- :mod:`replicate.rebalance`: Algorithm 1, SEI (eq. 10), class weights (eq. 12).
- :mod:`replicate.model`: the foot-conditioned network (Fig. 5).
- :mod:`replicate.profiles`: every size of every run, one frozen dataclass per profile.
- :mod:`replicate.pipeline`: runs the notebooks in order with papermill.
"""

__version__ = "0.1.0"
