"""The alpha_d study on Ray (replicate.study, issue 26): a local instance and a real two-node
cluster on loopback, a worker killed mid-study, resumption from the committed table, and the
same walks as the process pool's; the study's statistics against independent references."""

from __future__ import annotations

import contextlib
import gzip
import io
import ipaddress
import json
import os
import shutil
import signal
import socket
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import pandas as pd
import pytest
from scipy import stats

from replicate.profiles import get_profile
from replicate.sim.experiment import run_platform
from replicate.sim.metrics import mean_interval
from replicate.study import (
    TIMING_COLUMNS,
    TIMING_KEYS,
    collect_study,
    read_table,
    study_conditions,
    table_path,
)
from replicate.study.__main__ import parse_override
from replicate.study.analysis import detectable_difference
from replicate.study.loopback import is_loopback, ray_arguments

#: A tiny study: ball feet, the two planners that need no network, two seeds, no sweep (4 walks
#: of 0.15 m), as the CLI's overrides and as a profile.
TINY = {
    "platform_feet": "ball",
    "platform_planners": "oracle,baseline",
    "platform_seeds": 2,
    "platform_alpha_d_sweep": "",
    "platform_distance": 0.15,
}
TINY_ARGS = [a for k, v in TINY.items() for a in ("--set", f"{k}={v}")]


def tiny_profile():
    return get_profile("smoke", **TINY)


def test_a_local_ray_start_that_times_out_is_stopped_and_started_again(monkeypatch):
    """Ray gives its node a fixed 30 s to start and raises a bare Exception after it, leaving
    that node's processes running (the CI machine, loaded by the suite's other worker): connect
    stops what that start left (here a child whose command line names Ray's package, as a
    raylet's does) and starts again, START_TRIES times in all; other errors raise at once."""
    import ray

    import replicate.study as study

    monkeypatch.setattr(study, "bind_to_loopback", lambda: None)
    children, calls = [], []

    def init(**kwargs):
        calls.append(kwargs)
        children.append(
            subprocess.Popen(
                [
                    sys.executable,
                    "-c",
                    "import time; time.sleep(120)",
                    os.path.dirname(ray.__file__),
                ]
            )
        )
        if len(calls) < 2:
            raise Exception("The current node timed out during startup. This could happen ...")

    monkeypatch.setattr(ray, "init", init)
    with pytest.warns(UserWarning, match=r"did not start within Ray's 30 s.*stopped its 1 "):
        study.connect(None, 1)
    assert len(calls) == 2 and calls[0]["address"] == "local" and calls[0]["num_cpus"] == 1
    assert children[0].wait(timeout=15) is not None  # the first start's process was stopped
    assert children[1].poll() is None  # the second start's was left running
    children[1].kill()

    calls.clear()

    def always_late(**kwargs):
        calls.append(kwargs)
        raise Exception("The current node timed out during startup.")

    monkeypatch.setattr(ray, "init", always_late)
    with pytest.warns(UserWarning), pytest.raises(Exception, match="timed out during startup"):
        study.connect(None, 1)
    assert len(calls) == study.START_TRIES

    calls.clear()

    def broken(**kwargs):
        calls.append(kwargs)
        raise ValueError("bad runtime_env")

    monkeypatch.setattr(ray, "init", broken)
    with pytest.raises(ValueError, match="bad runtime_env"):
        study.connect(None, 1)
    assert len(calls) == 1


