"""Run profiles: every size of every notebook in one place (docs/design.md, "Profiles").

- ``smoke``: the whole chain in minutes, for tests and CI;
- ``default``: the CPU run a newcomer gets from ``make reproduce``;
- ``paper``: the paper's scale, for a GPU machine.

One frozen dataclass, :class:`Profile`; ``smoke`` and ``paper`` are ``default`` with only the
fields that must differ replaced. The pipeline injects each field into the notebooks whose
``parameters`` cell names it; a notebook builds its :class:`Profile` back with
:func:`get_profile` (``None`` there means "the profile's value").
"""

from __future__ import annotations

from dataclasses import asdict, dataclass, fields, replace
from typing import Any

__all__ = [
    "DEFAULT",
    "GRIP",
    "PAPER",
    "PROFILES",
    "SMOKE",
    "STUDY",
    "Profile",
    "as_dict",
    "get_profile",
    "profile_fields",
]


@dataclass(frozen=True)
class Profile:
    """Every size of a run; units in the comments."""

    name: str = "default"
    seed: int = 0  # master seed: every Generator of the run derives from it

    # Maps (docs/conventions.md)
    resolution: float = 0.02  # [m] cell size of every elevation map
    patch_cells: int = 40  # [cells] side of the hip-centred patch (s_x = s_y = 40)
    hip_height: float = 0.5  # [m] hip above the ground for example patches
    hip_shift: float = 0.06  # [m] up/down shift of the example patch for the J_K view

    # Foothold selection (eqs. 1, 2, 9)
    smoothing_cells: int = 5  # [cells] moving-average window (paper: 5 x 5)
    alpha_d_terrain: float = 0.15  # [1/m] distance weight on the analytic J_e scale (notebook 01)

    # Dataset (Sec. IV-B): world map, samples, labels
    world_cells: int = 600  # [cells] side of the square world map (12 m at 0.02 m)
    dataset_patches: int = 5000  # patches per training foot (paper: N_map = 20,000)
    unseen_patches: int = 200  # fresh patches labelled for the 12 unseen feet (test only)
    shard_patches: int = 100  # patches per shard (a shard holds 13 labelled maps per patch)
    calibration_patches: int = 200  # pilot patches that fix the quantisation range
    hip_height_min: float = 0.44  # [m] hip above the patch's ground: 10 cm crouch below standing
    hip_height_max: float = 0.56  # [m] standing (SRDF 0.54, legged_gym 0.55) + 1.5 cm of terrain
    alpha_k: float = 1.0  # weight of J_K in J_CNN (eq. 9)
    alpha_e: float = 1.0  # weight of J_e in J_CNN (eq. 9)
    dataset_workers: int = 2  # processes over shards (the result does not depend on it)
    cause_patches: int = 200  # validation patches of notebook 02's infeasible-cause breakdown

    # Rebalancing (Algorithm 1, eq. 12)
    n_classes: int = 17  # classes after merging, the infeasible class included (paper: 17)
    class_weight_c: float = 1.1  # w_c of w_j = 1 / ln(w_c + p_j); the released weights fit 1.1

    # Training (Table II; the default profile is CPU-sized, see replicate.train)
    train_steps: int = 3500  # optimiser steps: the budget, the same work on any CPU (paper: ~9M)
    patches_per_batch: int = 32  # patches per step (paper: 8 rows); the ablation's best per second
    feet_per_patch: int = 1  # feet per patch and step, sharing one encoder pass (paper: 1)
    learning_rate: float = 1e-3  # AdamW peak (paper: 5e-4)
    weight_decay: float = 1e-4  # AdamW's decoupled weight decay (paper: 1e-4)
    lr_schedule: str = "cosine"  # linear warm-up, then cosine to 0 per step; or "constant" (paper)
    warmup_steps: int = 200  # [steps] of the linear warm-up
    validation_every: int = 250  # [steps] between validations and checkpoints
    validation_patches: int = 150  # validation patches (all their feet) of each validation
    early_stopping_patience: int = 0  # [validations] without improvement; 0 = off (fixed budget)
    train_minutes: float = 50.0  # [min] safety net only: stops a too-slow run and warns loudly
    ordinal_loss: bool = True  # multiply the loss by |argmax - label| + 1 (authors' code)
    distance_loss: float = 0.05  # lambda of the expected squared class distance (paper: 0)
    class_weighting: str = "eq12"  # eq. 12's class weights, or "equal" (an ablation)
    dropout: float = 0.0  # element-wise encoder dropout (Table II: 0.3; the authors' runs: none)
    channels_last: bool = True  # NHWC convolutions (faster on this CPU, benchmarks/bench_train.py)
    train_bf16: bool = True  # bf16 autocast, only on a CPU with native bf16 (AVX512-BF16 / AMX)

    # Evaluation (eq. 13, Fig. 8, regret)
    sweep_step: float = 0.6  # [1/m] step of the fine foot sweep over [-2.4, 2.4]^2
    sweep_patches: int = 150  # test patches of Fig. 8: the 25 grid feet and the sweep, labelled
    regret_patches: int = 200  # test patches of the foothold-regret study
    offline_patches: int = 60  # test patches of the offline planner comparison
    latency_repeats: int = 30  # timed calls per planner and map

    # Platform runs in PyBullet (Sec. VI, notebook 06)
    platform_feet: str = "ball,soft,flat"  # comma-separated feet (replicate.sim.feet.FEET)
    platform_planners: str = "cnn,oracle,baseline"  # comma-separated planners
    platform_seeds: int = 10  # runs per condition; a seed moves the start and reseeds map noise
    platform_distance: float = 2.5  # [m] walked along +x from the start (the platform is 3 m)
    platform_terrain_per_run: bool = True  # each run on its own layout (its seed's)
    platform_terrain_seed: int = 0  # the one layout of every run when not per run
    platform_workers: int = 2  # processes over runs (the results do not depend on it)
    platform_alpha_d: float = 35.0  # [classes per metre] eq. 2's weight: the paper's 35, read so
    platform_alpha_d_sweep: str = "10,70"  # [classes/m] the trade-off's other values (small)
    platform_sweep_seeds: int = 2  # runs per (alpha_d, foot, planner) of the sweep
    platform_network: str = ""  # profile whose trained network a study adopts ("" = this one)
    platform_friction: float = 0.8  # Coulomb mu of the foot-terrain pair (WalkConfig.friction)
    platform_friction_sweep: str = ""  # the friction study's other mu values (comma-separated)
    platform_ground_seeds: int = 0  # flat-ground baseline controls per mu and foot (0 = none)

    # The grip bench's J_e survey (replicate.contact.survey, notebook 08)
    grip_cells: int = 8  # cells per foot, half from test patches, half from platform v3
    grip_patches: int = 40  # patches of each source the cells are drawn from
    grip_frictions: str = "0.8,0.4"  # Coulomb mu of the bench (comma-separated)
    grip_engines: str = "pybullet,mujoco"  # the bench's engines (comma-separated)
    grip_workers: int = 2  # processes over cells (the results do not depend on it)
    grip_profile: str = "grip"  # the profile whose committed grip study notebook 08 draws

    # The alpha_d study (replicate.study, notebook 07)
    study_profile: str = "study"  # the profile whose committed study notebook 07 draws

    # Figures
    figure_dpi: int = 150  # [dots per inch] PNG resolution


