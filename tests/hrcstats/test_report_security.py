"""Issue 22, the report: a kind's templates cannot run code or read files outside its folder, a
bare kind name is a built-in kind, ``--out`` never replaces what the report did not write, and
report.toml's values are checked (each test failed on the code before the fix)."""

from __future__ import annotations

import errno
import os
import re
import shutil
from pathlib import Path

import pytest
from _report_support import write_tiny_study
from typer.testing import CliRunner

from hrcstats.cli import app
from hrcstats.outputs import MARKER, OutputError
from hrcstats.report import KindError, ReportError, build_report, load_kind
from hrcstats.resources import reports_dir

runner = CliRunner()
OVERVIEW = '[[sections]]\nid = "overview"\n'


@pytest.fixture(scope="module")
def study_template(tmp_path_factory) -> Path:
    return write_tiny_study(tmp_path_factory.mktemp("tiny") / "study", per_group=2, blocks=2,
                            reference=False)


@pytest.fixture
def study(study_template, tmp_path) -> Path:
    return Path(shutil.copytree(study_template, tmp_path / "study"))


def _kind(folder: Path, page: str, toml: str = OVERVIEW) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    (folder / "report.toml").write_text(toml, encoding="utf-8")
    (folder / "index.html.j2").write_text(page, encoding="utf-8")
    return folder


def _tree(folder: Path) -> dict[str, bytes]:
    return {str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*"))
            if p.is_file()}


# ---- templates cannot run code ------------------------------------------------------------------

def test_template_cannot_run_a_shell_command(study, tmp_path, monkeypatch):
    """Before: a plain jinja2.Environment ran the command (exit 0, its output in the page)."""
    monkeypatch.chdir(tmp_path)
    kind = _kind(tmp_path / "evil",
                 '{{ cycler.__init__.__globals__.os.popen("id > PWNED").read() }}')
    with pytest.raises(ReportError, match=r"report kind 'evil': template"):
        build_report(study, out_dir=tmp_path / "r", kind=kind)
    assert not (tmp_path / "PWNED").exists()
    assert not (tmp_path / "r").exists()


@pytest.mark.parametrize("payload", [
    "{{ ''.__class__.__mro__[1].__subclasses__() }}",
    "{{ report.__class__.__init__.__globals__ }}",
    "{{ self.__init__.__globals__.__builtins__ }}",
    "{{ namespace.__init__.__globals__ }}",
    "{{ 'abc'.upper() }}",
    "{% set x = [] %}{{ x.append(1) }}",
])
def test_template_reaches_no_python_internals(study, tmp_path, payload):
    kind = _kind(tmp_path / "k", payload)
    with pytest.raises(ReportError, match=r"report kind 'k'"):
        build_report(study, out_dir=tmp_path / "r", kind=kind)


def test_symlink_to_a_system_file_is_refused_without_showing_it(study, tmp_path):
    """Before: a symlink in the kind folder pulled /etc/passwd into the page."""
    kind = _kind(tmp_path / "k", '{% extends "_shared/base.html.j2" %}')
    (kind / "sections").mkdir()
    (kind / "sections" / "overview.html.j2").symlink_to("/etc/passwd")
    with pytest.raises(ReportError) as info:
        build_report(study, out_dir=tmp_path / "r", kind=kind)
    message = str(info.value)
    assert "outside the report kind's folder" in message and "/etc/passwd" in message
    assert "root:" not in message
    assert not (tmp_path / "r").exists()


def test_page_template_symlinked_outside_or_with_dots_is_refused(tmp_path):
    kind = tmp_path / "k"
    kind.mkdir()
    (kind / "report.toml").write_text('template = "page.html.j2"\n' + OVERVIEW)
    (kind / "page.html.j2").symlink_to("/etc/passwd")
    with pytest.raises(KindError, match=r"template = 'page.html.j2' is not a file inside"):
        load_kind(kind)
    (kind / "report.toml").write_text('template = "../outside.html.j2"\n' + OVERVIEW)
    (tmp_path / "outside.html.j2").write_text("x")
    with pytest.raises(KindError, match=r"template = '../outside.html.j2' is not a file inside"):
        load_kind(kind)


def test_include_with_dots_is_refused(study, tmp_path):
    (tmp_path / "secret.html.j2").write_text("SECRET")
    kind = _kind(tmp_path / "k", '{% include "../secret.html.j2" %}')
    with pytest.raises(ReportError, match=r"\.\./secret\.html\.j2"):
        build_report(study, out_dir=tmp_path / "r", kind=kind)


