"""CasADi functions compiled to C and called through ctypes on preallocated NumPy buffers.

Calling a CasADi Function from Python converts every argument and result to a DM, which costs
far more than evaluating the residual of one frame. Generating C once per model and marker list,
compiling it with the system C compiler and calling it through ctypes removes that overhead.
Compiled libraries are built and cached by ik.c_build. CasADi is imported only to
compile, so worker processes that merely evaluate start fast. NativeLM runs the per-frame
Levenberg-Marquardt loop itself in C (ik_lm.c), on the buffers of a compiled residual.
"""

from __future__ import annotations

import ctypes
import os
import tempfile
import warnings
from pathlib import Path

import numpy as np

from roofing_pipeline.errors import SolverError
from roofing_pipeline.ik.c_build import build_library, default_cache_dir, package_c_source

_PTR = ctypes.POINTER(ctypes.c_double)


def _compile(function, cache_dir: Path) -> Path:
    import casadi as ca

    name = function.name()
    cg = ca.CodeGenerator(f"{name}.c", {"with_header": False, "casadi_int": "long long int"})
    cg.add(function)
    with tempfile.TemporaryDirectory() as tmp:
        cg.generate(tmp + os.sep)
        source = Path(tmp, f"{name}.c").read_text()
    # -O1: the generated code is one long straight-line function, whose -O2 compile took
    # 3x longer (7 s against 2 s for 56 markers) for evaluations 7% faster (1% of a frame).
    return build_library(name, source, cache_dir, "-O1")


_NATIVE: dict[Path, ctypes.CDLL] = {}


def native_library(cache_dir: Path) -> ctypes.CDLL:
    """The library of cholesky.c, ik_lm.c and ik_track.c (the LM loop, the warm tracking, row
    evaluation; package data, one library as each calls the ones before it), built once per
    machine into `cache_dir` and loaded once per process."""
    if cache_dir not in _NATIVE:
        source = "".join(map(package_c_source, ("cholesky.c", "ik_lm.c", "ik_track.c")))
        lib = ctypes.CDLL(str(build_library("ik_lm", source, cache_dir, "-O3")))
        for name, n_args in (("ik_lm_solve", 1), ("ik_track_warm", 2), ("ik_eval_rows", 1)):
            fn = getattr(lib, name)
            fn.restype, fn.argtypes = ctypes.c_int, [ctypes.c_void_p] * n_args
        _NATIVE[cache_dir] = lib
    return _NATIVE[cache_dir]


