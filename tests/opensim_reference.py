"""OpenSim's own evaluation of Functions, run as a separate process by the tests.

The opensim wheel bundles its own libcasadi, which clashes with the casadi package: whichever is
imported second fails to load. So the tests never import opensim; they run this script:
    python opensim_reference.py REQUESTS.json RESULTS.json
REQUESTS is a list of {"xml": "<SimmSpline ...>", "x": [...]} (one Function element) or
{"model": path, "joint": name, "axis": "rotation2", "x": [...]} (a CustomJoint's TransformAxis);
RESULTS is the list of {"class": concrete class, "value": [...], "slope": [...]}.
"""

from __future__ import annotations

import json
import sys
import tempfile
from pathlib import Path


def _from_xml(osim, xml: str, folder: Path):
    path = folder / "function.xml"
    path.write_text(
        f'<?xml version="1.0" encoding="UTF-8" ?>\n<OpenSimDocument Version="40000">{xml}'
        "</OpenSimDocument>\n"
    )
    return osim.Function.safeDownCast(osim.OpenSimObject.makeObjectFromFile(str(path)))


def _from_model(osim, models: dict, request: dict):
    path = request["model"]
    if path not in models:
        models[path] = osim.Model(path)
    joint = osim.CustomJoint.safeDownCast(models[path].getJointSet().get(request["joint"]))
    spatial = joint.getSpatialTransform()
    for k in range(6):
        if spatial.getTransformAxis(k).getName() == request["axis"]:
            return spatial.getTransformAxis(k).get_function()
    raise KeyError(f"{request['joint']} has no TransformAxis {request['axis']}")


def main(requests_path: str, results_path: str) -> None:
    import opensim as osim

    osim.Logger.setLevelString("off")  # the shared model's meshes are not beside it
    requests = json.loads(Path(requests_path).read_text())
    first = osim.StdVectorInt([0])
    models: dict = {}
    results = []
    with tempfile.TemporaryDirectory() as folder:
        for request in requests:
            if "xml" in request:
                function = _from_xml(osim, request["xml"], Path(folder))
            else:
                function = _from_model(osim, models, request)
            points = [osim.Vector(1, float(v)) for v in request["x"]]
            results.append(
                {
                    "class": function.getConcreteClassName(),
                    "value": [function.calcValue(p) for p in points],
                    "slope": [function.calcDerivative(first, p) for p in points],
                }
            )
    Path(results_path).write_text(json.dumps(results))


if __name__ == "__main__":
    main(sys.argv[1], sys.argv[2])
