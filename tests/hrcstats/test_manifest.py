"""The Manifest: study.toml parsed and written by one object, and the [design] geometry keys."""

from __future__ import annotations

import tomllib

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from hrcstats import StudyError, load_study
from hrcstats.manifest import DEFAULT_GOAL, DEFAULT_WORKSPACE, Design, Manifest, Survey, Team


def _manifest(**changes) -> Manifest:
    base = dict(
        design=Design(groups=("NoTL", "TL"), test_block_labels=("Baseline", "2"),
                      games_per_block=2),
        participants=(Team("P01", "games_info/run P01", "NoTL"),
                      Team("P02", "games_info/run_P02", "TL", label="second")),
        references=(Team("expert", "games_info/run_expert"),),
        surveys=(Survey("surveys/q1.csv", {"instruments": ["ipip50"], "occasion": "pre",
                                           "columns": {"Q 1": "ipip50:1"}}),),
        title="Pilot",
    )
    return Manifest(**{**base, **changes})


def test_round_trip_of_a_full_manifest():
    m = _manifest(design=Design(groups=("TL", "NoTL"), normalize_distance_by="block_max",
                                position_tolerance_m=0.01, goal=(-0.264, 0.242),
                                workspace=((-0.359, -0.179), (0.160, 0.340))),
                  source="mcap")
    assert Manifest.parse(m.to_toml()) == m
    assert Manifest.parse(m.to_toml(header=["written by a test", "seed 3"])) == m


def test_the_game_definition_is_always_written_and_defaults_are_not():
    text = _manifest().to_toml()
    raw = tomllib.loads(text)
    assert raw["design"]["goal"] == list(DEFAULT_GOAL)
    assert raw["design"]["workspace"] == [list(r) for r in DEFAULT_WORKSPACE]
    assert "max_game_s = 30.0\nstep_s = 0.2\n" in text
    assert "normalize_distance_by" not in text and "tolerance" not in text
    assert raw["participants"][0] == {"id": "P01", "group": "NoTL", "run": "games_info/run P01"}
    assert raw["surveys"][0]["columns"] == {"Q 1": "ipip50:1"}


ODD = ['say "hi"', "back\\slash", "C:\\Users\\me\\My Study\\run 1", "Κωδικός Συμμετέχοντα ",
       "tab\there", "line\nbreak", "del\x7f", "nul\x00", "emoji \U0001f916", "'single'",
       "#not a comment", "trailing\\"]


@pytest.mark.parametrize("text", ODD)
def test_odd_strings_survive_the_round_trip(text):
    # ids are safe file names (issue 22); every other string may be anything
    m = _manifest(title=text, participants=(Team("P01", text, "NoTL", label=text),),
                  surveys=(Survey(text, {text: text, "columns": {text: text}}),))
    again = Manifest.parse(m.to_toml())
    assert again == m
    assert again.participants[0].path == text and again.surveys[0].options[text] == text


@settings(max_examples=200, deadline=None)
@given(st.text(max_size=30), st.text(min_size=1, max_size=30))
def test_any_text_survives_the_round_trip(title, path):
    m = _manifest(title=title, participants=(Team("P01", path, "NoTL"),))
    assert Manifest.parse(m.to_toml()) == m


def test_a_hand_written_manifest_with_odd_strings():
    # written by hand the way people write TOML: literal strings, escapes, unicode, spaces
    text = """\ufeff
format = "hrcstats-study/1"
title = 'Pilot "A" \\ study'
[design]
groups = ["No TL", "TL \\u00e9"]
[source]
kind = "ros1-csv"
[[participants]]
id = "Π01"
group = "No TL"
run = 'C:\\data\\my runs\\P 01'
[[participants]]
id = 2
group = "TL é"
run = "runs/\\"quoted\\""
[[surveys]]
file = "surveys/ερωτηματολόγιο 1.csv"
columns = { "Q6 [x]" = "ipip50:1" }
"""
    m = Manifest.parse(text)
    assert m.title == 'Pilot "A" \\ study'
    assert m.design.groups == ("No TL", "TL é")
    assert [t.id for t in m.participants] == ["Π01", "2"]
    assert m.participants[0].path == "C:\\data\\my runs\\P 01"
    assert m.participants[1].path == 'runs/"quoted"'
    assert m.surveys[0].file == "surveys/ερωτηματολόγιο 1.csv"
    assert dict(m.surveys[0].options) == {"columns": {"Q6 [x]": "ipip50:1"}}
    assert Manifest.parse(m.to_toml()) == m