class CompiledFunction:
    """A CasADi Function evaluated in C: `f(*inputs)` returns views of its result buffers.

    Results are dense arrays. A mostly-zero output (the Jacobian: a marker moves only its
    own chain) is computed as its nonzeros only and scattered into its dense buffer after
    each call, fewer values to write for the generated code and fewer to read for NativeLM.
    The result arrays are reused by the next call: copy what must be kept. Pickles by library
    path, so worker processes reload the same compiled code.
    """

    def __init__(self, function, cache_dir: Path | None = None, *, dense: bool = False) -> None:
        prepared, self.patterns = _prepared(function, dense=dense)
        self.name = prepared.name()
        self._shapes_in = [prepared.size_in(i) for i in range(prepared.n_in())]
        self._shapes_out = [function.size_out(i) for i in range(function.n_out())]
        self._work = (prepared.sz_arg(), prepared.sz_res(), prepared.sz_iw(), prepared.sz_w())
        self._library = _compile(prepared, cache_dir or default_cache_dir())
        self._load()

    def _load(self) -> None:
        lib = ctypes.CDLL(str(self._library))
        self._fn = getattr(lib, self.name)
        self._fn.restype = ctypes.c_int
        sz_arg, sz_res, sz_iw, sz_w = self._work
        self._arg = (_PTR * max(sz_arg, 1))()
        self._res = (_PTR * max(sz_res, 1))()
        self._iw = (ctypes.c_longlong * max(sz_iw, 1))()
        self._w = np.zeros(max(sz_w, 1))
        self._in = [np.zeros(r * c, order="F") for r, c in self._shapes_in]
        self._sent: list[np.ndarray | None] = [None] * len(self._in)
        self._out = [np.zeros((r, c), order="F") for r, c in self._shapes_out]
        # What the C code writes: the dense buffer itself, or the nonzeros of a sparse output.
        self.raw = [
            out if pattern is None else np.zeros(len(pattern))
            for out, pattern in zip(self._out, self.patterns, strict=True)
        ]
        for i, buf in enumerate(self._in):
            self._arg[i] = buf.ctypes.data_as(_PTR)
        for i, buf in enumerate(self.raw):
            self._res[i] = buf.ctypes.data_as(_PTR)
        self._wp = self._w.ctypes.data_as(_PTR)
        self._native: tuple | None = None  # NativeLM's library and layout, made once
        self._layout: np.ndarray | None = None  # jacobian_layout's, made once

    def __call__(self, *inputs: np.ndarray | None) -> list[np.ndarray]:
        """Evaluate; an input given as None, or as the very array object of the previous
        call, keeps the value already in the buffer (constants are copied once)."""
        self.load(*inputs)
        if self._fn(self._arg, self._res, self._iw, self._wp, 0) != 0:
            raise SolverError(f"{self.name}: evaluation failed")
        for out, raw, pattern in zip(self._out, self.raw, self.patterns, strict=True):
            if pattern is not None:
                out.T.reshape(-1)[pattern] = raw  # a view: column-major flat indices
        return self._out

    def load(self, *inputs: np.ndarray | None) -> None:
        """Copy inputs into their buffers without evaluating (None: keep the buffer)."""
        for i, (buf, value) in enumerate(zip(self._in, inputs, strict=True)):
            if value is not None and value is not self._sent[i]:
                # CasADi matrices are column-major: ravel in Fortran order.
                buf[:] = np.ravel(value, order="F")
                self._sent[i] = value if not value.flags.writeable else None

    def input_buffer(self, i: int) -> np.ndarray:
        """The flat (column-major) buffer of input i, for callers that fill it in place."""
        self._sent[i] = None  # its content no longer matches the last array sent
        return self._in[i]

    def rows(self, *inputs: np.ndarray | None, raw: bool = False) -> list[np.ndarray]:
        """Evaluate on F rows at once, in C: an input given as an (F, ...) array varies by
        row (each row its column-major values), one given as None keeps the value loaded in
        its buffer (`load`). Returns each output as (F, rows * columns), row f its
        column-major values; needs dense outputs (made with dense=True), unless `raw`: then
        each output as (F, len(pattern)), row f the nonzeros the C code writes (`raw`)."""
        if not raw and any(pattern is not None for pattern in self.patterns):
            raise ValueError(f"{self.name}: rows() needs dense outputs")
        varying = [None if x is None else np.ascontiguousarray(x, dtype=float) for x in inputs]
        F = next(len(x) for x in varying if x is not None)
        sizes_in = [r * c for r, c in self._shapes_in]
        for x, size in zip(varying, sizes_in, strict=True):
            if x is not None and x.size != F * size:
                raise ValueError(f"{self.name}: an input of {x.shape} for {F} rows of {size}")
        sizes_out = [
            r * c if pattern is None or not raw else len(pattern)
            for (r, c), pattern in zip(self._shapes_out, self.patterns, strict=True)
        ]
        outs = [np.empty((F, size)) for size in sizes_out]
        ints = [F, len(varying), len(outs), self._work[0], self._work[1]]
        ints += [0 if x is None else size for x, size in zip(varying, sizes_in, strict=True)]
        ints += [o.shape[1] for o in outs]
        ints = np.array(ints, dtype=np.int64)
        in_ptrs = (ctypes.c_void_p * len(varying))(
            *[0 if x is None else x.ctypes.data for x in varying]
        )
        out_ptrs = (ctypes.c_void_p * len(outs))(*[o.ctypes.data for o in outs])
        address = ctypes.addressof
        spec = [ctypes.cast(self._fn, ctypes.c_void_p).value, address(self._arg)]
        spec += [address(self._res), address(self._iw), self._w.ctypes.data, ints.ctypes.data]
        spec += [address(in_ptrs), address(out_ptrs)]
        eval_rows = native_library(self._library.parent).ik_eval_rows
        done = eval_rows((ctypes.c_void_p * len(spec))(*spec))
        if done != F:
            raise SolverError(f"{self.name}: evaluation failed on row {done}")
        return outs

    def __getstate__(self) -> dict:
        keys = ("name", "patterns", "_shapes_in", "_shapes_out", "_work", "_library")
        return {k: getattr(self, k) for k in keys}

    def __setstate__(self, state: dict) -> None:
        self.__dict__.update(state)
        self._load()


