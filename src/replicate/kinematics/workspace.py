"""The workspace margin K_M of eq. 4: signed distance from a foot position to the border of the
leg's reachable set.

The paper fits Gaussian mixtures to the constrained regions; we compute the distance itself:

1. sample the joint space of the reference leg (LF) on a grid inside its limits, so finely that
   neighbouring samples land less than 0.7 voxel apart (the step of each joint is set by its
   largest lever arm), and compute the FOOT positions with the vectorised chain (tested equal to
   Pinocchio's FK);
2. mark the voxels (``voxel`` = 1 cm) of the hip frame that hold a sample, close 1-voxel gaps and
   fill enclosed holes;
3. take a signed Euclidean distance transform (scipy.ndimage): positive inside, negative
   outside, zero on the border (half a voxel between the last inside and the first outside
   centre);
4. look it up with trilinear interpolation (``scipy.ndimage.map_coordinates``, order 1); beyond
   the grid the margin keeps decreasing with the distance to the grid.

Other legs use the LF grid on mirrored positions (ANYmal C is mirror-symmetric; a test checks the
FK symmetry to 1e-12). The grid is cached under ``data/cache/`` keyed by a hash of the URDF, the
limits and these parameters; a damaged cache file is rebuilt with a warning (``workspace_grid``).
"""

from __future__ import annotations

import functools
import hashlib
import io
import json
import warnings
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from scipy import ndimage

from replicate.kinematics.model import LegKinematics, anymal_c_urdf, check_points, leg_kinematics
from replicate.paths import cache_dir
from replicate.storage import atomic_write_bytes

__all__ = [
    "PADDING",
    "VOXEL",
    "WORKSPACE_VERSION",
    "WorkspaceGrid",
    "build_workspace",
    "margin_slice",
    "workspace_grid",
    "workspace_margin",
]

#: Bump when the construction changes, so stale caches are never reused.
WORKSPACE_VERSION = 1
VOXEL = 0.01  # [m] voxel size of the reachable-set grid
PADDING = 0.05  # [m] free margin around the sampled set inside the grid


@dataclass(frozen=True)
class WorkspaceGrid:
    """Signed distance field of the LF leg's reachable set in its hip frame.

    Attributes
    ----------
    sdf : ndarray, shape (nx, ny, nz), float32
        Signed distance [m] at voxel centres, positive inside.
    origin : ndarray, shape (3,)
        Hip-frame position of voxel ``(0, 0, 0)``'s centre [m].
    voxel : float
        Voxel size [m].
    """

    sdf: np.ndarray
    origin: np.ndarray
    voxel: float

    def margin(self, p_hip: np.ndarray) -> np.ndarray:
        """Trilinear lookup of the signed distance at hip-frame positions ``(N, 3)``."""
        idx = (p_hip - self.origin) / self.voxel  # (N, 3) fractional voxel indices
        upper = np.array(self.sdf.shape) - 1
        clamped = np.clip(idx, 0, upper)
        value = ndimage.map_coordinates(self.sdf, clamped.T, order=1, mode="nearest")
        if np.array_equal(idx, clamped):  # all within the grid (the usual case)
            return value.astype(np.float64)
        outside = np.linalg.norm((idx - clamped) * self.voxel, axis=1)
        return value - outside