def test_a_run_another_profiles_study_walked_is_adopted_not_walked_again(tmp_path, monkeypatch):
    """collect_study takes a run whose key another profile's committed study holds (the
    ``study`` profile's alpha_d 35 arm is the ``grip`` profile's mu 0.8 arm): its row under this
    study's stem and its footholds table's bytes, committed here, in place of this study's stale
    row; a row of another key and a row without its footholds table are not taken; without
    ``record`` nothing is written."""
    from replicate.paths import figures_dir
    from replicate.sim.experiment import run_key
    from replicate.study import footholds_path

    monkeypatch.setenv("REPLICATE_ROOT", str(tmp_path))
    profile = tiny_profile()
    conditions = study_conditions(profile)
    keys = [run_key(profile, c, None)[1] for c in conditions]
    grip = figures_dir("grip")
    (grip / "study_footholds").mkdir(parents=True)
    footholds = b"step,leg,touchdown_x\n0,LF,0.31\n"
    for stem in ("walked_00", "other_key_01"):
        (grip / "study_footholds" / f"{stem}.csv.gz").write_bytes(gzip.compress(footholds, mtime=0))
    rows = [
        {"stem": "walked_00", "key": keys[0], "fell": "False", "travelled_m": 0.15},
        {"stem": "other_key_01", "key": "0" * 16, "fell": "True", "travelled_m": 0.1},
        {"stem": "no_footholds_02", "key": keys[1], "fell": "False", "travelled_m": 0.15},
    ]
    pd.DataFrame([{**row, "walk_digest": f"digest of {row['stem']}"} for row in rows]).to_csv(
        grip / "study_runs.csv", index=False
    )

    stem = conditions[0].stem
    own = figures_dir(profile.name)
    (own / "study_footholds").mkdir(parents=True)
    (own / "study_footholds" / f"{stem}.csv.gz").write_bytes(gzip.compress(footholds, mtime=0))
    older = {"stem": stem, "key": "f" * 16, "fell": "True", "travelled_m": 0.05}
    pd.DataFrame([{**older, "walk_digest": "an older walk"}]).to_csv(
        table_path(profile), index=False
    )
    looked = collect_study(profile, record=False)
    assert len(looked.todo) == len(conditions) and looked.stale == [stem]
    assert read_table(table_path(profile))["key"].tolist() == ["f" * 16]
    study = collect_study(profile)  # the stale row is replaced by the adopted walk, not kept
    assert list(study.rows) == [stem] and len(study.todo) == len(conditions) - 1
    assert not study.stale and not study.stale_rows
    assert study.rows[stem]["key"] == keys[0] and study.rows[stem]["fell"] is False
    assert (
        footholds_path(profile, stem).read_bytes()
        == (grip / "study_footholds" / "walked_00.csv.gz").read_bytes()
    )
    assert read_table(table_path(profile))["stem"].tolist() == [stem]
    again = collect_study(profile)  # now this study's own committed run
    assert list(again.rows) == [stem] and again.rows[stem]["travelled_m"] == 0.15


def test_a_study_table_is_read_from_any_path_and_a_corrupt_one_is_named(tmp_path):
    """read_table: no table reads as empty, a table reads back (a str path as well as a Path)
    with its empty cells missing, a ragged or binary file raises naming the file."""
    missing = tmp_path / "none.csv"
    assert read_table(missing).empty and read_table(str(missing)).empty
    path = tmp_path / "study_runs.csv"
    path.write_text("stem,key,fell_cause\nball_cnn_00,abc,\nball_cnn_01,def,slip\n")
    table = read_table(str(path))
    assert table["stem"].tolist() == ["ball_cnn_00", "ball_cnn_01"]
    assert table["fell_cause"].isna().tolist() == [True, False]
    for bad in (b"stem,key\na,b,c,d\ne\n", gzip.compress(b"stem,key\n" * 100), b""):
        path.write_bytes(bad)
        with pytest.raises(ValueError, match=r"study_runs.csv is not a readable study table"):
            read_table(path)


def test_every_study_task_gets_the_simulation_environment(monkeypatch):
    """A local instance and a joined cluster alike give their tasks one thread and the AVX2
    code paths (``SIMULATION_ENVIRON``), the process pools' settings: a run is the same walk on
    every node, whichever CPU it has."""
    import ray

    import replicate.study as study
    from replicate.environ import SIMULATION_ENVIRON

    monkeypatch.setattr(study, "bind_to_loopback", lambda: None)
    calls = []
    monkeypatch.setattr(ray, "init", lambda **kwargs: calls.append(kwargs))
    study.connect(None, 1)
    study.connect("10.1.2.3:6379")
    assert [c["runtime_env"]["env_vars"] for c in calls] == [SIMULATION_ENVIRON] * 2
    assert SIMULATION_ENVIRON["OMP_NUM_THREADS"] == "1"
    assert SIMULATION_ENVIRON["ATEN_CPU_CAPABILITY"] == "avx2"


def test_ray_start_is_pinned_to_loopback_without_dashboard():
    args = ray_arguments(["start", "--head", "--port", "6379"])
    assert "--node-ip-address=127.0.0.1" in args and "--include-dashboard=false" in args
    assert "--disable-usage-stats" in args
    joining = ray_arguments(["start", "--address", "127.0.0.1:6379"])
    assert "--node-ip-address=127.0.0.1" in joining and "--include-dashboard=false" not in joining
    assert ray_arguments(["stop", "--force"]) == ["stop", "--force"]
    with pytest.raises(SystemExit, match=r"127\.0\.0\.1"):
        ray_arguments(["start", "--head", "--node-ip-address=10.0.0.5"])
    assert is_loopback("127.0.0.1:6379") and is_loopback("localhost")
    assert not is_loopback("10.1.2.3:6379") and not is_loopback(None)


