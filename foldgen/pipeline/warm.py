"""Warm starts: a re-solve that starts from the nearest cached equilibrium instead of the base.

An artist iterating on a look changes λ, a growth factor or a texture and re-runs; the surface,
its pins, colliders and loads stay. The previous equilibrium is then a far better start than
the flat base: its folds only have to move (a new λ), grow (a new factor) or change where the
texture changed. :func:`plan_solve` picks the start, :func:`start_positions` carries its
folded positions onto the new rest mesh (scaled by the λ ratio on a flat base, so that a λ
edit starts with the folds at the new spacing), and the solver (``solve(..., initial_position=...)``)
skips the partial-expansion stages and the coarse levels (docs/solver.md, "Warm start").

**Which equilibria qualify.** A cached solve whose input matches on :data:`MATCH_SECTIONS`
(seed, surface, constraints, colliders, loads), compared by the digest of each section's
content (input files by their sha256) that every solve stage records (:func:`match_digests`,
``stage.json["match"]``), so the scan reads small JSON files and hashes nothing. The seed is
matched too: a new seed asks for another fold pattern, and a warm start from the old pattern
would hand it back nearly unchanged. With plasticity (``solver.plasticity > 0``) the rest
lengths depend on the growth history, which a warm start skips, and a growth animation shows
that history: such solves are always cold.
Among the qualifying ones the nearest shares the most of the other sections (expansion, folds,
solver, remesh); ties go to the most recent.

**Cache keys.** A warm-started equilibrium is another result than the cold one (another path
to another local minimum: folds in other places, statistics within the tolerances measured in
docs/lookdev.md), so it is never stored under the cold key: its key is the hash of the cold
key and the source's key (:func:`warm_key`), and its record says both (``cold_key``,
``warm_start.from``). Same input and same source give the same key, so a warm result is
content-addressed like any other. A later request re-uses, in this order: the cold result
(always the best answer), a warm result for the same input, then a new warm start.
"""
from __future__ import annotations

import hashlib
import json
import logging
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from foldgen.pipeline import cache

if TYPE_CHECKING:
    from foldgen.pipeline.contracts import SolveOutput

log = logging.getLogger("foldgen")

#: Sections of the solve input a warm-start source must share with the new input.
MATCH_SECTIONS = ("seed", "surface", "constraint", "collider", "forces")
#: Sections that may differ; the more of them a source shares, the nearer it is.
NEAR_SECTIONS = ("expansion", "folds", "solver", "remesh")


def match_digests(key_data: dict) -> dict:
    """sha256 (16 hex digits) of each section of a solve input's key data (files already
    replaced by their digests: :meth:`SolveInput.key_data`)."""
    out = {}
    for name in MATCH_SECTIONS + NEAR_SECTIONS:
        blob = json.dumps(key_data.get(name), sort_keys=True, separators=(",", ":"),
                          default=str)
        out[name] = hashlib.sha256(blob.encode()).hexdigest()[:16]
    return out


def warm_key(cold_key: str, source_key: str) -> str:
    """The stage key of a solve of input ``cold_key`` warm-started from ``source_key``."""
    blob = json.dumps({"cold": cold_key, "warm_from": source_key}, sort_keys=True)
    return hashlib.sha256(blob.encode()).hexdigest()[:16]


@dataclass(frozen=True)
class SolvePlan:
    """Which solve folder a variant uses, and how it is made if it is not there.

    Attributes
    ----------
    key : str
        The solve stage's key (the cold key, or a warm one).
    source : str or None
        Key of the cached equilibrium to start from; None for a cold solve or a re-use.
    source_folder : Path or None
    reason : str
        One line for the log: why this plan.
    """

    key: str
    source: str | None = None
    source_folder: Path | None = None
    reason: str = ""


def warm_allowed(inp) -> str | None:
    """None where ``inp`` (a SolveInput) may be warm-started, else why not."""
    if inp.solver.plasticity > 0:
        return "solver.plasticity > 0: the rest lengths depend on the growth history"
    if inp.growth:
        return "the growth animation shows every stage, which a warm start skips"
    return None


