"""Every invalid spec gives one SpecError with file:line, the layer, what is wrong and a hint.

Messages are compared with golden files (tests/golden/errors/, SPDNN_UPDATE_GOLDEN=1 rewrites
them) and the key facts are asserted here too, so a golden can never hide a wrong message.
"""

from __future__ import annotations

import pickle
from pathlib import Path
from typing import Annotated

import pytest
from click.testing import CliRunner
from helpers import check_golden
from pydantic import AfterValidator, BaseModel, ConfigDict, ValidationError

from spdnn_compiler.cli import main
from spdnn_compiler.errors import DataError, Location, SpdnnError, SpecError, clip
from spdnn_compiler.spec import InputRef, InputShape, LayerOrigin, LayerSpec, NetworkSpec, Options
from spdnn_compiler.validation import TEXT_LIMIT, Problem, model_at, problem, validation_error

OK = "defaults: {filters: 8}\nlayers:\n  - 3C\n"

CASES: dict[str, tuple[dict[str, str], list[str]]] = {
    "yaml_syntax": ({"bad": "layers:\n  - 3C\n  - [3C2P\n"}, ["bad.yaml:3:", "YAML syntax error"]),
    "yaml_unclosed_mapping": (
        {
            "uncl": "defaults: {filters: 8}\nlayers:\n  - 3C\n  - {label: 3C\n  - 3C\n"
            "output: {label: 3C}\n"
        },
        ["uncl.yaml:6:", "did not find expected ',' or '}'", "flow mapping at line 4"],
    ),
    "empty_file": ({"empty": ""}, ["empty.yaml:", "the file is empty", "hint:"]),
    "not_a_mapping": ({"list": "- 3C\n- 3C\n"}, ["list.yaml:1:", "must be a mapping"]),
    "unknown_label": (
        {"lab": "defaults: {filters: 8}\nlayers:\n  - 3C\n  - 3X2P\n"},
        ["lab.yaml:4:", "layer 2 (3X2P)", "unknown label '3X2P'", "hint:"],
    ),
    "unknown_option": (
        {"opt": "defaults: {filters: 8}\nlayers:\n  - 3C\n  - {label: 3C2P, activaton: relu}\n"},
        [
            "opt.yaml:4:",
            "layer 2 (3C2P)",
            "unknown option 'activaton'",
            "did you mean 'activation'",
        ],
    ),
    "unknown_top_level_key": (
        {"top": "defaults: {filters: 8}\nlayer:\n  - 3C\n"},
        ["top.yaml:", "unknown option 'layer'", "did you mean 'layers'"],
    ),
    "bad_option_value": (
        {"val": "defaults: {filters: 8}\nlayers:\n  - {label: 3C, activation: swish}\n"},
        ["val.yaml:3:", "layer 1 (3C)", "activation", "'relu'"],
    ),
    "non_integer_pooling_ratio": (
        {"ratio": "defaults: {filters: 8}\nlayers:\n  - 3C2P\n  - 3C3P\n"},
        ["ratio.yaml:4:", "layer 2 (3C3P)", "ratio 3/2 is not an integer"],
    ),
    "size_not_divisible": (
        {"div": "input: {height: 81}\ndefaults: {filters: 8}\nlayers:\n  - 3C\n  - 3C2P\n"},
        ["div.yaml:5:", "layer 2 (3C2P)", "81×264 cannot be pooled by 2"],
    ),
    "f_view_does_not_divide": (
        {"fv": "defaults: {filters: 8}\nlayers:\n  - 3C8P\n  - 100F\n  - 3C8P\n"},
        ["fv.yaml:5:", "layer 3 (3C8P)", "100 units", "10×33 map"],
    ),
    "wrong_stated_distance": (
        {"dist": "defaults: {filters: 8}\nlayers:\n  - 3C\n  - [3C2P, 3]\n"},
        ["dist.yaml:4:", "layer 2 (3C2P)", "stated distance 3", "at distance 2"],
    ),
    "unknown_from": (
        {"frm": "defaults: {filters: 8}\nlayers:\n  - 3C\n  - {label: 3C, from: [nope]}\n"},
        ["frm.yaml:4:", "layer 2 (3C)", "'nope'", "not a layer id"],
    ),
    "cycle": (
        {
            "cyc": "defaults: {filters: 8}\nlayers:\n  - {label: 3C, id: a, from: [b]}\n"
            "  - {label: 3C, id: b, from: [a]}\n"
        },
        ["cyc.yaml:3:", "cycle", "layer 1 (3C) → layer 2 (3C) → layer 1 (3C)"],
    ),
    "duplicate_id": (
        {
            "dup": "defaults: {filters: 8}\nlayers:\n"
            "  - {label: 3C, id: a}\n  - {label: 3C, id: a}\n"
        },
        ["dup.yaml:4:", "id 'a' is already used"],
    ),
    "duplicate_key": (
        {"dk": "defaults: {filters: 8}\nlayers:\n  - {label: 3C, filters: 2, filters: 3}\n"},
        ["dk.yaml:3:", "duplicate key 'filters'"],
    ),
    "kernel_larger_than_map": (
        {"ker": "defaults: {filters: 8}\nlayers:\n  - 3C\n  - 15C8P\n"},
        ["ker.yaml:4:", "layer 2 (15C8P)", "15×15 kernel is larger than the 10×33 map"],
    ),
    "inputs_disagree": (
        {"a": OK, "two": "input: {channels: 2}\n" + OK},
        ["two.yaml:1:", "inputs disagree", "a takes 1×80×264", "two takes 2×80×264"],
    ),
    "outputs_disagree": (
        {"a": OK, "tanh": OK + "output: {label: 3C, activation: tanh}\n"},
        ["tanh.yaml:4:", "output layer", "activation=sigmoid", "activation=tanh"],
    ),
    "options_conflict_at_contracted_node": (
        {"a": OK, "b": "defaults: {filters: 8}\nlayers:\n  - {label: 3C, filters: 4}\n"},
        ["b.yaml:3:", "a.yaml:3: note", "node A (3C, 1)", "filters=8", "filters=4"],
    ),
    "pool_mode_conflict": (
        {
            "a": "defaults: {filters: 8}\nlayers:\n  - 3C\n  - 3C2P\n",
            "b": "defaults: {filters: 8, pool: avg}\nlayers:\n  - 3C\n  - 3C2P\n",
        },
        ["b.yaml:4:", "a.yaml:4: note", "A → B", "max pool", "avg pool"],
    ),
    "layer_not_leading_to_output": (
        {
            "dead": "defaults: {filters: 8}\nlayers:\n  - {label: 3C, id: a}\n"
            "  - {label: 3C, id: b}\n  - {label: 3C, from: [a]}\n"
        },
        ["dead.yaml:4:", "layer 2 (3C)", "does not lead to the output", "hint:"],
    ),
    "empty_from": (
        {"ef": "defaults: {filters: 8}\nlayers:\n  - {label: 3C, from: []}\n"},
        ["ef.yaml:3:", "layer 1 (3C)", "from: must not be empty"],
    ),
    "input_named_twice": (
        {
            "tw": "defaults: {filters: 8}\nlayers:\n  - {label: 3C, id: a}\n"
            "  - {label: 3C, from: [a, a]}\n"
        },
        ["tw.yaml:4:", "layer 2 (3C)", "'from' names 'a' twice"],
    ),
    "id_input_is_reserved": (
        {"res": "defaults: {filters: 8}\nlayers:\n  - {label: 3C, id: input}\n"},
        ["res.yaml:3:", "id 'input' is reserved"],
    ),
    "dropout_on_a_conv": (
        {"dc": "defaults: {filters: 8}\nlayers:\n  - {label: 3C, dropout: 0.3}\n"},
        ["dc.yaml:3:", "'dropout' does not apply to a 3C layer", "option of F layers"],
    ),
    "filters_on_a_dense_layer": (
        {
            "fd": "defaults: {filters: 8}\nlayers:\n  - 3C8P\n  - {label: 330F, filters: 4}\n"
            "  - 3C8P\n"
        },
        ["fd.yaml:4:", "'filters' does not apply to a 330F layer", "units are in its label"],
    ),
    "filters_not_a_whole_number": (
        {"fb": "layers:\n  - {label: 3C, filters: true}\n"},
        ["fb.yaml:2:", "filters: expected a whole number", "hint: filters is a whole number"],
    ),
    "filters_out_of_range": (
        {"fr": "layers:\n  - {label: 3C, filters: 99999999999}\n"},
        ["fr.yaml:2:", "filters", "65536"],
    ),
    "batch_norm_on_a_dense_layer": (
        {"bd": "defaults: {filters: 8}\nlayers:\n  - 3C8P\n  - {label: 330F, batch_norm: true}\n"},
        ["bd.yaml:4:", "'batch_norm' does not apply to a 330F layer", "no batch norm"],
    ),
    "pool_on_a_dense_layer": (
        {
            "pd": "defaults: {filters: 8}\nlayers:\n  - {label: 3C, id: a}\n"
            "  - {label: 30F, from: [{id: a, pool: avg}]}\n"
        },
        ["pd.yaml:4:", "'pool' does not apply to a 30F layer", "flattens its input"],
    ),
    "pool_where_pooling_does_not_change": (
        {
            "pn": "defaults: {filters: 8}\nlayers:\n  - {label: 3C, id: a}\n"
            "  - {label: 3C, from: [{id: a, pool: avg}]}\n"
        },
        ["pn.yaml:4:", "layer 2 (3C)", "'pool: avg'", "not pooled", "both work at pooling 1"],
    ),
    "unpool_where_data_is_pooled": (
        {
            "up": "defaults: {filters: 8}\nlayers:\n  - {label: 3C, id: a}\n"
            "  - {label: 3C4P, from: [{id: a, unpool: bilinear}]}\n"
        },
        ["up.yaml:4:", "layer 2 (3C4P)", "'unpool: bilinear'", "it is pooled from 1 to 4"],
    ),
    "layer_pool_applies_to_no_input": (
        {"lp": "defaults: {filters: 8}\nlayers:\n  - 3C2P\n  - {label: 3C2P, pool: avg}\n"},
        ["lp.yaml:4:", "layer 2 (3C2P)", "'pool: avg' applies to none", "hint: remove 'pool'"],
    ),
    "network_does_not_lead_on": (
        {
            "nl": "defaults: {filters: 8}\nlayers:\n  - {label: 3C, networks: [net1, net2]}\n"
            "  - {label: 3C, networks: [net2]}\noutput: {label: 3C, networks: [net1, net2]}\n"
        },
        ["nl.yaml:3:", "layer 1 (3C)", "network 'net1'", "none of the layers it feeds does"],
    ),
    "connection_with_no_network": (
        {
            "cn": "defaults: {filters: 8}\nlayers:\n  - {label: 3C, networks: [net1]}\n"
            "  - {label: 3C, networks: [net2]}\noutput: {label: 3C, networks: [net1, net2]}\n"
        },
        ["cn.yaml:4:", "layer 2 (3C)", "from layer 1 (3C) belongs to no network", "is in net1"],
    ),
    "yaml_alias": (
        {"al": "defaults: &d {filters: 8}\nlayers:\n  - {label: 3C, <<: *d}\n"},
        ["al.yaml:1:", "YAML anchor '&d' is not allowed", "hint: write the value out"],
    ),
    "file_stem_not_a_name": (
        {"1st": OK},
        ["1st.yaml:1:", "no 'name:'", "file stem '1st' is not a valid network name", "rename"],
    ),
    "bad_name": (
        {"nm": "name: réseau\n" + OK},
        ["nm.yaml:1:", "name: must be a name of ASCII letters", "starting with a letter or '_'"],
    ),
    "too_many_parameters": (
        {"huge": "layers: [1000000F, 1000000F]\noutput: 1F\n"},
        ["huge.yaml:1:", "layer 2 (1000000F)", "1,021,122,000,000 parameters", "be allocated"],
    ),
    "same_network_name": (
        {"a": OK, "b": "name: a\n" + OK},
        [
            "b.yaml:1:",
            "two different specs are both named 'a' (a.yaml and b.yaml)",
            "a.yaml:1: note",
        ],
    ),
}


