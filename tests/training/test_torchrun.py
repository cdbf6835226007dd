"""Two processes on loopback under torchrun: both ranks finish, rank 0 writes the run."""

from __future__ import annotations

import shutil
import socket
import subprocess
import sys
from pathlib import Path

import torch


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_two_process_ddp_training(tiny_spec: Path, train_data: Path, tmp_path: Path) -> None:
    torchrun = shutil.which("torchrun", path=str(Path(sys.executable).parent))
    assert torchrun, "torchrun is installed with torch"
    out = tmp_path / "ddp"
    cmd = [
        torchrun,
        "--nnodes=1",
        "--nproc_per_node=2",
        "--master_addr=127.0.0.1",
        f"--master_port={_free_port()}",
        "-m",
        "spdnn_compiler",
        "train",
        str(tiny_spec),
        "--data",
        str(train_data),
        "--out",
        str(out),
        "--epochs",
        "2",
        "--batch-size",
        "2",
        "--workers",
        "0",
        "--threads",
        "1",
        "--device",
        "cpu",
    ]
    result = subprocess.run(cmd, capture_output=True, text=True, timeout=300)
    assert result.returncode == 0, result.stderr[-3000:]
    assert "2 processes" in result.stdout
    assert result.stdout.count("epoch 2/2") == 1  # rank 0 alone prints
    ckpt = torch.load(out / "last.pt", weights_only=True)
    assert ckpt["epoch"] == 2
    assert ckpt["step"] == 4  # 8 samples over 2 ranks of batch 2: 2 steps per epoch
    assert len(list(out.glob("*.pt"))) == 2 and (out / "log.csv").is_file()