def plan_solve(recipe_root: Path, inp, cold_key: str, digests: dict) -> SolvePlan:
    """The solve a warm-started request uses (module docstring for the order).

    Parameters
    ----------
    recipe_root : Path
        ``<out>/<recipe>``, whose ``.stages/solve`` is scanned.
    inp : SolveInput
    cold_key : str
        The input's own key (:func:`foldgen.pipeline.contracts.stage_keys`).
    digests : dict
        :func:`match_digests` of the input.
    """
    if cache.cached_stage(recipe_root, "solve", cold_key) is not None:
        return SolvePlan(cold_key, reason="the cold solve is cached")
    why_not = warm_allowed(inp)
    if why_not:
        return SolvePlan(cold_key, reason=f"cold start ({why_not})")
    same_input, candidates = [], []
    for record, folder in _solve_records(recipe_root):
        if record.get("key") == cold_key:
            continue
        if record.get("cold_key") == cold_key and record.get("warm_start"):
            same_input.append((folder.stat().st_mtime_ns, record["key"]))
            continue
        match = record.get("match") or {}
        if all(match.get(s) == digests[s] for s in MATCH_SECTIONS):
            near = sum(match.get(s) == digests[s] for s in NEAR_SECTIONS)
            candidates.append((near, folder.stat().st_mtime_ns, record["key"], folder))
    for _, key in sorted(same_input, reverse=True):
        if cache.cached_stage(recipe_root, "solve", key) is not None:
            return SolvePlan(key, reason=f"a warm solve of this input is cached ({key})")
    for near, _, key, folder in sorted(candidates, reverse=True):
        if cache.cached_stage(recipe_root, "solve", key) is not None:
            return SolvePlan(warm_key(cold_key, key), key, folder,
                             f"warm start from solve {key} ({near} of {len(NEAR_SECTIONS)} "
                             "other sections equal)")
    return SolvePlan(cold_key, reason="cold start (no cached solve of the same surface, "
                                      "constraints, colliders, loads and seed)")


def _solve_records(recipe_root: Path):
    """``(record, folder)`` of every finished solve under ``recipe_root`` (unreadable ones
    skipped: the scan only looks for starts, it never fails a run)."""
    for done in sorted((Path(recipe_root) / ".stages" / "solve").glob(f"*/{cache.DONE}")):
        try:
            record = json.loads(done.read_text())
        except (OSError, ValueError):
            continue
        if isinstance(record, dict) and isinstance(record.get("key"), str):
            yield record, done.parent