def _sample_reachable(kin: LegKinematics, voxel: float) -> np.ndarray:
    """FOOT positions in the hip frame over a joint grid inside the limits, ``(M, 3)``."""
    lower, upper = kin.lower_limits, kin.upper_limits
    # Lever arms bound how far a joint step moves the foot: HAA <= |hip -> foot|,
    # HFE <= |HFE -> foot|, KFE <= |KFE -> foot|.
    haa_hfe, hfe_kfe, kfe_foot = (np.linalg.norm(v) for v in kin.link_offsets)
    lever = np.array([haa_hfe + hfe_kfe + kfe_foot, hfe_kfe + kfe_foot, kfe_foot])
    steps = 0.7 * voxel / lever
    counts = np.ceil((upper - lower) / steps).astype(int) + 1
    q2, q3 = np.meshgrid(
        np.linspace(lower[1], upper[1], counts[1]),
        np.linspace(lower[2], upper[2], counts[2]),
        indexing="ij",
    )
    planar = np.stack([np.zeros(q2.size), q2.ravel(), q3.ravel()], axis=1)
    # HAA is a roll about the hip's x axis: rotate the zero-HAA positions instead of redoing FK.
    p0 = kin.forward(planar) - kin.hip  # (K, 3)
    s1 = kin.axis_signs[0]
    q1 = np.linspace(lower[0], upper[0], counts[0])
    c, s = np.cos(s1 * q1)[:, None], np.sin(s1 * q1)[:, None]
    x = np.broadcast_to(p0[:, 0], (len(q1), len(p0)))
    y = c * p0[:, 1] - s * p0[:, 2]
    z = s * p0[:, 1] + c * p0[:, 2]
    return np.stack([x.ravel(), y.ravel(), z.ravel()], axis=1)


def build_workspace(voxel: float = VOXEL) -> WorkspaceGrid:
    """Build the LF leg's signed distance field (seconds)."""
    kin = leg_kinematics("LF")
    points = _sample_reachable(kin, voxel)
    low = points.min(axis=0) - PADDING
    high = points.max(axis=0) + PADDING
    origin = np.floor(low / voxel) * voxel
    shape = np.ceil((high - origin) / voxel).astype(int) + 1
    index = np.floor((points - origin) / voxel + 0.5).astype(np.int64)
    inside = np.zeros(shape, dtype=bool)
    inside[index[:, 0], index[:, 1], index[:, 2]] = True
    inside = ndimage.binary_closing(inside, structure=np.ones((3, 3, 3)), border_value=0)
    inside = ndimage.binary_fill_holes(inside)
    d_in = ndimage.distance_transform_edt(inside)
    d_out = ndimage.distance_transform_edt(~inside)
    sdf = np.where(inside, d_in - 0.5, -(d_out - 0.5)) * voxel
    return WorkspaceGrid(sdf=sdf.astype(np.float32), origin=origin, voxel=voxel)


def _cache_key(voxel: float) -> str:
    kin = leg_kinematics("LF")
    payload = {
        "version": WORKSPACE_VERSION,
        "urdf_sha256": hashlib.sha256(anymal_c_urdf().read_bytes()).hexdigest(),
        "lower": kin.lower_limits.tolist(),
        "upper": kin.upper_limits.tolist(),
        "voxel": voxel,
        "padding": PADDING,
    }
    return hashlib.sha256(json.dumps(payload, sort_keys=True).encode()).hexdigest()[:16]


def _save(grid: WorkspaceGrid, path: Path) -> None:
    buffer = io.BytesIO()
    np.savez(buffer, sdf=grid.sdf, origin=grid.origin, voxel=np.array(grid.voxel))
    atomic_write_bytes(path, buffer.getvalue())


_KEYS = frozenset({"sdf", "origin", "voxel"})


def _load(path: Path, voxel: float) -> WorkspaceGrid:
    """Read and check a cached grid: ``ValueError`` saying what is wrong when it is not the grid
    :func:`_save` writes for ``voxel`` (the zip's CRC-32 catches altered bytes of the arrays)."""
    data = np.load(path, allow_pickle=False)
    if not isinstance(data, np.lib.npyio.NpzFile):
        raise ValueError(f"expected an .npz archive, found a {type(data).__name__}")
    with data:
        if set(data.files) != _KEYS:
            raise ValueError(f"expected the arrays {sorted(_KEYS)}, found {sorted(data.files)}")
        sdf, origin, size = data["sdf"], data["origin"], data["voxel"]
    if sdf.dtype != np.float32 or sdf.ndim != 3 or min(sdf.shape) < 2:
        raise ValueError(f"sdf must be a 3-D float32 array, got {sdf.dtype} {sdf.shape}")
    if origin.dtype != np.float64 or origin.shape != (3,) or not np.isfinite(origin).all():
        raise ValueError(f"origin must be 3 finite float64 values, got {origin.dtype} {origin}")
    if size.shape != () or not np.issubdtype(size.dtype, np.floating) or float(size) != voxel:
        raise ValueError(f"voxel must be the scalar {voxel}, got {size.dtype} {size}")
    if not np.isfinite(sdf).all():
        raise ValueError("sdf holds non-finite values")
    return WorkspaceGrid(sdf=sdf, origin=origin, voxel=float(size))