def test_cli_overrides_are_typed_and_named():
    assert parse_override("platform_seeds=3") == ("platform_seeds", 3)
    assert parse_override("platform_alpha_d=12.5") == ("platform_alpha_d", 12.5)
    assert parse_override("platform_terrain_per_run=false") == ("platform_terrain_per_run", False)
    for bad in ("platform_seeds", "nosuchfield=1", "platform_seeds=two"):
        with pytest.raises(Exception, match="--set"):
            parse_override(bad)


def test_mean_interval_is_scipys_t_interval():
    x = np.random.default_rng(0).normal(2.0, 1.5, 20)
    mean, low, high = mean_interval(x)
    ref = stats.t.interval(0.95, len(x) - 1, loc=x.mean(), scale=stats.sem(x))
    assert mean == pytest.approx(x.mean()) and (low, high) == pytest.approx(ref)


def test_the_detectable_difference_is_detected_four_times_in_five():
    """Independent reference: simulated arms of 20 runs whose means differ by the reported
    detectable difference are told apart by scipy's t test at 5 % about 80 % of the time."""
    rng = np.random.default_rng(1)
    sd, n = 1.7, 20
    table = pd.DataFrame(
        [
            {"foot": "ball", "planner": p, "alpha_d": a, "max_abs_roll_deg": v}
            for p, a in (("cnn", 10.0), ("cnn", 35.0), ("oracle", 35.0), ("baseline", 35.0))
            for v in rng.normal(3.0, sd, n)
        ]
    )
    rows = detectable_difference(table).set_index("alpha_d")
    assert list(rows.index) == [10.0, 35.0]  # per alpha_d: its arms and the baseline's
    row = rows.loc[35.0]
    assert row["runs_per_arm"] == n and row["pooled_sd"] == pytest.approx(sd, rel=0.2)
    delta = row["detectable_difference"]
    trials = 4000
    a = rng.normal(0.0, row["pooled_sd"], (trials, n))
    b = rng.normal(delta, row["pooled_sd"], (trials, n))
    power = float((stats.ttest_ind(a, b, axis=1).pvalue < 0.05).mean())
    assert power == pytest.approx(0.8, abs=0.03)


# --- Ray -----------------------------------------------------------------------------------


def _ray_processes() -> list[int]:
    """PIDs of this machine's Ray processes (GCS, raylets, workers, Ray's Python agents)."""
    pids = []
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            cmd = (entry / "cmdline").read_bytes().replace(b"\0", b" ").decode(errors="replace")
        except OSError:
            continue
        if cmd.startswith("ray::") or "/ray/" in cmd or "raylet" in cmd or "gcs_server" in cmd:
            pids.append(int(entry.name))
    return pids


def _listening(pids: list[int]) -> list[str]:
    """The addresses the processes ``pids`` listen on (TCP, IPv4 and IPv6), from /proc."""
    inodes = set()
    for pid in pids:
        try:
            for fd in Path(f"/proc/{pid}/fd").iterdir():
                target = os.readlink(fd)
                if target.startswith("socket:["):
                    inodes.add(target[8:-1])
        except OSError:
            continue
    found = []
    for table, v6 in (("/proc/net/tcp", False), ("/proc/net/tcp6", True)):
        for line in Path(table).read_text().splitlines()[1:]:
            fields = line.split()
            if fields[3] != "0A" or fields[9] not in inodes:  # 0A: LISTEN
                continue
            raw = bytes.fromhex(fields[1].split(":")[0])
            if v6:  # four little-endian 32-bit words
                raw = b"".join(raw[i : i + 4][::-1] for i in range(0, 16, 4))
                address = ipaddress.IPv6Address(raw)
                address = address.ipv4_mapped or address
            else:
                address = ipaddress.IPv4Address(raw[::-1])
            found.append(str(address))
    return found


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def _parent(pid: int) -> int | None:
    try:
        return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])
    except (OSError, IndexError, ValueError):
        return None


