"""The session file's schema: every key misspelt once and every value given a wrong type once
is refused in one line (exit 2) before any work; names that are paths are refused; settings
are judged alike from a session, a --config file and a flag; reversed ranges say so."""

from __future__ import annotations

import copy
import json
from pathlib import Path

import pytest

from roofing_pipeline.cli import main
from roofing_pipeline.config.schema import doc_rows
from roofing_pipeline.config.session import SETTINGS_OWNERS, load_session
from roofing_pipeline.errors import ConfigError, MarkerError, OutputError
from roofing_pipeline.markers.cleaning import CleanSettings, clean_markers
from roofing_pipeline.markers.io import read_markers
from roofing_pipeline.session.runner import subject_folder, trial_folder

REPO = Path(__file__).resolve().parents[1]


def _value(v) -> str:
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{json.dumps(k)} = {_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list):
        return "[" + ", ".join(_value(x) for x in v) + "]"
    return json.dumps(v)  # a JSON string or number is a TOML one


def _toml(doc: dict) -> str:
    """TOML of a session document: tables, [[subjects]] and [[subjects.trials]] arrays."""
    lines = []
    for table, body in doc.items():
        if table == "settings" and isinstance(body, dict):
            for name, values in body.items():
                lines += [f"[settings.{name}]", *(f"{k} = {_value(v)}" for k, v in values.items())]
        elif table == "subjects" and isinstance(body, list):
            for subject in body:
                lines.append("[[subjects]]")
                trials = subject.get("trials", [])
                lines += [f"{k} = {_value(v)}" for k, v in subject.items() if k != "trials"]
                if not isinstance(trials, list):
                    lines.append(f"trials = {_value(trials)}")
                    continue
                for trial in trials:
                    lines.append("[[subjects.trials]]")
                    lines += [f"{k} = {_value(v)}" for k, v in trial.items()]
        elif isinstance(body, dict):
            lines += [f"[{table}]", *(f"{k} = {_value(v)}" for k, v in body.items())]
        else:
            lines.append(f"{table} = {_value(body)}")  # a table given as a value
    return "\n".join(lines) + "\n"


@pytest.fixture(scope="module")
def valid(tmp_path_factory) -> tuple[Path, dict]:
    """A session folder with (empty) files, and a document using every key of the schema."""
    folder = tmp_path_factory.mktemp("schema")
    for name in ("static.c3d", "t1.c3d", "cal.xcp", "cam_0.avi", "cam_1.avi"):
        (folder / name).write_bytes(b"")
    trial = {
        "name": "t1", "c3d": "t1.c3d", "calibration": "cal.xcp",
        "videos": {"cam_0": "cam_0.avi", "cam_1": "cam_1.avi"},
        "sync_offset_s": 0.05, "rate_ratio": 1.0, "lab_up": "Z", "units": "mm",
    }  # fmt: skip
    doc = {
        "session": {"name": "s", "model": "human36", "markerset": "plug_in_gait",
                    "lab_up": "Z", "units": "mm"},
        "split": {"train": ["S1"], "val": [], "test": []},
        "settings": {"clean": {"max_gap_s": 0.1}, "ik": {"model_fill": True},
                     "scale": {"refine_iterations": 2}, "export": {"jpeg_quality": 80}},
        "subjects": [{"name": "S1", "static": "static.c3d", "mass_kg": 70.0,
                      "time_range_s": [0.5, 1.5], "lab_up": "Z", "units": "mm",
                      "trials": [trial]}],
    }  # fmt: skip
    return folder, doc


def _write(folder: Path, doc: dict, name: str = "session.toml") -> Path:
    path = folder / name
    path.write_text(_toml(doc))
    return path