@pytest.mark.parametrize("case", sorted(CASES))
def test_error_message(case: str, tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    files, facts = CASES[case]
    monkeypatch.chdir(tmp_path)
    # the parameter ceiling is the machine's memory: pretend a large one, so messages are stable
    monkeypatch.setattr("spdnn_compiler.limits.physical_memory", lambda: 10**15)
    monkeypatch.delenv("SPDNN_MAX_PARAMS", raising=False)
    for stem, text in files.items():
        Path(f"{stem}.yaml").write_text(text, encoding="utf-8")
    result = CliRunner().invoke(main, ["merge", *[f"{s}.yaml" for s in files], "-o", "m.py"])
    assert result.exit_code == 2, result.output
    assert "Traceback" not in result.stderr
    for fact in facts:
        assert fact in result.stderr, f"{fact!r} not in:\n{result.stderr}"
    assert not Path("m.py").exists()  # nothing written for an invalid spec
    check_golden(f"errors/{case}.txt", result.stderr)


def test_file_that_is_not_utf8(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    Path("latin.yaml").write_bytes(b"name: r\xe9seau\nlayers: [3C]\n")
    result = CliRunner().invoke(main, ["merge", "latin.yaml", "-o", "m.py"])
    assert result.exit_code == 2
    assert result.stderr.startswith("latin.yaml: the file is not UTF-8 text")


def test_missing_file(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    monkeypatch.chdir(tmp_path)
    result = CliRunner().invoke(main, ["merge", "nothere.yaml", "-o", "m.py"])
    assert result.exit_code == 2
    assert result.stderr.startswith("nothere.yaml: cannot read spec")


def test_error_excerpt_has_caret_under_the_problem(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch
) -> None:
    monkeypatch.chdir(tmp_path)
    Path("x.yaml").write_text(
        "defaults: {filters: 8}\nlayers:\n  - 3C\n  - {label: 3C, filtrs: 2}\n"
    )
    lines = CliRunner().invoke(main, ["merge", "x.yaml", "-o", "m.py"]).stderr.splitlines()
    source, caret = lines[1], lines[2]
    assert source.strip() == "- {label: 3C, filtrs: 2}"
    assert source[caret.index("^") :].startswith("filtrs")


def test_errors_keep_location_and_hint_through_pickle() -> None:
    """Worker pools pickle exceptions; the file, line and hint must survive the trip."""
    error = SpecError("bad", Location("a.yaml", 3, 5, "x: 1"), hint="h", related=(Location("b"),))
    again = pickle.loads(pickle.dumps(error))
    assert type(again) is SpecError
    assert again.format() == error.format()
    assert again.related == error.related


class _Inner(BaseModel):
    model_config = ConfigDict(extra="forbid")
    lr: float = 0.1
    epochs: int = 1


class _Outer(BaseModel):
    model_config = ConfigDict(extra="forbid")
    name: str
    train: _Inner = _Inner()
    runs: list[_Inner] = []
    by_name: dict[str, _Inner] = {}


def _translate(data: dict[str, object], **kw: object) -> SpdnnError:
    """The translation of validating ``data`` as _Outer; every path is located on line 7."""
    with pytest.raises(ValidationError) as info:
        _Outer.model_validate(data)
    return validation_error(info.value, _Outer, lambda loc: Location("f.yaml", 7), **kw)  # type: ignore[arg-type]


def test_unknown_key_suggests_the_closest_allowed_key() -> None:
    error = _translate({"name": "a", "train": {"lrr": 1}}, word="setting", error=DataError)
    assert type(error) is DataError
    assert error.format() == (
        "f.yaml:7: train: unknown setting 'lrr'\nhint: did you mean 'lr'? allowed: epochs, lr"
    )


def test_unknown_key_without_a_close_match_lists_the_allowed_keys() -> None:
    error = _translate({"name": "a", "zzzzzz": 1})
    assert error.message == "unknown key 'zzzzzz'"
    assert error.hint == "allowed: by_name, name, runs, train"


def test_unknown_key_inside_a_list_or_a_mapping_finds_the_items_model() -> None:
    listed = _translate({"name": "a", "runs": [{}, {"epoch": 2}]})
    assert listed.message == "runs.1: unknown key 'epoch'"
    assert listed.hint == "did you mean 'epochs'? allowed: epochs, lr"
    mapped = _translate({"name": "a", "by_name": {"x": {"lr": 1, "Lr": 2}}})
    assert mapped.message == "by_name.x: unknown key 'Lr'"
    assert mapped.hint == "did you mean 'lr'? allowed: epochs, lr"


def test_missing_key_and_wrong_value_in_the_callers_words() -> None:
    missing = _translate({})
    assert (missing.message, missing.hint) == ("missing required key 'name'", None)
    wrong = _translate(
        {"name": "a", "train": {"epochs": "many"}},
        plain={"int_parsing": "expected a whole number"},
        hint=lambda loc, kind, text: f"{loc[-1]} is counted",
    )
    assert (wrong.message, wrong.hint) == (
        "train.epochs: expected a whole number",
        "epochs is counted",
    )


def test_a_long_or_unprintable_unknown_key_is_clipped() -> None:
    error = _translate({"name": "a", "k" * 60 + "\x1b": 1})
    assert error.message == f"unknown key '{'k' * 39}…'"
    assert clip("a\x1bb") == "a\\x1bb"


def test_model_at_walks_the_spec_models() -> None:
    assert model_at(NetworkSpec, ()) is NetworkSpec
    assert model_at(NetworkSpec, ("layers", 3)) is LayerSpec
    assert model_at(NetworkSpec, ("layers", 0, "from", 1)) is InputRef
    assert model_at(NetworkSpec, ("output", "networks", 0)) is LayerOrigin
    assert model_at(NetworkSpec, ("input",)) is InputShape
    assert model_at(NetworkSpec, ("defaults",)) is Options
    assert model_at(NetworkSpec, ("name",)) is None


def _refused(value: int) -> int:
    raise ValueError("not wanted \x1b " + "x" * 400)


class _Checked(BaseModel):
    value: Annotated[int, AfterValidator(_refused)]


def _problem(data: object, under: str = "", model: type[BaseModel] = _Outer) -> Problem:
    with pytest.raises(ValidationError) as info:
        model.model_validate(data)
    return problem(info.value, under)


def test_a_problem_is_its_field_path_and_pydantics_words() -> None:
    """problem(): the first problem's dotted path (under the value's own path in its file), a
    missing key after any other problem, 'the file' for the document itself, pydantic's message
    without 'Value error, ', clipped and escaped; as an option, in click's words."""
    wrong = _problem({"name": "a", "runs": [{}, {"epochs": "many"}]})
    assert wrong.loc == ("runs", 1, "epochs")
    assert str(wrong) == (
        "'runs.1.epochs' is invalid: "
        "Input should be a valid integer, unable to parse string as an integer"
    )
    assert wrong.option("--runs") == f"Invalid value for '--runs': {wrong.text}"
    misspelt = _problem({"train": {"lrr": 1}}, "config")  # and 'name' missing: said after
    assert str(misspelt) == "'config.train.lrr' is invalid: Extra inputs are not permitted"
    assert str(_problem({})) == "'name' is invalid: Field required"
    assert str(_problem([1])).startswith("'the file' is invalid: Input should be a valid dict")
    long = _problem({"name": "a", "by_name": {"k" * 100: {"lr": "x"}}})
    assert long.path == f"by_name.{'k' * 71}…" and len(long.path) == 80
    refused = _problem({"value": 1}, model=_Checked).text
    assert refused.startswith("not wanted \\x1b xxx") and refused.endswith("…")
    assert len(refused) == TEXT_LIMIT + len("\\x1b") - 1  # clipped, then the escape written
