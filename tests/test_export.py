"""The exported network (``best.onnx``, issues #17, #29): its file and metadata, the ONNX Runtime
planner, which is the CNN planner's default (``CnnPlanner.from_checkpoint``), and its fallback,
the frozen TorchScript graph; the eager network is the reference for the outputs."""

from __future__ import annotations

import copy
import sys

import numpy as np
import pytest
import torch

from replicate.evaluate import nominal_cell
from replicate.export import (
    METADATA_KEYS,
    OUTPUT_TOLERANCE,
    _metadata_bytes,
    export_onnx,
    is_current,
    read_metadata,
)
from replicate.foot import BALL, SOFT
from replicate.model import FootholdNet, optimise_for_inference
from replicate.planner import CnnPlanner, OnnxPlanner
from replicate.rebalance import merge_levels
from replicate.terrain import example_patch


def _maps() -> np.ndarray:
    rng = np.random.default_rng(0)
    maps = np.stack([example_patch(rng, hip_height=h) for h in (0.44, 0.5, 0.56, 0.5)])
    maps = maps.astype(np.float64)
    maps[0, 3:6, 3:9] = np.nan
    maps[3, :4] = -2.0  # below the trained range
    return maps


def _planner() -> CnnPlanner:
    torch.manual_seed(0)
    eager = FootholdNet().eval()
    table = merge_levels(np.ones(256), 17)
    return CnnPlanner(eager, table, eager=eager, height_range=(-0.75, -0.25))


def test_metadata_round_trips_through_the_protobuf_fields():
    entries = {"format": '"replicate.FootholdNet.onnx/1"', "class_table": '{"a": [1, 2]}'}
    blob = _metadata_bytes(entries | {"other_tool": "not json"})
    # A ModelProto with only an ir_version (field 1, varint) and the appended fields; our keys
    # are JSON, another tool's are kept as they are.
    path = _tmp_file(b"\x08\x08" + blob)
    assert read_metadata(path) == {
        "format": "replicate.FootholdNet.onnx/1",
        "class_table": {"a": [1, 2]},
        "other_tool": "not json",
    }
    with pytest.raises(ValueError, match="not a"):
        read_metadata(_tmp_file(b"\x08\x08"))


def _tmp_file(data: bytes):
    import tempfile
    from pathlib import Path

    handle = tempfile.NamedTemporaryFile(suffix=".onnx", delete=False)
    handle.write(data)
    handle.close()
    return Path(handle.name)


def test_export_carries_what_a_planner_needs_and_plans_as_the_eager_network(tmp_path):
    cnn = _planner()
    maps = _maps()
    reference = cnn.cost_maps(maps, [SOFT, BALL, SOFT, BALL])  # PyTorch, eager: the reference
    frozen = CnnPlanner(optimise_for_inference(cnn.eager), cnn.table, height_range=cnn.height_range)
    fast = frozen.cost_maps(maps, [SOFT, BALL, SOFT, BALL])
    np.testing.assert_allclose(fast, reference, atol=1e-3)
    path = export_onnx(cnn, tmp_path / "best.onnx")
    assert not cnn.eager.training  # the export leaves the network in eval mode
    meta = read_metadata(path)
    assert set(meta) == set(METADATA_KEYS)
    assert meta["class_table"] == cnn.table.as_dict()
    assert meta["height_range"] == [-0.75, -0.25]
    assert meta["normalisation"]["height_offset"] == cnn.eager.config.height_offset
    assert meta["patch_cells"] == 40 and meta["smoothing"] == cnn.smoothing
    assert meta["alpha_d"] == cnn.alpha_d and meta["resolution"] == cnn.resolution
    assert meta["cost_rule"] == cnn.cost_rule == "feasible_expectation"
    np.testing.assert_array_equal(cnn.cost_maps(maps, [SOFT, BALL, SOFT, BALL]), reference)
    planner = OnnxPlanner(path)
    assert planner.height_range == cnn.height_range
    assert planner.table.as_dict() == cnn.table.as_dict()
    ours = planner.cost_maps(maps, [SOFT, BALL, SOFT, BALL])
    np.testing.assert_array_equal(np.isinf(ours), np.isinf(reference))
    # probabilities within 1e-5 of eager; on the 0-255 level scale within 255 x 1e-5
    x = np.ascontiguousarray(np.nan_to_num(maps, nan=-0.5), dtype=np.float32)[:, None]
    x = np.clip(x, -0.75, -0.25)
    f = np.array([[SOFT.cp, SOFT.cr]] * 4, dtype=np.float32)
    np.testing.assert_allclose(planner.probabilities(x, f), cnn.probabilities(x, f), atol=1e-5)
    np.testing.assert_allclose(ours, reference, rtol=0, atol=255 * 1e-5)
    nominal = nominal_cell((40, 40))
    for h, leg in zip(maps, ("LF", "RF", "LH", "RH"), strict=True):
        assert planner.plan(h, nominal, SOFT, leg).index == cnn.plan(h, nominal, SOFT, leg).index
    # The old rule, chosen at the export, is the file's: both paths agree on it too.
    old = CnnPlanner(
        cnn.eager, cnn.table, height_range=cnn.height_range, cost_rule="expected_level"
    )
    old_file = OnnxPlanner(export_onnx(old, tmp_path / "old.onnx"))
    assert old_file.cost_rule == "expected_level"
    np.testing.assert_allclose(
        old_file.cost_maps(maps, [SOFT] * 4), old.cost_maps(maps, [SOFT] * 4), atol=255 * 1e-5
    )


