"""Mesh files in and out: OBJ, PLY, STL, GLB/GLTF through trimesh's parsers.

Loading (:func:`load_mesh`) returns a welded :class:`Surface` and a report:

* **Welding.** trimesh splits a vertex wherever its corners carry different UVs (OBJ, GLB), and
  STL is a triangle soup. Those copies are welded back by exact position, the UVs staying per
  corner, with one report line (an OBJ without ``vt`` and groups is not split, so its coincident
  vertices are the file's own and go to :func:`check_surface`). PLY is read from trimesh's raw element table without splitting,
  so coincident vertices in a PLY are real duplicates and go to :func:`check_surface`.
* **UVs.** OBJ ``vt``; PLY face ``texcoord`` (6 floats per triangle) or per-vertex
  ``s t`` / ``u v`` / ``texture_u texture_v``; glTF ``TEXCOORD_0`` (trimesh flips it to v up).
* **Vertex attributes.** PLY vertex properties other than position, normal, colour and UV become
  ``vertex_attributes``; properties ``name_0 .. name_{k-1}`` are gathered into one (n, k)
  attribute ``name``. glTF custom attributes (``_name``) likewise, without the underscore.
* **Vertex groups.** A PLY property or glTF attribute named ``group_<name>`` becomes group
  ``<name>`` (non-zero = in); an integer PLY property holding only 0 and 1 becomes a group
  under its own name. OBJ ``g`` groups (or, without any ``g``, several ``o`` objects) become
  groups named as in the file, a vertex on the border of two groups being in both.
  STL carries none of these.
* **Checks.** The result goes through :func:`check_surface` with ``repair`` and
  ``repair_nonmanifold``, and positions are multiplied by ``scale`` first.

Vertex and face order follow the file where the parser keeps it (PLY, STL after welding in
order of first appearance); trimesh regroups OBJ faces by group and material.

Saving (:func:`save_mesh`) writes binary little-endian PLY (double positions, float attributes,
uchar groups, per-vertex ``s t`` and per-face ``texcoord`` from the corner UVs), OBJ (``v``,
``vt`` from the corner UVs, ``f v/vt``; OBJ has no place for attributes or groups) and GLB
through trimesh (vertices split at UV seams as glTF needs; attributes and groups as custom
``_name`` / ``_group_name`` float attributes).
"""
from __future__ import annotations

import io
import json
import re
from pathlib import Path

import numpy as np

from foldgen.errors import MeshError
from foldgen.surface.checks import check_surface
from foldgen.surface.mesh import Surface
from foldgen.surface.topology import unique_rows

__all__ = ["LOAD_FORMATS", "SAVE_FORMATS", "load_mesh", "save_mesh"]

LOAD_FORMATS = (".obj", ".ply", ".stl", ".glb", ".gltf")
SAVE_FORMATS = (".ply", ".obj", ".glb")

_PLY_RESERVED = {"x", "y", "z", "nx", "ny", "nz", "red", "green", "blue", "alpha",
                 "s", "t", "u", "v", "texture_u", "texture_v"}
_PLY_UV_NAMES = (("texture_u", "texture_v"), ("s", "t"), ("u", "v"))


# ----------------------------------------------------------------------------- helpers

class _Loaded:
    """What a format reader hands on: arrays before welding and checks."""

    def __init__(self, vertices, faces, corner_uv=None, attributes=None, groups=None, split=None):
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        self.corner_uv = corner_uv
        self.attributes = attributes or {}
        self.groups = groups or {}
        self.split = split  # why the reader's vertices are copies to weld, or None


def _weld_exact(loaded, report):
    vertices = loaded.vertices
    if len(vertices) == 0:
        return loaded
    first, inverse = unique_rows(vertices)
    n_copies = len(vertices) - len(first)
    if n_copies == 0:
        return loaded
    # Keep the order in which positions first appear.
    order = np.argsort(first)
    rank = np.empty_like(order)
    rank[order] = np.arange(len(order))
    new_index = rank[inverse]
    keep = first[order]
    groups = {}
    for name, mask in loaded.groups.items():
        merged = np.zeros(len(keep), bool)
        np.logical_or.at(merged, new_index, mask)
        groups[name] = merged
    report.append(f"welded {n_copies} vertex {'copy' if n_copies == 1 else 'copies'} ({loaded.split})")
    return _Loaded(
        vertices[keep],
        new_index[loaded.faces],
        loaded.corner_uv,
        {name: values[keep] for name, values in loaded.attributes.items()},
        groups,
    )


