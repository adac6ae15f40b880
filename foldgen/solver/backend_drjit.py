"""drjit backend of the fold solver's forces (``solver.backend = "drjit"``, issue #15).

Why drjit: the same traced array code compiles to vectorised CPU code (its LLVM backend) and to
CUDA kernels, so one implementation serves both; it is already a dependency (Mitsuba). The
device is CUDA when drjit finds one, else LLVM (:func:`device_backend`); which one ran is the
``device`` of :class:`DrjitForceModel` ("drjit-llvm" / "drjit-cuda").

What runs here, per force evaluation, in float64 with drjit's fast-math flag off (numba's
kernels are ``fastmath=False``; the flag would let LLVM contract and reorder the arithmetic):

* a corner pass over a padded vertex-to-face table (:class:`CornerTable`: n × V entries, V
  the largest valence, each face rotated so the entry's vertex is its corner 0): the membrane
  force −∂W/∂x of that corner, the face's cross product and area, the corner's share of the
  cotangent Laplacian, of the mixed Voronoi area and of Σ|cot| — the arithmetic of
  ``kernels.geometry_and_membrane``, each face evaluated from each of its corners;
* block sums of each vertex's V contiguous entries (deterministic: no atomics, the result
  does not depend on thread timing; round-off apart from numba's face-order sums, ≤ 4e-15
  relative measured), then normals, areal compression C_a, mean curvature (boundary
  vertices: half the normal curvature of the boundary polyline) and the total force
  (``kernels.assemble_total``);
* the foundation (foundation.py) and the frozen settle bending (settle.py, two padded sparse
  matrix-vector products), for the device-resident FIRE of backend_drjit_relax.py.

The fold filter (diffusion.py) stays on the host: scipy's sparse LU, every 5 iterations, on κ
copied back from the device (docs/backends.md says why and what was measured).

Not supported, refused with a SolverError naming the key (:func:`check_supported`):
self-contact, colliders and their cushion, rigid constraints, ``method = "lbfgs"``.
"""
from __future__ import annotations

import importlib
from dataclasses import dataclass
from typing import Any

import numpy as np

from foldgen.errors import SolverError
from foldgen.solver.forces import ForceModel, Geometry

# Largest number of faces at one vertex: the corner pass runs over valence × n entries, so a
# fan of 100 triangles would make every vertex pay for 100.
MAX_VALENCE = 24


def _drjit():
    """drjit, imported on first use (``import foldgen`` has pointed it at a libLLVM)."""
    try:
        import drjit
    except ImportError as exc:      # pragma: no cover - drjit is a dependency
        raise SolverError("solver.backend = 'drjit' needs the drjit package; install it or "
                          f"use solver.backend = 'numba' ({exc})") from exc
    return drjit


def device_backend() -> str:
    """"cuda" where drjit has a CUDA device, else "llvm"; SolverError when neither works."""
    dr = _drjit()
    if dr.has_backend(dr.JitBackend.CUDA):
        return "cuda"
    if dr.has_backend(dr.JitBackend.LLVM):
        return "llvm"
    raise SolverError("solver.backend = 'drjit': drjit found neither a CUDA device nor its "
                      "LLVM backend (libLLVM >= 16, DRJIT_LIBLLVM_PATH; see "
                      "foldgen/mitsuba/llvm.py); use solver.backend = 'numba'")