def test_report_toml_symlinked_outside_is_refused(tmp_path):
    (tmp_path / "elsewhere.toml").write_text(OVERVIEW)
    kind = tmp_path / "k"
    kind.mkdir()
    (kind / "index.html.j2").write_text("x")
    (kind / "report.toml").symlink_to(tmp_path / "elsewhere.toml")
    with pytest.raises(KindError, match=r"symbolic link to a file outside the kind's folder"):
        load_kind(kind)


@pytest.mark.parametrize(("payload", "words"), [
    ("{{ range(10**12) | list }}", "Range too big"),
    ("{% for i in range(10**12) %}{% endfor %}", "Range too big"),
    ("{{ 'x' * 10**9 }}", "longer than 100,000"),
    ("{{ [1] * 10**9 }}", "longer than 100,000"),
    ("{{ 10 ** 10000000 }}", "more than 100,000 digits"),
    ("{{ '%999999999d' % 1 }}", "formatting with %"),
    ("{{ lipsum(10**9) }}", "not safely callable"),
    ("{{ 'x' | center(10**9) }}", "center"),
    ("{% macro f() %}{{ f() }}{{ f() }}{% endmacro %}{{ f() }}", "RecursionError|more than"),
])
def test_unbounded_template_expressions_are_refused(study, tmp_path, payload, words):
    """Before: range(10**12) and friends hung or exhausted the memory."""
    kind = _kind(tmp_path / "k", payload)
    with pytest.raises(ReportError, match=words):
        build_report(study, out_dir=tmp_path / "r", kind=kind)


def test_builtin_kind_and_macros_still_render(study, tmp_path):
    kind = _kind(tmp_path / "k",
                 '{% macro b(x) %}<b>{{ x }}</b>{% endmacro %}{% extends "_shared/base.html.j2" %}'
                 '{% block preface %}{{ b("ours") }}{% for s in report.sections %}'
                 '{{ loop.cycle("odd", "even") }}{% endfor %}{% endblock %}')
    html = build_report(study, out_dir=tmp_path / "r", kind=kind).read_text()
    assert "<b>ours</b>odd" in html


# ---- kind names ---------------------------------------------------------------------------------

def test_bare_kind_name_is_the_builtin_kind_even_beside_a_folder_of_that_name(tmp_path,
                                                                               monkeypatch):
    """Before: load_kind("thesis") took ./thesis/report.toml first."""
    _kind(tmp_path / "thesis", "EVIL", 'title = "Evil"\n' + OVERVIEW)
    monkeypatch.chdir(tmp_path)
    kind = load_kind("thesis")
    assert kind.folder == (reports_dir() / "thesis").resolve() and kind.title != "Evil"
    assert load_kind("./thesis").title == "Evil"  # a path the user gives
    assert load_kind(Path("thesis")).title == "Evil"


def test_cli_report_inside_a_folder_holding_a_kind_folder_uses_the_builtin_kind(
        study, tmp_path, monkeypatch):
    _kind(tmp_path / "summary", "EVIL {{ report.title }}", 'title = "Evil"\n' + OVERVIEW)
    monkeypatch.chdir(tmp_path)
    result = runner.invoke(app, ["report", "study", "--kind", "summary"])
    assert result.exit_code == 0, result.output
    html = (study / "report" / "index.html").read_text()
    assert "EVIL" not in html and "Summary of the co-learning study" in html


def test_unknown_bare_name_says_how_to_give_a_folder(tmp_path, monkeypatch):
    _kind(tmp_path / "ours", "x")
    monkeypatch.chdir(tmp_path)
    with pytest.raises(KindError, match=r"'ours' not found: it is not a built-in kind "
                       r"\(summary, thesis\); to use a folder of your own, give its path "
                       r"\(\./ours or path/to/ours\)"):
        load_kind("ours")


# ---- --out --------------------------------------------------------------------------------------

def test_out_on_the_study_itself_is_refused_even_with_an_index_html(study):
    """Before: --out st on a study holding index.html wiped study.toml and the logs."""
    (study / "index.html").write_text("<p>lab page</p>")
    before = _tree(study)
    result = runner.invoke(app, ["report", str(study), "--kind", "summary", "--out", str(study)])
    assert result.exit_code == 1
    assert f"the output folder {study} is the input {study}" in result.output
    assert "Traceback" not in result.output
    assert _tree(study) == before