def _gather_indexed(table, reserved):
    """Split per-vertex columns into float attributes, 0/1 groups and ``name_0..k`` stacks."""
    attributes, groups = {}, {}
    names = [name for name in table if name not in reserved]
    stacked = {}
    for name in names:
        match = re.fullmatch(r"(.+)_(\d+)", name)
        if match and not name.startswith("group_"):
            stacked.setdefault(match.group(1), {})[int(match.group(2))] = name
    consumed = set()
    for base, parts in stacked.items():
        if sorted(parts) == list(range(len(parts))) and len(parts) > 1 and base not in table:
            attributes[base] = np.column_stack([np.asarray(table[parts[k]], np.float64) for k in range(len(parts))])
            consumed.update(parts.values())
    for name in names:
        if name in consumed:
            continue
        values = np.asarray(table[name])
        if values.ndim != 1:
            continue
        if name.startswith("group_"):
            groups[name[len("group_"):]] = values != 0
        elif values.dtype.kind in "iub" and np.all((values == 0) | (values == 1)):
            groups[name] = values.astype(bool)
        else:
            attributes[name] = values.astype(np.float64)
    return attributes, groups


def _trimesh():
    import trimesh

    return trimesh


# ----------------------------------------------------------------------------- readers

def _read_ply(path):
    trimesh = _trimesh()
    with open(path, "rb") as handle:
        kwargs = trimesh.exchange.ply.load_ply(handle, fix_texture=False, skip_materials=True)
    raw = kwargs["metadata"]["_ply_raw"]
    if "faces" not in kwargs or kwargs.get("faces") is None:
        raise MeshError(f"{path}: the PLY file has no faces; expected a triangle surface")
    vertex_data = raw["vertex"]["data"]
    if isinstance(vertex_data, np.ndarray) and vertex_data.dtype.names:
        table = {name: vertex_data[name] for name in vertex_data.dtype.names}
    else:
        table = dict(vertex_data)
    # trimesh's ASCII reader gives (n, 1) columns.
    table = {name: (np.asarray(v)[:, 0] if np.ndim(v) == 2 and np.shape(v)[1] == 1 else np.asarray(v)) for name, v in table.items()}
    faces = np.asarray(kwargs["faces"])
    corner_uv = None
    face_data = raw["face"]["data"]
    texcoord = None
    try:
        if isinstance(face_data, np.ndarray) and face_data.dtype.names and "texcoord" in face_data.dtype.names:
            texcoord = np.asarray(face_data["texcoord"]["f1"])
        elif isinstance(face_data, dict) and "texcoord" in face_data:
            texcoord = np.asarray(face_data["texcoord"])
    except (KeyError, ValueError, IndexError):
        texcoord = None
    if texcoord is not None and texcoord.shape == (len(faces), 6):
        corner_uv = texcoord.reshape(-1, 3, 2).astype(np.float64)
    else:
        for u_name, v_name in _PLY_UV_NAMES:
            if u_name in table and v_name in table:
                vertex_uv = np.column_stack([table[u_name], table[v_name]]).astype(np.float64)
                corner_uv = vertex_uv[faces]
                break
    attributes, groups = _gather_indexed(table, _PLY_RESERVED)
    return _Loaded(kwargs["vertices"], faces, corner_uv, attributes, groups)


def _scene_parts(scene_or_mesh):
    """(vertices, faces, uv or None, custom attributes, name) per geometry, transforms applied."""
    trimesh = _trimesh()
    if isinstance(scene_or_mesh, trimesh.Trimesh):
        yield scene_or_mesh, np.eye(4), scene_or_mesh.metadata.get("name", "mesh")
        return
    for node in scene_or_mesh.graph.nodes_geometry:
        transform, geometry_name = scene_or_mesh.graph[node]
        geometry = scene_or_mesh.geometry[geometry_name]
        if isinstance(geometry, trimesh.Trimesh):
            yield geometry, transform, geometry_name


