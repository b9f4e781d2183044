"""Dataset shards on disk: atomic writes, SHA-256 checks, memory-mapped loading.

A shard is a folder ``<out>/shards/<name>/`` of ``.npy`` arrays (:data:`ARRAYS`) and a
``sha256.json`` of their hashes. It is written into a temporary folder and renamed into place, so
it exists whole or not at all. :class:`Dataset` opens a synthesized dataset (its
``metadata.json`` and shards) as memory maps: nothing is copied into RAM.
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from collections.abc import Iterator, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from replicate.labels import LEVELS, LabelSpec, infeasible_share
from replicate.storage import read_json

__all__ = [
    "ARRAYS",
    "DTYPES",
    "SPLITS",
    "CorruptShard",
    "Dataset",
    "ShardArrays",
    "digest_on_disk",
    "rebuild_command",
    "recorded_digest",
    "verify_shard",
    "write_shard",
]

ARRAYS = ("inputs", "feet", "labels", "patch_id", "split")
DTYPES = {"inputs": "float16", "feet": "float32", "labels": "uint8", "patch_id": "int32"}
SPLITS = ("train", "val", "test", "unseen")


class CorruptShard(RuntimeError):
    """A shard's files do not match their recorded SHA-256."""


def _sha256(path: Path) -> str:
    digest = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _shard_digest(files: dict[str, str]) -> str:
    return hashlib.sha256("".join(files[k] for k in sorted(files)).encode()).hexdigest()


def write_shard(folder: Path, name: str, arrays: dict[str, np.ndarray]) -> str:
    """Write a shard into a temporary folder, then rename it into place; returns its SHA-256."""
    final = folder / name
    tmp = folder / f".{name}.tmp-{os.getpid()}"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    files = {}
    for key in ARRAYS:
        path = tmp / f"{key}.npy"
        with open(path, "wb") as fh:
            np.save(fh, arrays[key], allow_pickle=False)
            fh.flush()
            os.fsync(fh.fileno())
        files[key] = _sha256(path)
    digest = _shard_digest(files)
    (tmp / "sha256.json").write_text(json.dumps({"files": files, "shard": digest}, indent=1))
    if final.exists():  # a rebuild replaces the old copy
        shutil.rmtree(final)
    os.replace(tmp, final)
    return digest


def recorded_digest(folder: Path, profile: str | None = None) -> str:
    """The SHA-256 a shard recorded when it was written (its ``sha256.json``); a missing or
    unreadable record raises :class:`CorruptShard` naming the shard (and, given the profile, the
    command that rebuilds it)."""
    path = Path(folder) / "sha256.json"
    try:
        digest = json.loads(path.read_text())["shard"]
        if not isinstance(digest, str) or len(digest) != 64:
            raise ValueError(f"not a SHA-256: {digest!r}")
        return digest
    except (OSError, ValueError, KeyError, TypeError) as err:
        raise CorruptShard(
            f"shard {Path(folder).name}: its checksum record {path} is missing or invalid "
            f"({type(err).__name__}: {err}){_rebuild_hint(profile, Path(folder).name)}"
        ) from None


def _rebuild_hint(profile: str | None, name: str) -> str:
    return f"; rebuild it with: {rebuild_command(profile, name)}" if profile else ""


def digest_on_disk(folder: Path) -> str:
    """SHA-256 of a shard's files as they are now."""
    return _shard_digest({key: _sha256(folder / f"{key}.npy") for key in ARRAYS})


def rebuild_command(profile: str, name: str) -> str:
    return f"python -m replicate.dataset --profile {profile} --rebuild {name}"


def verify_shard(out_dir: Path, name: str, recorded: str, profile: str) -> None:
    """Raise :class:`CorruptShard` naming shard ``name`` if its files do not match ``recorded``."""
    folder = out_dir / "shards" / name
    try:
        actual = digest_on_disk(folder)
    except FileNotFoundError as err:
        actual = f"missing file {Path(err.filename).name}"
    if actual == recorded:
        return
    try:
        own = recorded_digest(folder)
    except CorruptShard:
        own = None
    if own == actual:  # the shard is whole; the record it was compared with is not
        raise CorruptShard(
            f"{out_dir / 'metadata.json'} records SHA-256 {recorded[:12]}... for shard {name}, but "
            f"the shard's files match their own sha256.json ({actual[:12]}...): metadata.json is "
            f"damaged, not the shard; rewrite it with: "
            f"python -m replicate.dataset --profile {profile}"
        )
    raise CorruptShard(
        f"shard {name} in {out_dir} does not match its SHA-256 (recorded {recorded[:12]}..., "
        f"found {actual[:24]}...); rebuild it with: {rebuild_command(profile, name)}"
    )