def _checkpoint(path, cnn: CnnPlanner):
    from replicate.checkpoint import CHECKPOINT_FORMAT, save_checkpoint

    return save_checkpoint(
        path,
        {
            "format": CHECKPOINT_FORMAT,
            "model_config": cnn.eager.config_dict(),
            "model_state": cnn.eager.state_dict(),
            "class_table": cnn.table.as_dict(),
            "height_range": [-0.75, -0.25],
        },
    )


def test_export_from_a_checkpoint_lands_beside_it(tmp_path, monkeypatch):
    best = _checkpoint(tmp_path / "best.pt", _planner())
    path = export_onnx(best)
    assert path == tmp_path / "best.onnx" and path.stat().st_size > 1_000_000
    assert read_metadata(path)["height_range"] == [-0.75, -0.25]
    assert sorted(p.name for p in tmp_path.iterdir()) == ["best.onnx", "best.pt"]  # no tmp left
    # Without the onnx package (a regular dependency), a clear error.
    monkeypatch.setattr("replicate.export.onnx_available", lambda: False)
    with pytest.raises(ImportError, match=r"requirements\.lock"):
        export_onnx(best)


def _random_inputs(n: int = 6) -> tuple[np.ndarray, np.ndarray]:
    """Random maps (example patches at random hip heights, noise, missing cells) and feet."""
    rng = np.random.default_rng(7)
    maps = np.stack([example_patch(rng, hip_height=rng.uniform(0.4, 0.6)) for _ in range(n)])
    maps = maps + rng.normal(0.0, 0.01, maps.shape)
    maps[rng.random(maps.shape) < 0.03] = np.nan
    return maps, rng.uniform(-2.4, 2.4, (n, 2)).astype(np.float32)


def test_the_default_cnn_planner_is_onnx_runtime_within_1e5_of_the_eager_network(tmp_path):
    best = _checkpoint(tmp_path / "best.pt", _planner())
    planner = CnnPlanner.from_checkpoint(best)  # the default: best.onnx exported beside best.pt
    assert isinstance(planner, OnnxPlanner) and planner.backend == "onnxruntime"
    from replicate.sim.walk import make_planner

    assert isinstance(make_planner("cnn", best), OnnxPlanner)  # the walk's, too
    assert planner.path == tmp_path / "best.onnx" and is_current(planner.path, planner)
    eager = CnnPlanner.from_checkpoint(best, backend="eager")
    assert eager.backend == "eager" and not isinstance(eager.model, torch.jit.ScriptModule)
    assert planner.height_range == eager.height_range == (-0.75, -0.25)
    maps, feet = _random_inputs()
    x = np.ascontiguousarray(np.clip(np.nan_to_num(maps, nan=-0.5), -0.75, -0.25), np.float32)
    p, reference = planner.probabilities(x[:, None], feet), eager.probabilities(x[:, None], feet)
    assert np.abs(p - reference).max() <= OUTPUT_TOLERANCE == 1e-5
    copied = copy.deepcopy(planner)  # a walk's config deep-copies a planner object
    assert copied.session is not planner.session and copied.eager is not None
    np.testing.assert_array_equal(copied.probabilities(x[:, None], feet), p)
    from replicate.foot import FootShape

    shapes = [FootShape(float(cp), float(cr)) for cp, cr in feet]
    ours, theirs = planner.cost_maps(maps, shapes), eager.cost_maps(maps, shapes)
    np.testing.assert_array_equal(np.isinf(ours), np.isinf(theirs))
    np.testing.assert_allclose(ours, theirs, rtol=0, atol=1e-3)  # class index, 17 classes
    nominal = nominal_cell((40, 40))
    for h, leg in zip(maps, ("LF", "RF", "LH", "RH"), strict=False):
        assert planner.plan(h, nominal, SOFT, leg).index == eager.plan(h, nominal, SOFT, leg).index
    # Reused while current; exported again once the weights change (a stale file).
    stamp = planner.path.stat().st_mtime_ns
    assert CnnPlanner.from_checkpoint(best).path.stat().st_mtime_ns == stamp
    retrained = _planner()
    with torch.no_grad():
        next(retrained.eager.head.parameters()).add_(0.1)
    _checkpoint(best, retrained)
    assert not is_current(planner.path, CnnPlanner.from_checkpoint(best, backend="eager"))
    again = CnnPlanner.from_checkpoint(best, threads=1, alpha_d=10.0)
    assert isinstance(again, OnnxPlanner) and again.alpha_d == 10.0
    assert is_current(again.path, again)
    # The other backends, by name; an unknown one, or a contradiction, is refused.
    frozen = CnnPlanner.from_checkpoint(best, backend="torchscript")
    assert frozen.backend == "torchscript" and isinstance(frozen.model, torch.jit.ScriptModule)
    with pytest.raises(ValueError, match="alpha_d"):  # the caller's error, not a fallback
        CnnPlanner.from_checkpoint(best, alpha_d=-1.0)
    with pytest.raises(ValueError, match="unknown backend"):
        CnnPlanner.from_checkpoint(best, backend="tensorrt")
    with pytest.raises(ValueError, match="optimise=False"):
        CnnPlanner.from_checkpoint(best, optimise=False, backend="torchscript")
    assert CnnPlanner.from_checkpoint(best, optimise=False).backend == "eager"