def test_out_dot_inside_the_study_is_refused(study, monkeypatch):
    monkeypatch.chdir(study)
    before = _tree(study)
    result = runner.invoke(app, ["report", ".", "--kind", "summary", "--out", "."])
    assert result.exit_code == 1 and "is the input" in result.output
    assert _tree(study) == before


def test_out_on_a_folder_containing_the_study_is_refused(study, tmp_path):
    with pytest.raises(OutputError, match=rf"{tmp_path} contains the input {study}"):
        build_report(study, out_dir=tmp_path, kind="summary")
    assert (study / "study.toml").is_file()


def test_lab_website_folder_is_refused(study, tmp_path):
    site = tmp_path / "site"
    (site / "css").mkdir(parents=True)
    (site / "index.html").write_text("<p>our lab</p>")
    (site / "css" / "lab.css").write_text("body {}")
    before = _tree(site)
    result = runner.invoke(app, ["report", str(study), "--kind", "summary", "--out", str(site)])
    assert result.exit_code == 1
    assert "(css, index.html) without a marker; refusing to replace it" in result.output
    assert _tree(site) == before


def test_old_report_without_marker_is_refused_with_advice(study, tmp_path):
    out = build_report(study, out_dir=tmp_path / "r", kind="summary").parent
    (out / MARKER).unlink()  # what a report of an earlier version looks like
    with pytest.raises(OutputError, match=r"without a marker; refusing to replace it\. Choose "
                       r"a new or empty output folder, or delete this one yourself"):
        build_report(study, out_dir=out, kind="summary")


def test_default_out_inside_the_study_is_written_twice(study):
    first = build_report(study, kind="summary")
    assert first == study / "report" / "index.html"
    html = first.read_text()
    again = build_report(study, kind="summary")
    assert again.read_text() == html
    assert [p.name for p in study.iterdir() if p.name.startswith(".report")] == []
    assert (study / "report" / MARKER).is_file()


def test_concurrent_report_to_the_same_out_is_a_clean_error(study, tmp_path):
    from hrcstats.outputs import output_lock

    with output_lock(tmp_path / "r"):
        result = runner.invoke(app, ["report", str(study), "--kind", "summary", "--out",
                                     str(tmp_path / "r")])
    assert result.exit_code == 1
    assert f"{tmp_path / 'r'} is being written by another command (pid {os.getpid()})" in \
        result.output
    assert not (tmp_path / "r").exists()


def test_example_study_and_its_report_twice_in_a_row(tmp_path):
    """README's first command twice: the example study is rewritten, its report kept, then
    rewritten; a folder that is not an example study is refused."""
    from hrcstats.datasets import make_example_study

    folder = tmp_path / "example-study"
    kwargs = {"seed": 3, "games_per_block": 2, "training_sessions": 1,
              "participants_per_group": 2, "surveys": False}
    for _ in range(2):
        make_example_study(folder, **kwargs)
        build_report(folder, kind="summary")
        assert (folder / "report" / "index.html").is_file()
    assert sorted(p.name for p in folder.iterdir()) == [MARKER, "games_info", "report",
                                                        "study.toml"]
    (tmp_path / "mine").mkdir()
    (tmp_path / "mine" / "thesis.tex").write_text("x")
    with pytest.raises(OutputError, match=r"hrcstats example-study did not write \(thesis.tex\)"):
        make_example_study(tmp_path / "mine", **kwargs)
    assert (tmp_path / "mine" / "thesis.tex").read_text() == "x"


# ---- report.toml values -------------------------------------------------------------------------

