"""torchrun faults (issue 18, item 4): ranks die with their agent; a dead peer ends the other
with one clear line and exit 2."""

from __future__ import annotations

import os
import shutil
import signal
import socket
import subprocess
import sys
import time
from pathlib import Path

import pytest


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def _children(pid: int) -> list[int]:
    """The processes whose parent is ``pid`` (from /proc)."""
    found = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                fields = (entry / "stat").read_text().rsplit(")", 1)[1].split()
            except OSError:
                continue
            if int(fields[1]) == pid:
                found.append(int(entry.name))
    return found


def _alive(pid: int) -> bool:
    try:
        state = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[0]
    except OSError:
        return False
    return state != "Z"


def _start(tiny_spec: Path, train_data: Path, out: Path, monitor: int) -> subprocess.Popen[str]:
    torchrun = shutil.which("torchrun", path=str(Path(sys.executable).parent))
    assert torchrun, "torchrun is installed with torch"
    cmd = [torchrun, "--nnodes=1", "--nproc_per_node=2", "--master_addr=127.0.0.1",
           f"--master_port={_free_port()}", f"--monitor-interval={monitor}", "-m",
           "spdnn_compiler", "train", str(tiny_spec), "--data", str(train_data), "--out",
           str(out), "--epochs", "500", "--batch-size", "2", "--workers", "0", "--threads",
           "1", "--device", "cpu"]  # fmt: skip
    env = {**os.environ, "SPDNN_DIST_TIMEOUT": "20"}
    return subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True,
                            env=env)  # fmt: skip


def _wait_training(agent: subprocess.Popen[str], out: Path) -> list[int]:
    """Wait until the ranks have joined (rank 0 wrote config.json); the two rank processes."""
    deadline = time.monotonic() + 90
    while not (out / "config.json").is_file():
        assert agent.poll() is None, agent.communicate()[1][-3000:]
        assert time.monotonic() < deadline, "training did not start"
        time.sleep(0.2)
    ranks = _children(agent.pid)
    assert len(ranks) == 2, ranks
    return ranks


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc and prctl")
def test_ranks_die_with_their_agent(tiny_spec: Path, train_data: Path, tmp_path: Path) -> None:
    agent = _start(tiny_spec, train_data, tmp_path / "run", monitor=1)
    try:
        ranks = _wait_training(agent, tmp_path / "run")
        os.kill(agent.pid, signal.SIGKILL)
        agent.wait()
        start = time.monotonic()
        while any(_alive(r) for r in ranks) and time.monotonic() < start + 5:
            time.sleep(0.05)
        assert not any(_alive(r) for r in ranks), "a rank outlived its agent"
        print(f"ranks gone {time.monotonic() - start:.2f} s after the agent's kill -9")
    finally:
        for pid in [agent.pid, *_children(agent.pid)]:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


@pytest.mark.skipif(not sys.platform.startswith("linux"), reason="/proc")
def test_a_dead_peer_ends_the_other_with_one_line(
    tiny_spec: Path, train_data: Path, tmp_path: Path
) -> None:
    # the agent looks only every 30 s, so the survivor meets the dead peer itself
    agent = _start(tiny_spec, train_data, tmp_path / "run", monitor=30)
    try:
        ranks = _wait_training(agent, tmp_path / "run")
        survivor = min(ranks)
        os.kill(max(ranks), signal.SIGKILL)
        start = time.monotonic()
        while _alive(survivor) and time.monotonic() < start + 25:
            time.sleep(0.05)
        assert not _alive(survivor), "the surviving rank kept waiting"
        print(f"survivor gone {time.monotonic() - start:.2f} s after its peer's kill -9")
    finally:
        agent.kill()
        _, err = agent.communicate(timeout=30)
    lines = [line for line in err.splitlines() if "another training process died" in line]
    assert lines, err[-3000:]
    assert "pair.cc" not in lines[0], lines[0]  # gloo's source position is cut off
    assert lines[0].startswith("error") or "error" in lines[0].lower(), lines[0]
    assert "Traceback" not in err.split(lines[0])[0][-2000:]  # no traceback before the line
