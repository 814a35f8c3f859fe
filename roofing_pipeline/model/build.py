"""Load a model from its definition: a URDF on a free-flyer root, or an imported OpenSim model."""

from __future__ import annotations

from pathlib import Path

import pinocchio as pin

from roofing_pipeline.errors import ModelError
from roofing_pipeline.model.coordinates import Coordinate, Drive
from roofing_pipeline.model.definition import ModelDefinition, load_model_definition
from roofing_pipeline.model.human import ROOT_JOINT, HumanModel, check_definition
from roofing_pipeline.model.osim_tree import build_osim_model
from roofing_pipeline.model.root import lab_zxy_root


def build_human_model(
    definition: ModelDefinition | None = None,
    *,
    urdf_path: str | Path | None = None,
    urdf_xml: str | None = None,
) -> HumanModel:
    """Load a model: the definition's URDF (or `urdf_path`, or the text `urdf_xml`) on a
    free-flyer root, or the definition's OpenSim model.

    With `urdf_xml`, `urdf_path` names where that text lives or will be written.
    """
    definition = definition or load_model_definition()
    if definition.kind == "osim":
        return build_osim_model(definition)
    path = Path(urdf_path) if urdf_path is not None else definition.urdf_path()
    if urdf_xml is None and not path.is_file():
        raise ModelError(f"{path}: URDF not found")
    try:
        if urdf_xml is not None:
            model = pin.buildModelFromXML(urdf_xml, pin.JointModelFreeFlyer())
        else:
            model = pin.buildModelFromUrdf(str(path), pin.JointModelFreeFlyer())
    except (RuntimeError, ValueError) as exc:
        raise ModelError(f"{path}: cannot be read as a URDF ({exc})") from None
    model.names[1] = ROOT_JOINT if model.names[1] != ROOT_JOINT else model.names[1]
    coordinates = tuple(
        Coordinate(
            name=model.names[j],
            rotational=True,
            range=(
                float(model.lowerPositionLimit[model.joints[j].idx_q]),
                float(model.upperPositionLimit[model.joints[j].idx_q]),
            ),
        )
        for j in range(2, model.njoints)
    )
    drives = tuple(Drive(joint_id=j, coordinate=j - 2) for j in range(2, model.njoints))
    human = HumanModel(model, definition, path, coordinates, drives, lab_zxy_root())
    check_definition(human)
    return human
