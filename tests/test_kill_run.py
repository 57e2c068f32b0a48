"""``cell run`` killed with SIGKILL at random moments leaves only files that parse.

Each kill is a real ``cell run`` of one cycle (the single-arm cell with its threshold
classifiers: tests/fastcell.py; forked from a process that did the imports once: ZYGOTE)
against the real simulator, killed after a seeded random delay spread over the run's life
(loading, the run directory, sim start, recorder start, the cycle, the summary, the end). Then:

- every complete line of ``events.jsonl`` is a JSON record, their ``seq`` count from 0 with no
  gap (at most the line being written is cut), the last one written before the kill;
- ``summary.json``, ``models.json``, ``overrides.json`` and ``cell.yaml``, when present, parse
  (they are written whole or not at all: petri.durable); a temporary file of a write the kill
  cut is named ``.tmp-*``;
- ``run.mcap``, when present, is a readable recording (the recorder sees its stdin close and
  closes the file);
- the simulator and the recorder die with their parent, and leave no temporary file;
- the models the run read are unchanged.

A SIGKILL cannot lose what was already written to the OS: the fsync every 100 ms
(controller.runlog.SYNC_S) bounds a power cut's loss and is tested in tests/test_runlog.py.
"""

from __future__ import annotations

import hashlib
import json
import os
import random
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest
import yaml

from controller.observe.recording import reader
from fastcell import alive, children, cmdline, fast_cell
from waiting import wait_until

#: how many kills (PETRICELL_KILLS=20 for more; the default keeps the test near 50 s: the
#: delays are still spread over the whole run, one kill per 1.5 s of its life)
KILLS = int(os.environ.get("PETRICELL_KILLS", "8"))
#: the kill delays (s after the start) are spread over this span: a one-cycle run of this cell
#: ends about 11 s after its start (its imports done: see ZYGOTE)
SPAN = (0.3, 12.0)

#: Each ``cell run`` is forked from this process, which has imported the controller, sklearn
#: and torch once: importing them takes 3-10 s on a loaded two-core machine, which 15 fresh
#: processes would spend on imports instead of on the run's life. The child is a real
#: ``cell run`` (``controller.cli.main.main(["run", ...])``, its own simulator and recorder
#: processes); the parent forks before any thread exists and reaps the children it is told to.
ZYGOTE = r"""
import os, sys, threading
from controller.cli.main import main
import controller.controller, controller.runner, controller.validate  # the slow imports, once
assert threading.active_count() == 1, threading.enumerate()  # fork is safe: no other thread
print("ready", flush=True)
for line in sys.stdin:
    cmd, *rest = line.split()
    if cmd == "run":
        pid = os.fork()
        if pid == 0:
            null = os.open(os.devnull, os.O_WRONLY)
            os.dup2(null, 1)
            os.dup2(null, 2)
            try:
                code = main(rest)
            except BaseException:
                code = 99
            os._exit(code if isinstance(code, int) else 98)
        print(pid, flush=True)
    elif cmd == "reap":
        print(os.waitpid(int(rest[0]), 0)[1], flush=True)
"""


def _digest(root: Path) -> str:
    h = hashlib.sha256()
    for p in sorted(root.rglob("*")):
        if p.is_file():
            h.update(str(p.relative_to(root)).encode() + b"\0" + p.read_bytes())
    return h.hexdigest()


def _check_run_dir(run_dir: Path, kill_wall: float) -> dict[str, bool]:
    seen: dict[str, bool] = {}
    log = run_dir / "events.jsonl"
    if log.exists():
        data = log.read_bytes()
        lines = data.split(b"\n")
        complete, last = lines[:-1], lines[-1]  # a last piece without its newline: cut by the kill
        records = [json.loads(line) for line in complete]
        assert [r["seq"] for r in records] == list(range(len(records))), f"{log}: a gap in seq"
        if last:
            with pytest.raises(json.JSONDecodeError):
                json.loads(last)  # a whole record always ends with its newline
        if records:
            assert records[-1]["wall"] <= kill_wall + 0.05, (records[-1], kill_wall)
        seen["events"] = bool(records)
    for name in ("summary.json", "models.json", "overrides.json"):
        if (run_dir / name).exists():
            json.loads((run_dir / name).read_text())
            seen[name] = True
    if (run_dir / "cell.yaml").exists():
        yaml.safe_load((run_dir / "cell.yaml").read_text())
    if (run_dir / "run.mcap").exists() and (run_dir / "run.mcap").stat().st_size:
        list(reader.read_messages(run_dir / "run.mcap"))
        seen["mcap"] = True
    left = [p for p in (run_dir / ".sim-tmp").rglob("*")] if (run_dir / ".sim-tmp").exists() else []
    assert not [p for p in left if p.is_file()], f"the simulator left temporary files: {left}"
    return seen


@pytest.mark.slow
def test_sigkill_at_random_moments_leaves_files_that_parse(tmp_path: Path) -> None:
    cell, _ = fast_cell(tmp_path, cycles=1)
    models = tmp_path / "models"
    before = _digest(models)
    rng = random.Random(20261217)
    lo, hi = SPAN
    step = (hi - lo) / KILLS
    delays = [lo + (i + rng.random()) * step for i in range(KILLS)]
    rng.shuffle(delays)
    seen: dict[str, int] = {}
    zygote = subprocess.Popen([sys.executable, "-c", ZYGOTE], stdin=subprocess.PIPE, stdout=subprocess.PIPE,
                              text=True, cwd=tmp_path)
    assert zygote.stdin is not None and zygote.stdout is not None
    try:
        assert zygote.stdout.readline().strip() == "ready"
        for i, delay in enumerate(delays):
            runs = tmp_path / f"runs{i}"
            zygote.stdin.write(f"run run {cell} --runs {runs} --no-progress\n")
            zygote.stdin.flush()
            pid = int(zygote.stdout.readline())
            t0 = time.monotonic()
            # the kill's moment: the delay, or sooner if the run ends first (a zombie)
            wait_until(lambda pid=pid, t0=t0, delay=delay: not alive(pid) or time.monotonic() - t0 >= delay,
                       delay + 5, "the kill's moment", every=0.02)
            kids = children(pid)
            kill_wall = time.time()
            os.kill(pid, signal.SIGKILL)
            zygote.stdin.write(f"reap {pid}\n")
            zygote.stdin.flush()
            zygote.stdout.readline()
            try:
                wait_until(lambda kids=kids: not any(alive(k) for k in kids), 60,
                           f"the children of cell run killed after {delay:.1f} s to die with it: "
                           + "; ".join(cmdline(k)[-120:] for k in kids if alive(k)), every=0.05)
            finally:
                for k in kids:
                    if alive(k):
                        os.kill(k, signal.SIGKILL)
            for run_dir in runs.iterdir() if runs.exists() else []:
                for what, ok in _check_run_dir(run_dir, kill_wall).items():
                    seen[what] = seen.get(what, 0) + ok
    finally:
        zygote.stdin.close()
        zygote.wait(timeout=30)
    assert _digest(models) == before
    # the delays reached into the run (on a loaded machine the sim's start takes most of them):
    # run directories, logs with events and recordings were left to check
    assert seen.get("models.json", 0) >= KILLS // 2 and seen.get("events", 0) >= 2 and seen.get("mcap", 0) >= 1, seen
