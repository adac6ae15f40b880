"""Validation and repair of input surfaces.

:func:`check_surface` runs, in this order:

1. NaN / infinite coordinates: always refused (there is no right value to put there).
2. Duplicate vertices (positions within 1e-9 of the bounding-box diagonal): merged; groups are
   united, attributes and vertex UVs taken from the lowest index; corner UVs are per corner and
   keep their values, so a seam survives the merge.
3. Degenerate faces (a repeated vertex, or zero area): removed.
4. Duplicate faces (the same three vertices in any order or orientation): the first one kept.
5. Unreferenced vertices: dropped.
6. Non-manifold edges (more than two faces) and non-manifold vertices (faces around a vertex
   that do not form one fan, a bow-tie): refused, with counts and the first vertex ids, unless
   ``repair_nonmanifold=True`` (``surface.repair_nonmanifold``): then
   :func:`foldgen.surface.repair.repair_surface_arrays` drops the faces beyond a consistently
   oriented pair on each such edge and splits each bow-tie, after the steps above (so the merge
   of duplicates cannot undo a split) and with a report line each.
7. Orientation: faces flipped to agree with their neighbours (per component, keeping the
   majority's orientation), then each closed component turned outward (positive volume).
   A non-orientable component (a Möbius strip) is refused.
8. Several components are allowed and reported.

Each repair adds a report line; with ``repair=False`` each repairable problem of steps 2–5 and 7
is refused with a :class:`~foldgen.errors.MeshError` instead (``repair_nonmanifold`` is separate).
"""
from __future__ import annotations

import numpy as np
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from foldgen.errors import MeshError
from foldgen.surface.manifold import (_corner_graph_components, _first, _plural,  # noqa: F401
                                      nonmanifold_edges, nonmanifold_vertices)
from foldgen.surface.mesh import Surface
from foldgen.surface.topology import face_components, face_normals_and_areas, mesh_edges, unique_rows

__all__ = ["check_surface", "nonmanifold_edges", "nonmanifold_vertices"]

DUPLICATE_TOLERANCE = 1e-9


def _refuse(source, what, ids, action, kind="vertex"):
    raise MeshError(
        f"{source}: {what} (first {kind} ids: {_first(ids)}); with surface.repair = false these are "
        f"refused — set repair = true to {action}"
    )


# ----------------------------------------------------------------------------- pieces

def _union_find_labels(n, pairs):
    graph = coo_matrix((np.ones(len(pairs)), (pairs[:, 0], pairs[:, 1])), shape=(n, n))
    _, labels = connected_components(graph, directed=False)
    return labels


def _duplicate_map(vertices):
    """Representative (lowest index) of each vertex's cluster of coincident positions."""
    from scipy.spatial import cKDTree

    n = len(vertices)
    if n < 2:
        return np.arange(n)
    diagonal = float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))
    tolerance = DUPLICATE_TOLERANCE * max(diagonal, np.finfo(float).tiny)
    pairs = cKDTree(vertices).query_pairs(tolerance, output_type="ndarray")
    if len(pairs) == 0:
        return np.arange(n)
    labels = _union_find_labels(n, pairs)
    representative = np.full(labels.max() + 1, n, dtype=np.int64)
    np.minimum.at(representative, labels, np.arange(n))
    return representative[labels]


def _orientation_flips(faces, face_edges):
    """Per-face flip making every component consistent (majority kept), or the faces of a
    non-orientable component."""
    m = len(faces)
    _, (f, g, same) = _corner_graph_components(faces, face_edges)
    # Doubled graph: node 2i is face i as stored, 2i+1 face i flipped. Neighbours running their
    # shared edge the same way must be in opposite states.
    a = np.where(same, 2 * g + 1, 2 * g)
    b = np.where(same, 2 * g, 2 * g + 1)
    rows = np.concatenate([2 * f, 2 * f + 1])
    cols = np.concatenate([a, b])
    graph = coo_matrix((np.ones(len(rows)), (rows, cols)), shape=(2 * m, 2 * m))
    _, labels = connected_components(graph, directed=False)
    kept, flipped = labels[0::2], labels[1::2]
    bad = np.flatnonzero(kept == flipped)
    if len(bad):
        return None, bad
    # Faces whose "as stored" node carries the smaller label share one orientation class.
    flip = kept > flipped
    pair = np.minimum(kept, flipped)
    n_pair = pair.max() + 1
    n_flip = np.bincount(pair, weights=flip, minlength=n_pair)
    n_all = np.bincount(pair, minlength=n_pair)
    majority_flipped = n_flip > n_all - n_flip
    return flip ^ majority_flipped[pair], None


