"""Hostile specs: bounded memory and time, and one located SpecError for each, never a crash.

The command-line cases run the installed ``spdnnc`` in a child process whose address space is
capped (``RLIMIT_AS``) and whose run time is bounded, so a regression fails the test instead of
exhausting the machine.
"""

from __future__ import annotations

import os
import resource
import subprocess
import sys
import time
from pathlib import Path

import pytest
from click.testing import CliRunner

from spdnn_compiler.cli import main
from spdnn_compiler.errors import Location, SpecError
from spdnn_compiler.limits import param_limit
from spdnn_compiler.pipeline import compile_specs
from spdnn_compiler.shapes import MAX_ELEMENTS, MAX_PARAMS, WARN_PARAMS
from spdnn_compiler.source import MAX_DEPTH
from spdnn_compiler.spec import MAX_LAYERS, MAX_SPEC_BYTES, load_spec, parse_spec

SPDNNC = Path(sys.executable).with_name("spdnnc")
MEMORY_LIMIT = 3 * 1024**3  # bytes of address space for the child: far below a YAML bomb's need
TIME_LIMIT = 60  # seconds


def _limited() -> None:
    resource.setrlimit(resource.RLIMIT_AS, (MEMORY_LIMIT, MEMORY_LIMIT))


def spdnnc(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    """Run the installed spdnnc under the memory cap and the time limit."""
    return subprocess.run(
        [str(SPDNNC), *args],
        cwd=cwd,
        capture_output=True,
        text=True,
        timeout=TIME_LIMIT,
        preexec_fn=_limited,
        check=False,
    )


def yaml_bomb(levels: int = 9) -> str:
    """The "billion laughs": each level repeats the previous one nine times (9**9 leaves)."""
    lines = ['a0: &a0 ["lol"]']
    for i in range(1, levels + 1):
        items = ", ".join([f"*a{i - 1}"] * 9)
        lines.append(f"a{i}: &a{i} [{items}]")
    lines.append(f"layers: *a{levels}")
    return "\n".join(lines) + "\n"


def test_yaml_bomb_is_refused_in_bounded_memory(tmp_path: Path) -> None:
    (tmp_path / "bomb.yaml").write_text(yaml_bomb(), encoding="utf-8")
    start = time.monotonic()
    result = spdnnc("explain", "bomb.yaml", cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith("bomb.yaml:1: YAML anchor '&a0' is not allowed in a spec")
    assert "Traceback" not in result.stderr and "MemoryError" not in result.stderr
    assert time.monotonic() - start < 20


@pytest.mark.skipif(not Path("/dev/zero").exists(), reason="needs /dev/zero")
def test_dev_zero_is_refused_without_reading_it(tmp_path: Path) -> None:
    result = spdnnc("explain", "/dev/zero", cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith("/dev/zero: cannot read spec: not a regular file")
    assert "hint: give the path of a .yaml spec file" in result.stderr


def test_fifo_is_refused_without_waiting_for_a_writer(tmp_path: Path) -> None:
    os.mkfifo(tmp_path / "pipe.yaml")
    result = spdnnc("explain", "pipe.yaml", cwd=tmp_path)  # would block forever if opened plainly
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith("pipe.yaml: cannot read spec: not a regular file")


def test_folder_is_refused(tmp_path: Path) -> None:
    (tmp_path / "specs.yaml").mkdir()
    with pytest.raises(SpecError, match="cannot read spec: a folder") as info:
        load_spec(tmp_path / "specs.yaml")
    assert info.value.location == Location(str(tmp_path / "specs.yaml"))
    result = spdnnc("explain", "specs.yaml", cwd=tmp_path)
    assert result.returncode == 2 and "Traceback" not in result.stderr


def test_file_over_the_size_cap_is_refused_unread(tmp_path: Path) -> None:
    big = tmp_path / "big.yaml"
    with big.open("w", encoding="utf-8") as handle:
        handle.write("layers: [3C]\n")
        handle.write("#" * MAX_SPEC_BYTES + "\n")  # a comment: valid YAML, just too large
    result = spdnnc("explain", "big.yaml", cwd=tmp_path)
    assert result.returncode == 2, result.stderr
    assert result.stderr.startswith("big.yaml: the file is larger than 10 MB")
    # Just under the cap is read (and here fails only for want of filters).
    big.write_text("layers: [3C]\n" + "#" * (MAX_SPEC_BYTES - 100) + "\n", encoding="utf-8")
    assert "needs 'filters'" in spdnnc("explain", "big.yaml", cwd=tmp_path).stderr


def test_alias_is_located_at_the_alias() -> None:
    text = "defaults: {filters: 8}\nlayers:\n  - 3C\n  - *x\n"
    with pytest.raises(SpecError) as info:
        parse_spec(text, "al.yaml")
    assert info.value.message == "YAML alias '*x' is not allowed in a spec"
    assert (info.value.location.line, info.value.location.column) == (4, 5)  # type: ignore[union-attr]
    assert "defaults:" in (info.value.hint or "")


def test_text_mentioning_stars_and_ampersands_is_still_fine() -> None:
    text = "description: 'conv & pool, 3*3 kernels'\ndefaults: {filters: 8}\nlayers: [3C]\n"
    spec = parse_spec(text, "ok.yaml")
    assert spec.spec.description == "conv & pool, 3*3 kernels"


@pytest.mark.parametrize("opener", ["[", "{a: "])
def test_deep_nesting_is_a_spec_error_not_a_recursion_error(opener: str) -> None:
    closer = "]" if opener == "[" else "}"
    for depth in (MAX_DEPTH + 5, 990):  # 990: under libyaml's own limit of 1000
        text = "layers: " + opener * depth + closer * depth + "\n"
        with pytest.raises(SpecError, match=f"nested more than {MAX_DEPTH} levels") as info:
            parse_spec(text, "deep.yaml")
        assert info.value.location is not None and info.value.location.line == 1
    parse_spec("layers: [{label: 3C, filters: 2, from: [{id: input, pool: max}]}]\n", "ok.yaml")


def test_control_character_is_located() -> None:
    with pytest.raises(SpecError) as info:
        parse_spec("layers: [3C]\n# a\x0bb\n", "ctl.yaml")
    assert "control character U+000B" in info.value.message
    assert (info.value.location.line, info.value.location.column) == (2, 4)  # type: ignore[union-attr]


def test_a_huge_label_is_not_echoed_whole() -> None:
    label = "3" * 100_000 + "C"
    with pytest.raises(SpecError) as info:
        parse_spec(f"defaults: {{filters: 8}}\nlayers: ['{label}']\n", "lab.yaml")
    text = info.value.format()
    assert len(text) < 1000, text[:300]
    assert "unknown label '" + "3" * 39 + "…'" in text
    # The excerpt of the 100 kB line is a window around the column, with the caret under it.
    source, caret = text.splitlines()[1:3]
    assert len(source) < 120 and source[caret.index("^")] == "'"  # where the label starts


def test_a_huge_key_is_not_echoed_whole() -> None:
    with pytest.raises(SpecError) as info:  # an explicit key ('? '): YAML caps implicit ones
        parse_spec("layers: [3C]\n? " + "k" * 200_000 + "\n: 1\n", "key.yaml")
    assert f"unknown option '{'k' * 39}…'" in info.value.message
    assert len(info.value.format()) < 1000


def test_unknown_from_hint_names_close_ids_first_and_at_most_a_dozen() -> None:
    layers = "".join(f"  - {{label: 1C, id: layer{i}}}\n" for i in range(300))
    text = f"input: {{height: 8, width: 8}}\ndefaults: {{filters: 2}}\nlayers:\n{layers}"
    text += "  - {label: 1C, from: [layer_7]}\n"
    with pytest.raises(SpecError) as info:
        compile_specs([parse_spec(text, "many.yaml")])
    hint = info.value.hint or ""
    assert hint.startswith("did you mean 'layer7'? known ids: layer7, ")
    assert hint.endswith("… (301 in all)") and hint.count(",") == 12


def _dense(units: int, size: int = 80) -> str:
    """Two dense layers of ``units`` on a size×size input, and a 1-unit output."""
    return f"input: {{height: {size}, width: {size}}}\nlayers: [{units}F, {units}F]\noutput: 1F\n"


def test_too_many_parameters_is_refused_where_it_happens(monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.setenv("SPDNN_MAX_PARAMS", str(MAX_PARAMS))  # the machine's own cap may be lower
    units = 10**8  # two such dense layers: 10**16 weights
    assert units * units > MAX_PARAMS
    with pytest.raises(SpecError) as info:
        compile_specs([parse_spec(_dense(units, size=8), "big.yaml")])
    message = info.value.message
    assert message.startswith("layer 2 (100000000F): the network reaches 10,000,")
    assert f"more than {param_limit()[1]}" in message  # what this machine holds, at most 1e11
    assert info.value.location is not None and info.value.location.line == 2


def test_a_tensor_too_large_is_refused() -> None:
    text = (
        "input: {channels: 64, height: 16384, width: 16384}\nlayers: [{label: 1C, filters: 64}]\n"
    )
    assert 64 * 16384 * 16384 > MAX_ELEMENTS
    with pytest.raises(SpecError, match="the input: one sample's 64×16384×16384 tensor holds"):
        compile_specs([parse_spec(text, "wide.yaml")])


def test_a_large_model_is_merged_with_a_warning(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.setattr("spdnn_compiler.limits.physical_memory", lambda: 10**15)  # any machine
    monkeypatch.delenv("SPDNN_MAX_PARAMS", raising=False)
    units = 40_000  # 80×80 → 40,000 → 40,000 → 1: about 1.9e9 parameters
    (tmp_path / "large.yaml").write_text(_dense(units), encoding="utf-8")
    result = CliRunner().invoke(main, ["explain", str(tmp_path / "large.yaml")])
    assert result.exit_code == 0, result.output
    params = 80 * 80 * units + units + units * units + units + units + 1
    assert WARN_PARAMS < params < MAX_PARAMS
    assert f"warning: the merged model has {params:,} parameters" in result.stdout
    (tmp_path / "small.yaml").write_text(_dense(1000), encoding="utf-8")
    small = CliRunner().invoke(main, ["explain", str(tmp_path / "small.yaml")])
    assert small.exit_code == 0 and "warning" not in small.stdout


def test_control_characters_never_reach_the_terminal() -> None:
    """An escape sequence in a label, a file name or a line is shown escaped, never sent raw."""
    with pytest.raises(SpecError) as info:
        parse_spec('layers: ["\\e[2J3C"]\n', "c\x1b[31m.yaml")  # YAML's \e is ESC
    text = info.value.format()
    assert "\x1b" not in text
    assert text.startswith("c\\x1b[31m.yaml:1: layer 1 (\\x1b[2J3C): unknown label")
    with pytest.raises(SpecError) as info:
        parse_spec("description: ééé\nlayers: [3C]\n# a\x1b[2Jb\n", "c.yaml")
    lines = info.value.format().splitlines()
    assert (
        lines[0]
        == "c.yaml:3: the file holds the control character U+001B, which YAML does not allow"
    )
    assert lines[1:3] == ["    # a?[2Jb", "       ^"]  # one '?' per character: the caret still fits


def test_too_many_layers_are_refused_before_each_is_validated() -> None:
    text = "layers:\n" + "  - 1C\n" * (MAX_LAYERS + 1)
    with pytest.raises(SpecError) as info:
        parse_spec(text, "many.yaml")
    assert info.value.message == f"layers: has {MAX_LAYERS + 1:,} items, more than {MAX_LAYERS:,}"
    assert info.value.location is not None and info.value.location.line == 1