def test_every_problem_of_a_manifest_is_listed():
    text = _manifest().to_toml().replace('group = "TL"', 'group = "X"').replace(
        'id = "P02"', 'id = "P01"')
    with pytest.raises(StudyError) as info:
        Manifest.parse(text)
    assert len(info.value.problems) == 1  # P02's entry is dropped for its group
    assert "in group 'X', which [design] groups does not declare" in info.value.problems[0]
    with pytest.raises(StudyError, match="format = 'x' is not understood"):
        Manifest.parse('format = "x"\n')
    with pytest.raises(StudyError, match="not valid TOML"):
        Manifest.parse("format = \n")


def test_read_names_the_file(tmp_path):
    (tmp_path / "study.toml").write_text('format = "hrcstats-study/1"\n[design]\n')
    with pytest.raises(StudyError) as info:
        Manifest.read(tmp_path)
    assert all(p.startswith(str(tmp_path / "study.toml")) for p in info.value.problems)
    _manifest().write(tmp_path)
    assert Manifest.read(tmp_path / "study.toml") == _manifest()


# ---- [design] goal and workspace ----------------------------------------------------------

def _with_design_lines(study, lines: str) -> None:
    path = study / "study.toml"
    path.write_text(path.read_text().replace("[design]\n", f"[design]\n{lines}\n", 1))


def test_the_geometry_defaults_to_the_original_study(tiny_study):
    design = load_study(tiny_study).design
    assert design.goal == (-0.265, 0.251)
    assert design.workspace == ((-0.356, -0.174), (0.162, 0.343))


def test_the_geometry_is_read_from_the_design(tiny_study):
    path = tiny_study / "study.toml"
    lines = [ln for ln in path.read_text().splitlines()
             if not ln.startswith(("goal =", "workspace ="))]
    path.write_text("\n".join(lines) + "\n")
    assert load_study(tiny_study).design.goal == DEFAULT_GOAL  # absent: the default
    _with_design_lines(tiny_study, "goal = [-0.264, 0.242]\n"
                                   "workspace = [[-0.359, -0.179], [0.160, 0.340]]")
    design = load_study(tiny_study).design
    assert design.goal == (-0.264, 0.242)
    assert design.workspace == ((-0.359, -0.179), (0.16, 0.34))


@pytest.mark.parametrize(
    ("lines", "message"),
    [
        ("goal = [-0.265]", r"goal must be \[x, y\], two finite numbers of metres within \+-10, "
                            r"got \[-0.265\]"),
        ('goal = ["a", 0.2]', r"goal must be \[x, y\]"),
        ("goal = [true, 0.2]", r"goal must be \[x, y\]"),
        ("goal = [nan, 0.2]", r"goal must be \[x, y\]"),
        ("goal = [-265.0, 251.0]", r"within \+-10, got \[-265.0, 251.0\]"),
        ("goal = 0.25", r"goal must be \[x, y\]"),
        ("workspace = [[-0.3, -0.1]]", r"workspace must be \[\[x min, x max\], \[y min, y max\]\]"),
        ("workspace = [[-0.1, -0.3], [0.1, 0.3]]",
         r"workspace: the x range must go from the smaller to the larger value"),
        ("workspace = [[-0.3, -0.1], [0.3, 0.3]]", r"the y range must go"),
        ("goal = [0.0, 0.0]", r"goal \[0.0, 0.0\] lies outside the workspace "
                              r"\[\[-0.356, -0.174\], \[0.162, 0.343\]\]"),
        ("workspace = [[-0.2, -0.1], [0.1, 0.2]]", r"goal \[-0.265, 0.251\] lies outside"),
    ],
)
def test_bad_geometry_is_a_clear_error(tiny_study, lines, message):
    path = tiny_study / "study.toml"
    kept = [ln for ln in path.read_text().splitlines()
            if not ln.startswith(("goal =", "workspace ="))]
    path.write_text("\n".join(kept) + "\n")
    _with_design_lines(tiny_study, lines)
    with pytest.raises(StudyError, match=message) as info:
        load_study(tiny_study)
    assert len(info.value.problems) == 1
    assert info.value.problems[0].startswith(str(tiny_study / "study.toml"))
