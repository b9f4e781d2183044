"""Progress reporting: plain progress lines in the kernels, forwarded live by the runner, and the
runner's end-of-run report (results table, wall times, paths)."""

from __future__ import annotations

import io
import json
import os
import re
import time

import pytest
from conftest import SMOKE_CHAIN
from test_pipeline import _notebook

from replicate.pipeline import KernelStderr, run_pipeline
from replicate.progress import PREFIX, LineWriter, PlainBar, interval, progress_bar

#: tqdm's "[elapsed<remaining" (the ETA).
ETA = re.compile(r"\[\d\d:\d\d<(\d\d:\d\d|\?)")


@pytest.fixture
def plain(monkeypatch):
    monkeypatch.setenv("REPLICATE_PROGRESS", "plain")
    monkeypatch.setenv("REPLICATE_PROGRESS_INTERVAL", "0")


def test_plain_bar_writes_whole_lines_with_count_rate_eta_and_postfix(plain, capsys):
    bar = progress_bar(total=5, desc="epoch 1/2", unit="step", leave=False)
    assert isinstance(bar, PlainBar)
    for i in range(5):
        bar.update()
        bar.set_postfix(loss=f"{1 + i:.3f}", lr="1e-03")  # prints nothing by itself
    bar.close()
    err = capsys.readouterr().err
    assert "\r" not in err and err.endswith("\n")
    lines = err.splitlines()
    assert len(lines) == 1 + 5 + 1  # on creation, every update (interval 0), on close
    assert all(line.startswith(PREFIX + "epoch 1/2:") for line in lines)
    assert "0/5" in lines[0]
    third = lines[3]
    assert "3/5" in third and ETA.search(third) and "step/s" in third
    assert "loss=2.000" in third and "lr=1e-03" in third
    assert "5/5" in lines[-1] and "loss=5.000" in lines[-1]  # leave=False still logs the end
    bar.write("step 5/5: val 0.1")  # tqdm.write, e.g. a validation result
    assert capsys.readouterr() == ("", f"{PREFIX}step 5/5: val 0.1\n")


def test_plain_bar_prints_at_most_and_at_least_every_interval(monkeypatch, capsys):
    monkeypatch.setenv("REPLICATE_PROGRESS", "plain")
    monkeypatch.setenv("REPLICATE_PROGRESS_INTERVAL", "0.3")
    assert interval() == pytest.approx(0.3)
    bar = progress_bar(total=1000, desc="walks")
    for _ in range(200):  # fast updates: throttled by the interval
        bar.update()
    assert len(capsys.readouterr().err.splitlines()) <= 2  # not 200
    time.sleep(1.0)  # nothing advances: the heartbeat still prints
    bar.close()
    lines = capsys.readouterr().err.splitlines()
    assert 2 <= len(lines) <= 5  # about 3 heartbeats, then the closing line
    assert all("200/1000" in line for line in lines)
    assert lines[-1].count("00:01") >= 1  # elapsed time moves on


#: tqdm's rate on a line: ``12.34step/s`` or ``5.67s/step``.
RATE = re.compile(r", ([0-9.]+)(step/s|s/step)")


def test_plain_bar_rate_follows_the_steps_when_the_heartbeat_prints(monkeypatch, capsys):
    """Steps a bit shorter than the interval (training at its default 20 s): the heartbeat
    prints most lines, and the rate (and so the ETA) still follows the steps. A heartbeat that
    only moved tqdm's ``last_print_t`` froze the rate at its first value (10.2 step/s shown for
    3.4 in a committed run's training; here 18 for 10)."""
    monkeypatch.setenv("REPLICATE_PROGRESS", "plain")
    monkeypatch.setenv("REPLICATE_PROGRESS_INTERVAL", "0.3")
    bar = progress_bar(total=1000, desc="training", unit="step")
    for _ in range(20):  # a fast start (100 steps/s), as before the first validation
        time.sleep(0.01)
        bar.update()
    start = time.monotonic()
    for _ in range(40):  # then 10 steps/s
        time.sleep(0.1)
        bar.update()
    slow = 40 / (time.monotonic() - start)
    # This bar's lines only: a bar another test left open may still beat into this capture.
    lines = [s for s in capsys.readouterr().err.splitlines() if "training:" in s]
    bar.close()
    match = RATE.search(lines[-1]) if lines else None
    assert match, lines[-4:]
    value, unit = match.groups()
    shown = float(value) if unit == "step/s" else 1 / float(value)
    assert shown == pytest.approx(slow, rel=0.35), lines[-4:]


def test_line_writer_turns_carriage_returns_into_lines():
    out = io.StringIO()
    writer = LineWriter(out)
    writer.write("\rstep 1   ")
    writer.write("\r" + " " * 20 + "\r")  # tqdm clearing its line: nothing
    writer.write("\n\x1b[Astep 2\n")
    assert out.getvalue() == f"{PREFIX}step 1\n{PREFIX}step 2\n"


def test_default_mode_keeps_tqdm_auto_and_off_disables(monkeypatch):
    from tqdm.auto import tqdm as auto_tqdm

    monkeypatch.delenv("REPLICATE_PROGRESS", raising=False)
    out = io.StringIO()
    bar = progress_bar(total=3, desc="x", file=out)
    assert isinstance(bar, auto_tqdm) and not isinstance(bar, PlainBar)
    bar.update(3)
    bar.close()
    assert "\r" in out.getvalue()  # an in-place bar, as before
    monkeypatch.setenv("REPLICATE_PROGRESS", "off")
    assert progress_bar(total=3).disable
    monkeypatch.setenv("REPLICATE_PROGRESS_INTERVAL", "soon")
    monkeypatch.setenv("REPLICATE_PROGRESS", "plain")
    with pytest.raises(ValueError, match="REPLICATE_PROGRESS_INTERVAL"):
        progress_bar(total=3)