class NativeLM:
    """FrameSolver's Levenberg-Marquardt loop run in C on a CompiledFunction (see ik_lm.c).

    Slot 0 is the function's own buffers; slot 1 has its own pose inputs (p, R, x) and
    outputs (r, J, points), so a candidate step never overwrites the current iterate. After
    `run`, the dense outputs of the function (its __call__ results) are stale. Not
    thread-safe, like the function it drives.
    lower, upper: (n) bounds of the free coordinates; tolerances: step (m or rad) and
    relative cost, as IKSettings.step_tolerance and cost_tolerance.
    """

    def __init__(self, function: CompiledFunction, lower, upper, tolerances) -> None:
        if function._native is None:  # a tracker makes two solvers per chunk: once will do
            lib = native_library(function._library.parent)
            solve, track = lib.ik_lm_solve, lib.ik_track_warm
            function._native = (solve, track, jacobian_layout(function))
        self._solve, self._track, layout = function._native
        self.function = function
        self.pose = [function._in[:3], [np.zeros_like(b) for b in function._in[:3]]]
        self.outputs = [function.raw[:3], [np.zeros_like(b) for b in function.raw[:3]]]
        arg1 = (_PTR * len(function._arg))(*function._arg)
        res1 = (_PTR * len(function._res))(*function._res)
        for i in range(3):
            arg1[i] = self.pose[1][i].ctypes.data_as(_PTR)
            res1[i] = self.outputs[1][i].ctypes.data_as(_PTR)
        self.layout = layout.copy()  # its iteration limit is per solver
        self.result = np.zeros(3)
        nx = function._shapes_out[1][1]
        # Everything ik_lm_solve reads or writes, kept alive as long as the context.
        self._arrays = [
            self.layout,
            np.array(tolerances, dtype=float),
            np.ascontiguousarray(lower, dtype=float),
            np.ascontiguousarray(upper, dtype=float),
            np.zeros(2 * nx * nx + 7 * nx),
            np.zeros(2 * nx, dtype=np.int64),
            self.result,
        ]
        self._pointers = (arg1, res1)
        address = ctypes.addressof
        pointers = [ctypes.cast(function._fn, ctypes.c_void_p).value]
        pointers += [address(a) for a in (function._arg, arg1, function._res, res1)]
        pointers += [address(function._iw), function._w.ctypes.data]
        pointers += [a.ctypes.data for a in self._arrays]
        self._context = (ctypes.c_void_p * len(pointers))(*pointers)

    def track(self, arrays, max_iterations: int) -> int:
        """Warm frames in C from the pose in `arrays` (track_native.WarmArrays); returns
        how many were solved before one needs Python."""
        self.layout[2] = max_iterations
        done = self._track(self._context, arrays.context)
        if done < 0:
            raise SolverError(f"{self.function.name}: evaluation failed")
        self.function._sent[:5] = [None] * 5  # the pose, target and weight buffers
        return done

    def run(self, max_iterations: int) -> int:
        """Solve from the pose in slot 0 (inputs loaded); returns the solution's slot, with
        cost, iterations and converged in `result`."""
        self.layout[2] = max_iterations
        slot = self._solve(self._context)
        if slot < 0:
            raise SolverError(f"{self.function.name}: evaluation failed")
        self.function._sent[:3] = [None] * 3  # the pose buffers were written to
        return slot


