"""The options of a report kind (hrcstats.report.options): every key and value is checked when the
kind is read, the sections get them as frozen dataclasses, and the sections call the statistics
engine with its real signatures (a renamed keyword is a TypeError, not an argument dropped)."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path

import pandas as pd
import pytest

sys.path.insert(0, str(Path(__file__).parent))
from _report_support import write_tiny_study, write_tiny_surveys

import hrcstats.report.sections.tests as test_sections
from hrcstats import load_study
from hrcstats.report import KindError, build_report, load_kind
from hrcstats.report.options import (
    SECTION_OPTIONS,
    HeatmapsOptions,
    LearningCurvesOptions,
    RobustAnovaOptions,
)
from hrcstats.report.sections import SECTION_BUILDERS
from hrcstats.scoring import score_study_surveys
from hrcstats.stats import mann_whitney, robust_mixed_anova


@pytest.fixture(scope="module")
def tiny(tmp_path_factory) -> Path:
    return write_tiny_study(tmp_path_factory.mktemp("tiny") / "study", per_group=2, blocks=2,
                            reference=False)


def write_kind(folder: Path, toml: str) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "report.toml").write_text(toml, encoding="utf-8")
    (folder / "index.html.j2").write_text('{% extends "_shared/base.html.j2" %}')
    return folder


def test_every_section_has_an_options_class_and_a_builder():
    assert list(SECTION_OPTIONS) == list(SECTION_BUILDERS)
    for cls in SECTION_OPTIONS.values():
        assert dataclasses.is_dataclass(cls)
        assert cls.__dataclass_params__.frozen  # type: ignore[attr-defined]


def test_the_shipped_kinds_resolve_to_frozen_options():
    thesis = load_kind("thesis")
    heat = next(s for s in thesis.sections if s.id == "heatmaps")
    assert isinstance(heat.options, HeatmapsOptions)
    assert heat.options.blocks == ("first", "middle", "last") and heat.options.cell_m == 0.01
    with pytest.raises(dataclasses.FrozenInstanceError):
        heat.options.cell_m = 0.02  # type: ignore[misc]
    anova = next(s for s in thesis.sections if s.id == "robust_anova")
    assert anova.options == RobustAnovaOptions(tr=0.2)  # tr from the kind's [options]
    assert anova.intro.startswith("The thesis's Table 6.4")
    assert thesis.options.distance_normalization == "block_max"


def test_unknown_option_of_a_section_names_file_section_and_key(tmp_path):
    kind = write_kind(tmp_path / "k", '[[sections]]\nid = "overview"\n'
                      '[[sections]]\nid = "heatmaps"\npooled = false\ncel_m = 0.02\n')
    with pytest.raises(KindError) as e:
        load_kind(kind)
    message = str(e.value)
    assert str(kind / "report.toml") in message
    assert "[[sections]] entry 2 (id = 'heatmaps')" in message
    assert "unknown option 'cel_m'" in message and "cell_m" in message  # the known ones listed
    assert "\n" not in message


def test_unknown_key_of_the_kind_options_is_an_error(tmp_path):
    kind = write_kind(tmp_path / "k", '[options]\ntrim = 0.1\n[[sections]]\nid = "overview"\n')
    with pytest.raises(KindError, match=r"report\.toml: \[options\]: unknown key 'trim'"):
        load_kind(kind)


@pytest.mark.parametrize(("entry", "expected"), [
    ('id = "robust_anova"\ntr = "0.2"', "tr = '0.2' is not a number"),
    ('id = "learning_curves"\nindividual = 1', "individual = 1 is not true or false"),
    ('id = "heatmaps"\nblocks = "last"', "blocks = 'last' is not a list of"),
    ('id = "learning_curves"\nsd = "pop"', "sd = 'pop' is not 'sample' or 'population'"),
    ('id = "data_notes"\nmax_notes = 2.5', "max_notes = 2.5 is not a whole number"),
    ('id = "overview"\ntitle = 3', "title must be a text"),
])
def test_a_value_of_the_wrong_type_is_an_error(tmp_path, entry, expected):
    kind = write_kind(tmp_path / "k", f"[[sections]]\n{entry}\n")
    with pytest.raises(KindError, match="entry 1") as e:
        load_kind(kind)
    assert expected in str(e.value)


def test_a_wrong_default_in_the_kind_options_names_the_section(tmp_path):
    kind = write_kind(tmp_path / "k", '[options]\nsd = "n-1"\n[[sections]]\nid = "distance"\n')
    with pytest.raises(KindError, match=r"\[options\]: sd = 'n-1' is not .* of distance"):
        load_kind(kind)
    kind = write_kind(tmp_path / "k2", '[options]\ndistance_normalization = "max"\n'
                      '[[sections]]\nid = "distance"\n')
    with pytest.raises(KindError, match="distance_normalization = 'max' is not 'max_game'"):
        load_kind(kind)


def test_kind_options_are_the_defaults_of_the_sections_that_have_them(tiny, tmp_path):
    kind = write_kind(tmp_path / "k", '[options]\nsd = "population"\ntr = 0.1\n'
                      '[[sections]]\nid = "learning_curves"\nindividual = false\n'
                      '[[sections]]\nid = "distance"\nsd = "sample"\n'
                      '[[sections]]\nid = "overview"\n')
    loaded = load_kind(kind)
    assert loaded.sections[0].options == LearningCurvesOptions(sd="population", individual=False)
    assert loaded.sections[1].options.sd == "sample"  # the section's own key wins
    html = build_report(tiny, out_dir=tmp_path / "r", kind=kind).read_text(encoding="utf-8")
    curves = html.split('id="section-learning_curves"')[1].split("</section>")[0]
    assert "population standard deviation" in curves
    distance = html.split('id="section-distance"')[1].split("</section>")[0]
    assert "sample standard deviation" in distance
    # a section added by --compare takes its options from the kind's [options] too
    assert loaded.spec("comparison").options.tr == 0.1


def test_sections_pass_keywords_the_statistics_have(tiny, tmp_path, monkeypatch):
    # If the engine renamed order= (which says whose U is reported), the report must fail
    # loudly instead of dropping the keyword and silently reporting the other group's U.
    def renamed(data, *, dv, between, group_order=()):
        return mann_whitney(data, dv=dv, between=between, order=group_order)

    monkeypatch.setattr(test_sections, "mann_whitney", renamed)
    with pytest.raises(TypeError, match="unexpected keyword argument 'order'"):
        build_report(tiny, out_dir=tmp_path / "r", kind="summary")


def test_sections_pass_the_trimming_to_the_robust_anova(tiny, tmp_path, monkeypatch):
    seen = []

    def spy(data, *, dv, between, within, subject, tr=0.2):
        seen.append(tr)
        return robust_mixed_anova(data, dv=dv, between=between, within=within,
                                  subject=subject, tr=tr)

    monkeypatch.setattr(test_sections, "robust_mixed_anova", spy)
    kind = write_kind(tmp_path / "k", '[[sections]]\nid = "robust_anova"\ntr = 0.1\n')
    build_report(tiny, out_dir=tmp_path / "r", kind=kind)
    assert seen == [0.1]

    def trim_renamed(data, *, dv, between, within, subject, trim=0.2):
        raise AssertionError("not reached")

    monkeypatch.setattr(test_sections, "robust_mixed_anova", trim_renamed)
    with pytest.raises(TypeError, match="unexpected keyword argument 'tr'"):
        build_report(tiny, out_dir=tmp_path / "r2", kind=kind)


def test_reliabilities_are_the_scorings_per_occasion(tmp_path):
    root = write_tiny_study(tmp_path / "study", per_group=3, blocks=2, reference=False)
    write_tiny_surveys(root, blocks=2)
    study = load_study(root)
    out = build_report(study, out_dir=tmp_path / "r").parent
    got = pd.read_csv(out / "tables" / "collaboration_hrc_questionnaire2_reliability.csv")
    scored = score_study_surveys(study.surveys, {p.id: p.group for p in study.participants},
                                 root=study.root).reliability
    want = scored[scored["instrument"] == "hrc_questionnaire2"].reset_index(drop=True)
    assert set(got["occasion"]) == {"post"} and set(got["file"]) == {"q2.csv"}
    assert list(got["subscale"]) == list(want["subscale"])
    pd.testing.assert_series_equal(got["alpha"], want["alpha"], rtol=1e-9)
    pd.testing.assert_series_equal(got["n"], want["n"])


def test_a_kind_file_that_is_not_utf8_is_a_clear_error(tmp_path):
    kind = write_kind(tmp_path / "k", '[[sections]]\nid = "overview"\n')
    (kind / "report.toml").write_bytes('title = "Ergebnisse f\u00fcr"\n'.encode("latin-1")
                                       + b'[[sections]]\nid = "overview"\n')
    with pytest.raises(KindError, match=r"not UTF-8 text \(at byte offset 21\)"):
        load_kind(kind)
    (kind / "report.toml").write_bytes(b'\xef\xbb\xbf[[sections]]\nid = "overview"\n')
    assert [s.id for s in load_kind(kind).sections] == ["overview"]  # a BOM is accepted


def test_a_section_listed_twice_is_a_kind_error(tmp_path):
    kind = write_kind(tmp_path / "k", '[[sections]]\nid = "distance"\n'
                      '[[sections]]\nid = "overview"\n[[sections]]\nid = "distance"\n')
    with pytest.raises(KindError, match=r"entry 3: section 'distance' is listed twice"):
        load_kind(kind)


def test_figures_are_drawn_in_this_process_when_the_workers_die(tmp_path, monkeypatch):
    from concurrent.futures.process import BrokenProcessPool

    from hrcstats.report import figures

    class DeadPool:
        def __init__(self, *args, **kwargs):
            raise BrokenProcessPool("a worker was killed")

    root = write_tiny_study(tmp_path / "study", per_group=3, blocks=2, reference=False)
    study = load_study(root)
    serial = build_report(study, out_dir=tmp_path / "serial").parent
    monkeypatch.setattr(figures, "available_cpus", lambda: 2)
    monkeypatch.setattr(figures, "ProcessPoolExecutor", DeadPool)
    fallback = build_report(study, out_dir=tmp_path / "fallback").parent
    for f in sorted(p.relative_to(serial) for p in serial.rglob("*") if p.is_file()):
        assert (serial / f).read_bytes() == (fallback / f).read_bytes(), f