def _cluster(temp_dir: Path) -> list[int]:
    """The processes of the cluster whose session lives under ``temp_dir`` (its GCS, raylets and
    their agents name it on their command line) and their children (the workers): this test's
    own, not another Ray's on the machine."""
    named = set()
    for pid in _ray_processes():
        try:
            if str(temp_dir).encode() in Path(f"/proc/{pid}/cmdline").read_bytes():
                named.add(pid)
        except OSError:
            continue
    return sorted(named | {pid for pid in _ray_processes() if _parent(pid) in named})


def _walk_workers(temp_dir: Path) -> list[int]:
    found = []
    for pid in _cluster(temp_dir):
        try:
            if Path(f"/proc/{pid}/cmdline").read_bytes().startswith(b"ray::walk:"):
                found.append(pid)
        except OSError:
            continue
    return found


def _stop(temp_dir: Path) -> None:
    """SIGKILL this test's cluster (``ray stop`` would stop every Ray of the machine)."""
    for pid in _cluster(temp_dir):
        with contextlib.suppress(OSError):
            os.kill(pid, signal.SIGKILL)


def _study(root: Path, *args: str) -> subprocess.Popen:
    env = os.environ | {"REPLICATE_ROOT": str(root), "RAY_USAGE_STATS_ENABLED": "0"}
    return subprocess.Popen(
        [sys.executable, "-m", "replicate.study", "--profile", "smoke", *TINY_ARGS, *args],
        env=env,
        stdout=subprocess.PIPE,
        stderr=subprocess.STDOUT,
        text=True,
    )


def _loopback(*args: str) -> subprocess.CompletedProcess:
    """``python -m replicate.study.loopback`` with ``args``; a failure raises with Ray's output."""
    env = os.environ | {"RAY_USAGE_STATS_ENABLED": "0"}
    done = subprocess.run(
        [sys.executable, "-m", "replicate.study.loopback", *args],
        env=env,
        capture_output=True,
        text=True,
        timeout=180,
    )
    if done.returncode != 0:
        raise RuntimeError(
            f"loopback {' '.join(args)} exited {done.returncode}:\n{done.stdout}\n{done.stderr}"
        )
    return done


def _start_cluster(temp_dir: Path, tries: int = 3) -> int:
    """Start the head node on a free port and a second node that joins it; start both again
    (the head on another port) when either fails: the port found free can be taken before Ray
    binds it, and a node that misses Ray's fixed 30 s to register on a loaded machine fails
    (races and load, not the code under test). The last failure raises with Ray's output.
    Returns the head's port."""
    for attempt in range(tries):
        port = _free_port()
        try:
            _loopback(
                "start", "--head", "--port", str(port), "--num-cpus", "1", f"--temp-dir={temp_dir}"
            )
            _loopback("start", "--address", f"127.0.0.1:{port}", "--num-cpus", "1")
            return port
        except RuntimeError:
            _stop(temp_dir)
            if attempt == tries - 1:
                raise
            time.sleep(2.0)
    raise AssertionError("unreachable")


def _same_walk(a: Path, b: Path, stem: str) -> None:
    """Two stored runs are the same walk: the log's bytes, the footholds table but for its
    per-step timings, the summary but for its timings (TIMING_KEYS)."""
    assert (a / f"{stem}_log.csv.gz").read_bytes() == (b / f"{stem}_log.csv.gz").read_bytes()
    tables = [
        pd.read_csv(p / f"{stem}_footholds.csv").drop(columns=list(TIMING_COLUMNS)) for p in (a, b)
    ]
    assert tables[0].to_csv(index=False) == tables[1].to_csv(index=False), stem
    summaries = [json.loads((p / f"{stem}.json").read_text()) for p in (a, b)]
    assert summaries[0]["key"] == summaries[1]["key"]
    for s in summaries:
        for key in TIMING_KEYS:
            s["summary"].pop(key)
    assert summaries[0]["summary"] == summaries[1]["summary"], stem


