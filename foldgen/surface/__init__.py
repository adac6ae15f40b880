"""Base surfaces: the Surface container, primitives, mesh files, checks and selections.

Imports nothing of foldgen but :mod:`foldgen.errors` (and, lazily, ``foldgen.textures`` for image
selections).
"""
from foldgen.surface.checks import check_surface
from foldgen.surface.io import load_mesh, save_mesh
from foldgen.surface.mesh import Surface
from foldgen.surface.primitives import PRIMITIVES, make_primitive
from foldgen.surface.selections import select_vertices
from foldgen.surface.topology import boundary_loops, mesh_edges

__all__ = [
    "PRIMITIVES",
    "Surface",
    "boundary_loops",
    "check_surface",
    "load_mesh",
    "make_primitive",
    "mesh_edges",
    "save_mesh",
    "select_vertices",
]