@dataclass(frozen=True)
class Types:
    """The drjit array types of one backend (drjit.llvm or drjit.cuda)."""

    name: str
    Float: Any
    UInt: Any
    Bool: Any
    Vec: Any

    @classmethod
    def of(cls, name: str | None = None) -> Types:
        name = name or device_backend()
        mod = importlib.import_module(f"drjit.{name}")
        return cls(name, mod.Float64, mod.UInt32, mod.Bool, mod.Array3f64)

    def owned(self, kind: Any, a: np.ndarray) -> Any:
        """A copy of the numpy array ``a`` in drjit's own (64-byte aligned) memory.

        drjit maps a NumPy array in place, and a kernel reading mapped memory is compiled for
        its alignment: uploads at varying alignments made every solve compile a dozen kernel
        variants again (~0.1 s each, measured); a copy keeps one variant per kernel.
        """
        dr = _drjit()
        mapped = kind(np.ascontiguousarray(a))
        # (a gather by arange is simplified to the mapped array itself; a scatter is not)
        out = dr.empty(kind, len(a))
        dr.scatter(out, mapped, dr.arange(self.UInt, len(a)))
        dr.eval(out)
        return out

    def float(self, a: Any) -> Any:
        """(n,) -> Float64."""
        return self.owned(self.Float, np.asarray(a, dtype=np.float64))

    def bool(self, a: Any) -> Any:
        """(n,) -> Bool."""
        return self.owned(self.Bool, np.asarray(a, dtype=bool))

    def vec(self, a: np.ndarray) -> Any:
        """(n,3) float64 -> Array3f64, in drjit's own memory (one kernel for the three)."""
        dr = _drjit()
        a = np.ascontiguousarray(a, dtype=np.float64)
        flat = self.Float(a.reshape(-1))
        idx = dr.arange(self.UInt, len(a)) * 3
        out = self.Vec(*(dr.gather(self.Float, flat, idx + c) for c in range(3)))
        dr.eval(out)
        return out

    def index(self, a: np.ndarray) -> Any:
        """(n,) -> UInt32."""
        return self.owned(self.UInt, np.asarray(a, dtype=np.uint32))


def to_numpy(v: Any) -> np.ndarray:
    """Array3f64 (n) -> (n,3) float64, or a flat array -> (n,)."""
    a = v.numpy()
    return np.ascontiguousarray(a.T, dtype=np.float64) if a.ndim == 2 else np.asarray(a, np.float64)


class CornerTable:
    """Each vertex's face corners as table entries, vertex-major: entry ``i V + s`` is the
    s-th face of vertex i by increasing face index (V the largest valence; padded), with the
    face's corners rotated so that vertex i comes first. A per-vertex sum is then a block sum
    over contiguous entries, and every entry evaluates its face from its own corner.

    Parameters
    ----------
    faces : (m,3) int
    grad : (m,3,2) float64
        Rest shape gradients per face corner.
    a0 : (m,) float64
        Rest areas.
    n : int
        Number of vertices.
    t : Types

    Attributes
    ----------
    valence : int
    vertex : list of 3 UInt (n·V,)
        The entry's face corners (own, next, previous); 0, 0, 0 on padding: a degenerate
        triangle with zero gradients and area, whose every share is an exact zero.
    grad : list of 3 pairs of Float (n·V,)
        Their shape gradients (zero on padding, so padding adds exact zeros).
    a0 : Float (n·V,)
    first : Float (n·V,)
        a0 where the entry's vertex is the face's corner 0, else 0: each face's energy once.
    """

    def __init__(self, faces: np.ndarray, grad: np.ndarray, a0: np.ndarray, n: int,
                 t: Types) -> None:
        self._dr = _drjit()
        faces = np.asarray(faces, dtype=np.int64)
        flat = faces.ravel()
        order = np.argsort(flat, kind="stable")      # corners by vertex, then by face
        count = np.bincount(flat, minlength=n)
        self.n = n
        self.valence = int(count.max()) if len(count) else 0
        if self.valence > MAX_VALENCE:
            raise SolverError(f"solver.backend = 'drjit' handles vertices with up to "
                              f"{MAX_VALENCE} incident faces; this mesh has one with "
                              f"{self.valence} (remesh it, or set solver.backend = 'numba')")
        size = self.valence * n
        start = np.concatenate([[0], np.cumsum(count)[:-1]])
        slot = np.arange(len(flat)) - np.repeat(start, count)
        entry = flat[order] * self.valence + slot
        face, k = order // 3, order % 3
        self.vertex, self.grad = [], []
        for r in range(3):
            corner = (k + r) % 3
            idx = np.zeros(size, dtype=np.int64)
            idx[entry] = faces[face, corner]
            self.vertex.append(t.index(idx))
            g = np.zeros((size, 2))
            g[entry] = grad[face, corner]
            self.grad.append((t.float(g[:, 0]),
                              t.float(g[:, 1])))
        area = np.zeros(size)
        area[entry] = a0[face]
        self.a0 = t.float(area)
        first = np.zeros(size)
        first[entry] = np.where(k == 0, a0[face], 0.0)
        self.first = t.float(first)

    def sum(self, values: Any) -> Any:
        """Per-vertex sums (n,) (or Array3) of per-entry ``values`` (n·V,), padding 0."""
        # A block reduction over contiguous entries: measured 0.25 ms for 405k entries against
        # 41 ms for the same sums as gathers in one kernel (50k vertices, one thread).
        return self._dr.block_sum(values, self.valence)


