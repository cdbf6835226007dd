"""Outputs go only where it is safe (issue 18, item 1), through the real commands.

A character device (``mknod`` when root, else a FIFO), a FIFO, a folder or a socket given as the
output is refused with exit 2 and left as it was; a symlink is written through to its target.
"""

from __future__ import annotations

import json
import os
import socket
import stat
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from study_fixture import make_study

from spdnn_compiler.cli import main
from spdnn_compiler.fileio import output_target
from spdnn_compiler.runtime.data.io import write_png16

PAPER_SPECS = sorted((Path(__file__).resolve().parents[2] / "specs" / "paper").glob("*.yaml"))


def _special(kind: str, path: Path) -> Callable[[], bool]:
    """Make a special file at ``path``; return a check that it is still that kind of file."""
    if kind == "device" and os.geteuid() == 0:
        os.mknod(path, 0o666 | stat.S_IFCHR, os.makedev(1, 3))  # /dev/null's numbers
        return lambda: stat.S_ISCHR(os.lstat(path).st_mode)
    if kind in ("device", "fifo"):
        os.mkfifo(path)
        return lambda: stat.S_ISFIFO(os.lstat(path).st_mode)
    if kind == "folder":
        path.mkdir()
        return lambda: path.is_dir() and not any(path.iterdir())
    sock = socket.socket(socket.AF_UNIX)
    sock.bind(str(path))
    return lambda: stat.S_ISSOCK(os.lstat(path).st_mode)


def _pred_gt(tmp_path: Path) -> list[str]:
    tmp_path.mkdir(exist_ok=True)
    depth = np.full((4, 6), 20.0, np.float32)
    for name in ("pred", "gt"):
        (tmp_path / name).mkdir()
        write_png16(tmp_path / name / "a.png", depth)
    return ["eval", "--pred", str(tmp_path / "pred"), "--gt-dir", str(tmp_path / "gt"), "--json"]


def _command(name: str, tmp_path: Path) -> list[str]:
    """The command line of one writer, its output path left off (appended by the test)."""
    if name == "merge":
        return ["merge", *(str(p) for p in PAPER_SPECS[:2]), "-o"]
    if name == "eval":
        return _pred_gt(tmp_path)
    (tmp_path / "study").mkdir()
    make_study(tmp_path / "study")
    return ["report", str(tmp_path / "study"), "-o"]


@pytest.mark.parametrize("command", ["merge", "eval", "report"])
@pytest.mark.parametrize("kind", ["device", "fifo", "folder", "socket"])
def test_a_special_output_is_refused_and_left_alone(
    command: str, kind: str, tmp_path: Path
) -> None:
    args = _command(command, tmp_path)
    out = tmp_path / "out"
    still = _special(kind, out)
    result = CliRunner().invoke(main, [*args, str(out)])
    assert result.exit_code == 2, result.output
    said = "cannot write: it is a" in result.output or "is a directory" in result.output  # click
    assert said and str(out) in result.output
    assert "Traceback" not in result.output
    assert still()
    assert not [p for p in tmp_path.iterdir() if p.name.startswith(".out")]  # no temporaries


@pytest.mark.parametrize("command", ["merge", "eval", "report"])
def test_a_symlink_output_is_written_through_to_its_target(command: str, tmp_path: Path) -> None:
    args = _command(command, tmp_path)
    target, link = tmp_path / "target.txt", tmp_path / "link"
    target.write_text("old")
    link.symlink_to(target)
    result = CliRunner().invoke(main, [*args, str(link)])
    assert result.exit_code == 0, result.output
    assert link.is_symlink() and os.readlink(link) == str(target)  # the link is kept
    text = target.read_text()
    assert text != "old"
    if command == "eval":
        assert json.loads(text)["images"] == 1


def test_a_link_to_a_device_or_a_loop_is_refused(tmp_path: Path) -> None:
    device, link = tmp_path / "dev", tmp_path / "link"
    still = _special("device", device)
    link.symlink_to(device)
    result = CliRunner().invoke(main, [*_pred_gt(tmp_path), str(link)])
    assert result.exit_code == 2 and "cannot write: it is a" in result.output
    assert still() and link.is_symlink()
    loop = tmp_path / "loop"
    loop.symlink_to(loop)
    result = CliRunner().invoke(main, [*_pred_gt(tmp_path / "x"), str(loop)])
    assert result.exit_code == 2 and "cannot write" in result.output, result.output
    assert loop.is_symlink()


def test_a_dangling_link_creates_its_target(tmp_path: Path) -> None:
    link = tmp_path / "link"
    link.symlink_to(tmp_path / "new.json")
    assert output_target(link) == (tmp_path / "new.json").resolve()


def test_a_checkpoint_is_never_written_over_a_special_file(tmp_path: Path) -> None:
    from spdnn_compiler.errors import OutputError
    from spdnn_compiler.runtime.model import checkpoint

    out = tmp_path / "init.pt"
    still = _special("device", out)
    with pytest.raises(OutputError, match="cannot write: it is a"):
        checkpoint.save(out, {"model": {}})
    assert still() and [p.name for p in tmp_path.iterdir()] == ["init.pt"]
    target, link = tmp_path / "real.pt", tmp_path / "link.pt"
    target.write_bytes(b"old")
    link.symlink_to(target)
    checkpoint.save(link, {"model": {}})
    assert link.is_symlink() and target.read_bytes()[:2] == b"PK"  # a zip, as torch.save writes