class ShardArrays:
    """Memory-mapped arrays of an ordered list of shards, addressed by global row."""

    def __init__(
        self, out_dir: str | Path, names: Sequence[str], profile: str | None = None
    ) -> None:
        self.out_dir = Path(out_dir)
        self.names = list(names)
        self.profile = profile
        self._arrays = [self._open(name) for name in self.names]
        sizes = np.array([len(a["labels"]) for a in self._arrays], dtype=np.int64)
        self._offsets = np.concatenate([[0], np.cumsum(sizes)])

    def _open(self, name: str) -> dict[str, np.ndarray]:
        """The memory maps of one shard; :class:`CorruptShard` naming it if a file is missing,
        truncated, of the wrong dtype or of a length that disagrees with the others."""
        folder = self.out_dir / "shards" / name
        arrays = {}
        for key in ARRAYS:
            path = folder / f"{key}.npy"
            try:
                arrays[key] = np.load(path, mmap_mode="r", allow_pickle=False)
            except (OSError, ValueError, EOFError) as err:
                raise CorruptShard(
                    f"shard {name}: {path.name} cannot be read ({type(err).__name__}: {err})"
                    f"{_rebuild_hint(self.profile, name)}"
                ) from None
        lengths = {key: len(a) for key, a in arrays.items()}
        dtypes_ok = all(arrays[key].dtype == np.dtype(d) for key, d in DTYPES.items())
        if len(set(lengths.values())) != 1 or not dtypes_ok:
            found = {k: f"{len(a)} x {a.dtype}" for k, a in arrays.items()}
            raise CorruptShard(
                f"shard {name}: its arrays disagree in length or dtype ({found})"
                f"{_rebuild_hint(self.profile, name)}"
            )
        return arrays

    def check_inputs(self, split: str | None = None) -> tuple[float, float]:
        """Raise :class:`CorruptShard` naming the first shard with a non-finite height or foot;
        returns the ``(min, max)`` height [m] over the rows of ``split`` (all rows: None)."""
        lo, hi = np.inf, -np.inf
        for k, (name, a) in enumerate(zip(self.names, self._arrays, strict=True)):
            inputs = np.asarray(a["inputs"])
            bad = ~np.isfinite(inputs).all(axis=(1, 2)) | ~np.isfinite(np.asarray(a["feet"])).all(1)
            if bad.any():
                raise CorruptShard(
                    f"shard {name}: {int(bad.sum())} rows hold non-finite heights or feet (first: "
                    f"row {int(np.argmax(bad))}){_rebuild_hint(self.profile, name)}"
                )
            keep = self._select(k, split, None)
            if keep.any():
                lo = min(lo, float(inputs[keep].min()))
                hi = max(hi, float(inputs[keep].max()))
        return lo, hi

    def __len__(self) -> int:
        return int(self._offsets[-1])

    def locate(self, i: int) -> tuple[int, int]:
        """``(shard, row in shard)`` of global row ``i``."""
        if not 0 <= i < len(self):
            raise IndexError(f"row {i} out of range for {len(self)} rows")
        shard = int(np.searchsorted(self._offsets, i, side="right") - 1)
        return shard, i - int(self._offsets[shard])

    def __getitem__(self, i: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(input (40, 40) float16, foot (2,) float32, label (40, 40) uint8)`` of row ``i``."""
        shard, row = self.locate(int(i))
        a = self._arrays[shard]
        return a["inputs"][row], a["feet"][row], a["labels"][row]

    def gather(self, rows: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``(inputs, feet, labels)`` of global ``rows`` (any order), read from the memory maps."""
        rows = np.asarray(rows, dtype=np.int64)
        if rows.size and (rows.min() < 0 or rows.max() >= len(self)):
            raise IndexError(f"rows out of range for {len(self)} rows")
        shard = np.searchsorted(self._offsets, rows, side="right") - 1
        cells = self._arrays[0]["labels"].shape[1:] if self._arrays else (0, 0)
        inputs = np.empty((len(rows), *cells), dtype=np.float16)
        feet = np.empty((len(rows), 2), dtype=np.float32)
        labels = np.empty((len(rows), *cells), dtype=np.uint8)
        for k in np.unique(shard):
            sel = np.flatnonzero(shard == k)
            local = rows[sel] - self._offsets[k]
            a = self._arrays[k]
            inputs[sel], feet[sel], labels[sel] = (
                a["inputs"][local],
                a["feet"][local],
                a["labels"][local],
            )
        return inputs, feet, labels

    def column(self, key: str) -> Iterator[np.ndarray]:
        """The memory-mapped array ``key`` of each shard, in order."""
        return (a[key] for a in self._arrays)

    def rows(self, split: str) -> np.ndarray:
        """Global row indices of ``split`` (``train``, ``val``, ``test`` or ``unseen``)."""
        code = SPLITS.index(split)
        parts = [
            np.flatnonzero(np.asarray(s) == code) + off
            for s, off in zip(self.column("split"), self._offsets[:-1], strict=True)
        ]
        return np.concatenate(parts) if parts else np.zeros(0, dtype=np.int64)

    def _select(
        self, shard: int, split: str | None, foot: tuple[float, float] | None
    ) -> np.ndarray:
        a = self._arrays[shard]
        keep = np.ones(len(a["labels"]), dtype=bool)
        if split is not None:
            keep &= np.asarray(a["split"]) == SPLITS.index(split)
        if foot is not None:
            keep &= np.all(np.isclose(np.asarray(a["feet"]), foot, atol=1e-6), axis=1)
        return keep

    def label_histogram(
        self, split: str | None = None, foot: tuple[float, float] | None = None
    ) -> np.ndarray:
        """Counts of each of the 256 label levels, ``(256,)`` int64, over the rows of a split
        and/or a foot ``(C_p, C_r)`` (all rows by default)."""
        counts = np.zeros(LEVELS, dtype=np.int64)
        for k, a in enumerate(self._arrays):
            keep = self._select(k, split, foot)
            counts += np.bincount(np.asarray(a["labels"][keep]).ravel(), minlength=LEVELS)
        return counts

    def infeasible_fraction(
        self, split: str | None = None, foot: tuple[float, float] | None = None
    ) -> float:
        return infeasible_share(self.label_histogram(split, foot))

    def patches(
        self, split: str, count: int, feet: dict[str, tuple[float, float]]
    ) -> tuple[np.ndarray, dict[str, np.ndarray]]:
        """The first ``count`` patches of ``split`` that carry every foot of ``feet``.

        Returns the inputs ``(n, 40, 40)`` and, per foot name, its labels ``(n, 40, 40)``.
        """
        inputs, labels = [], {name: [] for name in feet}
        for k, a in enumerate(self._arrays):
            rows = {name: np.flatnonzero(self._select(k, split, f)) for name, f in feet.items()}
            ids = [np.asarray(a["patch_id"])[r] for r in rows.values()]
            common = ids[0]
            for other in ids[1:]:
                common = np.intersect1d(common, other)
            for pid in common[: count - len(inputs)]:
                for name, r in rows.items():
                    row = r[np.asarray(a["patch_id"])[r] == pid][0]
                    labels[name].append(np.asarray(a["labels"][row]))
                inputs.append(np.asarray(a["inputs"][row]))
            if len(inputs) >= count:
                break
        return np.stack(inputs), {name: np.stack(v) for name, v in labels.items()}


class Dataset(ShardArrays):
    """A synthesized dataset (``metadata.json`` + shards), memory-mapped.

    ``verify=True`` checks every shard against the SHA-256 in the metadata and raises
    :class:`CorruptShard` naming the first that differs.
    """

    def __init__(self, out_dir: str | Path, verify: bool = False) -> None:
        out_dir = Path(out_dir)
        self.metadata: dict[str, Any] = read_json(out_dir / "metadata.json")
        digests = self.metadata["shards"]
        names = sorted(digests)
        profile = self.metadata["config"]["profile"]
        for name in names:
            folder = out_dir / "shards" / name
            if not folder.is_dir():
                raise FileNotFoundError(
                    f"shard {name} of {out_dir} is missing; rebuild it with: "
                    f"{rebuild_command(profile, name)}"
                )
            if verify:
                verify_shard(out_dir, name, digests[name], profile)
        super().__init__(out_dir, names, profile)

    @property
    def label_spec(self) -> LabelSpec:
        """What the labels quantise (eq. 9's spec, :mod:`replicate.labels`)."""
        return LabelSpec.from_dict(self.metadata["label_spec"])
