"""Killed jobs: a data generator's workers die with it, Ctrl-C is one line, nothing half-written."""

from __future__ import annotations

import os
import pathlib
import signal
import subprocess
import sys
import time

import pytest


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid``."""
    found = []
    for stat in pathlib.Path("/proc").glob("[0-9]*/stat"):
        try:
            fields = stat.read_text().rsplit(")", 1)[1].split()
        except OSError:
            continue
        if int(fields[1]) == pid:
            found.append(int(stat.parent.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = pathlib.Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _start(args: list[str], tmp_path: pathlib.Path) -> tuple[subprocess.Popen, list[int]]:
    """Starts `v2c ARGS` with two workers; returns it and its worker pids once both render."""
    # A job started in the background by a shell without job control (as CI may be) inherits an
    # ignored SIGINT, and Python then leaves it ignored: restore it, as a terminal has it.
    job = subprocess.Popen([sys.executable, "-m", "v2c_drake", *args, "--workers", "2"],
                           cwd=tmp_path, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                           start_new_session=True,
                           preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_DFL))
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        workers = [p for p in _children(job.pid)
                   if "spawn_main" in pathlib.Path(f"/proc/{p}/cmdline").read_text(errors="replace")]
        if len(workers) == 2 and any((tmp_path / "out").rglob("*.json")):
            return job, workers
        time.sleep(0.2)
    job.kill()
    pytest.fail("the workers did not start rendering within 120 s")


def _gone_within(pids: list[int], seconds: float) -> bool:
    deadline = time.monotonic() + seconds
    while time.monotonic() < deadline:
        if not any(_alive(p) for p in pids):
            return True
        time.sleep(0.1)
    return False


@pytest.mark.parametrize("command", [["data", "gnet", "--images", "2000"],
                                     ["data", "demos", "--clips", "400"]], ids=["gnet", "demos"])
def test_killed_generator_leaves_no_orphan_and_no_partial_file(command, tmp_path):
    job, workers = _start([*command, "--out", "out", "--seed", "0"], tmp_path)
    job.send_signal(signal.SIGKILL)
    job.wait(timeout=30)
    assert _gone_within(workers, 20), "worker processes outlived their killed parent"
    leftovers = [p.name for p in (tmp_path / "out").rglob("*") if ".tmp" in p.name]
    assert leftovers == []


# A worker forked afresh each run: set up as the pool's workers are, with a second thread (as
# torch's and the renderer's make), writing one file over and over until its SIGTERM. Prints how
# many runs left a temporary file behind.
_STOPPED_WRITERS = r"""
import os, pathlib, random, signal, sys, threading, time
from v2c_drake import io, parallel

out, runs = pathlib.Path(sys.argv[1]), int(sys.argv[2])
random.seed(0)
left = 0
for run in range(runs):
    ready, go = os.pipe()
    pid = os.fork()
    if pid == 0:
        try:
            parallel._start_worker(os.getppid())
            threading.Thread(target=lambda: [time.sleep(0.001) for _ in iter(int, 1)], daemon=True).start()
            os.write(go, b"1")
            while True:
                io.write_bytes_atomic(out / "000002_rgb.png", b"pixels")
        finally:
            os._exit(0)
    os.read(ready, 1)
    os.close(ready), os.close(go)
    time.sleep(random.uniform(0, 0.004))
    os.kill(pid, signal.SIGTERM)
    os.waitpid(pid, 0)
    leftovers = [p for p in out.iterdir() if ".tmp" in p.name]
    left += bool(leftovers)
    for p in leftovers:
        p.unlink()
print(left)
"""


def test_a_stopped_worker_leaves_no_temporary_file_wherever_the_stop_lands(tmp_path):
    # A stop lands between two bytecodes, anywhere in a write: 300 runs (~5 s) land a few times in
    # the narrow places no ``finally`` covers (before the cleanup is entered, inside it), where
    # only the record of unfinished files (``io.remove_unfinished``) finds the file.
    runs = subprocess.run([sys.executable, "-c", _STOPPED_WRITERS, str(tmp_path), "300"],
                          capture_output=True, text=True, timeout=120, check=True)
    assert runs.stdout.split() == ["0"]


def test_ctrl_c_is_one_line_and_stops_the_workers(tmp_path):
    job, workers = _start(["data", "gnet", "--images", "2000", "--out", "out", "--seed", "0"], tmp_path)
    os.killpg(job.pid, signal.SIGINT)  # what a terminal sends to the job's process group
    try:
        _, err = job.communicate(timeout=60)
    finally:
        if job.poll() is None:  # it ignored the Ctrl-C: stop it, and fail below
            os.killpg(job.pid, signal.SIGKILL)
            job.wait()
    assert job.returncode == 130
    assert "Traceback" not in err
    assert err.strip().splitlines()[-1] == "v2c data: interrupted"
    assert _gone_within(workers, 20)