def _refused(capsys, path: Path, out: Path, *named: str) -> str:
    """`run` on `path`: exit 2, one line naming the file and each of `named`, no output."""
    assert main(["run", str(path), "-o", str(out), "--no-progress"]) == 2
    err = capsys.readouterr().err
    assert err.count("\n") == 1 and "Traceback" not in err, err
    assert f"error: {path}: " in err, err
    for word in named:
        assert word in err, (word, err)
    assert not out.exists()
    return err


def test_the_valid_document_loads_with_every_key(valid):
    folder, doc = valid
    session = load_session(_write(folder, doc))
    (subject,) = session.subjects
    (trial,) = subject.trials
    assert (subject.mass_kg, subject.time_range_s, subject.units) == (70.0, (0.5, 1.5), "mm")
    assert (trial.sync_offset_s, sorted(trial.videos), trial.units) == (0.05, ["cam_0", "cam_1"],
                                                                        "mm")  # fmt: skip
    assert session.settings.ik.model_fill and session.settings.export.jpeg_quality == 80
    assert session.settings.origins["clean.max_gap_s"].endswith("[settings.clean]")


def _misspelt(key: str, known) -> str:
    """A near miss: two letters swapped (or an extra 's' when that gives a known key)."""
    wrong = key[0] + key[2] + key[1] + key[3:] if len(key) > 2 else key + "x"
    return wrong if wrong not in known and wrong != key else key + "s"


def _key_paths(doc: dict):
    """(path, key) of every key of the document, table names included; cameras left out
    (they are free names: a misspelt camera is another camera)."""
    for table, body in doc.items():
        yield (), table
        if isinstance(body, dict):
            for key, value in body.items():
                yield (table,), key
                if table == "settings":
                    for inner in value:
                        yield (table, key), inner
        else:
            for key, value in body[0].items():
                yield (table, 0), key
                if key == "trials":
                    for inner in value[0]:
                        yield (table, 0, "trials", 0), inner


def _at(doc: dict, path: tuple):
    node = doc
    for step in path:
        node = node[step]
    return node


def test_every_key_misspelt_once_is_refused_naming_it(valid, capsys, tmp_path):
    folder, doc = valid
    cases = list(_key_paths(doc))
    assert len(cases) >= 35
    for path, key in cases:
        mutated = copy.deepcopy(doc)
        parent = _at(mutated, path)
        wrong = _misspelt(key, parent)
        parent[wrong] = parent.pop(key)
        err = _refused(capsys, _write(folder, mutated, "typo.toml"), tmp_path / "out", wrong)
        assert "unknown" in err, err