@functools.lru_cache(maxsize=2)
def workspace_grid(voxel: float = VOXEL, cache: Path | None = None) -> WorkspaceGrid:
    """The LF workspace grid, from ``data/cache/`` when present and valid, else built and cached.

    A cache file that cannot be read or is not such a grid (truncated, altered, foreign: any
    error of the zip, of NumPy's format or of its arrays' keys, shapes, dtypes) is rebuilt: one
    ``UserWarning`` naming the file, then the grid is built again and written atomically over it.
    A cache folder that cannot be written only warns (the grid is still returned).
    """
    folder = cache if cache is not None else cache_dir()
    path = folder / f"workspace_LF_{_cache_key(voxel)}.npz"
    if path.exists():
        try:
            return _load(path, voxel)
        # Any failure to read a cache means "rebuild it": zipfile.BadZipFile (truncated file,
        # bad CRC-32), OSError, EOFError, ValueError (NumPy header, our checks), KeyError,
        # pickle.UnpicklingError, zlib.error and whatever else a damaged file raises.
        except Exception as err:
            warnings.warn(
                f"rebuilding the corrupt workspace cache {path}: {type(err).__name__}: {err}",
                UserWarning,
                stacklevel=2,
            )
    grid = build_workspace(voxel)
    try:
        _save(grid, path)
    except OSError as err:
        warnings.warn(
            f"could not write the workspace cache {path}: {err}", UserWarning, stacklevel=2
        )
    return grid


def workspace_margin(p: np.ndarray, leg: str = "LF") -> np.ndarray:
    """Workspace margin K_M (eq. 4) of FOOT positions ``p (N, 3)`` in the base frame [m].

    Positive inside the leg's reachable set (the distance to its border), negative outside.
    """
    kin = leg_kinematics(leg)
    p = check_points(p)
    return workspace_grid().margin(kin.to_reference(p - kin.hip))


def margin_slice(
    leg: str = "LF",
    plane: str = "xz",
    offset: float = 0.0,
    half_width: float = 0.7,
    step: float = 0.005,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """The margin K_M on a plane of the leg's hip frame, for plotting.

    Parameters
    ----------
    plane : {"xz", "xy"}
        A vertical plane at ``y = offset`` or a horizontal one at ``z = offset`` (hip frame) [m].
    half_width, step : float
        Extent ``[-half_width, half_width]`` of both plane axes, and their step [m].

    Returns
    -------
    u, v : ndarray, shape (n, n)
        Plane coordinates (x and z, or x and y) [m].
    margin : ndarray, shape (n, n)
        K_M [m], positive inside the workspace.
    """
    if plane not in ("xz", "xy"):
        raise ValueError(f"plane must be 'xz' or 'xy', got {plane!r}")
    axis = np.arange(-half_width, half_width + step / 2, step)
    u, v = np.meshgrid(axis, axis, indexing="ij")
    fixed = np.full(u.size, offset)
    if plane == "xz":
        p_hip = np.stack([u.ravel(), fixed, v.ravel()], axis=1)
    else:
        p_hip = np.stack([u.ravel(), v.ravel(), fixed], axis=1)
    kin = leg_kinematics(leg)
    return u, v, workspace_margin(kin.hip + p_hip, leg).reshape(u.shape)