def test_a_study_on_a_two_node_loopback_cluster_survives_a_killed_worker(tmp_path, monkeypatch):
    """Issue 26's Done-when: a local instance walks one run (nothing it starts listens beyond
    127.0.0.1); a real two-node cluster (``ray start --head`` and ``ray start --address``, both
    on 127.0.0.1) walks the rest through ``--address`` while one walk's worker is SIGKILLed; the
    study completes with every run once, resumes from the committed table alone on a new
    machine, and its walks are the process pool's (the same bytes, timings aside)."""
    root = tmp_path / "study"
    profile = tiny_profile()
    stems = [c.stem for c in study_conditions(profile)]
    assert len(stems) == 4

    # 1. A local Ray instance (no --address), one walk; every server it starts is on loopback
    # (the driver's descendants: the instance ray.init starts is its children).
    driver = _study(root, "--limit", "1", "--workers", "1", "--no-progress")
    addresses = set()
    while driver.poll() is None:
        ray = _ray_processes()
        mine = {driver.pid}
        for _ in range(3):  # the driver, its GCS and raylet, their workers and agents
            mine |= {pid for pid in ray if _parent(pid) in mine}
        addresses |= set(_listening(sorted(mine)))
        time.sleep(0.5)
    output = driver.stdout.read()
    assert driver.returncode == 0, output
    assert addresses and all(ipaddress.ip_address(a).is_loopback for a in addresses), addresses
    assert "1 of 4 walks done" in output, output

    # 2. Two nodes of one cluster on loopback; the study joins it, one walk's worker is killed.
    temp_dir = Path(tempfile.mkdtemp(prefix="ray-", dir="/tmp"))  # short: Ray's socket paths
    try:
        port = _start_cluster(temp_dir)
        cluster = _cluster(temp_dir)
        assert len([p for p in cluster if "raylet" in Path(f"/proc/{p}/cmdline").read_text()]) >= 2
        addresses = set(_listening(cluster))
        assert addresses and all(ipaddress.ip_address(a).is_loopback for a in addresses), addresses
        driver = _study(root, "--address", f"127.0.0.1:{port}", "--no-progress")
        killed = None
        deadline = time.monotonic() + 900
        while driver.poll() is None and time.monotonic() < deadline:
            if killed is None and (workers := _walk_workers(temp_dir)):
                killed = workers[0]
                os.kill(killed, signal.SIGKILL)
            time.sleep(0.2)
        output = driver.communicate(timeout=60)[0]
    finally:
        _stop(temp_dir)
        shutil.rmtree(temp_dir, ignore_errors=True)
    assert killed is not None, "no walk's worker was seen to kill"
    assert driver.returncode == 0, output
    assert "4 of 4 walks done" in output, output

    table = read_table(root / "figures" / "smoke" / "study_runs.csv")
    assert sorted(table["stem"]) == sorted(stems)  # every run once
    platform = root / "data" / "smoke" / "platform"
    assert sorted(p.stem for p in platform.glob("*.json")) == sorted(stems)
    for stem in stems:
        committed = root / "figures" / "smoke" / "study_footholds" / f"{stem}.csv.gz"
        assert (
            gzip.decompress(committed.read_bytes())
            == (platform / f"{stem}_footholds.csv").read_bytes()
        )

    # 3. A new machine with only what is committed: nothing left to walk.
    fresh = tmp_path / "fresh"
    (fresh / "figures").mkdir(parents=True)
    subprocess.run(
        ["cp", "-r", str(root / "figures" / "smoke"), str(fresh / "figures")], check=True
    )
    monkeypatch.setenv("REPLICATE_ROOT", str(fresh))
    again = collect_study(profile)
    assert not again.todo and not again.stale and len(again.rows) == 4
    assert again.table().to_csv(index=False) == table_path(profile).read_text()

    # 4. The process pool's walks of the same conditions are the same walks.
    pool = tmp_path / "pool"
    run_platform(profile, None, pool, workers=2, progress=False)
    for stem in stems:
        _same_walk(platform, pool, stem)
    rows = pd.read_csv(io.StringIO(table_path(profile).read_text()))
    assert set(rows["key"]) == {json.loads((pool / f"{s}.json").read_text())["key"] for s in stems}


def _committed(name: str):
    """A committed study of profile ``name``: the profile, its folder, what of it is current
    (:func:`collect_study`, nothing adopted or recorded) and its table, each row once with its
    footholds table; skipped when none is committed yet."""
    from replicate.paths import project_root

    profile = get_profile(name)
    folder = project_root() / "figures" / name
    if not (folder / "study_runs.csv").is_file():
        pytest.skip(f"no committed {name} study yet: `make {name}` writes it")
    study = collect_study(profile, adopt=False, record=False)
    table = read_table(folder / "study_runs.csv")
    assert table["stem"].is_unique and len(table) == len(study.rows) + len(study.stale_rows)
    footholds = sorted((folder / "study_footholds").glob("*.csv.gz"))
    assert sorted(p.name.removesuffix(".csv.gz") for p in footholds) == sorted(table["stem"])
    return profile, folder, study, table