DEFAULT = Profile()
SMOKE = replace(
    DEFAULT,
    name="smoke",
    figure_dpi=60,
    world_cells=300,
    dataset_patches=24,
    unseen_patches=6,
    shard_patches=8,
    calibration_patches=16,
    cause_patches=2,
    train_steps=24,
    patches_per_batch=4,
    feet_per_patch=4,
    warmup_steps=4,
    validation_every=8,
    validation_patches=4,
    train_minutes=5.0,
    sweep_step=1.2,
    sweep_patches=2,
    regret_patches=4,
    offline_patches=3,
    latency_repeats=3,
    platform_feet="ball,soft,flat",
    platform_planners="cnn,baseline",
    platform_seeds=1,
    platform_distance=0.2,
    platform_alpha_d_sweep="70",
    platform_sweep_seeds=1,
    study_profile="smoke",  # notebook 07 draws the smoke chain's own runs: a tiny study
    grip_cells=2,
    grip_patches=3,
    grip_frictions="0.4",  # one mu: the bench's friction axis is the default profile's
    grip_profile="smoke",  # notebook 08 draws the smoke chain's own runs as a tiny grip study
)
#: The alpha_d study (replicate.study, ``make study``): notebook 06's conditions at six alpha_d
#: values x 20 seeds, each seed its own layout, with the default profile's network: 780 walks.
STUDY = replace(
    DEFAULT,
    name="study",
    platform_seeds=20,
    platform_alpha_d_sweep="5,10,20,70,140",
    platform_sweep_seeds=20,
    platform_network="default",
)
#: The grip study (issue 41, ``make grip``, notebook 08): notebook 06's conditions at alpha_d 35
#: on platform v3 at mu in {0.3, 0.4, 0.8} x 20 seeds (540 walks) plus a flat-ground baseline
#: control per mu and foot (5 seeds, 45 walks), with the default profile's network; and the
#: J_e-grip table at its full sample (replicate.contact.grip_table's GRIP_SAMPLE).
GRIP = replace(
    DEFAULT,
    name="grip",
    platform_seeds=20,
    platform_alpha_d_sweep="",
    platform_friction_sweep="0.3,0.4",
    platform_ground_seeds=5,
    platform_network="default",
    grip_cells=300,
    grip_patches=150,
)
PAPER = replace(
    DEFAULT,
    name="paper",
    figure_dpi=200,
    dataset_patches=20_000,
    unseen_patches=2_000,
    shard_patches=500,
    calibration_patches=1_000,
    dataset_workers=16,
    train_steps=9_100_000,  # 400 epochs of 182,000 training rows at 8 rows a step
    distance_loss=0.0,  # eq. 11 alone
    patches_per_batch=8,
    feet_per_patch=1,  # Table II's batch of 8 rows, one foot each
    learning_rate=5e-4,
    lr_schedule="constant",
    warmup_steps=0,
    validation_every=22_750,  # one epoch
    validation_patches=3_000,  # the whole validation split
    early_stopping_patience=30,
    train_minutes=0.0,
    dropout=0.3,
    channels_last=False,
    train_bf16=False,
)

