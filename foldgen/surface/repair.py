"""Opt-in repair of non-manifold input meshes: extra faces on an edge dropped, bow-ties split.

:func:`~foldgen.surface.checks.check_surface` refuses both kinds of non-manifold input by
default (a clear error). With ``surface.repair_nonmanifold = true`` it calls this module after
it has merged duplicate vertices, removed degenerate and duplicate faces and dropped
unreferenced vertices, and before its non-manifold and orientation checks:

1. **Edges on more than two faces.** On each such edge two faces are kept, the others dropped
   (the rule is in :func:`_faces_beyond_a_pair`).
2. **Bow-tie vertices** (faces around a vertex that form several fans, also the ones that
   dropping faces leaves behind): the fan holding the lowest face index keeps the vertex,
   each other fan gets its own copy, moved ``SPLIT_STEP`` of the way toward that fan's centroid.
3. Vertices that lose all their faces in step 1 are dropped.

The steps repeat until neither problem is left (one round of each suffices; the loop is the
guarantee). The merge of coincident vertices runs *before* this, so it cannot undo a split
here; the split copies are still moved, see ``SPLIT_STEP`` for why.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from foldgen.errors import MeshError
from foldgen.surface.manifold import _corner_graph_components, _first, _plural, nonmanifold_vertices
from foldgen.surface.topology import mesh_edges

__all__ = ["SPLIT_STEP", "NonmanifoldRepair", "repair_nonmanifold", "repair_surface_arrays"]

# Why the copies move: a copy at the very same position would survive this load (the merge of
# duplicates has already run), but not the next one. The solve stage writes rest.ply and the
# bake stage reads it back through load_mesh (repair=False refuses coincident vertices as
# duplicates; repair=True merges them into the bow-tie again and then refuses it), and the
# self-intersection count sees two unrelated triangles touching at a point. 2 % of the way to
# the fan's centroid is what tests/data/robustness/make_fixed_meshes.py does by hand, so a
# repaired original and its "-fixed" copy are the same mesh.
SPLIT_STEP = 0.02
_MAX_ROUNDS = 8


@dataclass(frozen=True)
class NonmanifoldRepair:
    """What :func:`repair_surface_arrays` did, with the maps a caller needs for attributes.

    Attributes
    ----------
    vertices : (n', 3) float64
    faces : (m', 3) int64
        The kept input faces, in input order, with split vertices renumbered.
    kept_faces : (m,) bool
        Which input faces are kept (``faces`` are their rows).
    source_vertex : (n',) int64
        The input vertex each output vertex is (a split copy: the vertex it was split from).
    report : list of str
        Empty when the input had no non-manifold edge or vertex.
    """

    vertices: np.ndarray
    faces: np.ndarray
    kept_faces: np.ndarray
    source_vertex: np.ndarray
    report: list


def _faces_beyond_a_pair(faces, edges, face_edges, counts):
    """Faces to drop so that no edge keeps more than two, (m,) bool.

    Why this rule: of the faces on an edge only a pair that runs it in opposite directions
    (a→b and b→a) is one consistently oriented sheet through it; two faces running it the same
    way meet back to back (a fin folded onto the sheet) and one of them would have to be flipped.
    Geometry gives no neutral choice between the sheets that pass an edge, so the file order
    decides: the face with the lowest index is kept, with the lowest-indexed face that runs the
    edge the other way (when every face runs it the same way, the next face: the orientation
    step then flips it or refuses the mesh). The others are dropped. Edges are taken in
    canonical order and a face already dropped for one edge no longer counts on the next.
    """
    crowded = np.flatnonzero(counts > 2)
    slot = np.flatnonzero(np.isin(face_edges.ravel(), crowded))
    order = np.lexsort((slot // 3, face_edges.ravel()[slot]))   # by edge, then by face
    slot = slot[order]
    slot_edge = face_edges.ravel()[slot]
    starts = np.flatnonzero(np.r_[True, slot_edge[1:] != slot_edge[:-1]])
    drop = np.zeros(len(faces), bool)
    for group in np.split(slot, starts[1:]):
        group = group[~drop[group // 3]]
        if len(group) <= 2:
            continue
        face, corner = group // 3, group % 3
        edge = face_edges.ravel()[group[0]]
        forward = faces[face, corner] == edges[edge, 0]
        # Keep the first face and its first opposite-running partner: the one pair through the
        # edge that is a single consistently oriented sheet (see the docstring for why).
        opposite = np.flatnonzero(forward != forward[0])
        partner = opposite[0] if len(opposite) else 1
        keep = np.zeros(len(group), bool)
        keep[[0, partner]] = True
        drop[face[~keep]] = True
    return drop


def _split_bowties(vertices, faces, face_edges, bowties):
    """New vertices and faces with every fan but the first at each bow-tie on its own copy.

    Returns (vertices, faces, source of each new vertex).
    """
    m = len(faces)
    labels, _ = _corner_graph_components(faces, face_edges)
    flat = faces.ravel()
    corner = np.flatnonzero(np.isin(flat, bowties))
    key = flat[corner] * (3 * m) + labels[corner]        # one key per (vertex, fan)
    fans, fan_of_corner = np.unique(key, return_inverse=True)
    fan_vertex = fans // (3 * m)
    first_face = np.full(len(fans), m, dtype=np.int64)
    np.minimum.at(first_face, fan_of_corner, corner // 3)
    order = np.lexsort((first_face, fan_vertex))
    extra = order[np.r_[False, fan_vertex[order][1:] == fan_vertex[order][:-1]]]
    new_id = np.full(len(fans), -1, dtype=np.int64)
    new_id[extra] = len(vertices) + np.arange(len(extra))
    # Centroid of each fan: the mean of its faces' corners.
    corner_sum = vertices[faces[corner // 3]].sum(axis=1)
    centroid = np.column_stack([np.bincount(fan_of_corner, weights=corner_sum[:, k],
                                            minlength=len(fans)) for k in range(3)])
    centroid /= 3.0 * np.bincount(fan_of_corner, minlength=len(fans))[:, None]
    source = fan_vertex[extra]
    copies = vertices[source] + SPLIT_STEP * (centroid[extra] - vertices[source])
    moved = new_id[fan_of_corner] >= 0
    flat = flat.copy()
    flat[corner[moved]] = new_id[fan_of_corner[moved]]
    return np.vstack([vertices, copies]), flat.reshape(-1, 3), source


def repair_surface_arrays(vertices: np.ndarray, faces: np.ndarray, *,
                          vertex_ids: npt.ArrayLike | None = None) -> NonmanifoldRepair:
    """:func:`repair_nonmanifold` with the face and vertex maps (for corner UVs, groups and
    attributes); ``vertex_ids`` (n,) names the vertices in the report (default: their index)."""
    vertices = np.array(vertices, dtype=np.float64, copy=True)
    faces = np.array(faces, copy=True)
    if vertices.ndim != 2 or vertices.shape[1] != 3:
        raise MeshError(f"repair_nonmanifold: vertices must have shape (n, 3), got {vertices.shape}")
    if faces.ndim != 2 or faces.shape[1] != 3 or (faces.size and faces.dtype.kind not in "iu"):
        raise MeshError(f"repair_nonmanifold: faces must be integer indices of shape (m, 3), "
                        f"got {faces.shape} {faces.dtype}")
    faces = faces.astype(np.int64)
    input_faces = faces.copy()
    n, m = len(vertices), len(faces)
    if m and (faces.min() < 0 or faces.max() >= n):
        raise MeshError(f"repair_nonmanifold: face indices must lie in [0, {n - 1}], got "
                        f"[{faces.min()}, {faces.max()}]")
    ids = np.arange(n) if vertex_ids is None else np.asarray(vertex_ids)
    kept = np.ones(m, bool)
    source = np.arange(n)
    report = []
    for _ in range(_MAX_ROUNDS):
        current = faces[kept]
        if len(current) == 0:
            break
        edges, face_edges = mesh_edges(current)
        counts = np.bincount(face_edges.ravel(), minlength=len(edges))
        if counts.max() > 2:
            drop = _faces_beyond_a_pair(current, edges, face_edges, counts)
            dropped = np.flatnonzero(kept)[drop]
            crowded = edges[counts > 2]
            shown = ", ".join(f"{ids[source[a]]}–{ids[source[b]]}" for a, b in crowded[:5]) + (", ..." if len(crowded) > 5 else "")
            triples = "; ".join(" ".join(str(int(ids[source[v]])) for v in faces[f]) for f in dropped[:5])
            report.append(
                f"dropped {_plural(len(dropped), 'face')} beyond the consistently oriented pair kept on "
                f"{_plural(len(crowded), 'edge')} shared by more than two faces (edges {shown}; "
                f"face ids {_first(dropped)}, vertices {triples}{'; ...' if len(dropped) > 5 else ''})")
            kept[dropped] = False
            continue
        bowties = nonmanifold_vertices(current, face_edges)
        if len(bowties) == 0:
            break
        vertices, split_faces, new_source = _split_bowties(vertices, current, face_edges, bowties)
        faces[kept] = split_faces
        source = np.concatenate([source, source[new_source]])
        report.append(
            f"split {_plural(len(bowties), 'non-manifold (bow-tie) vertex', 'non-manifold (bow-tie) vertices')} "
            f"at vertex ids {_first(ids[source[bowties]])}: {_plural(len(new_source), 'fan')} given "
            f"{'its' if len(new_source) == 1 else 'their'} own vertex, moved {SPLIT_STEP:.0%} of the way "
            "to the fan's centroid so that it is not merged back as a duplicate")
    # Vertices whose faces were all dropped go; vertices the input left unreferenced stay.
    orphan = np.zeros(len(vertices), bool)
    orphan[np.unique(input_faces)] = True
    orphan[faces[kept].ravel()] = False
    if orphan.any():
        report.append(f"dropped {_plural(int(orphan.sum()), 'vertex', 'vertices')} left without faces "
                      f"(vertex ids {_first(ids[source[orphan]])})")
    keep_vertex = np.flatnonzero(~orphan)
    new_index = np.full(len(vertices), -1, dtype=np.int64)
    new_index[keep_vertex] = np.arange(len(keep_vertex))
    return NonmanifoldRepair(vertices[keep_vertex], new_index[faces[kept]], kept,
                             source[keep_vertex], report)


def repair_nonmanifold(vertices: np.ndarray, faces: np.ndarray
                       ) -> tuple[np.ndarray, np.ndarray, list[str]]:
    """Drop the faces beyond a consistently oriented pair on each edge and split bow-ties.

    Parameters
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int32
        Triangles; run :func:`~foldgen.surface.checks.check_surface`'s merge of duplicate
        vertices and removal of degenerate and duplicate faces first (``check_surface`` with
        ``repair_nonmanifold=True`` does), as this only looks at the face indices.

    Returns
    -------
    vertices : (n', 3) float64
        The input vertices less those whose every face was dropped, in input order, then one
        copy per split fan (moved ``SPLIT_STEP`` of the way to the fan's centroid).
    faces : (m', 3) int32
        The kept faces in input order, renumbered.
    report : list of str
        One line per change with counts and ids (face ids and vertex ids of the input); empty
        when there was nothing to repair.

    Raises
    ------
    MeshError
        Arrays of the wrong shape or face indices out of range.

    The inputs are not modified.
    """
    result = repair_surface_arrays(vertices, faces)
    return result.vertices, result.faces.astype(np.int32), result.report