def test_without_onnx_runtime_the_default_falls_back_to_torchscript_naming_why(
    tmp_path, monkeypatch
):
    best = _checkpoint(tmp_path / "best.pt", _planner())
    eager = CnnPlanner.from_checkpoint(best, backend="eager")
    maps, _ = _random_inputs(4)
    nominal = nominal_cell((40, 40))
    monkeypatch.setitem(sys.modules, "onnxruntime", None)  # import onnxruntime fails
    with pytest.warns(
        RuntimeWarning,
        match=r"ModuleNotFoundError: import of onnxruntime.*falling back to TorchScript",
    ):
        planner = CnnPlanner.from_checkpoint(best)
    assert planner.backend == "torchscript" and not isinstance(planner, OnnxPlanner)
    for h, leg in zip(maps, ("LF", "RF", "LH", "RH"), strict=True):
        assert planner.plan(h, nominal, SOFT, leg).index == eager.plan(h, nominal, SOFT, leg).index
    monkeypatch.undo()
    # A broken file beside the checkpoint is stale: exported again, then ONNX Runtime plans.
    (tmp_path / "best.onnx").write_bytes(b"not an onnx file")
    assert isinstance(CnnPlanner.from_checkpoint(best), OnnxPlanner)
    # A runtime whose outputs drift from eager's is not used either.
    monkeypatch.setattr(
        OnnxPlanner, "probabilities", lambda _, x, f: eager.probabilities(x, f) + 1e-3
    )
    with pytest.warns(RuntimeWarning, match=r"differ from the eager network's by 1\.0e-03"):
        assert CnnPlanner.from_checkpoint(best).backend == "torchscript"


def test_a_network_without_its_training_state_plans_the_same(tmp_path):
    """replicate.checkpoint.save_network (the study's committed network): the optimiser, the
    schedule and the generator state dropped, the weights, class table and calibration kept."""
    import torch

    from replicate.checkpoint import TRAINING_STATE, load_checkpoint, save_checkpoint, save_network

    cnn = _planner()
    best = _checkpoint(tmp_path / "best.pt", cnn)
    payload = load_checkpoint(best)
    optimiser = torch.optim.AdamW(cnn.eager.parameters())
    payload |= {"optimizer": optimiser.state_dict(), "scheduler": {"step": 3}, "rng": torch.ones(4)}
    save_checkpoint(best, payload)
    network = save_network(best, tmp_path / "network" / "best.pt")
    kept = load_checkpoint(network)
    assert not set(TRAINING_STATE) & set(kept) and kept["model_sha256"] == payload["model_sha256"]
    maps, _ = _random_inputs()
    a = CnnPlanner.from_checkpoint(best, backend="eager")
    b = CnnPlanner.from_checkpoint(network, backend="eager")
    feet = [SOFT] * len(maps)
    np.testing.assert_array_equal(a.cost_maps(maps, feet), b.cost_maps(maps, feet))