def test_kernel_stderr_passes_progress_lines_and_warnings_only():
    logs: list[str] = []
    stderr = KernelStderr(logs.append, "[smoke] 04 |")
    stderr.write(f"{PREFIX}epoch 1/2:  50%| 4/8 [00:01<00:01, loss=3")
    stderr.write(".1]\npybullet build time: Jan 29 2025\n")
    stderr.write("/x.py:3: UserWarning: careful\n  warnings.warn(\n")
    stderr.write("\rsomebody else's bar 3/9")
    stderr.write(f"\n{PREFIX}last")
    stderr.close()
    assert logs == [
        "[smoke] 04 | epoch 1/2:  50%| 4/8 [00:01<00:01, loss=3.1]",
        "[smoke] 04 | /x.py:3: UserWarning: careful",
        "[smoke] 04 | last",
    ]


BAR_CELL = """
import warnings
import pandas as pd
from replicate.progress import progress_bar
bar = progress_bar(total=4, desc="steps", unit="step")
for i in range(4):
    bar.update()
    bar.set_postfix(loss=f"{i:.2f}")
bar.close()
print("a printed line")
warnings.warn("something to know")
import subprocess, sys  # a worker process printing a banner, as PyBullet's do
subprocess.run([sys.executable, "-c", "print('pybullet build time: Jan 29 2025')"], check=True)
pd.DataFrame({"column": [1, 2]})
"""


def _outputs(path) -> str:
    """The outputs of a notebook's cells, as JSON text."""
    return json.dumps([cell.get("outputs") for cell in json.loads(path.read_text())["cells"]])


def test_runner_forwards_the_kernels_progress_lines_and_warnings(tmp_path, monkeypatch, capfd):
    """Only the progress lines and the warning reach the runner's log, and nothing else reaches
    its terminal: the kernel runs over IPC, so ipykernel has no TCP warning to print, and its own
    output (the echo of its processes' banners) goes to its log."""
    _notebook(tmp_path / "notebooks" / "01_bar.ipynb", BAR_CELL)
    monkeypatch.setenv("REPLICATE_PROGRESS_INTERVAL", "0")
    monkeypatch.delenv("REPLICATE_PROGRESS", raising=False)
    # The kernel captures its processes' output, as under `make reproduce` (not under pytest).
    monkeypatch.delenv("PYTEST_CURRENT_TEST")
    logs: list[str] = []
    run_pipeline("smoke", root=tmp_path, log=logs.append)
    forwarded = [line for line in logs if line.startswith("[smoke] 01_bar |")]
    assert len(forwarded) == 1 + 4 + 1 + 1  # bar lines, then the warning
    assert "4/4" in forwarded[-2] and "loss=3.00" in forwarded[-2]
    assert "UserWarning: something to know" in forwarded[-1]
    text = "\n".join(logs)
    assert "a printed line" not in text and "column" not in text  # stays in the notebook
    assert "Wall time per notebook" in text and "| Network parameters | not run |" in text
    assert os.environ.get("REPLICATE_PROGRESS") is None  # set for the kernel only
    terminal = capfd.readouterr()  # the kernel inherits the runner's stdout and stderr
    for shown in (terminal.out, terminal.err, text):
        for noise in ("IPKernelApp", "without encryption", "pybullet build time"):
            assert noise not in shown, shown
    runs = tmp_path / "runs" / "smoke"
    assert "pybullet build time" in _outputs(runs / "01_bar.ipynb")  # captured...
    assert "pybullet build time" in (runs / "01_bar.kernel.log").read_text()  # ...and echoed
    published = _outputs(tmp_path / "figures" / "smoke" / "notebooks" / "01_bar.ipynb")
    assert "pybullet build time" not in published and "a printed line" in published
    logs.clear()
    run_pipeline("smoke", root=tmp_path, log=logs.append, progress=False, force=True)
    assert not any("01_bar |" in line for line in logs)


@pytest.mark.xdist_group(SMOKE_CHAIN)
def test_make_reproduce_shows_live_training_progress_and_ends_with_the_table(smoke_chain):
    """The smoke chain through the command line, as `make reproduce` runs it (the session's one
    run, :func:`conftest.smoke_chain`): its output is a pipe (a CI log), read line by line as it
    comes."""
    smoke_chain.check()
    arrivals, output = smoke_chain.arrivals, smoke_chain.output
    assert "\r" not in output

    training = [(t, s) for t, s in arrivals if s.startswith("[smoke] 04_training |")]
    with_loss = [s for _, s in training if "loss=" in s]
    assert with_loss, output
    assert all(re.search(r"\d+/\d+", s) and ETA.search(s) for s in with_loss)
    (done,) = [t for t, s in arrivals if s.startswith("[smoke] 04_training done")]
    assert training[0][0] < done - 0.5, "training progress arrived only at the end"
    dataset = [s for _, s in arrivals if s.startswith("[smoke] 02_dataset_synthesis |")]
    assert any("map/s" in s and "shards" in s for s in dataset), output

    assert "| result | ours | paper |" in output
    (parameters,) = [s for _, s in arrivals if s.startswith("| Network parameters |")]
    assert "not run" not in parameters
    assert re.search(r"04_training +\d+\.\d s", output)
    assert re.search(r"total, this run +\d+\.\d s", output)
    for name in ("Executed notebooks:", "Figures:", "Results:", "Results table:"):
        assert name in output