def test_the_committed_study_is_current_or_drawn_as_stale_and_within_its_size():
    """``figures/study/``: every committed row is of this code and the committed network, or,
    while a change to the simulation or the platform has not yet been rerun (``make study``),
    every row is stale, kept, and drawn as such: the committed results say ``drawn_stale`` (the
    README's block says *stale*). Each row once, with its footholds table; the results (table
    and footholds) stay under 20 MB."""
    _, folder, study, _ = _committed("study")
    results = json.loads((folder / "results.json").read_text())["07_alpha_d_study"]["study"]
    assert results["stale"] == len(study.stale)
    # All stale: drawn as what they are; a rerun under way draws its fresh part only.
    assert bool(results.get("drawn_stale")) == (bool(study.stale) and not study.rows)
    files = [folder / "study_runs.csv", *(folder / "study_footholds").glob("*.csv.gz")]
    assert sum(p.stat().st_size for p in files) < 20_000_000


def test_the_committed_grip_study_holds_each_walk_once_within_25_mb():
    """``figures/grip/`` (issue 41, ``make grip``): each committed walk once, with its footholds
    table, of a condition of the grip profile (current, or stale rows kept until their rerun),
    and what is committed of the folder, network included, under 25 MB."""
    profile, folder, _, table = _committed("grip")
    assert set(table["stem"]) <= {c.stem for c in study_conditions(profile)}
    assert set(table["friction"]) <= {0.3, 0.4, 0.8}
    assert set(table["terrain"]) <= {"platform", "flat"}
    # best.onnx is built beside the network by the CNN planner (git-ignored, not committed)
    size = sum(p.stat().st_size for p in folder.rglob("*") if p.is_file() and p.suffix != ".onnx")
    assert size < 25_000_000


def test_a_runs_key_does_not_depend_on_where_the_robot_model_is_installed(tmp_path, monkeypatch):
    """The committed study resumes on another machine: the key holds the URDF variant's digest
    with its meshes under a placeholder root, not the install's absolute paths (which the cached
    URDF file, and so its name, holds)."""
    import shutil

    from replicate.sim import feet
    from replicate.sim.experiment import Condition, run_key

    profile = tiny_profile()
    before = run_key(profile, Condition("ball", "oracle", 0), None)[1]
    source = feet.anymal_c_urdf()
    moved = tmp_path / "a" / "b" / "c" / "d" / "e" / source.name
    moved.parent.mkdir(parents=True)
    shutil.copyfile(source, moved)
    monkeypatch.setattr(feet, "anymal_c_urdf", lambda: moved)
    assert str(tmp_path) in feet.foot_urdf("ball", cache=tmp_path / "cache").read_text()
    assert run_key(profile, Condition("ball", "oracle", 0), None)[1] == before


def test_the_alpha_d_trend_is_the_least_squares_slope_per_doubling():
    """The slope and its interval against NumPy's least squares and the textbook standard error
    of a slope, on runs drawn with a known trend."""
    import pandas as pd
    from scipy import stats

    from replicate.study.analysis import alpha_d_trend

    rng = np.random.default_rng(3)
    alpha = np.repeat([5.0, 10, 20, 35, 70, 140], 20)
    roll = 4.0 - 0.5 * np.log2(alpha) + rng.normal(0, 0.8, len(alpha))
    table = pd.DataFrame(
        {"foot": "ball", "planner": "cnn", "alpha_d": alpha, "max_abs_roll_deg": roll}
    )
    base = pd.DataFrame(
        {"foot": "ball", "planner": "baseline", "alpha_d": np.nan, "max_abs_roll_deg": [9.0]}
    )
    trend = alpha_d_trend(pd.concat([table, base]), "max_abs_roll_deg")
    assert len(trend) == 1 and trend["runs"].iloc[0] == len(alpha)
    x = np.log2(alpha)
    design = np.stack([x, np.ones_like(x)], axis=1)
    (slope, intercept), *_ = np.linalg.lstsq(design, roll, rcond=None)
    residual = roll - design @ [slope, intercept]
    se = np.sqrt(residual @ residual / (len(x) - 2) / ((x - x.mean()) ** 2).sum())
    half = stats.t.ppf(0.975, len(x) - 2) * se
    assert trend["slope"].iloc[0] == pytest.approx(slope)
    assert trend["low"].iloc[0] == pytest.approx(slope - half)
    assert trend["high"].iloc[0] == pytest.approx(slope + half)
    assert trend["low"].iloc[0] < -0.5 < trend["high"].iloc[0]
