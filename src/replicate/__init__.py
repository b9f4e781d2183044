"""Open replication of "Learning-based Foot-Shape-Aware Foothold Selection for Quadrupedal Robots".

One module per concept of the paper (see ``../shared/design.md``):

- :mod:`replicate.foot`: the polynomial foot-sole model (eqs. 5, 8) and the foot registry.
- :mod:`replicate.cost`: the analytic terrain cost (eqs. 6, 7), smoothing and selection
  (eqs. 1, 2, 9).
- :mod:`replicate.terrain`: terrain primitives in metres.
- :mod:`replicate.profiles`: every size of every run, one frozen dataclass per profile.
- :mod:`replicate.pipeline`: runs the notebooks in order with papermill.
"""

__version__ = "0.1.0"