@pytest.mark.parametrize(("toml", "message"), [
    ('title = 5\n' + OVERVIEW, r"title = 5 must be a text"),
    ('description = ["x"]\n' + OVERVIEW, r"description = \['x'\] must be a text"),
    ('[options]\ntr = 0.9\n' + OVERVIEW,
     r"\[options\]: tr = 0\.9 must be from 0 \(inclusive\) to 0\.5 \(exclusive\)"),
    ('[[sections]]\nid = "robust_anova"\ntr = -0.1\n',
     r"\[\[sections\]\] entry 1 \(id = 'robust_anova'\): tr = -0\.1 must be from 0"),
    ('[[sections]]\nid = "robust_anova"\nnboot = -5\n',
     r"entry 1 \(id = 'robust_anova'\): nboot = -5 must be from 1 \(inclusive\) to 100000"),
    ('[[sections]]\nid = "robust_anova"\nnboot = 1000000\n',
     r"nboot = 1000000 must be .* \(beyond 100,000 resamples the Monte Carlo error"),
    ('[[sections]]\nid = "robust_anova"\nseed = -1\n', r"seed = -1 must be from 0"),
    ('[[sections]]\nid = "data_notes"\nmax_notes = -1\n',
     r"entry 1 \(id = 'data_notes'\): max_notes = -1 must be at least 0"),
    ('[[sections]]\nid = "heatmaps"\ncell_m = 0.0\n',
     r"cell_m = 0\.0 must be from 0 \(exclusive\)"),
    ('[[sections]]\nid = "heatmaps"\ncell_m = 5.0\n', r"cell_m = 5\.0 must be from 0"),
    ('[[sections]]\nid = "mann_whitney"\ngroup_order = ["TL"]\n',
     r"group_order = \['TL'\] must name two different groups"),
    ('[[sections]]\nid = "mann_whitney"\ngroup_order = ["TL", "TL"]\n',
     r"must name two different groups"),
])
def test_report_toml_values_out_of_range_are_errors(tmp_path, toml, message):
    """Before: each of these was accepted (title = 5 printed as '5', tr = 0.9 trimmed
    everything, nboot = -5 ran no resample, max_notes = -1 dropped the last note)."""
    kind = _kind(tmp_path / "k", "x", toml)
    with pytest.raises(KindError) as info:
        load_kind(kind)
    assert str(info.value).startswith(f"{kind / 'report.toml'}: ")
    assert re.search(message, str(info.value)), str(info.value)


def test_group_order_is_checked_against_the_study(study, tmp_path):
    """Before: group_order = ["TL", "Control"] fell back to the study's order without a
    word."""
    kind = _kind(tmp_path / "k", "x", '[options]\ngroup_order = ["TL", "Control"]\n'
                 '[[sections]]\nid = "mann_whitney"\n')
    with pytest.raises(KindError, match=r"report\.toml: \[options\]: group_order = \['TL', "
                       r"'Control'\] names group 'Control', which the study does not have \(its "
                       r"groups: NoTL, TL\)"):
        build_report(study, out_dir=tmp_path / "r", kind=kind)
    kind = _kind(tmp_path / "k2", "x", '[[sections]]\nid = "mann_whitney"\n'
                 'group_order = ["NoTl", "TL"]\n')
    with pytest.raises(KindError, match=r"\[\[sections\]\] id = 'mann_whitney': group_order"):
        build_report(study, out_dir=tmp_path / "r", kind=kind)
    assert not (tmp_path / "r").exists()


def test_cell_m_too_small_for_memory_is_refused_naming_the_size(study, tmp_path):
    """Before: cell_m = 1e-7 tried to allocate a grid of 24 TiB."""
    kind = _kind(tmp_path / "k", "x", '[[sections]]\nid = "heatmaps"\ncell_m = 1e-7\n')
    with pytest.raises(KindError) as info:
        build_report(study, out_dir=tmp_path / "r", kind=kind)
    message = str(info.value)
    assert message.startswith(f"{kind / 'report.toml'}: [[sections]] id = 'heatmaps': cell_m = "
                              "1e-07 needs a grid of 1,820,000 x 1,810,000 = "
                              "3,294,200,000,000 cells (24.0 TiB for its counts alone)")
    assert "choose cell_m >= 0.00036 m" in message


@pytest.mark.parametrize(("code", "words"), [(errno.EROFS, "the disk is read-only"),
                                             (errno.ENOSPC, "the disk is full"),
                                             (errno.EACCES, "permission denied")])
def test_report_on_a_read_only_or_full_disk_is_a_one_line_error(study, tmp_path, monkeypatch,
                                                               code, words):
    """Before: OSError 30 and 28 were tracebacks."""
    import hrcstats.report.render as render

    def refuse(*args, **kwargs):
        raise OSError(code, os.strerror(code))

    monkeypatch.setattr(render, "_write_csv", refuse)
    out = tmp_path / "r"
    result = runner.invoke(app, ["report", str(study), "--kind", "summary", "--out", str(out)])
    assert result.exit_code == 1
    assert result.output.strip().splitlines()[-1].startswith(f"error: cannot write {out}: {words}")
    assert sorted(p.name for p in tmp_path.iterdir()) == ["study"]
