"""Self-contact of the folding sheet: a vertex–triangle repulsion layer of finite thickness.

The paper lets distant folds pass through each other (§5, Fig. 9: above a growth of about 3);
so did foldgen's first solver, and where growth is large or the sheet bends over onto itself
(scrunchie, bending square, sleeve, floor drape) the folds interpenetrated and, pushing through
each other, often kept the solve from settling. Here every vertex is kept at least a thickness
``h`` away from every triangle that is not in its two-ring, by the penalty energy

    E = Σ_pairs ½ k (h − d)²   for d < h,

d the distance from the vertex p to its closest point q = Σ_j w_j x_j on the triangle. The
force on p is k (h − d) n and on the triangle's vertices −w_j k (h − d) n (q is stationary on
the triangle, so this is −∂E/∂x exactly). The penalty is conservative: it is part of the
equilibrium, and the residual counts it like any other force.

No tunnelling. The distance is unsigned, so the force is continuous; a vertex that got through
a triangle would be pushed on through, so the solver caps every vertex's step at half its
thickness (level.py) and at 0.45 of its smallest gap, and a log barrier inside the layer
diverges at contact (BARRIER, contact_barrier.py): no listed pair reaches 0. (A side memory,
pushing a crossed vertex back, locked vertices where the closest point passed to an edge: on
the reduced scrunchie the residual froze at 0.127 for 3,000 iterations.) Pairs are listed within
h + margin (a Verlet list: uniform-grid broad phase, a box test with each candidate's own reach,
exact point–triangle distances), measured at each vertex's reference position, which is where
it was when its pairs were last listed; when a vertex has moved more than margin/2 from its
reference, its pairs are listed again with its current position as the new reference
(:meth:`SelfContact._rebuild_near`), so no pair can come within h unseen. (Before #12 all pairs
were listed again whenever any vertex had moved that far: 68–87 % of the full-size sheets'
solves; docs/benchmarks.md, "Self-contact cost".)

Thickness and skin (#12's contact-cost change). A vertex's thickness is ``thickness`` × its
shortest edge (THICKNESS_SPACING), a vertex–triangle pair's the mean of the vertex's and the
triangle's, an edge pair's the mean of its four; a pair is capped at REST_CAP × its distance
in the base mesh; its skin is the sum of the largest moves its two sides make before they are
listed again (½ margin × the vertex's thickness + ½ margin × the triangle's largest, or ½
margin × the larger of each edge's), which is exactly what keeps it from coming within its
thickness unlisted; and only the pairs within MASS_REACH thicknesses when listed add to the
FIRE masses. On an even mesh these are the old lists and masses but for a thinner layer (the
shortest edge against the mean: 0.88× on the grids); on uneven ones (the remeshed Suzanne and
teapot of the robustness matrix, the remeshed sheets) the rest state lists few pairs and
weighs none, where the mean-edge thickness, the rest cap at 1 and the widest side's skin
listed tens of thousands of idle pairs there, each adding k to the masses.

Skin and broad phase (#12's broad-phase change). A vertex's skin (``vertex_skin``, how far it
moves from its reference before its pairs are listed again) is ½ margin × its thickness, or
with SKIN_SPACING "mean" ½ margin × the thickness of its mean edge where that is larger. The
partial updates scan over grids at the references kept between updates (contact_partial.
BroadPhase, contact_grid.py) or built for each update, whichever measured faster (BROAD_PHASE):
the same pairs in the same order, the same solve to the bit.

Edge scans on uneven meshes (session s24, SCAN "auto"): the edge–edge pairs over grids of
median-sized cells that each edge enters by its own grown box (contact_scan.py: the same pairs,
in another order; the partial updates grid only the query edges); the even meshes keep the
frame scans, bit for bit. Measured and off: WEIGH_NOW (every pair weighs in the masses by its
distance now), SKIN_SPACING "floor" (docs/benchmarks.md, "Self-contact cost on the mesh cases").

One-ring exclusion: the triangles that hold the vertex are left to the membrane and
curvature forces. The two-ring's triangles are 0.7 edge lengths away at rest (more than the
default thickness of 0.5 edge lengths), so they only touch in a crease sharper than the mesh,
which the contact then resists. At 0.5 edge lengths a vertex cannot slip through the middle of
a triangle (the centroid is 0.58 edges from its corners).

Edge–edge pairs (``edges=True``, the default). Two edges can pass through each other while
every vertex stays a thickness away from the other's triangles; the self-intersections left
with vertex–triangle pairs alone were all of that kind, between triangles one edge apart. So
every two edges that share no vertex are kept apart too, by the same ½ k (h − d)², d the
distance between the segments, h the mean of their four vertex thicknesses (half that where
the two edges span one triangle, and never more than REST_CAP × their rest distance: see
contact_edges.SAME_TRIANGLE_THICKNESS, where the edge kernels live). The force k (h − d) n is
spread on each edge's ends by the closest points' parameters (stationary, so again −∂E/∂x exactly). Measured on the reduced scrunchie:
63 self-intersecting pairs without them, 0 with them, both converged; the 10k tarp, where
nothing touches, pays ~20 ms more per pair-list rebuild.

:meth:`SelfContact.energy` is the energy whose negative gradient :meth:`SelfContact.force`
returns, over the same pair list (for a line search).
"""
from __future__ import annotations