class DeviceCSR:
    """A fixed sparse matrix (n,n) for matrix-vector products on the device (padded rows)."""

    def __init__(self, matrix: Any, t: Types) -> None:
        m = matrix.tocsr().copy()
        m.sort_indices()
        n = m.shape[0]
        nnz = np.diff(m.indptr)
        width = int(nnz.max()) if n else 0
        self.t = t
        self.cols = []
        for s in range(width):
            has = nnz > s
            col = np.zeros(n, dtype=np.int64)
            val = np.zeros(n)
            col[has] = m.indices[m.indptr[:-1][has] + s]
            val[has] = m.data[m.indptr[:-1][has] + s]
            self.cols.append((t.index(col), t.float(val), t.bool(has)))

    def matvec(self, x: Any) -> Any:
        """A x for an Array3 ``x`` (n)."""
        dr = _drjit()
        out = dr.zeros(self.t.Vec, dr.width(x))
        for col, val, has in self.cols:
            out = out + val * dr.gather(self.t.Vec, x, col, has)
        return out


@dataclass
class DeviceGeometry:
    """One force evaluation's geometry on the device (each (n,) or Array3 of (n,))."""

    membrane: Any
    normal: Any
    area: Any
    kappa: Any
    compression: Any
    weight_sum: Any
    energy: Any       # per table entry (n·valence,): dr.sum gives W; None if not asked


