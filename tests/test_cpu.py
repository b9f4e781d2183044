"""The code-path switch of ``make test-avx2`` (``replicate.cpu``): each library honours its
setting, checked on what the process reports, not on what was asked."""

from __future__ import annotations

import json
import os
import subprocess
import sys

import pytest

from replicate.cpu import CODE_PATHS, code_path_env, dispatch


def _dispatch_under(env: dict[str, str]) -> dict:
    clean = {k: v for k, v in os.environ.items() if k not in CODE_PATHS["avx2"]}
    out = subprocess.run(
        [sys.executable, "-m", "replicate.cpu"],
        env={**clean, **env},
        check=True,
        capture_output=True,
        text=True,
    ).stdout
    return json.loads(out)


def test_the_avx2_switch_leaves_no_avx512_code_path():
    report = _dispatch_under(code_path_env("avx2"))
    assert report["avx512"] is False, report
    assert report["aten_capability"] in {"AVX2", "DEFAULT"}
    assert set(report["openblas_core"].values()) <= {"Haswell"}, report
    assert report["settings"] == code_path_env("avx2")


def test_every_setting_changes_the_dispatch_on_this_cpu():
    """The lower level (SSE4) is below both CPUs of the machine kind, so on either one each
    library must report a different path under it than without it: the switch is read."""
    plain, low = _dispatch_under({}), _dispatch_under(code_path_env("sse4"))
    assert plain["numpy_dispatch"] and low["numpy_dispatch"] == []
    assert set(low["openblas_core"].values()) == {"Nehalem"} != set(plain["openblas_core"].values())
    assert low["aten_capability"] == "DEFAULT" != plain["aten_capability"]


def test_this_run_takes_the_code_paths_it_was_asked_for():
    """Under ``make test-avx2`` (REPLICATE_CODE_PATHS=avx2) the suite itself runs without
    AVX-512; otherwise it runs the CPU's own paths (AVX-512 exactly where NumPy finds it)."""
    report = dispatch()
    if os.environ.get("REPLICATE_CODE_PATHS") == "avx2":
        assert report["avx512"] is False, report
    else:
        import numpy._core._multiarray_umath as umath

        assert report["avx512"] == bool(umath.__cpu_features__.get("X86_V4")), report


def test_an_unknown_level_is_named():
    with pytest.raises(ValueError, match="unknown code-path level 'avx512'"):
        code_path_env("avx512")


def _worker_report() -> tuple[dict, int]:
    import torch

    return dispatch(), torch.get_num_threads()


def test_simulation_workers_take_the_avx2_code_paths_and_one_thread_on_any_cpu():
    """Walks and grip benchings run in spawned workers started under
    ``simulation_processes()`` (and Ray tasks with the same variables): whatever the parent's
    CPU and settings, a worker takes no AVX-512 path and one thread, so a study walked across
    machines is one code path (docs/reliability.md, "Two CPUs")."""
    import multiprocessing as mp
    from concurrent.futures import ProcessPoolExecutor

    from replicate.environ import SIMULATION_ENVIRON, simulation_processes

    assert set(code_path_env("avx2").items()) <= set(SIMULATION_ENVIRON.items())
    before = {k: os.environ.get(k) for k in SIMULATION_ENVIRON}
    with simulation_processes(), ProcessPoolExecutor(1, mp_context=mp.get_context("spawn")) as pool:
        report, threads = pool.submit(_worker_report).result(timeout=120)
    assert report["avx512"] is False, report
    assert report["aten_capability"] in {"AVX2", "DEFAULT"}, report
    assert set(report["openblas_core"].values()) <= {"Haswell"}, report
    assert threads == 1
    assert {k: os.environ.get(k) for k in SIMULATION_ENVIRON} == before  # the parent's, restored