import time

import numpy as np
import numpy.typing as npt

from foldgen.solver.contact_edges import (SAME_TRIANGLE_THICKNESS, _edge_candidates,  # noqa: F401
                                           _edge_candidates_of, _edge_contact)
# re-export: the vertex-triangle kernels moved to contact_vertices.py in #12
from foldgen.solver.contact_vertices import (_candidates, _candidates_among,  # noqa: F401
                                             _closest, _contact, _kept, _moved_parts,
                                             _rest_gap, _stiffness_diag)
from foldgen.solver import contact_scan
from foldgen.solver import contact_barrier
from foldgen.solver import contact_dormant
from foldgen.solver.contact_partial import BroadPhase
from foldgen.solver.rest import vertex_adjacency
from foldgen.surface.topology import mesh_edges

# What a vertex's thickness is a multiple of (vertex_spacing): "shortest", its shortest edge;
# "mean", the mean of its edges (before #12's contact-cost change). On uneven, anisotropic
# meshes the mean exceeds the spacing of the small neighbours: the remeshed Suzanne of the
# robustness matrix (quick, 6,603 vertices) listed 23,412 vertex–triangle and 118,528 edge
# pairs at rest with "mean", idle but each adding k to the FIRE masses (median 24× the
# membrane's); see docs/solver.md, "Self-contact".
THICKNESS_SPACING = "shortest"
# A pair's thickness is at most this fraction of its distance in the base mesh. 1 (before
# #12's contact-cost change) kept artist meshes whose parts touch at rest from being pushed
# apart, but left every pair nearer than its thickness at rest exactly at it: listed and in
# the FIRE masses (on the remeshed Suzanne 37 % of the vertex–triangle pairs, 15 % of the
# edge pairs). At 0.6 such a pair rests 1.67 thicknesses apart, outside a skin of ½ thickness;
# on the primitives and grids the cap does not bind (pairs joined by an edge are ≥ 1.69
# thicknesses apart at rest, those spanning a triangle 2.4 halved thicknesses).
REST_CAP = 0.6
# Only the pairs within this multiple of their thickness when listed add their stiffness to
# the FIRE masses (the others are listed because a side's skin is wide, not because they are
# near: on uneven meshes, pairs of a thin and a thick side). 1.5 = 1 + MARGIN_FACTOR is what
# every listed pair of an even mesh satisfies, so there the masses are the old ones.
MASS_REACH = 1.5
# Multiple of the thickness that pairs are listed within beyond it (Verlet skin): the list is
# rebuilt after a move of half the skin. 1.0 instead of 0.5 rebuilt 221 instead of 349 times
# on the 10k tarp, but each rebuild scans ~2× the cells: the same 4.3-4.6 s in all.
MARGIN_FACTOR = 0.5
# ... but triangles of the two-ring only within a thin skin: at rest they are 0.71 edge lengths
# away, and a skin reaching them would list a dozen idle pairs per vertex. Missing one for part
# of a rebuild interval only delays the resistance of a forming crease.
RING_MARGIN_FACTOR = 0.2
# Triangles holding the vertex are never its contacts; with 2, neither are those holding one
# of its neighbours. 1 measured better on the reduced scrunchie (a ×1.6 torus over a core):
# 11 self-intersections and converged against 99 and a residual of 0.014 with 2, all of them
# between triangles one edge apart — creases sharper than the mesh, which the contact of the
# two-ring resists. At rest the nearest two-ring triangle is 0.7 edge lengths away (> 0.5).
EXCLUDE_RING = 1
# What a vertex's skin (how far it moves from its reference before its pairs are listed again:
# ½ MARGIN_FACTOR × this) is a multiple of: "thickness", its thickness; "mean", the thickness
# of its mean edge where that is larger (the thickness THICKNESS_SPACING "mean" gives);
# "floor", its thickness but at least SKIN_FLOOR × the median skin. On the
# uneven meshes the thinnest quarter of the vertices (a sliver's shortest edge) made 62–75 % of
# the partial updates' moved vertices, each moving past a skin of a fraction of a millimetre
# (docs/benchmarks.md, "Self-contact broad phase and skin").
SKIN_SPACING = "thickness"
# Where at most this fraction of the vertices moved past margin/2, only their pairs may be listed
# again (SelfContact._rebuild_near); 0: every update lists all pairs again (as before #12).
PARTIAL_FRACTION = 0.3
# Cost of a partial update relative to a full one: per vertex moved (× the vertex count) and
# fixed; measured on the full matrix's ellipse (6.5k vertices): 5.6 ms with 330 vertices moved,
# 15 ms for a full rebuild. A full rebuild at least every REFRESH_CALLS updates re-measures how
# long one lasts.
PARTIAL_COST = 5.5
PARTIAL_FIXED = 0.1
REFRESH_CALLS = 200
# How the partial updates scan: "auto", over the grids kept between them (contact_partial.
# BroadPhase) or over grids built for each update: after a full rebuild TRIAL_UPDATES updates
# over each, then whichever has the lower mean CPU time so far (the kept grids' first update,
# which builds them, not counted); True: the kept grids; False: grids built for each update
# (before #12's broad-phase change). The lists are the same in every case, so the choice does
# not change a solve: the kept grids measured 20–25 % faster on the quick Suzanne's updates and
# 10 % slower on the teapot's (docs/benchmarks.md, "Self-contact broad phase and skin").
BROAD_PHASE = "auto"
TRIAL_UPDATES = 8
# How the edge–edge pairs are scanned: "frame", over grids whose cells are one largest reach +
# half the longest edge wide (contact_edges, with BROAD_PHASE); "cells", over grids of
# median-sized cells that each edge enters by its own grown box (contact_scan.py, session
# s24); "auto", "cells" on uneven meshes (the 95th percentile of the edge lengths over the 5th
# above EDGE_SPREAD: the quick teapot 6.3, Suzanne 8.2, woody-spots 3.3), else "frame" (the
# grids 1.41). The same pairs, in another order; 1.23–1.35× cheaper per evaluation on the
# same trajectory (quick teapot-spots, woody-spots, suzanne-gradient; docs/benchmarks.md,
# "Self-contact cost on the mesh cases").
SCAN = "auto"
EDGE_SPREAD = 2.5
# The "cells" scan keeps PARTIAL_COST and PARTIAL_FIXED. Measured for it (quick teapot-spots:
# 7.7 ms per partial update of 251 moved vertices, 33 ms per full one) they would be 4.0 / 0.035,
# but those moved the quick mesh solves by −25 % to +69 % iterations (woody-spots over budget);
# the old ones keep most of them (woody-spots, suzanne-fixed-gradient: the same iterations).
# Whether every pair weighs in the FIRE masses by its distance now (the kernels' diag), not then.
WEIGH_NOW = False
# SKIN_SPACING "floor": every vertex's skin at least this multiple of the median skin.
SKIN_FLOOR = 1.0
# The log barrier and the gaps for the step cap (#12 item 2, contact_barrier.py); False: the
# penalty alone, as before bit for bit.
BARRIER = True
_NO_OUT = np.zeros((0, 3))   # the force buffer of an energy-only pass (never written)