# What each format should look like, for the messages about files that are not that.
_EXPECTED = {
    ".obj": "a Wavefront OBJ text file ('v' and 'f' lines)",
    ".ply": "a PLY file (ASCII 'ply' header, ASCII or binary data)",
    ".stl": "a binary STL (84-byte header, 50 bytes per triangle) or an ASCII STL "
            "('solid' ... 'endsolid')",
    ".glb": "a binary glTF file (starting with the 'glTF' magic)",
    ".gltf": "a glTF JSON file (UTF-8)",
}
# Control characters that do not occur in text (tab, newlines, form feed are fine).
_BINARY = re.compile(r"[\x00-\x08\x0e-\x1f\x7f]")


def _decode_text(data: bytes, path, kind: str, report: list) -> str:
    """A text mesh file's bytes as text: UTF-8, else Windows-1252, else Latin-1.

    Decoding here, not in trimesh, because trimesh guesses the encoding of non-UTF-8 text
    with charset-normalizer (not a foldgen dependency); OBJ and ASCII STL numbers and
    keywords are ASCII, so only names and comments depend on the guess, and this one is
    deterministic. Binary data (control characters) is refused without quoting it.
    """
    for encoding in ("utf-8-sig", "cp1252", "latin-1"):
        try:
            text = data.decode(encoding)
            break
        except UnicodeDecodeError:
            continue
    binary = _BINARY.search(text)
    if binary is not None:
        raise MeshError(f"{path}: not a text {kind} file (binary data at byte "
                        f"{len(text[:binary.start()].encode(encoding))}); expected "
                        f"{_EXPECTED[Path(path).suffix.lower()]}")
    if encoding != "utf-8-sig":
        report.append(f"{path}: not UTF-8 text; read as {encoding} (names and comments only)")
    return text


def _stl_source(path, data: bytes, report: list):
    """A file object trimesh's STL reader can take: binary as is, ASCII decoded here."""
    if len(data) >= 84:
        count = int.from_bytes(data[80:84], "little")
        if 84 + 50 * count == len(data):
            return io.BytesIO(data)
    text = _decode_text(data, path, "STL", report) if data else ""
    if not re.search(r"^\s*solid\b", text, flags=re.IGNORECASE) or "endsolid" not in text.lower():
        count = int.from_bytes(data[80:84], "little") if len(data) >= 84 else None
        binary = (f"the header counts {count} triangles, which takes {84 + 50 * count} bytes, "
                  f"the file has {len(data)}" if count is not None
                  else f"the file has {len(data)} bytes, less than the 84-byte header")
        raise MeshError(f"{path}: neither a binary STL ({binary}) nor an ASCII STL (no "
                        "'solid' ... 'endsolid' text); expected an STL file, binary or ASCII")
    return io.StringIO(text)


def _check_gltf(path, suffix, data: bytes):
    if suffix == ".glb":
        if data[:4] != b"glTF":
            raise MeshError(f"{path}: not a binary glTF file (no 'glTF' magic at the start); "
                            f"expected {_EXPECTED['.glb']}")
        return
    try:
        json.loads(data.decode("utf-8-sig"))
    except UnicodeDecodeError as exc:
        raise MeshError(f"{path}: not UTF-8 text (byte {exc.start}); expected "
                        f"{_EXPECTED['.gltf']}") from None
    except ValueError as exc:
        raise MeshError(f"{path}: not valid JSON (line {getattr(exc, 'lineno', '?')}, column "
                        f"{getattr(exc, 'colno', '?')}); expected {_EXPECTED['.gltf']}") from None


