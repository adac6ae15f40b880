"""Adaptive remeshing (paper §4.2, §4.6): arrays in, arrays out.

The pipeline runs :func:`remesh_pass` before the solve
(:func:`foldgen.pipeline.adapt.adapt_surface`), to refine the base surface where folds will
form, and, with ``remesh.between_stages``, between the solver's growth stages where the
forming folds bend (foldgen/pipeline/stage_remesh.py). See docs/remesh.md for the state, the
operations, the sizing field, strict mode (``FOLDGEN_STRICT``) and the between-stage pass.
"""
from foldgen.remesh.invariants import assert_invariants, check_invariants
from foldgen.remesh.ops import (collapse_edges, face_quality, flip_edges, split_edges)
from foldgen.remesh.params import RemeshParams
from foldgen.remesh.remesh import edge_measure, remesh_pass, strict_from_env
from foldgen.remesh.sizing import sizing_field, vertex_growth_from_edges
from foldgen.remesh.state import RemeshState, build_topology

__all__ = ["RemeshParams", "RemeshState", "assert_invariants", "build_topology",
           "check_invariants", "collapse_edges", "edge_measure", "face_quality", "flip_edges",
           "remesh_pass", "sizing_field", "split_edges", "strict_from_env",
           "vertex_growth_from_edges"]