class DeviceForces:
    """The force kernels of one :class:`~foldgen.solver.forces.ForceModel` on the device.

    Parameters
    ----------
    model : ForceModel
        Gives the rest model (faces (m,3), shape gradients (m,3,2), rest areas, κ0, boundary
        neighbours), μ, λ, the loads and the tangent projection flag.
    t : Types
    """

    def __init__(self, model: ForceModel, t: Types) -> None:
        self.dr = _drjit()
        self.t = t
        r = model.rest
        faces = np.asarray(r.faces, dtype=np.int64)
        n, m = len(r.base_vertices), len(faces)
        self.n, self.m = n, m
        g = np.asarray(r.tri_shape_gradient, dtype=np.float64)
        a0 = np.asarray(r.tri_rest_area, dtype=np.float64)
        self.table = CornerTable(faces, g, a0, n, t)
        self.fa0 = self.table.sum(self.table.a0)
        self.kappa0 = t.float(np.asarray(r.vertex_kappa0, dtype=np.float64))
        self.rest_area = t.float(np.asarray(r.vertex_rest_area, dtype=np.float64))
        bn = np.asarray(r.vertex_boundary_neighbour, dtype=np.int64)
        isb = (bn[:, 0] >= 0) & (bn[:, 1] >= 0)
        self.boundary = t.bool(isb)
        self.bp = t.index(np.where(isb, bn[:, 0], 0))
        self.bq = t.index(np.where(isb, bn[:, 1], 0))
        self.lam, self.mu = float(model.lam), float(model.mu)
        self.project = float(model.project)
        self.gravity = [float(c) for c in model.gravity]
        self.load = [float(c) for c in model.load]
        self.dr.eval(self.fa0)

    def geometry(self, x: Any, energy: bool = True) -> DeviceGeometry:
        """Membrane force, normals, areas, κ, C_a and |cot| sums at positions ``x`` (Array3,
        n); the arithmetic of ``kernels.geometry_and_membrane`` (module docstring).
        ``energy=False`` leaves the membrane energy out (None; FIRE does not use it).

        The corner pass runs once per table entry (n·valence): each entry evaluates its face
        seen from its own vertex (corner 0 of the rotated face) and keeps that corner's share;
        the vertex pass block-sums a vertex's entries. No atomics: the result does not depend
        on thread timing.
        """
        dr, t = self.dr, self.t
        Vec = t.Vec
        lam, mu = self.lam, self.mu
        tb = self.table
        with dr.scoped_set_flag(dr.JitFlag.FastMath, False):
            x0, x1, x2 = (dr.gather(Vec, x, i) for i in tb.vertex)
            (g0a, g0b), (g1a, g1b), (g2a, g2b) = tb.grad
            fa = x0 * g0a + x1 * g1a + x2 * g2a            # deformation gradient, column a
            fb = x0 * g0b + x1 * g1b + x2 * g2b
            c00 = fa.x * fa.x + fa.y * fa.y + fa.z * fa.z
            c01 = fa.x * fb.x + fa.y * fb.y + fa.z * fb.z
            c11 = fb.x * fb.x + fb.y * fb.y + fb.z * fb.z
            e00, e01, e11 = 0.5 * (c00 - 1.0), 0.5 * c01, 0.5 * (c11 - 1.0)
            tr = e00 + e11
            s00 = lam * tr + 2.0 * mu * e00
            s01 = 2.0 * mu * e01
            s11 = lam * tr + 2.0 * mu * e11
            # W per entry, its face counted once (``first``); summed only when asked for
            w_entry = (tb.first * (0.5 * lam * tr * tr
                                   + mu * (e00 * e00 + 2.0 * e01 * e01 + e11 * e11))
                       if energy else None)
            p0 = fa * s00 + fb * s01
            p1 = fa * s01 + fb * s11
            force = -(tb.a0 * (p0 * g0a + p1 * g0b))
            u, v, w = x1 - x0, x2 - x0, x2 - x1
            cross = Vec(u.y * v.z - u.z * v.y, u.z * v.x - u.x * v.z, u.x * v.y - u.y * v.x)
            dbl = dr.sqrt(cross.x * cross.x + cross.y * cross.y + cross.z * cross.z)
            area = 0.5 * dbl
            ok = dbl > 0.0
            safe = dr.select(ok, dbl, 1.0)
            # cot of the own corner and of the next and previous ones (opposite edges a-b:
            # cot = (xa-xk).(xb-xk)/|cross|)
            cot0 = (u.x * v.x + u.y * v.y + u.z * v.z) / safe
            cot1 = -(u.x * w.x + u.y * w.y + u.z * w.z) / safe
            cot2 = (v.x * w.x + v.y * w.y + v.z * w.z) / safe
            # own share of the cotangent Laplacian: edges (0,1) weighted by cot2, (2,0) by cot1
            lap = dr.select(ok, (0.5 * cot2) * (x0 - x1) - (0.5 * cot1) * (x2 - x0), 0.0)
            wsum = dr.select(ok, 0.5 * dr.abs(cot1) + 0.5 * dr.abs(cot2), 0.0)
            # Mixed Voronoi area (Meyer et al. 2003): half at an obtuse own corner, a quarter
            # when another corner is obtuse, else the Voronoi part 1/8 (|v|² cot1 + |u|² cot2)
            voronoi = 0.125 * ((v.x * v.x + v.y * v.y + v.z * v.z) * cot1
                               + (u.x * u.x + u.y * u.y + u.z * u.z) * cot2)
            va = dr.select(cot0 < 0.0, 0.5 * area,
                           dr.select((cot1 < 0.0) | (cot2 < 0.0), 0.25 * area, voronoi))
            va = dr.select(ok, va, 0.0)
            per_entry = (force, cross, area, lap, va, wsum)
            dr.eval(*per_entry, w_entry)    # the corner pass: one kernel
            fm, nrm, farea, lsum, varea, ws = (tb.sum(c) for c in per_entry)
            nn = dr.sqrt(nrm.x * nrm.x + nrm.y * nrm.y + nrm.z * nrm.z)
            nns = dr.select(nn > 0.0, nn, 1.0)
            # per component: Array3 / Float multiplies by a reciprocal (1 ulp off numba)
            nrm = dr.select(nn > 0.0, Vec(nrm.x / nns, nrm.y / nns, nrm.z / nns), nrm)
            fa0 = self.fa0
            ca = dr.select(fa0 > 0.0, (fa0 - farea) / dr.select(fa0 > 0.0, fa0, 1.0), 0.0)
            s = lsum.x * nrm.x + lsum.y * nrm.y + lsum.z * nrm.z
            kappa = dr.select(varea > 0.0, s / (2.0 * dr.select(varea > 0.0, varea, 1.0)), 0.0)
            # Boundary vertices: half the normal curvature of the boundary polyline
            dp = dr.gather(Vec, x, self.bp, self.boundary) - x
            dq = dr.gather(Vec, x, self.bq, self.boundary) - x
            lp = dr.sqrt(dp.x * dp.x + dp.y * dp.y + dp.z * dp.z)
            lq = dr.sqrt(dq.x * dq.x + dq.y * dq.y + dq.z * dq.z)
            okb = (lp > 0.0) & (lq > 0.0)
            lps, lqs = dr.select(okb, lp, 1.0), dr.select(okb, lq, 1.0)
            tb = Vec(*(dp[c] / lps + dq[c] / lqs for c in range(3)))
            sb = tb.x * nrm.x + tb.y * nrm.y + tb.z * nrm.z
            kb = dr.select(okb, -sb / (lps + lqs), 0.0)
            kappa = dr.select(self.boundary, kb, kappa)
            # left unevaluated: the vertex pass fuses into the total force's kernel
            return DeviceGeometry(fm, nrm, varea, kappa, ca, ws, w_entry)

    def total(self, geom: DeviceGeometry, kstar: Any, drive_coef: Any, curv_coef: float
              ) -> Any:
        """Total force (Array3, n): membrane + normal curvature/pressure + loads, the
        arithmetic of ``kernels.assemble_total``; ``drive_coef`` (n,) is
        press_coef·S(κ*) + bias_coef."""
        dr, t = self.dr, self.t
        with dr.scoped_set_flag(dr.JitFlag.FastMath, False):
            fm, nrm = geom.membrane, geom.normal
            dot = fm.x * nrm.x + fm.y * nrm.y + fm.z * nrm.z
            normal = geom.area * (-curv_coef * (geom.kappa - self.kappa0 - kstar)
                                  + drive_coef * geom.compression)
            g, q = self.gravity, self.load
            out = (fm + (normal - self.project * dot) * nrm
                   + t.Vec(g[0] * self.rest_area, g[1] * self.rest_area, g[2] * self.rest_area)
                   + t.Vec(q[0] * geom.area, q[1] * geom.area, q[2] * geom.area))
        return out


