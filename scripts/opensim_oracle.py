"""OpenSim as the reference, run in a process of its own: forward kinematics, ScaleTool, IK tool.

The opensim wheel bundles its own libcasadi, which clashes with the casadi package (whichever
loads second fails), so tests and benchmarks never import opensim: they call this script.
    python scripts/opensim_oracle.py REQUESTS.json RESULTS.json
REQUESTS is a list of operations; RESULTS the list of their results, in order:
- {"op": "info", "model": PATH}: coordinates (name, motion type, default, range, locked,
  clamped), bodies (mass, mass centre, inertia xx yy zz xy xz yz), markers (body, location).
- {"op": "fk", "model": PATH, "coordinates": {name: [F values]}, "markers": true,
  "joints": true, "bodies": false}: positions in ground (m) per frame: markers {name: (F, 3)},
  joints {name: {"parent": (F, 3), "child": (F, 3)}}, bodies {name: {"p": (F, 3),
  "R": (F, 3, 3)}}. Coordinates not given keep their default; the state is assembled (couplers).
  With "exact": true, the given values are restored after assembly and the constraints met
  by the dependent coordinates alone; adds "dependents" {name: (F,)} and "constraint_error"
  (F,), OpenSim's largest position-constraint error (QErr) per frame. With "values": true,
  adds "values" {name: (F,)}: every coordinate as OpenSim set it (a locked one keeps its
  default, a clamped one is held in its range, a coupled one follows).
- {"op": "scale", "setup": PATH}: runs ScaleTool(PATH); returns {"seconds", "ok"}.
- {"op": "ik", "setup": PATH}: runs InverseKinematicsTool(PATH); returns {"seconds", "frames"}.
- {"op": "mot_markers", "model": PATH, "mot": PATH, "markers": [names]}: marker positions in
  ground at every row of a .mot (degrees as its header says), {name: (F, 3)}.
- {"op": "read", "kind": "scale" | "ik" | "markerset", "file": PATH}: what OpenSim reads in a
  setup or marker set file (see _read_scale, _read_ik, _read_markerset).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

import numpy as np


def call(requests: list[dict], *, python: str = sys.executable, timeout_s: float = 1800) -> list:
    """Run `requests` through this script in a child process; their results, in order."""
    with tempfile.TemporaryDirectory() as tmp:
        req, res = Path(tmp, "requests.json"), Path(tmp, "results.json")
        req.write_text(json.dumps(requests))
        done = subprocess.run(
            [python, __file__, str(req), str(res)],
            capture_output=True,
            text=True,
            check=False,
            timeout=timeout_s,
        )
        if done.returncode != 0:
            tail = (done.stderr or done.stdout).strip().splitlines()[-5:]
            raise RuntimeError("OpenSim oracle failed: " + " | ".join(tail))
        return json.loads(res.read_text())


def _vec(v) -> list[float]:
    return [v.get(i) for i in range(3)]


def _info(osim, request: dict) -> dict:
    model = osim.Model(request["model"])
    state = model.initSystem()
    coords = []
    for c in model.getCoordinateSet():
        coords.append(
            {
                "name": c.getName(),
                "motion_type": int(c.getMotionType()),
                "default": c.getDefaultValue(),
                "range": [c.getRangeMin(), c.getRangeMax()],
                "locked": bool(c.get_locked()),
                "clamped": bool(c.get_clamped()),
            }
        )
    bodies = {}
    for b in model.getBodySet():
        inertia = b.getInertia()
        moments, products = inertia.getMoments(), inertia.getProducts()
        bodies[b.getName()] = {
            "mass": b.getMass(),
            "mass_center": _vec(b.getMassCenter()),
            "inertia": _vec(moments) + _vec(products),
        }
    markers = {}
    for m in model.getMarkerSet():
        base = m.getParentFrame().findBaseFrame()
        markers[m.getName()] = {
            "body": base.getName(),
            "location": _vec(m.findLocationInFrame(state, base)),
        }
    return {"coordinates": coords, "bodies": bodies, "markers": markers,
            "total_mass": model.getTotalMass(state)}  # fmt: skip


def _constraint_errors(model, state) -> np.ndarray:
    model.realizePosition(state)
    errors = state.getQErr()
    return np.array([errors.get(i) for i in range(state.getNQErr())])


def _solve_dependents(model, state, dependents: list) -> float:
    """Zero OpenSim's own position-constraint errors by moving the dependent coordinates
    alone (Newton steps, finite-difference Jacobian); the largest |error| left."""
    errors = _constraint_errors(model, state)
    for _ in range(5):
        if errors.size == 0 or np.abs(errors).max() < 1e-14:
            break
        J = np.empty((errors.size, len(dependents)))
        for k, c in enumerate(dependents):
            x = c.getValue(state)
            c.setValue(state, x + 1e-6, False)
            J[:, k] = (_constraint_errors(model, state) - errors) / 1e-6
            c.setValue(state, x, False)
        step = np.linalg.lstsq(J, -errors, rcond=None)[0]
        for c, dx in zip(dependents, step, strict=True):
            c.setValue(state, c.getValue(state) + float(dx), False)
        errors = _constraint_errors(model, state)
    return float(np.abs(errors).max(initial=0.0))


def _fk(osim, request: dict) -> dict:
    model = osim.Model(request["model"])
    state = model.initSystem()
    values = request.get("coordinates", {})
    frames = len(next(iter(values.values()))) if values else 1
    coords = model.getCoordinateSet()
    exact = request.get("exact", False)
    dependents = [c for c in coords if c.isDependent(state)]
    out = {"markers": {}, "joints": {}, "bodies": {}}
    if exact:
        out.update(dependents={c.getName(): [] for c in dependents}, constraint_error=[])
    for f in range(frames):
        for name, series in values.items():
            coords.get(name).setValue(state, float(series[f]), False)
        model.assemble(state)
        if exact:
            # assemble() moves every coordinate a little (3e-7 measured on a coupled model)
            # to meet the constraints approximately: restore the values given, then meet the
            # constraints with the dependent coordinates alone.
            for name, series in values.items():
                coords.get(name).setValue(state, float(series[f]), False)
            out["constraint_error"].append(_solve_dependents(model, state, dependents))
            for c in dependents:
                out["dependents"][c.getName()].append(c.getValue(state))
        model.realizePosition(state)
        if request.get("markers", True):
            for m in model.getMarkerSet():
                out["markers"].setdefault(m.getName(), []).append(
                    _vec(m.getLocationInGround(state))
                )
        if request.get("joints", True):
            for j in model.getJointSet():
                entry = out["joints"].setdefault(j.getName(), {"parent": [], "child": []})
                entry["parent"].append(_vec(j.getParentFrame().getPositionInGround(state)))
                entry["child"].append(_vec(j.getChildFrame().getPositionInGround(state)))
        if request.get("bodies", False):
            for b in model.getBodySet():
                X = b.getTransformInGround(state)
                entry = out["bodies"].setdefault(b.getName(), {"p": [], "R": []})
                entry["p"].append(_vec(X.p()))
                R = X.R()
                entry["R"].append([[R.get(i, k) for k in range(3)] for i in range(3)])
        if request.get("values", False):  # what OpenSim set: locked, clamped, coupled
            for c in coords:
                out.setdefault("values", {}).setdefault(c.getName(), []).append(c.getValue(state))
    if request.get("coordinates_out", False):
        out["coordinates"] = {c.getName(): c.getValue(state) for c in coords}
    return out


def _scale(osim, request: dict) -> dict:
    t0 = time.perf_counter()
    # run() also reports false when the MarkerPlacer is off: callers check the files written.
    ok = osim.ScaleTool(request["setup"]).run()
    return {"seconds": time.perf_counter() - t0, "ok": bool(ok)}


def _ik(osim, request: dict) -> dict:
    # The IK tool opens its model_file before it moves to the setup's folder (its marker file
    # after): run it from that folder, as a user in a shell there does.
    os.chdir(Path(request["setup"]).resolve().parent)
    tool = osim.InverseKinematicsTool(request["setup"])
    t0 = time.perf_counter()
    ok = tool.run()
    seconds = time.perf_counter() - t0
    if not ok:
        raise RuntimeError(f"InverseKinematicsTool failed on {request['setup']}")
    table = osim.TimeSeriesTable(tool.getOutputMotionFileName())
    return {"seconds": seconds, "frames": table.getNumRows()}


def _mot_markers(osim, request: dict) -> dict:
    model = osim.Model(request["model"])
    state = model.initSystem()
    storage = osim.Storage(request["mot"])
    if storage.isInDegrees():
        model.getSimbodyEngine().convertDegreesToRadians(storage)
    labels = [storage.getColumnLabels().get(i) for i in range(storage.getColumnLabels().size())]
    coords = model.getCoordinateSet()
    wanted = request.get("markers") or [m.getName() for m in model.getMarkerSet()]
    out = {name: [] for name in wanted}
    for row in range(storage.getSize()):
        data = storage.getStateVector(row).getData()
        for k, label in enumerate(labels[1:]):
            if coords.contains(label):
                coords.get(label).setValue(state, data.get(k), False)
        model.assemble(state)
        model.realizePosition(state)
        for name in wanted:
            out[name].append(_vec(model.getMarkerSet().get(name).getLocationInGround(state)))
    return out


def _tasks(task_set) -> dict:
    """{name: [class, apply, weight, value_type or None, value or None]} of an IKTaskSet."""
    out = {}
    for i in range(task_set.getSize()):
        task = task_set.get(i)
        coordinate = task.getConcreteClassName() == "IKCoordinateTask"
        if coordinate:
            task = osim_module().IKCoordinateTask.safeDownCast(task)
        out[task.getName()] = [
            task.getConcreteClassName(), bool(task.getApply()), task.getWeight(),
            int(task.getValueType()) if coordinate else None,
            task.getValue() if coordinate else None,
        ]  # fmt: skip
    return out


def _range(array) -> list[float]:
    return [array.get(0), array.get(1)]


def _read_scale(osim, path: str) -> dict:
    tool = osim.ScaleTool(path)
    scaler, placer, maker = (
        tool.getModelScaler(),
        tool.getMarkerPlacer(),
        tool.getGenericModelMaker(),
    )
    measurements = {}
    for i in range(scaler.getMeasurementSet().getSize()):
        m = scaler.getMeasurementSet().get(i)
        pairs = [[m.getMarkerPair(k).getMarkerName(j) for j in (0, 1)]
                 for k in range(m.getNumMarkerPairs())]  # fmt: skip
        bodies = {}
        for k in range(m.getBodyScaleSet().getSize()):
            scale = m.getBodyScaleSet().get(k)
            bodies[scale.getName()] = "".join(
                scale.getAxisNames().get(a) for a in range(scale.getAxisNames().getSize())
            )
        measurements[m.getName()] = {"apply": bool(m.getApply()), "pairs": pairs, "bodies": bodies}
    manual = {}
    for i in range(scaler.getScaleSet().getSize()):
        scale = scaler.getScaleSet().get(i)
        factors = scale.getScaleFactors()
        manual[scale.getSegmentName()] = [bool(scale.getApply())] + [
            factors.get(k) for k in range(3)
        ]
    order = scaler.getScalingOrder()
    return {
        "mass": tool.getSubjectMass(), "folder": tool.getPathToSubject(),
        "model_file": maker.getModelFileName(), "marker_set_file": maker.getMarkerSetFileName(),
        "scaler": {"apply": bool(scaler.getApply()), "marker_file": scaler.getMarkerFileName(),
                   "time_range": _range(scaler.getTimeRange()),
                   "order": [order.get(i) for i in range(order.getSize())],
                   "preserve_mass": bool(scaler.getPreserveMassDist()),
                   "measurements": measurements, "manual": manual},
        "placer": {"apply": bool(placer.getApply()), "marker_file": placer.getMarkerFileName(),
                   "time_range": _range(placer.getTimeRange()),
                   "tasks": _tasks(placer.getIKTaskSet())},
    }  # fmt: skip


def _read_ik(osim, path: str) -> dict:
    tool = osim.InverseKinematicsTool(path)
    return {
        "model_file": tool.get_model_file(), "marker_file": tool.get_marker_file(),
        "time_range": [tool.get_time_range(0), tool.get_time_range(1)],
        "constraint_weight": tool.get_constraint_weight(), "accuracy": tool.get_accuracy(),
        "tasks": _tasks(tool.getIKTaskSet()),
    }  # fmt: skip


def _read_markerset(osim, path: str) -> dict:
    markers = osim.MarkerSet(path)
    out = {}
    for i in range(markers.getSize()):
        m = markers.get(i)
        out[m.getName()] = {"frame": m.getParentFrameName(), "location": _vec(m.get_location()),
                            "fixed": bool(m.get_fixed())}  # fmt: skip
    return out


def _read(osim, request: dict) -> dict:
    readers = {"scale": _read_scale, "ik": _read_ik, "markerset": _read_markerset}
    return readers[request["kind"]](osim, request["file"])


def osim_module():
    import opensim

    return opensim


OPERATIONS = {
    "info": _info, "fk": _fk, "scale": _scale, "ik": _ik, "mot_markers": _mot_markers,
    "read": _read,
}  # fmt: skip


def main(requests_path: str, results_path: str) -> None:
    import opensim as osim

    osim.Logger.setLevelString("error")  # models are read without their meshes
    osim.Logger.removeFileSink()  # no opensim.log in the caller's folder
    requests = json.loads(Path(requests_path).read_text())
    results = [OPERATIONS[r["op"]](osim, r) for r in requests]
    Path(results_path).write_text(json.dumps(results))


if __name__ == "__main__":
    main(*sys.argv[1:3])