def _read_with_trimesh(path, suffix, report):
    trimesh = _trimesh()
    group_source = None
    kwargs = {}
    data = Path(path).read_bytes()
    if suffix == ".obj":
        text = _decode_text(data, path, "OBJ", report)
        has_g = re.search(r"^\s*g\s+\S", text, flags=re.MULTILINE) is not None
        n_o = len(re.findall(r"^\s*o\s+\S", text, flags=re.MULTILINE))
        if has_g:
            kwargs["split_groups"], group_source = True, "g"
        elif n_o > 1:
            kwargs["split_objects"], group_source = True, "o"
        source = io.StringIO(text)
    elif suffix == ".stl":
        source = _stl_source(path, data, report)
    else:
        _check_gltf(path, suffix, data)
        source = None
    if source is None:
        loaded = trimesh.load(str(path), process=False, **kwargs)
    else:
        # The decoded text goes to trimesh (so it never guesses an encoding); the resolver
        # finds an OBJ's material library beside the file as before.
        loaded = trimesh.load(source, file_type=suffix[1:], process=False,
                              resolver=trimesh.resolvers.FilePathResolver(str(path)), **kwargs)
    pieces_v, pieces_f, pieces_uv, pieces_attr, group_of_piece = [], [], [], [], []
    any_uv = False
    offset = 0
    for geometry, transform, name in _scene_parts(loaded):
        vertices = np.asarray(geometry.vertices, dtype=np.float64)
        if not np.allclose(transform, np.eye(4)):
            vertices = vertices @ transform[:3, :3].T + transform[:3, 3]
        faces = np.asarray(geometry.faces, dtype=np.int64)
        uv = getattr(geometry.visual, "uv", None)
        if uv is not None and len(uv) == len(vertices):
            any_uv = True
            pieces_uv.append(np.asarray(uv, dtype=np.float64)[faces])
        else:
            pieces_uv.append(None)
        pieces_v.append(vertices)
        pieces_f.append(faces + offset)
        pieces_attr.append({k.lstrip("_"): np.asarray(v) for k, v in geometry.vertex_attributes.items()})
        group_of_piece.append(name)
        offset += len(vertices)
    if not pieces_v:
        raise MeshError(f"{path}: no triangle mesh found in the file; expected a triangle surface")
    vertices = np.concatenate(pieces_v)
    faces = np.concatenate(pieces_f)
    corner_uv = None
    if any_uv:
        corner_uv = np.concatenate(
            [uv if uv is not None else np.zeros((len(f), 3, 2)) for uv, f in zip(pieces_uv, pieces_f)]
        )
    table = {}
    names = set.intersection(*(set(a) for a in pieces_attr)) if pieces_attr else set()
    for name in names:
        if all(pieces_attr[i][name].shape[0] == len(pieces_v[i]) for i in range(len(pieces_v))):
            table[name] = np.concatenate([pieces_attr[i][name] for i in range(len(pieces_v))])
    flat = {}
    for name, values in table.items():
        values = np.asarray(values)
        if values.ndim == 2 and values.shape[1] == 1:
            values = values[:, 0]
        flat[name] = values
    attributes, groups = _gather_indexed({k: v for k, v in flat.items() if np.ndim(v) == 1}, set())
    attributes.update({k: v.astype(np.float64) for k, v in flat.items() if np.ndim(v) == 2})
    if group_source is not None:
        piece_of_vertex = np.repeat(np.arange(len(pieces_v)), [len(v) for v in pieces_v])
        for index, name in enumerate(group_of_piece):
            groups.setdefault(name, np.zeros(len(vertices), bool))
            groups[name] = groups[name] | (piece_of_vertex == index)
    if suffix == ".obj":
        # Without vt or groups trimesh keeps the file's vertices: copies there are the file's own
        # duplicates, for check_surface to report (or refuse).
        split = "the OBJ loader splits vertices at UV seams and groups" if (any_uv or group_source) else None
    elif suffix == ".stl":
        split = "STL stores a triangle soup"
    else:
        split = "glTF splits vertices at UV seams"
    return _Loaded(vertices, faces, corner_uv, attributes, groups, split=split)


def _reason(exc: Exception) -> str:
    """The parser's complaint, without anything it quotes from the file.

    Messages such as numpy's ``could not convert string to float: 'root:x:0:0'`` carry the
    file's bytes, so only a short, plain-ASCII message without quotes is kept.
    """
    text = str(exc)
    if len(text) <= 120 and text.isascii() and not re.search(r"['\"`]|\\x", text):
        return f"{type(exc).__name__}: {text}" if text else type(exc).__name__
    return type(exc).__name__