def vertex_edge_length(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """Mean length (n,) of the edges at each vertex of ``vertices`` (n,3), ``faces`` (m,3)."""
    edges, _ = mesh_edges(faces)
    n = len(vertices)
    length = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
    total = np.bincount(edges.ravel(), weights=np.repeat(length, 2), minlength=n)
    return total / np.maximum(np.bincount(edges.ravel(), minlength=n), 1)


def vertex_spacing(vertices: np.ndarray, faces: np.ndarray) -> np.ndarray:
    """The contact layer's local spacing (n,) at each vertex of ``vertices`` (n,3), ``faces``
    (m,3): its shortest edge (THICKNESS_SPACING "shortest"), or the mean of its edges
    ("mean", before #12's contact-cost change)."""
    if THICKNESS_SPACING == "mean":
        return vertex_edge_length(vertices, faces)
    edges, _ = mesh_edges(faces)
    length = np.linalg.norm(vertices[edges[:, 0]] - vertices[edges[:, 1]], axis=1)
    out = np.full(len(vertices), np.inf)
    np.minimum.at(out, edges[:, 0], length)
    np.minimum.at(out, edges[:, 1], length)
    return np.where(np.isfinite(out), out, 0.0)


class SelfContact:
    """Precomputed state of the self-contact layer of one mesh (see the module docstring).

    Parameters
    ----------
    vertices : (n,3) float64
        Base surface: the thickness is ``thickness`` × each vertex's shortest edge
        (:func:`vertex_spacing`).
    faces : (m,3) int
    stiffness : float
        Penalty stiffness k (N/m per pair).
    thickness : float
        Thickness relative to the local edge length.
    edges : bool
        Also keep edges sharing no vertex apart (edge–edge pairs, thickness the mean of the
        four vertices'); False: vertex–triangle pairs only.
    may_sleep : bool
        Sleep while a flat base is a graph over its plane (contact_dormant.py: the solver's
        levels); False: awake from the first evaluation.
    """

    def __init__(self, vertices: npt.ArrayLike, faces: npt.ArrayLike, stiffness: float,
                 thickness: float = 0.5, edges: bool = True, may_sleep: bool = False) -> None:
        vertices = np.asarray(vertices, dtype=np.float64)
        self.faces = np.ascontiguousarray(faces, dtype=np.int64)
        n = len(vertices)
        self.n = n
        self.vertex_thickness = thickness * vertex_spacing(vertices, self.faces)
        # how far a vertex moves from its reference before its pairs are listed again
        if SKIN_SPACING == "thickness":
            base_skin = 0.5 * MARGIN_FACTOR * self.vertex_thickness
        elif SKIN_SPACING == "floor":
            base_skin = 0.5 * MARGIN_FACTOR * self.vertex_thickness
            base_skin = np.maximum(base_skin, SKIN_FLOOR * np.median(base_skin))
        else:
            base_skin = 0.5 * MARGIN_FACTOR * np.maximum(
                thickness * vertex_edge_length(vertices, self.faces), self.vertex_thickness)
        self.weigh_now = bool(WEIGH_NOW)
        self.vertex_skin = base_skin
        # a vertex's part of its pairs' reach (the thickness is the mean of the two sides',
        # the skin the sum of their moves): for the scans' box tests
        self.reach = 0.5 * self.vertex_thickness + self.vertex_skin
        self.reach_ring = self.vertex_thickness * (1.0 + RING_MARGIN_FACTOR)
        self.stiffness = float(stiffness)
        mesh_e, face_edges = mesh_edges(self.faces)
        self.nbr_ptr, self.nbr_idx = vertex_adjacency(mesh_e, n)
        self.edges = bool(edges)
        self.rest_vertices = np.ascontiguousarray(vertices)
        length = np.linalg.norm(vertices[mesh_e[:, 0]] - vertices[mesh_e[:, 1]], axis=1)
        p5, p95 = np.percentile(length, [5, 95]) if len(length) else (1.0, 1.0)
        # the edge scan of SCAN (deterministic: a solve is the same from run to run)
        self.scan = (SCAN if SCAN != "auto"
                     else "cells" if p95 > EDGE_SPREAD * max(p5, 1e-300) else "frame")
        self.mesh_edges = np.ascontiguousarray(mesh_e, dtype=np.int64)
        # the corners opposite each edge in its (at most two) triangles, -1 where none
        e = face_edges.ravel()
        order = np.argsort(e, kind="stable")
        e = e[order]
        second = np.r_[False, e[1:] == e[:-1]].astype(np.int64)   # a 2nd face on the edge
        self.edge_apex = np.full((len(mesh_e), 2), -1, np.int64)
        self.edge_apex[e, second] = self.faces[:, [2, 0, 1]].ravel()[order]
        self.pair_edge = np.empty((0, 2), np.int64)
        self.pair_edge_thickness = np.empty(0)
        self.active_edges = 0
        self._x_built = None
        self.pair_vertex = np.empty(0, np.int64)
        self.pair_triangle = np.empty(0, np.int64)
        self.pair_thickness = np.empty(0)
        self.pair_weight = np.empty(0)
        self.diag = np.zeros(n)
        self.pair_edge_weight = np.empty((0, 4))
        self.builds = 0
        self.partial_builds = 0
        self.active = 0
        self.rebuilt = False
        self._all_vertices = np.arange(n, dtype=np.int64)
        self._tri_h = self.vertex_thickness[self.faces].mean(axis=1)
        # a triangle's part of its pairs' skin: its corners move up to ½ margin × their own
        # thickness before they are listed again
        self._tri_skin = self.vertex_skin[self.faces].max(axis=1)
        self._scan = (self.vertex_thickness, self._tri_h, self._tri_skin)
        self._move2 = self.vertex_skin ** 2
        self._broad = BroadPhase(self)
        self._trial: dict[bool, list] = {False: [], True: []}
        self._calls = 0                     # updates since the last full rebuild
        self._interval = None               # of them until a vertex first moved past margin/2
        (self.barrier, self.gap_reach, self.gap, self.barrier_diag, self.barrier_vertices,
         self.exempt) = contact_barrier.state(self, bool(BARRIER))
        # asleep while a flat sheet is a graph over its plane (contact_dormant.py); ``slept``:
        # evaluations slept through, ``woke``: after how many it woke (None: never)
        self.guard = contact_dormant.sheet_guard(vertices, self.faces) if may_sleep else None
        self.dormant = self.guard is not None
        self.slept = 0
        self.woke: int | None = None

    def wake(self) -> None:
        """Wake the sleeping layer for good: its pairs are listed at the next evaluation."""
        if self.dormant:
            self.dormant = False
            self.woke = self.slept

    def _scans(self):
        """(vertex–triangle full scan, among, edge full scan, edge scan of) of ``scan``."""
        if self.scan == "cells":
            # the vertex–triangle scans over median cells measured 5–25 % slower than over
            # frame grids (the vertices' reaches vary less than the edges'): frame grids
            return (_candidates, _candidates_among, contact_scan._edge_scan,
                    contact_scan._edge_scan_of)
        return _candidates, _candidates_among, _edge_candidates, _edge_candidates_of

    def _rebuild(self, x):
        """All pairs listed again at ``x``, which every vertex's reference becomes (asleep:
        the references only)."""
        if self.dormant:
            self._x_built = x.copy()
            self._calls, self._interval = 0, None
            self.builds += 1
            self.rebuilt = True
            return
        full_vt, _, full_ee, _ = self._scans()
        pv, pt, ph, pw = full_vt(x, self.rest_vertices, self.faces, *self._scan, self.reach,
                                 self.nbr_ptr, self.nbr_idx, EXCLUDE_RING, self.vertex_skin,
                                 RING_MARGIN_FACTOR, REST_CAP, MASS_REACH)
        self.pair_vertex, self.pair_triangle, self.pair_thickness = pv, pt, ph
        self.pair_weight = pw
        if self.edges:
            p1, p2, ph, w = full_ee(x, self.rest_vertices, self.mesh_edges, self.edge_apex,
                                    self.vertex_thickness, self.vertex_skin,
                                    SAME_TRIANGLE_THICKNESS, REST_CAP, MASS_REACH)
            self.pair_edge = np.stack([p1, p2], axis=1)
            self.pair_edge_thickness = ph
            self.pair_edge_weight = w
        self._set_diag()
        self._x_built = x.copy()
        self._broad.invalidate()
        self._trial = {False: [], True: []}     # CPU seconds of partial updates, by scan
        self._calls, self._interval = 0, None
        self.builds += 1
        self.rebuilt = True

    def _list_at_references(self):
        """The pairs of a layer waking where it is: all of them listed at the references a
        sleeping layer kept (the list an awake one would hold, in another order), which
        stay, as do the update counters."""
        y = self._x_built
        calls, interval = self._calls, self._interval
        self._rebuild(y.copy())
        self._x_built = y
        self._calls, self._interval = calls, interval
        # nothing listed: the masses an awake layer gives are the ones the solver has
        self.rebuilt = bool(len(self.pair_vertex) or len(self.pair_edge))

    def _rebuild_near(self, x, dirty):
        """The pairs of the vertices ``dirty`` (n,) bool listed again, at the references
        (which theirs become ``x``); the others' stay (see the module docstring). Asleep:
        the references only."""
        y = self._x_built
        y[dirty] = x[dirty]
        if self.dormant:
            self.builds += 1
            self.partial_builds += 1
            self.rebuilt = True
            return
        corner, near = _moved_parts(dirty, self.faces, self.mesh_edges)
        keep = _kept(self.pair_vertex, self.pair_triangle, dirty, corner)
        ring = (self.reach, self.nbr_ptr, self.nbr_idx, EXCLUDE_RING, self.vertex_skin,
                RING_MARGIN_FACTOR, REST_CAP, MASS_REACH)
        _, among, _, edges_of = self._scans()
        use = self._use_broad()
        started = time.process_time()
        broad = self._broad if use else None
        if broad is None:
            self._broad.invalidate()        # its grids no longer follow the references
        else:
            broad.move(y, dirty, corner, near)
            new = broad.vertex_pairs(y, corner, dirty, (self.nbr_ptr, self.nbr_idx),
                                     EXCLUDE_RING, self.vertex_skin, RING_MARGIN_FACTOR, REST_CAP,
                                     MASS_REACH)
        if broad is None or new is None:
            # the triangles with a dirty corner against every vertex, the others against the
            # dirty vertices
            new = [among(y, self.rest_vertices, self.faces, *self._scan,
                         np.flatnonzero(corner), self._all_vertices, *ring),
                   among(y, self.rest_vertices, self.faces, *self._scan,
                         np.flatnonzero(~corner), np.flatnonzero(dirty), *ring)]
        self.pair_vertex = np.concatenate([self.pair_vertex[keep]] + [p[0] for p in new])
        self.pair_triangle = np.concatenate([self.pair_triangle[keep]] + [p[1] for p in new])
        self.pair_thickness = np.concatenate([self.pair_thickness[keep]] + [p[2] for p in new])
        self.pair_weight = np.concatenate([self.pair_weight[keep]] + [p[3] for p in new])
        if self.edges:
            pe = self.pair_edge
            # contiguous columns: one numba specialisation of _kept (and of _edge_contact
            # below), not a second one for strided arrays (1.2 s of first-run compilation)
            keep = _kept(np.ascontiguousarray(pe[:, 0]), np.ascontiguousarray(pe[:, 1]),
                         near, near)
            queries = np.flatnonzero(near)
            found = None if broad is None else broad.edge_pairs(
                y, REST_CAP, MASS_REACH, SAME_TRIANGLE_THICKNESS, queries, near)
            if found is None:
                found = edges_of(y, self.rest_vertices, self.mesh_edges, self.edge_apex,
                                 self.vertex_thickness, self.vertex_skin,
                                 SAME_TRIANGLE_THICKNESS, REST_CAP, MASS_REACH, queries, near,
                                 False)
            p1, p2, ph, w = found
            self.pair_edge = np.concatenate([pe[keep], np.stack([p1, p2], axis=1)])
            self.pair_edge_thickness = np.concatenate([self.pair_edge_thickness[keep], ph])
            self.pair_edge_weight = np.concatenate([self.pair_edge_weight[keep], w])
        self._trial[use].append(time.process_time() - started)
        self._set_diag()
        self.builds += 1
        self.partial_builds += 1
        self.rebuilt = True

    def _use_broad(self):
        """Whether this partial update scans over the kept grids (BROAD_PHASE; never with
        SCAN "cells")."""
        if self.scan == "cells":
            return False
        if BROAD_PHASE != "auto":
            return bool(BROAD_PHASE)
        old, kept = self._trial[False], self._trial[True]
        if len(old) < TRIAL_UPDATES or len(kept) < TRIAL_UPDATES:
            # the trials: first over grids built for each update, then over the kept ones
            # (the first of which builds them: not counted)
            return len(old) >= TRIAL_UPDATES
        return sum(kept[1:]) / (len(kept) - 1) < sum(old[1:]) / (len(old) - 1)

    def _set_diag(self):
        if self.weigh_now:
            return                          # the force kernels weigh the pairs (_evaluate)
        # Each edge pair's stiffness on its vertices is k w² (its Hessian's diagonal at the
        # closest points of its listing). k on all four, like the vertex–triangle pairs, made
        # the masses so heavy that the reduced scrunchie did not settle in 3,000 iterations
        # (residual 1.6e-3, converged 6,789 with w²); none: residual 0.015.
        pe = self.pair_edge
        self.diag = _stiffness_diag(self.n, self.faces, self.pair_vertex, self.pair_triangle,
                                    self.pair_weight, self.mesh_edges,
                                    np.ascontiguousarray(pe[:, 0]),
                                    np.ascontiguousarray(pe[:, 1]), self.pair_edge_weight,
                                    self.stiffness)

    def update(self, x: np.ndarray) -> None:
        """Update the pair list if a vertex moved more than margin/2 × its thickness from its
        reference: those vertices' pairs, or all of them where that is estimated cheaper or
        more than PARTIAL_FRACTION of the vertices moved. A sleeping layer (contact_dormant)
        keeps the references as if it listed (and found nothing), so the solver refreshes
        its masses at the same evaluations, while ``x`` lets it sleep; where it does not, it
        wakes and lists every pair at ``x``."""
        if self.dormant and self.guard is not None:
            state = self.guard.state(x)
            if state == "back":
                # not a graph here (a stage's first positions, an L-BFGS point): listed here
                self.wake()
                self._rebuild(x)
                return
            if state == "wake":
                self.wake()
                if self._x_built is not None:
                    self._list_at_references()
            else:
                self.slept += 1
        if self._x_built is None:
            self._rebuild(x)
            return
        d = x - self._x_built
        dirty = np.einsum("nc,nc->n", d, d) > self._move2
        count = int(np.count_nonzero(dirty))
        self._calls += 1
        if not count:
            return
        if self._interval is None:
            self._interval = self._calls
        # Partial updates are cheaper per vertex moved, but there is one on nearly every call
        # once the references spread; a full one waits until the fastest vertex has moved.
        # Compared per call, in units of a full rebuild: a partial one PARTIAL_COST × the
        # fraction moved + PARTIAL_FIXED, a full one 1 / the calls it lasted last time (on the
        # full matrix's ellipse about 0.4 against 0.7: partial; factor2 0.3 against 0.1: full).
        # The choice counts calls, not seconds, so a solve stays deterministic.
        partial = PARTIAL_COST * count / self.n + PARTIAL_FIXED
        if (count > PARTIAL_FRACTION * self.n or partial * self._interval >= 1.0
                or self._calls > REFRESH_CALLS):
            self._rebuild(x)
        else:
            self._rebuild_near(x, dirty)

    def force(self, x: np.ndarray, out: np.ndarray | None = None) -> np.ndarray:
        """Penalty forces (n,3) at positions ``x`` (added to ``out`` when given): −∂E/∂x of
        :meth:`energy` over the same pair list."""
        return self.energy_and_force(x, out)[1]

    def energy(self, x: np.ndarray) -> float:
        """Penalty energy Σ ½ k (h − d)² at positions ``x`` (n,3), the energy whose negative
        gradient :meth:`force` returns; the pair list is updated exactly as by ``force`` (so
        ``energy(x)`` and ``force(x)`` use the same pairs). Sets ``active`` too."""
        return self._evaluate(x, _NO_OUT, False)

    def energy_and_force(self, x: np.ndarray, out: np.ndarray | None = None
                         ) -> tuple[float, np.ndarray]:
        """(energy, forces (n,3)) at ``x`` in one pass; the forces are added to ``out`` when
        given (and ``out`` is returned)."""
        if out is None:
            out = np.zeros((self.n, 3))
        return self._evaluate(x, out, True), out

    def _evaluate(self, x, out, add):
        x = np.ascontiguousarray(x, dtype=np.float64)
        self.update(x)
        if self.dormant:
            self.active = self.active_edges = 0
            return 0.0
        if self.weigh_now:
            return self._evaluate_weighed(x, out, add)
        if self.barrier:
            return contact_barrier.evaluate(self, x, out, add)
        e, self.active = _contact(x, self.faces, self.pair_vertex, self.pair_triangle,
                                  self.pair_thickness, self.stiffness, out, add)
        self.active_edges = 0
        if self.edges:
            ee, self.active_edges = _edge_contact(
                x, self.mesh_edges, np.ascontiguousarray(self.pair_edge[:, 0]),
                np.ascontiguousarray(self.pair_edge[:, 1]), self.pair_edge_thickness,
                self.stiffness, out, add)
            e += ee
            self.active += self.active_edges
        return float(e)

    def step_limit(self) -> np.ndarray:
        """Largest step (n,) of each vertex from the positions of the last evaluation that
        leaves every listed pair 1 − 2 GAP_FRACTION of its gap at least: GAP_FRACTION × the
        vertex's smallest gap (inf without a pair in reach, or without BARRIER)."""
        return contact_barrier.GAP_FRACTION * self.gap

    def _evaluate_weighed(self, x, out, add):
        """:meth:`_evaluate` with every pair within MASS_REACH × its thickness now adding its
        stiffness to ``diag`` (the kernels' ``diag``, WEIGH_NOW); ``rebuilt`` where the masses
        changed, so that the solver takes them up at once."""
        diag = np.zeros(self.n)
        e, self.active = _contact(x, self.faces, self.pair_vertex, self.pair_triangle,
                                  self.pair_thickness, self.stiffness, out, add, MASS_REACH,
                                  diag)
        self.active_edges = 0
        if self.edges:
            ee, self.active_edges = _edge_contact(
                x, self.mesh_edges, np.ascontiguousarray(self.pair_edge[:, 0]),
                np.ascontiguousarray(self.pair_edge[:, 1]), self.pair_edge_thickness,
                self.stiffness, out, add, MASS_REACH, diag)
            e += ee
            self.active += self.active_edges
        if not np.array_equal(diag, self.diag):
            self.diag = diag
            self.rebuilt = True
        return float(e)


def self_contact_force(vertices: npt.ArrayLike, faces: npt.ArrayLike, positions: np.ndarray,
                       stiffness: float, thickness: float = 0.5) -> np.ndarray:
    """One-shot :class:`SelfContact` force (n,3) at ``positions`` for the base ``vertices``."""
    return SelfContact(vertices, faces, stiffness, thickness).force(positions)