@dataclass
class HostGeometry(Geometry):
    """A :class:`~foldgen.solver.forces.Geometry` (numpy arrays, for the host-side code)
    that keeps its device arrays for :meth:`DrjitForceModel.total`."""

    device: Any = None


class DrjitForceModel(ForceModel):
    """A :class:`~foldgen.solver.forces.ForceModel` whose force evaluations run on drjit.

    Takes ForceModel's arguments (``backend`` is ignored) plus ``device`` ("llvm", "cuda" or
    None: :func:`device_backend`). The host-side API is ForceModel's (numpy in, numpy out), so
    the stage problem and the numba FIRE loop use it unchanged; backend_drjit_relax.py keeps
    a whole relaxation on the device instead. The fold drive S(κ*) is the base class's (host:
    it follows the filter, which runs on the host).

    Attributes
    ----------
    device : str
        "drjit-llvm" or "drjit-cuda": the backend that ran.
    kernels : DeviceForces
    """

    def __init__(self, rest: Any, *, device: str | None = None, **kw: Any) -> None:
        kw["backend"] = "numba"         # ForceModel's own check; every force runs below
        super().__init__(rest, **kw)
        self.backend = "drjit"
        self.types = Types.of(device)
        self.device = f"drjit-{self.types.name}"
        self.kernels = DeviceForces(self, self.types)

    def drive_coefficient(self, drive: np.ndarray) -> np.ndarray:
        """press_coef·S(κ*) + bias_coef per vertex (n,), as kernels.assemble_total forms it."""
        return self.press_coef * np.asarray(drive, np.float64) + self.bias_coef

    def geometry(self, x: np.ndarray) -> HostGeometry:
        """As ForceModel.geometry, at positions ``x`` (n,3); the arrays are fresh copies."""
        dg = self.kernels.geometry(self.types.vec(x))
        dr = self.kernels.dr
        with dr.scoped_set_flag(dr.JitFlag.FastMath, False):
            dr.eval(dg.membrane, dg.normal, dg.area, dg.kappa, dg.compression, dg.weight_sum)
        energy = float(self.kernels.dr.sum(dg.energy).numpy()[0])
        return HostGeometry(to_numpy(dg.membrane), to_numpy(dg.normal), to_numpy(dg.area),
                            to_numpy(dg.kappa), to_numpy(dg.compression), energy,
                            to_numpy(dg.weight_sum), device=dg)

    def total(self, geom: Geometry, kstar: np.ndarray, drive: np.ndarray | None = None,
              out: np.ndarray | None = None) -> np.ndarray:
        """As ForceModel.total: (n,3) from a geometry, κ* (n,) and S(κ*) (n,)."""
        if drive is None:
            drive = self.fold_drive(kstar)
        t = self.types
        dg = getattr(geom, "device", None)
        if dg is None:          # a geometry measured elsewhere: upload it
            dg = DeviceGeometry(t.vec(geom.membrane), t.vec(geom.normal), t.float(geom.area),
                                t.float(geom.kappa), t.float(geom.compression), None, None)
        f = self.kernels.total(dg, t.float(np.asarray(kstar, np.float64)),
                               t.float(self.drive_coefficient(drive)), self.curv_coef)
        dr = self.kernels.dr
        with dr.scoped_set_flag(dr.JitFlag.FastMath, False):
            dr.eval(f)
        res = to_numpy(f)
        if out is None:
            return res
        out[:] = res
        return out


