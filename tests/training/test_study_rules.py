"""The runner's rules as unit tests: what makes a finished run stale, and which names clash."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import TINY_SPEC

from spdnn_compiler.runtime.model.config import TrainConfig
from spdnn_compiler.runtime.study.measures import plan_for
from spdnn_compiler.runtime.study.provenance import StudySettings, Versions
from spdnn_compiler.runtime.study.runner import sized
from spdnn_compiler.runtime.study.runs import StudyOptions
from spdnn_compiler.runtime.study.stamp import (
    Stamp,
    recorded_stamp,
    settings_of,
    stamp_changes,
    stamp_of,
)
from spdnn_compiler.runtime.study.studyfile import RESERVED, Study, name_clash
from spdnn_compiler.runtime.study.verdicts import EFFECT, Family, family_of


def _cfg(**values: object) -> TrainConfig:
    return TrainConfig.model_validate({"data": "d", "out": "o", "model": ["a.yaml"], **values})


def test_the_stamp_holds_what_a_run_computes_not_where_it_runs() -> None:
    base = settings_of(_cfg())
    assert {"epochs", "patience", "lr", "seed", "input", "target", "batch_size"} <= set(base)
    assert not {"out", "threads", "workers", "device", "data", "model", "init"} & set(base)
    assert settings_of(_cfg(threads=3, workers=2, out="elsewhere", model=["b.yaml"])) == base
    assert base["lr"] == 0.002  # the recipe's value, resolved: an explicit 0.002 is the same
    assert settings_of(_cfg(lr=0.002)) == base


@pytest.mark.parametrize(
    ("change", "expected"),
    [
        ({"epochs": 3}, ["epochs 30 -> 3"]),
        ({"lr": 0.004}, ["lr 0.002 -> 0.004"]),
        ({"recipe": "paper"}, None),  # several fields: each named
        ({"threads": 2}, []),
    ],
)
def test_stamp_changes_name_each_field(
    change: dict[str, object], expected: list[str] | None
) -> None:
    old, new = stamp_of(_cfg(), "m", "d"), stamp_of(_cfg(**change), "m", "d")
    changes = stamp_changes(old, new)
    if expected is None:
        assert "recipe 'default' -> 'paper'" in changes and "optimizer 'adamw' -> 'sgd'" in changes
    else:
        assert changes == expected


def test_data_and_model_changes_and_a_damaged_stamp() -> None:
    old = stamp_of(_cfg(), "m1", "d1")
    assert stamp_changes(old, stamp_of(_cfg(), "m2", "d1")) == ["the model (its specs)"]
    assert stamp_changes(old, stamp_of(_cfg(), "m1", "d2")) == ["the data folder's content"]
    assert stamp_changes(Stamp(), old)  # an eval.json of an older spdnnc: everything differs
    assert stamp_changes(Stamp(settings="not json", data="d1", model="m1"), old)
    assert old.settings is not None and json.loads(old.settings)["seed"] == 0


def test_a_stamp_is_written_as_given_and_read_leniently() -> None:
    """Absent fields are not written (a run without warm start has no init); an eval.json
    without a stamp, or with one of another shape, records an empty stamp."""
    stamp = stamp_of(_cfg(), "m1", "d1")
    assert stamp.model_dump() == {"settings": stamp.settings, "data": "d1", "model": "m1"}
    assert stamp_of(_cfg(), "m1", "d1", "i1").model_dump()["init"] == "i1"
    assert recorded_stamp({"training": {"stamp": stamp.model_dump()}, "eval": {}}) == stamp
    for old in ({}, {"training": None}, {"training": {"stamp": {"data": 3}}}, [1]):
        assert recorded_stamp(old) == Stamp()
    assert Stamp(settings="[1, 2]").settings_values() == {}


@pytest.mark.parametrize(
    ("names", "message"),
    [
        (["exp1", "exp2"], None),
        (["exp1", "Exp1"], "names 'exp1' and 'Exp1' differ only in case"),
        (["a", "b", "a"], "name 'a' is used twice"),
        *[
            ([name.upper()], f"name '{name.upper()}' is one of the runner's own")
            for name in sorted(RESERVED)
        ],
    ],
)
def test_name_clash(names: list[str], message: str | None) -> None:
    found = name_clash(names, "run")
    assert (found is None) if message is None else (message in (found or "")), found


PAPERISH = {
    "name": "p",
    "specs": ["a.yaml"],
    "seeds": [3, 1, 2],
    "train": {"epochs": 10},
    "runs": [{"name": "exp1", "input": "gray+seg"}, {"name": "exp2"}],
    "seg": "predicted",
    "segmenter": {"spec": "s.yaml", "epochs": 10},
    "ablation": {"run": "exp2", "compute_matched": {"seeds": [0, 1], "max_epochs": 50}},
}


def test_quick_shrinks_the_study_and_explicit_options_win() -> None:
    study = Study.model_validate(PAPERISH)
    quick, opts = sized(study, StudyOptions(quick=True))
    assert quick.seeds == [3] and quick.train.epochs == 2 and opts.limit == 64
    assert quick.segmenter is not None and quick.segmenter.epochs == 2
    assert quick.ablation is not None and quick.ablation.compute_matched is not None
    assert quick.ablation.compute_matched.seeds is None  # the one seed left
    assert quick.ablation.compute_matched.max_epochs == 4
    assert [r.name for r in quick.runs] == ["exp1", "exp2"] and quick.seg == "predicted"
    assert study.seeds == [3, 1, 2] and study.train.epochs == 10  # the original is untouched
    _, given = sized(study, StudyOptions(quick=True, limit=8, seeds=(1, 2)))
    assert given.limit == 8 and given.seeds == (1, 2)
    assert sized(study, StudyOptions()) == (study, StudyOptions())


def test_settings_and_versions_keep_every_key_as_given() -> None:
    """The typed fields are read by attribute; the other keys are kept; only keys given are
    written, listed sorted as the file holds them; a wrong type is refused."""
    given = {"lr": None, "seeds": [0, 1], "recipe": "default", "batch_size": 8}
    settings = StudySettings.model_validate(given)
    assert settings.seeds == [0, 1] and settings.recipe == "default" and settings.epochs is None
    assert settings.model_dump() == given  # epochs, patience: not given, not written
    assert list(settings.listing()) == ["batch_size", "lr", "recipe", "seeds"]
    versions = Versions.model_validate({"torch": "2.x", "cpu_count": 4})
    assert versions.cpu_count == 4 and versions.threads is None
    assert versions.listing() == {"cpu_count": 4, "torch": "2.x"}
    with pytest.raises(ValueError, match="seeds"):
        StudySettings.model_validate({"seeds": "all"})
    with pytest.raises(ValueError, match="nested"):
        Versions.model_validate({"nested": {"a": 1}})


@pytest.mark.parametrize(
    ("text", "ids", "effect"),
    [
        ("claims: {family: [a, b], effect: 0.25}\n", ("a", "b"), 0.25),
        ("claims: {family: [a], effect: -1, note: x}\n", ("a",), EFFECT),  # not positive
        ("claims: {family: [a], effect: yes}\n", ("a",), 1.0),  # YAML's true is 1, as before
        ("claims: {family: [a], effect: .inf}\n", ("a",), EFFECT),  # no family keeps infinity
        ("claims: {family: a}\n", None, EFFECT),  # not a list: the default family
        ("claims: [a]\n", None, EFFECT),
        ("claims:\n", None, EFFECT),
        ("- a\n", None, EFFECT),
        ("{unclosed\n", None, EFFECT),
    ],
)
def test_the_family_of_a_stored_study_file(text: str, ids: object, effect: float) -> None:
    assert family_of(text) == Family(ids, effect)  # type: ignore[arg-type]


def test_a_spec_rewritten_in_the_same_process_is_compiled_again(tmp_path: Path) -> None:
    """The study's compiled-model cache is keyed by the spec files' content version, so a
    long-lived process (a cluster worker, a second study in a notebook) sees a changed spec."""
    spec = tmp_path / "a.yaml"
    spec.write_text(TINY_SPEC)
    first = plan_for((str(spec),), 1)
    assert plan_for((str(spec),), 1) is first  # unchanged: compiled once
    spec.write_text(TINY_SPEC.replace("filters: 4", "filters: 16"))  # another size: a coarse
    # file clock (older kernels stamp mtimes per tick) cannot hide the rewrite
    second = plan_for((str(spec),), 1)
    assert second.source_sha256 != first.source_sha256