def transfer_positions(old_rest, old_folded: np.ndarray, new_rest, *, scale: float = 1.0,
                       old_fixed: np.ndarray | None = None) -> tuple[np.ndarray, dict]:
    """The old equilibrium carried onto the new rest mesh.

    Each new rest vertex is located on the old rest surface (closest point, its barycentric
    coordinates in the old triangle) and placed at the same barycentric point of the old folded
    triangle: with remeshing the refined mesh changes with λ and with the growth field, but
    both meshes refine the same base surface, so the rest configurations are the common frame.
    Equal meshes are copied exactly.

    With ``scale`` ≠ 1 (a λ edit: new λ / old λ) on a flat base, the old fold pattern is
    carried *similar* instead (:func:`similar_displacement`): the new vertex at p takes
    ``scale`` × the old displacement read at ``c + (p − c) / scale``, c the centroid of the
    old pins (of the base where nothing is pinned). A fold pattern of uniform growth is
    self-similar in λ (the same shape with every length × s has the same area gain), so the
    folds start at the new spacing and only the pins' neighbourhood and the phase have to
    settle, instead of the whole pattern travelling sideways to the new spacing (measured in
    docs/lookdev.md, "Watch and warm start"). A curved base has no such map on the surface
    (a scaled point leaves it), so it gets the plain transfer, and says so.

    Parameters
    ----------
    old_rest, new_rest : foldgen.surface.mesh.Surface
        The rest surfaces of the source solve and of the new one.
    old_folded : (n0, 3) float64
        The source's equilibrium.
    scale : float
        New λ over the source's λ (medians); 1: the plain transfer.
    old_fixed : (n0,) bool or None
        The source's pinned vertices: the centre of the similarity.

    Returns
    -------
    positions : (n, 3) float64
    info : dict
        ``{"transfer": "same mesh" | "barycentric" | "similar", "max_distance": float}``
        (metres from a new rest vertex to the old rest surface), with ``"scale"`` for a
        similar transfer and ``"similar_skipped"`` (why) where one was asked for but not made.
    """
    from foldgen.analysis.closest import project_onto_base

    old_v = np.asarray(old_rest.vertices, np.float64)
    new_v = np.asarray(new_rest.vertices, np.float64)
    faces = np.asarray(old_rest.faces)
    skipped = None
    if abs(scale - 1.0) > SIMILAR_MIN_CHANGE:
        skipped = _flatness_problem(old_v, faces)
        if skipped is None:
            positions, distance = similar_displacement(old_v, faces, old_folded, new_v, scale,
                                                       old_fixed)
            return positions, {"transfer": "similar", "scale": float(scale),
                               "max_distance": distance}
    if (old_v.shape == new_v.shape and np.array_equal(old_rest.faces, new_rest.faces)
            and np.array_equal(old_v, new_v)):
        info = {"transfer": "same mesh", "max_distance": 0.0}
        positions = np.array(old_folded, np.float64, copy=True)
    else:
        closest, face, _ = project_onto_base(old_v, faces, new_v)
        weights = barycentric(closest, old_v[faces[face]])
        folded = np.asarray(old_folded, np.float64)[faces[face]]
        positions = np.einsum("nk,nkj->nj", weights, folded)
        distance = float(np.linalg.norm(closest - new_v, axis=1).max()) if len(new_v) else 0.0
        info = {"transfer": "barycentric", "max_distance": distance}
    if skipped is not None:
        info["similar_skipped"] = skipped
    return positions, info


# A λ change below this (relative) is carried plainly: the similar map would move the pattern
# by less than the solver's own drift.
SIMILAR_MIN_CHANGE = 0.005
# A base is flat when every vertex is within this fraction of its bounding-box diagonal of the
# best-fit plane (the tarp: 0; a 1 m sheet with a 1 mm bump: 7e-4).
FLAT_TOLERANCE = 1e-3


def _flatness_problem(vertices: np.ndarray, faces: np.ndarray) -> str | None:
    """None where the base is flat enough for a similar transfer, else why not."""
    if len(vertices) < 3 or len(faces) == 0:
        return "the base has no triangles"
    centred = vertices - vertices.mean(axis=0)
    diagonal = float(np.linalg.norm(centred.max(axis=0) - centred.min(axis=0)))
    if diagonal <= 0:
        return "the base has no extent"
    normal = np.linalg.svd(centred, full_matrices=False)[2][-1]
    off = float(np.abs(centred @ normal).max())
    if off > FLAT_TOLERANCE * diagonal:
        return (f"the base is not flat ({off:.3g} m off its plane, over "
                f"{FLAT_TOLERANCE:g} of its {diagonal:.3g} m size)")
    return None