def check_supported(params: Any, level: Any) -> None:
    """Raise SolverError when a stage asks for what the drjit backend does not do.

    Refused rather than run on the host behind the user's back: self-contact
    (``solver.self_contact``), colliders (``[[collider]]`` and ``solver.collider_cushion``),
    rigid constraints (``[[constraint]] type = "rigid"``) and ``solver.method = "lbfgs"``.
    Supported: membrane, curvature, pressure, side bias, gravity and loads, foundation, settle
    phase, pins, axis and plane constraints, coarse-to-fine levels, methods fire and explicit.
    """
    hint = "or set solver.backend = 'numba'"
    if getattr(params, "method", "fire") not in ("fire", "explicit"):
        raise SolverError(f"solver.backend = 'drjit' supports solver.method 'fire' and "
                          f"'explicit'; received {params.method!r} ({hint})")
    if level.self_contact is not None:
        raise SolverError("solver.backend = 'drjit' has no self-contact, and "
                          f"solver.self_contact = {params.self_contact!r} turned it on "
                          "(\"auto\" does at an area gain >= 1.25 or where a collider or a "
                          f"foundation presses the folds); set solver.self_contact = false, {hint}")
    colliders = level.colliders
    if colliders is not None and (getattr(colliders, "colliders", None) is None
                                  or len(colliders.colliders)):
        raise SolverError("solver.backend = 'drjit' does not support colliders ([[collider]] "
                          f"tables, with their solver.collider_cushion); remove them, {hint}")
    cons = level.constraints
    if cons is not None:
        from foldgen.solver.constraints import Constraints

        if not isinstance(cons, Constraints):
            raise SolverError("solver.backend = 'drjit' supports foldgen Constraints (pin, axis, "
                              f"plane); received {type(cons).__name__} ({hint})")
        if cons.rigid_groups:
            raise SolverError("solver.backend = 'drjit' supports constraint types 'pin', "
                              "'axis' and 'plane'; received a 'rigid' constraint "
                              f"([[constraint]] type = \"rigid\"), {hint}")
