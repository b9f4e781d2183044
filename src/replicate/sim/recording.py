"""The platform's maps as a walk's planner sees them (issue 38): every hip-centred patch of the
ray-cast elevation map (its noise, dropout and occlusion, :mod:`replicate.sim.mapping`) that a
walk hands its planner, with the nominal cell, the leg and the foot, kept for offline scoring.

:class:`RecordingPlanner` wraps any planner and records each call of ``plan``;
:func:`record_platform_maps` walks a profile's platform conditions with it (by default the
baseline planner, whose base follows the nominal gait, seeds 0 and 1 of the experiment's
layouts) and stores the maps, cached under ``data/<profile>/platform_maps/`` by the walks' keys.
The offline comparison of notebook 05 scores the CNN against the oracle on them.
"""

from __future__ import annotations

import hashlib
import multiprocessing as mp
from collections.abc import Sequence
from concurrent.futures import ProcessPoolExecutor
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from replicate.environ import exit_with_parent, simulation_processes
from replicate.paths import data_dir
from replicate.sim.experiment import Condition, run_key
from replicate.sim.walk import SIMULATION_VERSION, make_planner, run_walk
from replicate.storage import atomic_write

__all__ = ["PlatformMaps", "RecordingPlanner", "record_platform_maps", "record_walk"]

#: The walks' planners a recording may walk with (a base that follows the nominal gait, or the
#: oracle's choices).
RECORDED_PLANNERS = ("baseline", "oracle")


class RecordingPlanner:
    """A planner that records every map it plans on, then lets ``planner`` plan it."""

    def __init__(self, planner: Any) -> None:
        self.planner = planner
        self.maps: list[np.ndarray] = []
        self.nominals: list[tuple[int, int]] = []
        self.legs: list[str] = []

    def plan(self, elevation: np.ndarray, nominal: tuple[int, int], foot, leg: str = "LF"):
        self.maps.append(np.array(elevation, dtype=np.float32, copy=True))
        self.nominals.append((int(nominal[0]), int(nominal[1])))
        self.legs.append(str(leg))
        return self.planner.plan(elevation, nominal, foot, leg)

    def __getattr__(self, name: str) -> Any:  # the wrapped planner's attributes
        if name == "planner":  # not yet set (copy, unpickling): no recursion
            raise AttributeError(name)
        return getattr(self.planner, name)


@dataclass(frozen=True)
class PlatformMaps:
    """Recorded maps: ``maps (N, 40, 40)`` [m, hip-relative, NaN = missing], each leg's own
    frame; ``nominals (N, 2)``; ``legs``, ``feet`` (the walk's foot name) and ``seeds`` per map."""

    maps: np.ndarray
    nominals: np.ndarray
    legs: np.ndarray
    feet: np.ndarray
    seeds: np.ndarray

    def __len__(self) -> int:
        return len(self.maps)

    def select(self, foot: str) -> PlatformMaps:
        keep = self.feet == foot
        return PlatformMaps(*(getattr(self, f)[keep] for f in self.__dataclass_fields__))


def record_walk(config) -> dict[str, np.ndarray]:
    """Walk ``config`` (its planner, by name or object, wrapped) and return the maps its
    planner was handed."""
    planner = config.planner
    if isinstance(planner, str):
        planner = make_planner(planner, config.checkpoint, config.alpha_d)
    recorder = RecordingPlanner(planner)
    run_walk(replace(config, planner=recorder))
    n = len(recorder.maps)
    return {
        "maps": np.stack(recorder.maps) if n else np.zeros((0, 40, 40), np.float32),
        "nominals": np.array(recorder.nominals, dtype=np.int64).reshape(n, 2),
        "legs": np.array(recorder.legs, dtype="U2"),
    }


def _path(profile, conditions: Sequence[Condition], checkpoint: Path | None, planner: str) -> Path:
    keys = [run_key(profile, c, checkpoint)[1] for c in conditions]
    digest = hashlib.sha256(
        "|".join([planner, str(SIMULATION_VERSION), *keys]).encode()
    ).hexdigest()[:16]
    return data_dir(profile.name) / "platform_maps" / f"{planner}_{digest}.npz"


def record_platform_maps(
    profile,
    checkpoint: Path | None,
    seeds: Sequence[int] = (0, 1),
    feet: Sequence[str] = ("ball", "flat", "soft"),
    planner: str = "baseline",
    workers: int | None = None,
) -> PlatformMaps:
    """The maps of ``profile``'s platform walks of ``feet`` x ``seeds`` with ``planner`` (at the
    profile's alpha_d), walked once and cached (npz, written atomically); ``checkpoint``: the
    oracle's calibration, as in the experiment."""
    if planner not in RECORDED_PLANNERS:
        raise ValueError(f"record with one of {sorted(RECORDED_PLANNERS)}, not {planner!r}")
    conditions = [Condition(foot, planner, int(seed)) for seed in seeds for foot in feet]
    path = _path(profile, conditions, checkpoint, planner)
    if not path.is_file():
        configs = [run_key(profile, c, checkpoint)[0] for c in conditions]
        n = max(1, min(workers or profile.platform_workers, len(configs)))
        with (
            simulation_processes(),
            ProcessPoolExecutor(
                n, mp_context=mp.get_context("spawn"), initializer=exit_with_parent
            ) as pool,
        ):
            parts = list(pool.map(record_walk, configs))
        pairs = list(zip(parts, conditions, strict=True))
        arrays = {
            "maps": np.concatenate([p["maps"] for p in parts]),
            "nominals": np.concatenate([p["nominals"] for p in parts]),
            "legs": np.concatenate([p["legs"] for p in parts]),
            "feet": np.concatenate([np.full(len(p["legs"]), c.foot, "U4") for p, c in pairs]),
            "seeds": np.concatenate([np.full(len(p["legs"]), c.seed) for p, c in pairs]),
        }
        path.parent.mkdir(parents=True, exist_ok=True)

        def write(tmp: Path) -> None:
            with open(tmp, "wb") as handle:  # a handle: savez would append ".npz" to a name
                np.savez_compressed(handle, **arrays)

        atomic_write(path, write)
    with np.load(path) as data:
        return PlatformMaps(*(data[k] for k in ("maps", "nominals", "legs", "feet", "seeds")))