PROFILES: dict[str, Profile] = {p.name: p for p in (SMOKE, DEFAULT, PAPER, STUDY, GRIP)}


def profile_fields() -> tuple[str, ...]:
    """Names of the :class:`Profile` fields (the parameters the pipeline can inject)."""
    return tuple(f.name for f in fields(Profile))


def get_profile(name: str, /, **overrides: Any) -> Profile:
    """The profile ``name`` with ``overrides`` applied; ``None`` values are ignored.

    Raises ``ValueError`` for an unknown profile name or an unknown or mistyped field.
    """
    try:
        profile = PROFILES[name]
    except KeyError:
        raise ValueError(f"unknown profile {name!r}; choose one of {sorted(PROFILES)}") from None
    overrides = {k: v for k, v in overrides.items() if v is not None}
    known = {f.name: f for f in fields(Profile)}
    unknown = sorted(set(overrides) - set(known))
    if unknown:
        raise ValueError(f"unknown profile field(s) {unknown}; known: {sorted(known)}")
    if "name" in overrides:
        raise ValueError("the profile name cannot be overridden; pick another profile")
    for key, value in overrides.items():
        expected = type(getattr(profile, key))
        ok = isinstance(value, expected) or (expected is float and isinstance(value, int))
        if not ok or isinstance(value, bool) != (expected is bool):
            raise ValueError(f"profile field {key!r} expects {expected.__name__}, got {value!r}")
        if expected is float:
            overrides[key] = float(value)
    return replace(profile, **overrides)


def as_dict(profile: Profile) -> dict[str, Any]:
    """The profile as a plain dict (for metadata and papermill parameters)."""
    return asdict(profile)
