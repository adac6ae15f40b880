"""UV atlases for LODs: xatlas on the (small) LOD, or the primitive's own corner UVs.

xatlas splits the LOD into charts and packs them. Two choices matter for speed and utilisation
(measured on a 5k-face LOD of a folded sheet, 2 cores): capping ``max_chart_area`` at 2 % of the
surface keeps chart growth cheap (uncapped, xatlas spent 38 s on a 20k-face sheet), and packing
with an explicit ``texels_per_unit`` makes ``padding`` a real texel count at the final
resolution. We estimate ``texels_per_unit`` from the area, pack once into a single free-size
atlas, and re-pack with a corrected density only when that atlas overflows the texture.

UVs here follow the OpenGL convention of :mod:`foldgen.textures`: (0, 0) is the image's
bottom-left corner, texel (i, j) (column i, row j from the bottom) has its centre at
``((i + .5) / W, (j + .5) / H)``. The GLB writer flips v for glTF's top-left origin.
"""
from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import numpy.typing as npt

from foldgen.errors import MeshError
from foldgen.surface.topology import face_normals_and_areas


@dataclass(frozen=True, eq=False)
class Unwrap:
    """A LOD with per-chart (split) vertices.

    Attributes
    ----------
    vertex_index : (k,) int32
        For each split vertex, the LOD vertex it copies (several where a seam passes).
    faces : (l, 3) int32
        The LOD's faces, same order, indexing split vertices.
    uv : (k, 2) float64
        Texture coordinates in [0, 1], OpenGL convention.
    chart_count : int
    padding : float
        Gap kept around each chart, in texels of the final texture.
    """

    vertex_index: np.ndarray
    faces: np.ndarray
    uv: np.ndarray
    chart_count: int
    padding: float


def unwrap(vertices: npt.ArrayLike, faces: npt.ArrayLike, *, resolution: int, padding: int = 8,
           max_chart_fraction: float = 0.02, tries: int = 3) -> Unwrap:
    """Chart and pack a (small) mesh with xatlas into one ``resolution``² atlas.

    Parameters
    ----------
    vertices : (n, 3) float
    faces : (m, 3) int
    resolution : int
        Texture width and height in texels.
    padding : int
        Texels kept free around every chart.
    max_chart_fraction : float
        Largest chart area, as a fraction of the surface area.
    tries : int
        Packing attempts while the atlas overflows the texture; the last one is used, scaled
        down if it still overflows.

    Returns
    -------
    Unwrap
    """
    import xatlas

    from foldgen.bake._xatlas_safe import generate

    v = np.asarray(vertices, dtype=np.float64)
    f = np.asarray(faces, dtype=np.int64)
    if len(f) > 200_000:
        raise MeshError(
            f"bake: refusing to unwrap {len(f)} faces with xatlas (about 9 s per 100k faces here); "
            "unwrap a LOD (lod_faces of a few thousand) instead"
        )
    _, area = face_normals_and_areas(v, f)
    total = float(area.sum())
    if not total > 0:
        raise MeshError(f"bake: the LOD has zero area ({len(f)} faces); nothing to unwrap")
    res = int(resolution)
    chart = xatlas.ChartOptions()
    chart.max_chart_area = max_chart_fraction * total
    # Aim at an atlas ~85 % of the texture (about 62 % of the square ends up in charts with
    # padding 8 at 2048², measured), then scale the UVs up to fill it: that only widens the
    # padding. Re-pack only when the atlas overflows, since shrinking would narrow the padding.
    v32, f32 = v.astype(np.float32), f.astype(np.uint32)
    density = 0.85 * np.sqrt(0.5 * res * res / total)
    for attempt in range(tries):
        pack = xatlas.PackOptions()
        pack.padding = int(padding)
        pack.bilinear = True
        pack.texels_per_unit = float(density)
        # not xatlas.Atlas() directly: its teardown can deadlock (see _xatlas_safe)
        width, height, chart_count, mesh = generate(v32, f32, chart, pack)
        size = max(width, height)
        if size <= res or attempt == tries - 1:
            break
        # Padding is fixed in texels, so size is not proportional to density: aim a bit low.
        density *= 0.9 * res / size
    vmap, idx, uv = mesh
    # xatlas normalises by its own (possibly oblong) atlas size; go back to its texels, then
    # scale the atlas's longer side to the texture's.
    pix = uv.astype(np.float64) * np.array([width, height], dtype=np.float64)
    scale = 1.0 / size
    out_faces = idx.reshape(-1, 3).astype(np.int32)
    vertex_index = vmap.astype(np.int32)
    if not np.array_equal(vertex_index[out_faces], f):
        raise MeshError("bake: xatlas changed the LOD's face order; cannot keep per-face data aligned")
    return Unwrap(vertex_index, out_faces, pix * scale, chart_count, float(padding) * res / size)


def split_corner_uv(faces: np.ndarray, corner_uv: np.ndarray) -> Unwrap:
    """Split vertices where corner UVs differ (the primitive's own UVs on a base-surface LOD).

    Parameters
    ----------
    faces : (m, 3) int
    corner_uv : (m, 3, 2) float

    Returns
    -------
    Unwrap
        ``chart_count`` counts connected UV islands; ``padding`` is 0 (the primitive's layout
        decides it).
    """
    f = np.asarray(faces, dtype=np.int64)
    cuv = np.asarray(corner_uv, dtype=np.float64)
    if cuv.shape != (len(f), 3, 2):
        raise MeshError(f"bake: base_corner_uv must have shape ({len(f)}, 3, 2); got {cuv.shape}")
    if not np.all(np.isfinite(cuv)):
        raise MeshError("bake: base_corner_uv contains non-finite values")
    key = np.concatenate([f.reshape(-1, 1).astype(np.float64), cuv.reshape(-1, 2)], axis=1)
    uniq, inverse = np.unique(key, axis=0, return_inverse=True)
    split_faces = inverse.reshape(-1, 3).astype(np.int32)
    vertex_index = uniq[:, 0].astype(np.int32)
    from scipy.sparse import coo_matrix
    from scipy.sparse.csgraph import connected_components

    a = split_faces.ravel()
    b = np.roll(split_faces, -1, axis=1).ravel()
    graph = coo_matrix((np.ones(len(a)), (a, b)), shape=(len(uniq), len(uniq)))
    n_islands, _ = connected_components(graph, directed=False)
    return Unwrap(vertex_index, split_faces, uniq[:, 1:].copy(), int(n_islands), 0.0)
