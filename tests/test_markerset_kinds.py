"""Marker classes (landmark, technical, unfollowed): a set's `kind` and `note` per marker.

The class is how the trial verdict judges a marker (docs/report.md); a set may name it per
marker (`kind`, with a `note`), else it follows the IK weights as OpenSim's setups encode trust.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from roofing_pipeline.errors import MarkerSetError
from roofing_pipeline.model.markerset import marker_kinds
from roofing_pipeline.model.markerset_io import load_markerset, write_markerset

SET = """
[markerset]
name = "kinds"
[[markers]]
name = "ASIS"
body = "pelvis"
offset_m = [0.0, 0.0, 0.1]
weight = 10.0
anatomical = false
[[markers]]
name = "Wand"
body = "pelvis"
offset_m = [0.0, 0.1, 0.1]
weight = 1.0
anatomical = false
[[markers]]
name = "Acromion"
body = "pelvis"
offset_m = [0.0, 0.4, 0.1]
weight = 0.5
anatomical = false
[[markers]]
name = "Knee"
body = "pelvis"
offset_m = [0.0, -0.4, 0.1]
weight = 0.5
anatomical = true
[[markers]]
name = "Off"
body = "pelvis"
offset_m = [0.0, -0.4, 0.0]
weight = 0.0
anatomical = false
"""


def _write(tmp_path: Path, text: str) -> Path:
    path = tmp_path / "set.toml"
    path.write_text(text)
    return path


def test_classes_follow_the_weights_as_opensim_setups_encode_trust(tmp_path):
    """Gait2354's weights: pelvis 10 (landmark), clusters 1 (technical), acromia 0.5 and
    below (unfollowed); an anatomical (fixed) marker is a landmark; weight 0 is not tracked."""
    kinds = marker_kinds(load_markerset(_write(tmp_path, SET)))
    assert kinds == {
        "ASIS": "landmark", "Wand": "technical", "Acromion": "unfollowed", "Knee": "landmark",
    }  # fmt: skip


def test_a_named_kind_wins_and_reads_back_with_its_note(tmp_path):
    text = SET.replace(
        "weight = 0.5\nanatomical = false",
        'weight = 0.5\nanatomical = false\nkind = "technical"\nnote = "why: \\"quoted\\""',
    )
    ms = load_markerset(_write(tmp_path, text))
    assert marker_kinds(ms)["Acromion"] == "technical"
    assert ms.marker("Acromion").note == 'why: "quoted"'
    write_markerset(ms, tmp_path / "back.toml")
    assert load_markerset(tmp_path / "back.toml") == ms


@pytest.mark.parametrize(
    ("field", "message"),
    [('kind = "bony"', "kind 'bony' is not one of landmark, technical, unfollowed"),
     ('note = ""', "note must be a non-empty string"), ("kind = 1", "kind must be")],
)  # fmt: skip
def test_bad_kind_or_note_is_a_one_line_error(tmp_path, field, message):
    path = _write(tmp_path, SET.replace("weight = 1.0\nanatomical = false", f"weight = 1.0\n"
                                        f"anatomical = false\n{field}", 1))  # fmt: skip
    with pytest.raises(MarkerSetError) as info:
        load_markerset(path)
    assert message in str(info.value) and str(path) in str(info.value)