def test_every_value_of_a_wrong_type_once_is_refused_naming_its_key(valid, capsys, tmp_path):
    folder, doc = valid
    wrong_of = {str: 12, float: "fast", int: "three", bool: "yes", list: 7, dict: "x"}
    cases = 0
    for path, key in _key_paths(doc):
        parent = _at(doc, path)
        if not path or path == ("settings",) or key == "trials":
            continue  # tables, checked as tables by the misspellings
        mutated = copy.deepcopy(doc)
        _at(mutated, path)[key] = wrong_of[type(parent[key])]
        _refused(capsys, _write(folder, mutated, "type.toml"), tmp_path / "out", key)
        cases += 1
    assert cases > 25


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda d: d["session"].update(modle="human36"),
         "unknown key 'modle' in [session]; did you mean 'model'?"),
        (lambda d: d["subjects"][0].update(mass_kgg=70),
         "unknown key 'mass_kgg' in [[subjects]] 'S1'; did you mean 'mass_kg'?"),
        (lambda d: d["subjects"][0]["trials"][0].update(sync_ofset_s=0.1),
         "unknown key 'sync_ofset_s' in [[subjects.trials]] 'S1'/'t1'; did you mean "
         "'sync_offset_s'?"),
        (lambda d: d.update(splits=d.pop("split")),
         "unknown table [splits]; did you mean [split]?"),
        (lambda d: d.update(sesion=d.pop("session")),
         "unknown table [sesion]; did you mean [session]?"),
        (lambda d: d["subjects"][0]["trials"][0].update(vidoes=d["subjects"][0]["trials"][0].pop(
            "videos")), "unknown key 'vidoes'"),
        (lambda d: d["subjects"][0]["trials"][0].update(rate_ratio="fast"),
         "[[subjects.trials]] 'S1'/'t1' rate_ratio must be a number > 0, got 'fast'"),
        (lambda d: d["subjects"][0]["trials"][0].update(rate_ratio=0),
         "rate_ratio must be a number > 0, got 0"),
        (lambda d: d["settings"]["clean"].update(max_gap_s=-1.0),
         "[settings.clean] max_gap_s must be a number >= 0, got -1.0"),
        (lambda d: d["settings"]["clean"].update(min_support=0),
         "[settings.clean] min_support must be a whole number >= 2, got 0"),
        (lambda d: d["subjects"][0].update(time_range_s=[1.5, 0.5]),
         "[[subjects]] 'S1' time_range_s is reversed: [1.5, 0.5]"),
        (lambda d: d["subjects"][0]["trials"].append(dict(d["subjects"][0]["trials"][0])),
         "[[subjects]] 'S1' has two trials named 't1'"),
        (lambda d: d["session"].update(model="humann36"),
         "[session] no model named 'humann36' (known: human36, pose2sim)"),
        (lambda d: d["session"].update(markerset="plug_in_gate"),
         "[session] no markersets entry named 'plug_in_gate'"),
        (lambda d: d["split"].update(test=["S1"]),
         "[split] test names subject 'S1' and in train: a subject belongs to one part"),
        (lambda d: d["split"].update(train=["S1", "S1"]),
         "[split] train names subject 'S1' twice"),
        (lambda d: d["split"].update(val=["S2"]), "[split] val names unknown subject 'S2'"),
    ],
)  # fmt: skip
def test_the_issue_s_typos_and_values_are_refused_in_one_line(valid, capsys, tmp_path, edit,
                                                              message):  # fmt: skip
    folder, doc = valid
    mutated = copy.deepcopy(doc)
    edit(mutated)
    _refused(capsys, _write(folder, mutated, "case.toml"), tmp_path / "out", message)


def test_nan_and_inf_settings_are_refused(valid, capsys, tmp_path):
    folder, doc = valid
    for text in ("high_error_m = nan", "high_error_m = inf", "jump_deg = -inf"):
        path = _write(folder, doc, "nan.toml")
        path.write_text(path.read_text().replace("model_fill = true", text))
        _refused(capsys, path, tmp_path / "out", "[settings.ik]", text.split(" =")[0])


@pytest.mark.parametrize(
    ("where", "name"),
    [("trial", "../../../escaped_trial"), ("subject", "/tmp/absolute_subject"),
     ("camera", "../cam"), ("trial", "t\x01")],
)  # fmt: skip
def test_names_that_are_paths_are_refused_and_nothing_is_written(valid, capsys, tmp_path, where,
                                                                 name):  # fmt: skip
    folder, doc = valid
    mutated = copy.deepcopy(doc)
    subject = mutated["subjects"][0]
    if where == "trial":
        subject["trials"][0]["name"] = name
    elif where == "subject":
        subject["name"], mutated["split"]["train"] = name, [name]
    else:
        subject["trials"][0]["videos"] = {name: "cam_0.avi"}
    run = tmp_path / "deep" / "er" / "run"
    before = [p.name for p in tmp_path.rglob("*")]
    err = _refused(capsys, _write(folder, mutated, "names.toml"), run, "must be a plain name")
    assert "letters, digits" in err
    assert set(p.name for p in tmp_path.rglob("*")) - set(before) <= {"deep", "er"}
    assert not list(tmp_path.parent.glob("escaped_trial*"))


