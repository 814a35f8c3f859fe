"""Two HDF5 files compared dataset by dataset and attribute by attribute (tests' helper).

`differences(a, b, provenance_may_differ=...)` lists every object present in one file only,
every dataset whose dtype, shape or values differ (NaN equal to NaN), every attribute that
differs, and, inside `recordings/provenance_json`, every key that differs but those allowed.
"""

from __future__ import annotations

import json
from pathlib import Path

import h5py
import numpy as np


def _objects(h5: h5py.File) -> dict[str, h5py.HLObject]:
    found = {"/": h5}

    def keep(name: str, obj: h5py.HLObject) -> None:  # visititems stops at a non-None
        found[name] = obj

    h5.visititems(keep)
    return found


def _same_values(x: np.ndarray, y: np.ndarray) -> bool:
    if x.shape != y.shape or x.dtype != y.dtype:
        return False
    if x.dtype.kind == "O":
        return all(
            np.array_equal(np.asarray(p), np.asarray(q))
            for p, q in zip(x.ravel(), y.ravel(), strict=True)
        )
    return np.array_equal(x, y, equal_nan=x.dtype.kind in "fc")


def _same_attr(x, y) -> bool:
    x, y = np.asarray(x), np.asarray(y)
    return x.shape == y.shape and (x == y).all() if x.dtype.kind != "f" else _same_values(x, y)


def _provenance(name: str, a: h5py.Dataset, b: h5py.Dataset, allowed) -> list[str]:
    out = []
    for k, (p, q) in enumerate(zip(a[()], b[()], strict=True)):
        p, q = json.loads(p), json.loads(q)
        for key in sorted(set(p) | set(q)):
            if p.get(key) != q.get(key) and key not in allowed:
                out.append(f"{name}[{k}] {key}")
    return out


def differences(a: Path, b: Path, *, provenance_may_differ=()) -> list[str]:
    """What differs between HDF5 files `a` and `b` (empty when equal but the allowed keys)."""
    out = []
    with h5py.File(a, "r") as fa, h5py.File(b, "r") as fb:
        oa, ob = _objects(fa), _objects(fb)
        out += [f"only in {a.name}: {n}" for n in sorted(set(oa) - set(ob))]
        out += [f"only in {b.name}: {n}" for n in sorted(set(ob) - set(oa))]
        for name in sorted(set(oa) & set(ob)):
            x, y = oa[name], ob[name]
            for attr in sorted(set(x.attrs) | set(y.attrs)):
                if attr not in x.attrs or attr not in y.attrs:
                    out.append(f"{name} attribute {attr} in one file only")
                elif not _same_attr(x.attrs[attr], y.attrs[attr]):
                    out.append(f"{name} attribute {attr}")
            if not isinstance(x, h5py.Dataset):
                continue
            if name.endswith("provenance_json"):
                out += _provenance(name, x, y, provenance_may_differ)
            elif not _same_values(x[()], y[()]):
                out.append(f"{name} values")
    return out


def count_objects(path: Path) -> tuple[int, int]:
    """(datasets, attributes) of an HDF5 file: what `differences` compared."""
    with h5py.File(path, "r") as h5:
        objects = _objects(h5)
        datasets = sum(isinstance(o, h5py.Dataset) for o in objects.values())
        return datasets, sum(len(o.attrs) for o in objects.values())
