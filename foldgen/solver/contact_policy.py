"""Whether a solve needs the self-contact layer (``solver.self_contact = "auto"``).

Self-contact costs (the 10k tarp, where nothing touches: 10.4 s with it against 7.0 s without,
~400 pair-list rebuilds) and changes nothing where the sheet only ripples, so "auto" turns it
on only where folds can lie over one another and pack.
"""
from __future__ import annotations

from typing import Any

import numpy as np
import numpy.typing as npt


# self_contact = "auto" turns the contact layer on from this area gain (rest-length area over
# base area) up. Measured on the 1 m tarp without it (docs/benchmarks.md, robustness matrix):
# ×1.5 along one axis between left/right pins crossed itself at 45–90° (5–247 pairs at 6.5k
# vertices), ×2–×4 by 431–5,807 pairs; ×1.2 stayed clean.
AUTO_CONTACT_AREA_GAIN = 1.25
# The gain is read over the faces that grow (rest area above this factor of the base's), not
# over the whole mesh: three spots grown ×1.3 on the teapot gain ×1.19 over the mesh and ×1.49
# where they grow, and with contact off their folds crossed (298–1,021 pairs created on the
# quick teapot and Suzanne, docs/benchmarks.md "Mesh cases measured again").
GROWING_FACE_GAIN = 1.05


def decide_self_contact(params: Any, vertices: npt.ArrayLike, faces: npt.ArrayLike,
                        edge_rest_length: np.ndarray, colliders: Any) -> dict[str, Any]:
    """``{"self_contact": bool, "reason": str}``: ``params.self_contact`` when it is a bool;
    for "auto", on when the rest lengths' area exceeds the base area by AUTO_CONTACT_AREA_GAIN
    or more, over the whole surface or over the faces that grow (folds that deep can lie over
    and pack), or when a collider or an elastic
    foundation presses the folds together; off where the sheet only ripples."""
    from foldgen.surface.topology import mesh_edges

    if params.self_contact != "auto":
        return {"self_contact": bool(params.self_contact), "reason": "set in the recipe"}
    v = np.asarray(vertices, np.float64)
    f = np.asarray(faces, np.int64)
    face_base = 0.5 * np.linalg.norm(np.cross(v[f[:, 1]] - v[f[:, 0]], v[f[:, 2]] - v[f[:, 0]]),
                                     axis=1)
    base = face_base.sum()
    edges, face_edges = mesh_edges(f)
    length = np.asarray(edge_rest_length, np.float64)
    if length.shape != (len(edges),):
        # RestModel refuses this input with the message that names it.
        return {"self_contact": False, "reason": "auto: invalid rest lengths"}
    a, b, c = (length[face_edges[:, k]] for k in range(3))
    s = 0.5 * (a + b + c)
    face_rest = np.sqrt(np.maximum(s * (s - a) * (s - b) * (s - c), 0.0))
    rest = face_rest.sum()
    gain = float(rest / base) if base > 0 else 1.0
    if gain >= AUTO_CONTACT_AREA_GAIN:
        return {"self_contact": True, "reason": f"auto: area gain {gain:.3f} >= "
                                                f"{AUTO_CONTACT_AREA_GAIN}"}
    grow = face_rest > GROWING_FACE_GAIN * face_base
    local = float(face_rest[grow].sum() / face_base[grow].sum()) if grow.any() else 1.0
    if local >= AUTO_CONTACT_AREA_GAIN:
        share = float(face_base[grow].sum() / base)
        return {"self_contact": True, "reason": f"auto: area gain {local:.3f} >= "
                                                f"{AUTO_CONTACT_AREA_GAIN} where it grows "
                                                f"({share:.0%} of the surface; {gain:.3f} "
                                                "over all of it)"}
    # a ColliderSet may be empty; any other object with resolve() counts as one collider
    if colliders is not None and len(getattr(colliders, "colliders", (colliders,))):
        return {"self_contact": True, "reason": "auto: a collider presses the folds"}
    if params.foundation > 0:
        return {"self_contact": True, "reason": "auto: an elastic foundation"}
    return {"self_contact": False, "reason": f"auto: area gain {gain:.3f} < "
                                             f"{AUTO_CONTACT_AREA_GAIN}, no collider or "
                                             "foundation"}