def load_mesh(path, *, scale=1.0, repair=True, repair_nonmanifold=False):
    """Read a mesh file into a checked :class:`Surface`.

    Parameters
    ----------
    path : str or Path
        ``.obj``, ``.ply``, ``.stl``, ``.glb`` or ``.gltf``.
    scale : float
        Uniform scale applied to positions after loading.
    repair : bool
        Passed to :func:`check_surface`.
    repair_nonmanifold : bool
        Passed to :func:`check_surface`: drop the faces beyond two on an edge and split bow-tie
        vertices instead of refusing them (after the weld, so the weld cannot undo a split).

    Returns
    -------
    surface : Surface
        Named after the file's stem.
    report : list of str
        Welding and repair lines.
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in LOAD_FORMATS:
        raise MeshError(f"{path}: unsupported mesh format {suffix or '(none)'!r}; expected one of {', '.join(LOAD_FORMATS)}")
    if not path.is_file():
        raise MeshError(f"{path}: mesh file does not exist")
    if not (isinstance(scale, (int, float)) and np.isfinite(scale) and scale > 0):
        raise MeshError(f"{path}: scale must be a number > 0, got {scale!r}")
    report = []
    try:
        loaded = _read_ply(path) if suffix == ".ply" else _read_with_trimesh(path, suffix, report)
    except MeshError:
        raise
    except ModuleNotFoundError as exc:
        if exc.name != "charset_normalizer":
            raise
        # trimesh met text that is not UTF-8 and wanted to guess its encoding.
        raise MeshError(f"{path}: not UTF-8 text where the {suffix[1:].upper()} format needs "
                        f"it; expected {_EXPECTED[suffix]}") from None
    except (ValueError, KeyError, IndexError, TypeError, OSError, AttributeError) as exc:
        raise MeshError(f"{path}: cannot read the {suffix[1:].upper()} file "
                        f"({_reason(exc)}); expected {_EXPECTED[suffix]}") from exc
    if len(loaded.faces) == 0:
        raise MeshError(f"{path}: the file has no faces; expected a triangle surface")
    if loaded.split is not None:
        loaded = _weld_exact(loaded, report)
    surface = Surface(
        loaded.vertices * float(scale),
        loaded.faces,
        loaded.corner_uv,
        None,
        loaded.groups,
        loaded.attributes,
        path.stem,
    )
    surface, check_report = check_surface(surface, repair=repair,
                                          repair_nonmanifold=repair_nonmanifold, source=str(path))
    return surface, report + check_report


# ----------------------------------------------------------------------------- writers

def _attribute_columns(surface, vertex_attributes):
    attributes = dict(surface.vertex_attributes)
    for name, values in (vertex_attributes or {}).items():
        values = np.asarray(values, dtype=np.float64)
        if values.ndim not in (1, 2) or len(values) != surface.n_vertices:
            raise MeshError(
                f"save_mesh: vertex attribute {name!r} must have shape ({surface.n_vertices},) or "
                f"({surface.n_vertices}, k), got {values.shape}"
            )
        attributes[name] = values
    columns = {}
    for name, values in attributes.items():
        if not re.fullmatch(r"[A-Za-z_][A-Za-z0-9_]*", name):
            raise MeshError(f"save_mesh: attribute name {name!r} must be letters, digits and underscores")
        if values.ndim == 1:
            columns[name] = values
        else:
            for k in range(values.shape[1]):
                columns[f"{name}_{k}"] = values[:, k]
    return columns


def _write_ply(path, surface, columns):
    n, m = surface.n_vertices, surface.n_faces
    fields = [("x", "<f8"), ("y", "<f8"), ("z", "<f8")]
    if surface.vertex_uv is not None:
        fields += [("s", "<f4"), ("t", "<f4")]
    fields += [(name, "<f4") for name in columns]
    fields += [(f"group_{name}", "u1") for name in surface.vertex_groups]
    vertex = np.zeros(n, dtype=fields)
    for k, axis in enumerate("xyz"):
        vertex[axis] = surface.vertices[:, k]
    if surface.vertex_uv is not None:
        vertex["s"], vertex["t"] = surface.vertex_uv[:, 0], surface.vertex_uv[:, 1]
    for name, values in columns.items():
        vertex[name] = values
    for name, mask in surface.vertex_groups.items():
        vertex[f"group_{name}"] = mask
    face_fields = [("n", "u1"), ("vertex_indices", "<i4", (3,))]
    if surface.corner_uv is not None:
        face_fields += [("n_uv", "u1"), ("texcoord", "<f4", (6,))]
    face = np.zeros(m, dtype=face_fields)
    face["n"] = 3
    face["vertex_indices"] = surface.faces
    if surface.corner_uv is not None:
        face["n_uv"] = 6
        face["texcoord"] = surface.corner_uv.reshape(m, 6)
    ply_type = {"<f8": "double", "<f4": "float", "u1": "uchar"}
    header = ["ply", "format binary_little_endian 1.0", "comment written by foldgen",
              "comment up_axis Z", "comment units metres", f"element vertex {n}"]
    header += [f"property {ply_type[kind]} {name}" for name, kind in fields]
    header += [f"element face {m}", "property list uchar int vertex_indices"]
    if surface.corner_uv is not None:
        header.append("property list uchar float texcoord")
    header.append("end_header")
    with open(path, "wb") as handle:
        handle.write(("\n".join(header) + "\n").encode("ascii"))
        handle.write(vertex.tobytes())
        handle.write(face.tobytes())


def _write_obj(path, surface):
    lines = [f"# written by foldgen: {surface.n_vertices} vertices, {surface.n_faces} faces"]
    lines += [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in surface.vertices]
    faces = surface.faces + 1
    if surface.corner_uv is not None:
        corners = surface.corner_uv.reshape(-1, 2)
        first, uv_index = unique_rows(corners)
        uv = corners[first]
        uv_index = uv_index.reshape(-1, 3) + 1
        lines += [f"vt {u:.17g} {v:.17g}" for u, v in uv]
        lines += [f"f {a}/{p} {b}/{q} {c}/{r}" for (a, b, c), (p, q, r) in zip(faces.tolist(), uv_index.tolist())]
    else:
        lines += [f"f {a} {b} {c}" for a, b, c in faces.tolist()]
    Path(path).write_text("\n".join(lines) + "\n")


def _write_glb(path, surface, columns):
    trimesh = _trimesh()
    faces = surface.faces
    if surface.corner_uv is not None:
        # glTF has one UV per vertex: one vertex per distinct (vertex, UV) corner.
        corner_key = np.column_stack([faces.reshape(-1, 1).astype(np.float64), surface.corner_uv.reshape(-1, 2)])
        first, inverse = unique_rows(corner_key)
        unique = corner_key[first]
        source = unique[:, 0].astype(np.int64)
        split_faces = inverse.reshape(-1, 3)
        visual = trimesh.visual.TextureVisuals(uv=unique[:, 1:])
    else:
        source = np.arange(surface.n_vertices)
        split_faces = faces
        visual = None
    mesh = trimesh.Trimesh(surface.vertices[source], split_faces, visual=visual, process=False)
    for name, values in columns.items():
        mesh.vertex_attributes[f"_{name}"] = values[source].astype(np.float32)
    for name, mask in surface.vertex_groups.items():
        mesh.vertex_attributes[f"_group_{name}"] = mask[source].astype(np.float32)
    Path(path).write_bytes(trimesh.exchange.gltf.export_glb(trimesh.Scene(mesh), include_normals=False))


def save_mesh(path, surface: Surface, vertex_attributes=None):
    """Write ``surface`` as PLY, OBJ or GLB (by the file suffix).

    Parameters
    ----------
    path : str or Path
    surface : Surface
    vertex_attributes : dict[str, (n,) or (n, k) array] or None
        Extra per-vertex attributes written beside the surface's own (PLY and GLB).
    """
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in SAVE_FORMATS:
        raise MeshError(f"{path}: cannot write format {suffix or '(none)'!r}; expected one of {', '.join(SAVE_FORMATS)}")
    columns = _attribute_columns(surface, vertex_attributes)
    path.parent.mkdir(parents=True, exist_ok=True)
    if suffix == ".ply":
        _write_ply(path, surface, columns)
    elif suffix == ".obj":
        _write_obj(path, surface)
    else:
        _write_glb(path, surface, columns)