def row_layout(rows: int, cols: int, pattern: np.ndarray | None) -> np.ndarray:
    """The nonzeros of a (rows, cols) output row by row, as the compiled code writes them
    (column-major flat `pattern`; None: dense): [rowptr (rows + 1), column, position among
    the written values], columns ascending within a row (int64)."""
    flat = np.arange(rows * cols) if pattern is None else np.asarray(pattern)
    r, c = flat % rows, flat // rows
    order = np.lexsort((c, r))
    rowptr = np.concatenate([[0], np.cumsum(np.bincount(r, minlength=rows))])
    return np.concatenate([rowptr, c[order], order]).astype(np.int64)


def jacobian_layout(function: CompiledFunction) -> np.ndarray:
    """[rows, columns, 0 (iteration limit), then row_layout of output 1, then the columns in
    elimination order] (the layout ik_lm_solve reads), made once per function."""
    if function._layout is None:
        nr, nx = function._shapes_out[1]
        rows = row_layout(nr, nx, function.patterns[1])
        rowptr, col = rows[: nr + 1], rows[nr + 1 : nr + 1 + rows[nr]]
        coupled = np.zeros((nx, nx), dtype=bool)
        for k in range(nr):
            c = col[rowptr[k] : rowptr[k + 1]]
            coupled[np.ix_(c, c)] = True
        layout = [[nr, nx, 0], rows, _minimum_degree(coupled)]
        function._layout = np.concatenate(layout).astype(np.int64)
    return function._layout


def _minimum_degree(coupled: np.ndarray) -> np.ndarray:
    """An elimination order of a symmetric pattern (n, n) that keeps the Cholesky factor
    sparse: repeatedly the unknown with the fewest neighbours left, its neighbours joined
    (the fill its elimination creates). Distal joints go first, the root's six (on every
    marker's chain) late, and the limbs, which do not couple, leave the factor sparse."""
    graph = coupled.copy()
    np.fill_diagonal(graph, False)
    left = list(range(len(graph)))
    order = []
    while left:
        degrees = graph[np.ix_(left, left)].sum(axis=1)
        node = left.pop(int(np.argmin(degrees)))
        neighbours = np.flatnonzero(graph[node])
        graph[np.ix_(neighbours, neighbours)] = True
        graph[node, :] = graph[:, node] = False
        np.fill_diagonal(graph, False)
        order.append(node)
    return np.array(order)


def _prepared(function, *, dense: bool = False):
    """The function to compile, with every output dense but the mostly-zero ones (explicit
    zeros dropped from their pattern; none when `dense`), and per output the column-major
    flat indices of its nonzeros (None: dense)."""
    import casadi as ca

    sx_in = function.sx_in()
    outs, patterns = [], []
    for out in function.call(sx_in):
        sparse = ca.sparsify(out)
        if not dense and sparse.nnz() <= out.numel() // 2:
            rows, cols = sparse.sparsity().get_triplet()
            patterns.append(np.array(rows, dtype=np.int64) + out.shape[0] * np.array(cols))
            outs.append(sparse)
        else:
            patterns.append(None)
            outs.append(ca.densify(out))
    return ca.Function(function.name(), sx_in, outs), patterns


def compile_or_fallback(function, cache_dir: Path | None = None, *, dense: bool = False):
    """A CompiledFunction, or (no compiler) a slow wrapper with the same call signature."""
    try:
        return CompiledFunction(function, cache_dir, dense=dense)
    except SolverError as exc:
        warnings.warn(f"IK runs without compiled code ({exc}); expect ~10x slower", stacklevel=2)
        return _VMFunction(function)


class _VMFunction:
    def __init__(self, function) -> None:
        self._f = function
        self._last: list = [None] * function.n_in()

    def __call__(self, *inputs: np.ndarray | None) -> list[np.ndarray]:
        self._last = [
            old if new is None else new for old, new in zip(self._last, inputs, strict=True)
        ]
        return [np.asarray(o.full()) for o in self._f(*self._last)]