def similar_displacement(old_vertices: np.ndarray, faces: np.ndarray, old_folded: np.ndarray,
                         new_vertices: np.ndarray, scale: float,
                         old_fixed: np.ndarray | None = None) -> tuple[np.ndarray, float]:
    """Positions (n, 3) of ``new_vertices`` (n, 3) on a flat base carrying the old fold pattern
    scaled by ``scale`` about the old pins' centroid (see :func:`transfer_positions`), and the
    largest distance (m) from a scaled query point to the old base (> 0 where ``scale`` < 1
    reads beyond the old boundary: the boundary's displacement is used there).

    ``old_vertices`` (n0, 3) and ``faces`` (m0, 3): the old rest surface; ``old_folded``
    (n0, 3): its equilibrium; ``old_fixed`` (n0,) bool or None."""
    from foldgen.analysis.closest import project_onto_base

    pinned = (np.zeros(len(old_vertices), bool) if old_fixed is None
              else np.asarray(old_fixed, bool))
    if pinned.shape != (len(old_vertices),) or not pinned.any():
        pinned = np.ones(len(old_vertices), bool)
    centre = old_vertices[pinned].mean(axis=0)
    query = centre + (new_vertices - centre) / scale
    closest, face, _ = project_onto_base(old_vertices, faces, query)
    weights = barycentric(closest, old_vertices[faces[face]])
    displacement = (np.asarray(old_folded, np.float64) - old_vertices)[faces[face]]
    positions = new_vertices + scale * np.einsum("nk,nkj->nj", weights, displacement)
    distance = float(np.linalg.norm(closest - query, axis=1).max()) if len(query) else 0.0
    return positions, distance


def barycentric(points: np.ndarray, triangles: np.ndarray) -> np.ndarray:
    """Barycentric coordinates (n, 3) of ``points`` (n, 3) in ``triangles`` (n, 3, 3), for
    points on their triangle (clipped to it, renormalised; a degenerate triangle gives its
    first corner)."""
    a, b, c = triangles[:, 0], triangles[:, 1], triangles[:, 2]
    v0, v1, v2 = b - a, c - a, points - a
    d00, d01, d11 = (np.einsum("ij,ij->i", x, y) for x, y in ((v0, v0), (v0, v1), (v1, v1)))
    d20, d21 = np.einsum("ij,ij->i", v2, v0), np.einsum("ij,ij->i", v2, v1)
    denom = d00 * d11 - d01 * d01
    ok = np.abs(denom) > 1e-300
    safe = np.where(ok, denom, 1.0)
    v = np.where(ok, (d11 * d20 - d01 * d21) / safe, 0.0)
    w = np.where(ok, (d00 * d21 - d01 * d20) / safe, 0.0)
    out = np.clip(np.column_stack([1.0 - v - w, v, w]), 0.0, 1.0)
    return out / out.sum(axis=1, keepdims=True)


@dataclass(frozen=True)
class WarmSource:
    """A cached equilibrium a solve starts from.

    Attributes
    ----------
    key : str
        Its solve stage's key.
    output : foldgen.pipeline.contracts.SolveOutput
        Its rest surface, equilibrium and pins.
    wavelength : float or None
        The λ it was solved for (``metrics.requested_wavelength`` of its record: the median
        over vertices); None where the record lacks it (then no similar transfer).
    """

    key: str
    output: "SolveOutput"
    wavelength: float | None = None


def load_source(folder: Path, key: str = "") -> WarmSource:
    """The rest surface, equilibrium and λ of a source solve folder."""
    from foldgen.pipeline.contracts import SolveOutput

    wavelength = None
    try:
        record = json.loads((Path(folder) / cache.DONE).read_text())
        value = (record.get("metrics") or {}).get("requested_wavelength")
        if isinstance(value, (int, float)) and np.isfinite(value) and value > 0:
            wavelength = float(value)
    except (OSError, ValueError, AttributeError):
        wavelength = None      # an old record: the plain transfer, which needs no λ
    return WarmSource(key, SolveOutput.load(folder), wavelength)


def start_positions(source: WarmSource, new_rest, new_wavelength: float
                    ) -> tuple[np.ndarray, dict]:
    """The warm start of a solve of ``new_rest`` at λ ``new_wavelength`` (median, m) from
    ``source``: :func:`transfer_positions`, similar when λ changed."""
    out = source.output
    scale = 1.0
    if source.wavelength and new_wavelength > 0:
        scale = float(new_wavelength) / source.wavelength
    return transfer_positions(out.surface, out.folded, new_rest, scale=scale,
                              old_fixed=out.fixed)