def test_an_output_path_from_a_name_never_leaves_its_folder(tmp_path):
    run = tmp_path / "run"
    assert trial_folder(run, "S1", "t1") == run / "trials" / "S1" / "t1"
    for subject, trial in (("S1", "../../../escaped_trial"), ("..", "..")):
        with pytest.raises(OutputError, match="is outside the output folder"):
            trial_folder(run, subject, trial)
    with pytest.raises(OutputError, match="is outside the output folder"):
        subject_folder(run, "/tmp/absolute_subject")


def test_reversed_time_ranges_say_reversed_everywhere(capsys, tmp_path):
    for command in (["scale", "x.c3d", "-o", str(tmp_path / "s")],
                    ["ik", "x.c3d", "--subject", "s", "-o", str(tmp_path / "t")]):  # fmt: skip
        assert main([*command, "--time-range", "1.5", "0.5"]) == 2
        err = capsys.readouterr().err
        assert "--time-range 1.5 0.5 is reversed: the start must come before the end" in err
    from roofing_pipeline.markers.time_range import frames_in_range

    with pytest.raises(MarkerError, match=r"walk\.trc: time range 1.5-0.5 s is reversed"):
        frames_in_range([0.0, 1.0, 2.0], (1.5, 0.5), source="walk.trc")


def test_settings_are_judged_alike_from_a_file_a_flag_and_code(tmp_path, capsys):
    config = tmp_path / "c.toml"
    config.write_text("[settings.clean]\nmax_gap_s = -1.0\n")
    assert main(["ik", "x.c3d", "--subject", "s", "-o", str(tmp_path / "o"),
                 "--config", str(config)]) == 2  # fmt: skip
    err = capsys.readouterr().err
    assert f"{config}: [settings.clean] max_gap_s must be a number >= 0, got -1.0" in err
    with pytest.raises(SystemExit):
        main(["ik", "x.c3d", "--subject", "s", "-o", "o", "--max-gap-s", "-1"])
    assert "--max-gap-s: must be zero or positive" in capsys.readouterr().err
    with pytest.raises(ConfigError, match=r"settings.clean.max_gap_s must be a number >= 0"):
        CleanSettings(max_gap_s=-1.0)
    with pytest.raises(ConfigError, match=r"settings.clean.min_support must be a whole number"):
        CleanSettings(min_support=0)


def test_a_cut_off_above_nyquist_names_the_trial_and_where_the_setting_came_from(
    real_data, valid, tmp_path, capsys
):
    movement = real_data / "pycgm" / "Movement_trial.c3d"  # 120 Hz
    out = tmp_path / "m.trc"
    assert main(["markers", "clean", str(movement), "-o", str(out), "--lowpass-hz", "70"]) == 2
    err = capsys.readouterr().err
    assert f"{movement}: settings.clean.lowpass_hz 70 Hz (from --lowpass-hz) must be below " \
           "the Nyquist frequency 60 Hz" in err and not out.exists()  # fmt: skip
    folder, doc = valid
    mutated = copy.deepcopy(doc)
    mutated["settings"]["clean"]["lowpass_hz"] = 70
    session = load_session(_write(folder, mutated, "lowpass.toml"))
    with pytest.raises(MarkerError, match=rf"from {folder / 'lowpass.toml'} \[settings.clean\]"):
        clean_markers(read_markers(movement), settings=session.settings.clean,
                      origins=session.settings.origins)  # fmt: skip


def test_docs_session_file_md_holds_the_schema():
    text = (REPO / "docs" / "session_file.md").read_text()
    rows = [line for line in text.splitlines() if line.startswith("| `")]
    assert rows == doc_rows(SETTINGS_OWNERS)


def test_the_example_of_docs_session_file_md_passes_the_schema():
    from roofing_pipeline import toml_compat
    from roofing_pipeline.config.schema import check_document

    text = (REPO / "docs" / "session_file.md").read_text()
    example = text.split("```toml\n", 1)[1].split("```", 1)[0]
    check_document(toml_compat.loads(example), Path("session.toml"), SETTINGS_OWNERS)
