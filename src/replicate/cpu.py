"""Which SIMD code paths NumPy, OpenBLAS and PyTorch take on this CPU, and the environment that
makes a faster CPU take a slower one's (``make test-avx2``, docs/reliability.md).

The machine kind comes with an Intel Xeon (AVX-512) or an AMD EPYC (AVX2; AVX-512 on Zen 5
hosts). NumPy dispatches its
loops at run time (``__cpu_dispatch__``), OpenBLAS picks a kernel set per core type
(``DYNAMIC_ARCH``), PyTorch's ATen picks a capability (``get_cpu_capability()``) and MKL and
oneDNN pick their own. Each honours an environment variable read when the library loads:

- NumPy: ``NPY_DISABLE_CPU_FEATURES`` (names from ``__cpu_dispatch__``);
- OpenBLAS (NumPy's and SciPy's copies): ``OPENBLAS_CORETYPE``;
- ATen: ``ATEN_CPU_CAPABILITY``; MKL: ``MKL_ENABLE_INSTRUCTIONS``; oneDNN: ``ONEDNN_MAX_CPU_ISA``.

:data:`CODE_PATHS` holds the settings per level; :func:`dispatch` reports what a process
actually runs, so a test can check that a setting took. ``python -m replicate.cpu`` prints the
report; ``python -m replicate.cpu --env avx2`` prints the settings as ``NAME=value`` words for
``env``. Limits (measured, docs/reliability.md): on the AMD EPYC, MKL reports its generic
"Intel(R) Architecture processors" path, which no setting reproduces on the Xeon; PyBullet and
Pinocchio are compiled for the baseline ISA and dispatch nothing.
"""

from __future__ import annotations

import argparse
import ctypes
import glob
import json
import os
import sys
from pathlib import Path
from typing import Any

from replicate.cli import plain_text

__all__ = [
    "AVX512_CORES",
    "CODE_PATHS",
    "code_path_env",
    "cpu_model",
    "dispatch",
    "main",
]

#: NumPy's dispatch targets above AVX2, comma-separated (NumPy 2.4 names; a name the CPU lacks
#: is ignored, so one setting serves both CPUs).
_AVX512 = "X86_V4,AVX512_ICL,AVX512_SPR"

#: The environment of each code-path level: ``"avx2"`` is the AMD EPYC's (AVX2 + FMA3, OpenBLAS
#: Haswell kernels), ``"sse4"`` a lower level that any x86-64 CPU of the machine kind can take
#: (the tests use it to show that each setting changes the dispatch, on either CPU).
CODE_PATHS: dict[str, dict[str, str]] = {
    "avx2": {
        "NPY_DISABLE_CPU_FEATURES": _AVX512,
        "OPENBLAS_CORETYPE": "Haswell",
        "ATEN_CPU_CAPABILITY": "avx2",
        "MKL_ENABLE_INSTRUCTIONS": "AVX2",
        "ONEDNN_MAX_CPU_ISA": "AVX2",
    },
    "sse4": {
        "NPY_DISABLE_CPU_FEATURES": f"X86_V3,{_AVX512}",
        "OPENBLAS_CORETYPE": "Nehalem",
        "ATEN_CPU_CAPABILITY": "default",
        "MKL_ENABLE_INSTRUCTIONS": "SSE4_2",
        "ONEDNN_MAX_CPU_ISA": "SSE41",
    },
}

#: OpenBLAS core types that use AVX-512 kernels.
AVX512_CORES = frozenset({"SkylakeX", "Cooperlake", "SapphireRapids", "Zen4"})


def code_path_env(level: str) -> dict[str, str]:
    """The environment variables of a code-path level (:data:`CODE_PATHS`)."""
    try:
        return dict(CODE_PATHS[level])
    except KeyError:
        raise ValueError(
            f"unknown code-path level {level!r}; one of {sorted(CODE_PATHS)}"
        ) from None


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo``), for timings that must say which CPU ran them."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return "unknown"


def _openblas_cores() -> dict[str, str]:
    """The core type each loaded OpenBLAS copy (NumPy's, SciPy's) runs, asked of the library."""
    import numpy
    import scipy

    cores: dict[str, str] = {}
    for package in (numpy, scipy):
        libs = Path(package.__file__).parent.parent / f"{package.__name__}.libs"
        for lib in sorted(glob.glob(str(libs / "*openblas*"))):
            handle = ctypes.CDLL(lib)
            for symbol in (
                "scipy_openblas_get_corename64_",
                "scipy_openblas_get_corename",
                "openblas_get_corename64_",
                "openblas_get_corename",
            ):
                function = getattr(handle, symbol, None)
                if function is not None:
                    function.restype = ctypes.c_char_p
                    cores[package.__name__] = function().decode()
                    break
    return cores


def dispatch() -> dict[str, Any]:
    """What this process runs: the CPU, NumPy's enabled dispatch targets, each OpenBLAS copy's
    core type, ATen's capability, the code-path variables set, and ``avx512``: whether any of
    them uses AVX-512."""
    import numpy._core._multiarray_umath as umath
    import torch

    features = umath.__cpu_features__
    numpy_targets = [t for t in umath.__cpu_dispatch__ if features.get(t)]
    cores = _openblas_cores()
    aten = torch.backends.cpu.get_cpu_capability()
    return {
        "cpu": cpu_model(),
        "numpy_dispatch": numpy_targets,
        "openblas_core": cores,
        "aten_capability": aten,
        "settings": {k: os.environ[k] for k in CODE_PATHS["avx2"] if k in os.environ},
        "avx512": (
            any(t.startswith(("X86_V4", "AVX512")) for t in numpy_targets)
            or any(core in AVX512_CORES for core in cores.values())
            or "AVX512" in aten.upper()
        ),
    }


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(
        prog="python -m replicate.cpu", description=plain_text(__doc__.split("\n\n")[0])
    )
    parser.add_argument("--env", choices=sorted(CODE_PATHS), help="print a level's settings")
    args = parser.parse_args(argv)
    if args.env:
        print(" ".join(f"{k}={v}" for k, v in code_path_env(args.env).items()))
    else:
        json.dump(dispatch(), sys.stdout, indent=1)
        print()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