def _signed_volumes(vertices, faces, face_component, n_components):
    v = vertices[faces]
    six_volume = np.einsum("ij,ij->i", v[:, 0], np.cross(v[:, 1], v[:, 2]))
    return np.bincount(face_component, weights=six_volume, minlength=n_components) / 6.0


# ----------------------------------------------------------------------------- the check

_NONMANIFOLD_HINT = "set surface.repair_nonmanifold = true to split/drop them"


def check_surface(surface: Surface, *, repair: bool = True, repair_nonmanifold: bool = False,
                  source: str = "<surface>") -> tuple[Surface, list[str]]:
    """Validate a surface, repairing what can be repaired.

    Parameters
    ----------
    surface : Surface
    repair : bool
        False refuses every repairable problem with a MeshError instead.
    repair_nonmanifold : bool
        True drops the faces beyond two on an edge and splits bow-tie vertices (vertex groups,
        attributes and vertex UVs copied to the split vertices) instead of refusing them.
    source : str
        Name used in messages (the file path).

    Returns
    -------
    surface : Surface
        The repaired surface (the input itself when nothing changed).
    report : list of str
        One line per repair, plus a line for several components.

    Raises
    ------
    MeshError
        NaN/inf coordinates, (without ``repair_nonmanifold``) non-manifold edges or vertices, a
        non-orientable component, an empty mesh, or (with ``repair=False``) any repairable
        problem.
    """
    report = []
    vertices = surface.vertices
    faces = surface.faces.astype(np.int64)
    corner_uv = surface.corner_uv
    changed = False

    bad = np.flatnonzero(~np.all(np.isfinite(vertices), axis=1))
    if len(bad):
        raise MeshError(
            f"{source}: {len(bad)} of {len(vertices)} vertices have NaN or infinite coordinates "
            f"(first vertex ids: {_first(bad)}); expected finite coordinates"
        )
    if len(faces) == 0:
        raise MeshError(f"{source}: the mesh has no faces; expected a triangle surface")

    keep_vertex = np.arange(len(vertices))  # old index of each surviving vertex, after merging
    representative = _duplicate_map(vertices)
    n_duplicates = int(np.sum(representative != np.arange(len(vertices))))
    if n_duplicates:
        if not repair:
            _refuse(source, _plural(n_duplicates, "duplicate vertex", "duplicate vertices"), np.flatnonzero(representative != np.arange(len(vertices))), "merge them")
        faces = representative[faces]
        report.append(f"merged {_plural(n_duplicates, 'duplicate vertex', 'duplicate vertices')}")
        changed = True

    def drop_faces(mask):
        nonlocal faces, corner_uv
        faces = faces[~mask]
        if corner_uv is not None:
            corner_uv = corner_uv[~mask]

    repeated = (faces[:, 0] == faces[:, 1]) | (faces[:, 1] == faces[:, 2]) | (faces[:, 2] == faces[:, 0])
    _, area = face_normals_and_areas(vertices, faces)
    diagonal = float(np.linalg.norm(vertices.max(axis=0) - vertices.min(axis=0)))
    degenerate = repeated | (area <= (DUPLICATE_TOLERANCE * diagonal) ** 2)
    if degenerate.any():
        if not repair:
            _refuse(source, f"{_plural(int(degenerate.sum()), 'degenerate face')} (zero area or a repeated vertex)", np.flatnonzero(degenerate), "remove them", "face")
        drop_faces(degenerate)
        report.append(f"removed {_plural(int(degenerate.sum()), 'degenerate face')} (zero area or a repeated vertex)")
        changed = True

    if len(faces) == 0:
        raise MeshError(f"{source}: no face is left after removing degenerate faces; expected a triangle surface")
    first, _ = unique_rows(np.sort(faces, axis=1))
    duplicate_face = np.ones(len(faces), bool)
    duplicate_face[first] = False
    if duplicate_face.any():
        if not repair:
            _refuse(source, _plural(int(duplicate_face.sum()), "duplicate face"), np.flatnonzero(duplicate_face), "remove them", "face")
        drop_faces(duplicate_face)
        report.append(f"removed {_plural(int(duplicate_face.sum()), 'duplicate face')}")
        changed = True

    used = np.zeros(len(vertices), bool)
    used[faces.ravel()] = True
    n_unused = int((~used).sum())
    if n_unused:
        # Merged-away duplicates are unreferenced by construction; only the others are news.
        n_loose = n_unused - n_duplicates
        if n_loose and not repair:
            _refuse(source, _plural(n_loose, "unreferenced vertex", "unreferenced vertices"), np.flatnonzero(~used & (representative == np.arange(len(vertices)))), "drop them")
        if n_loose:
            report.append(f"dropped {_plural(n_loose, 'unreferenced vertex', 'unreferenced vertices')}")
        keep_vertex = np.flatnonzero(used)
        new_index = np.full(len(vertices), -1, dtype=np.int64)
        new_index[keep_vertex] = np.arange(len(keep_vertex))
        faces = new_index[faces]
        changed = True
    vertices_kept = vertices[keep_vertex]

    if repair_nonmanifold:
        # Imported here: foldgen.surface.repair builds on this module's fan labelling.
        from foldgen.surface.repair import repair_surface_arrays

        fixed = repair_surface_arrays(vertices_kept, faces, vertex_ids=keep_vertex)
        if fixed.report:
            drop_faces(~fixed.kept_faces)
            faces = fixed.faces
            vertices_kept = fixed.vertices
            keep_vertex = keep_vertex[fixed.source_vertex]
            report += fixed.report
            changed = True

    edges, face_edges = mesh_edges(faces)
    counts = np.bincount(face_edges.ravel(), minlength=len(edges))
    crowded = edges[counts > 2]
    if len(crowded):
        ids = keep_vertex[np.unique(crowded.ravel())]
        raise MeshError(
            f"{source}: {_plural(len(crowded), 'non-manifold edge')} shared by more than two faces (up to "
            f"{int(counts.max())}) at vertex ids {_first(ids)}; expected each edge on one or two faces. "
            f"This is not repaired by default: {_NONMANIFOLD_HINT} (or split or delete the extra "
            "faces in a modelling tool)"
        )
    bowties = nonmanifold_vertices(faces, face_edges)
    if len(bowties):
        raise MeshError(
            f"{source}: {_plural(len(bowties), 'non-manifold vertex', 'non-manifold vertices')} where separate fans of faces touch "
            f"(bow-ties) at vertex ids {_first(keep_vertex[bowties])}; expected one fan of faces "
            f"around each vertex. This is not repaired by default: {_NONMANIFOLD_HINT} (or split "
            "those vertices in a modelling tool)"
        )

    flip, nonorientable = _orientation_flips(faces, face_edges)
    if nonorientable is not None:
        ids = keep_vertex[np.unique(faces[nonorientable].ravel())]
        raise MeshError(
            f"{source}: a component is non-orientable (a Möbius-like strip of {len(nonorientable)} faces, "
            f"vertex ids {_first(ids)}); expected an orientable surface"
        )
    n_flip = int(flip.sum())
    if n_flip:
        if not repair:
            _refuse(source, f"{_plural(n_flip, 'face')} oriented against their neighbours", np.flatnonzero(flip), "flip them", "face")
        faces = np.where(flip[:, None], faces[:, ::-1], faces)
        if corner_uv is not None:
            corner_uv = np.where(flip[:, None, None], corner_uv[:, ::-1], corner_uv)
        report.append(f"flipped {_plural(n_flip, 'face')} whose orientation disagreed with their neighbours")
        changed = True

    n_components, face_component = face_components(faces, face_edges)
    open_component = np.zeros(n_components, bool)
    open_component[face_component[np.flatnonzero((counts[face_edges] == 1).any(axis=1))]] = True
    volume = _signed_volumes(vertices_kept, faces, face_component, n_components)
    inward = ~open_component & (volume < 0)
    if inward.any():
        flip = inward[face_component]
        if not repair:
            _refuse(source, f"{_plural(int(inward.sum()), 'closed component')} oriented inward ({_plural(int(flip.sum()), 'face')})", np.flatnonzero(flip), "turn them outward", "face")
        faces = np.where(flip[:, None], faces[:, ::-1], faces)
        if corner_uv is not None:
            corner_uv = np.where(flip[:, None, None], corner_uv[:, ::-1], corner_uv)
        report.append(f"turned {_plural(int(inward.sum()), 'closed component')} outward ({_plural(int(flip.sum()), 'face')} flipped)")
        changed = True

    if n_components > 1:
        sizes = np.bincount(face_component)
        shown = ", ".join(str(int(s)) for s in sizes[:8]) + (", ..." if n_components > 8 else "")
        report.append(f"{n_components} connected components (faces: {shown})")

    if not changed:
        return surface, report
    vertex_uv = None if surface.vertex_uv is None or corner_uv is not None else surface.vertex_uv[keep_vertex]
    groups = {name: _merged_group(mask, representative)[keep_vertex] for name, mask in surface.vertex_groups.items()}
    attributes = {name: values[keep_vertex] for name, values in surface.vertex_attributes.items()}
    repaired = Surface(vertices_kept, faces, corner_uv, vertex_uv, groups, attributes, surface.name)
    return repaired, report


def _merged_group(mask, representative):
    """A group over the original vertices where a representative is in if any duplicate is."""
    merged = np.zeros(len(mask), bool)
    np.logical_or.at(merged, representative, mask)
    return merged
