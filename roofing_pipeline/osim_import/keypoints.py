"""Map the 14 dataset keypoints onto an OpenSim model's joints (written to model.toml).

Each keypoint is a joint centre (the joint's child frame) and the rotation of a child body
relative to a parent body. The joints are found by name, as full-body OpenSim models name
them (Rajagopal, Hamner/gait2392, Pose2Sim: hip_r, walker_knee_r or knee_r, ankle_r, back,
acromial_r or shoulder_r, elbow_r, radius_hand_r or wrist_r); the user can edit the result.
A keypoint no joint matches is absent from the model (an arm-less model such as gait2354 has
no shoulders, elbows or wrists): model.toml names it in a comment, and the dataset writes it
as NaN (docs/models.md).
"""

from __future__ import annotations

import re

from roofing_pipeline.model.definition import KEYPOINT_ORDER, KeypointDef, missing_keypoints
from roofing_pipeline.osim.document import JointRecord, OsimDocument

# (keypoint, joint name patterns, hinge); "{s}" is r or l. First match wins.
_PATTERNS = {
    "hip": ([r"hip_{s}$", r"^{s}_?hip$", r"^hip_{side}$"], False),
    "knee": ([r"knee.*_{s}$", r"^{s}_?knee", r"knee_{side}$"], True),
    "ankle": ([r"ankle.*_{s}$", r"^{s}_?ankle", r"ankle_{side}$"], False),
    "shoulder": (
        [r"acromial_{s}$", r"shoulder.*_{s}$", r"^{s}_?shoulder", r"glenohumeral_{s}$"],
        False,
    ),
    "elbow": ([r"elbow.*_{s}$", r"^{s}_?elbow", r"elbow_{side}$"], True),
    "wrist": ([r"radius_hand_{s}$", r"wrist.*_{s}$", r"^{s}_?wrist", r"hand_{s}$"], False),
}
_BACK = [r"^back$", r"lumbar", r"L5_S1", r"^spine", r"pelvis_torso"]
# Ankle rotations are those of the foot: the calcaneus, below the subtalar joint.
_FOOT_BODY = r"^calcn_{s}$"


def _filled(patterns: list[str], side: str | None) -> list[str]:
    """The patterns with the side filled in ("{s}": r or l, "{side}": right or left)."""
    words = {"s": side or "", "side": {"r": "right", "l": "left"}.get(side or "", "")}
    return [pattern.format(**words) for pattern in patterns]


def _find(doc: OsimDocument, patterns: list[str], side: str | None) -> JointRecord | None:
    for pattern in _filled(patterns, side):
        regex = re.compile(pattern, re.IGNORECASE)
        for joint in doc.joints:
            if regex.search(joint.name):
                return joint
    return None


def _foot(doc: OsimDocument, ankle: JointRecord, side: str) -> str:
    regex = re.compile(_FOOT_BODY.format(s=side), re.IGNORECASE)
    for body in doc.bodies:
        if regex.search(body.name):
            return body.name
    return ankle.child.body


def map_keypoints(doc: OsimDocument) -> tuple[KeypointDef, ...]:
    """The keypoints `doc`'s joints match, in KEYPOINT_ORDER; the others are left out (the
    pelvis, the root joint, is always there)."""
    root = doc.root_joint()
    found: dict[str, KeypointDef] = {
        "pelvis": KeypointDef("pelvis", root.name, "world", root.child.body)
    }
    back = _find(doc, _BACK, None)
    if back is not None:
        found["back"] = KeypointDef("back", back.name, back.parent.body, back.child.body)
    for side in ("r", "l"):
        for part, (patterns, hinge) in _PATTERNS.items():
            name = f"{side}_{part}"
            joint = _find(doc, patterns, side)
            if joint is not None:
                child = _foot(doc, joint, side) if part == "ankle" else joint.child.body
                found[name] = KeypointDef(name, joint.name, joint.parent.body, child, hinge)
    return tuple(found[name] for name in KEYPOINT_ORDER if name in found)


def missing_keypoints_comment(keypoints: tuple[KeypointDef, ...]) -> list[str]:
    """model.toml comment lines naming the keypoints no joint matched (none: one line)."""
    missing = missing_keypoints(tuple(k.name for k in keypoints))
    if not missing:
        return ["# Every one of the 14 keypoints matched a joint."]
    return [
        f"# Missing keypoints (no joint matched): {', '.join(missing)}.",
        "# export-h5 writes them as NaN (keypoints_present false); to-kinematicnet, which needs",
        "# all 14, refuses such a dataset. To add one, write its [[keypoints]] table in its",
        "# place in the order above (docs/models.md).",
    ]


def keypoints_toml(keypoints: tuple[KeypointDef, ...]) -> str:
    """The [[keypoints]] tables of model.toml."""
    out = []
    for kp in keypoints:
        out += [
            "[[keypoints]]",
            f'name = "{kp.name}"',
            f'joint = "{kp.joint}"',
            f'parent_body = "{kp.parent_body}"',
            f'child_body = "{kp.child_body}"',
        ]
        out += ["hinge = true"] if kp.hinge else []
        out.append("")
    return "\n".join(out)
