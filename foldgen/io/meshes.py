"""Reading mesh files into raw arrays: OBJ, PLY, STL, GLB/GLTF (trimesh's parsers).

:func:`read_mesh` returns a :class:`RawMesh`: the file's vertices, faces, corner UVs, vertex
attributes and groups as the parser gives them, *before* welding and checks (those are the
surface's: :func:`foldgen.surface.io.load_mesh`). trimesh is the dependency for mesh file
parsing; the text decoding and the messages about malformed files are ours.

* **UVs.** OBJ ``vt``; PLY face ``texcoord`` or per-vertex ``s t`` / ``u v`` /
  ``texture_u texture_v``; glTF ``TEXCOORD_0`` (trimesh flips it to v up).
* **Attributes and groups** (:func:`gather_columns`): PLY vertex properties other than
  position, normal, colour and UV, and glTF custom attributes (``_name``, without the
  underscore), become attributes; ``name_0 .. name_{k-1}`` are stacked into one (n, k)
  attribute; ``group_<name>`` (non-zero = in) and integer 0/1 properties become groups. OBJ
  ``g`` groups (or, without any ``g``, several ``o`` objects) become groups named as in the file.
* **Splits.** trimesh splits a vertex wherever its corners carry different UVs (OBJ, glTF) and
  STL is a triangle soup: :attr:`RawMesh.split` then says why its vertices are copies to weld.
  PLY is read unsplit.
"""
from __future__ import annotations

import io
import json
import re
from collections.abc import Collection
from pathlib import Path

import numpy as np
import numpy.typing as npt

from foldgen.errors import MeshError
from foldgen.io.messages import parser_reason
from foldgen.io.ply import PLY_RESERVED, read_ply

__all__ = ["LOAD_FORMATS", "RawMesh", "check_mesh_path", "gather_columns", "read_mesh"]

LOAD_FORMATS = (".obj", ".ply", ".stl", ".glb", ".gltf")

# What each format should look like, for the messages about files that are not that.
EXPECTED = {
    ".obj": "a Wavefront OBJ text file ('v' and 'f' lines)",
    ".ply": "a PLY file (ASCII 'ply' header, ASCII or binary data)",
    ".stl": "a binary STL (84-byte header, 50 bytes per triangle) or an ASCII STL "
            "('solid' ... 'endsolid')",
    ".glb": "a binary glTF file (starting with the 'glTF' magic)",
    ".gltf": "a glTF JSON file (UTF-8)",
}
# Control characters that do not occur in text (tab, newlines, form feed are fine).
_BINARY = re.compile(r"[\x00-\x08\x0e-\x1f\x7f]")


class RawMesh:
    """What a format reader hands on: arrays before welding and checks.

    Attributes
    ----------
    vertices : (n, 3) float64
    faces : (m, 3) int64
    corner_uv : (m, 3, 2) float64 or None
    attributes : dict of str -> (n,) or (n, k) float64
    groups : dict of str -> (n,) bool
    split : str or None
        Why the reader's vertices are copies to weld (UV seams, a triangle soup), or None.
    """

    def __init__(self, vertices: npt.ArrayLike, faces: npt.ArrayLike,
                 corner_uv: np.ndarray | None = None,
                 attributes: dict[str, np.ndarray] | None = None,
                 groups: dict[str, np.ndarray] | None = None, split: str | None = None) -> None:
        self.vertices = np.asarray(vertices, dtype=np.float64)
        self.faces = np.asarray(faces, dtype=np.int64).reshape(-1, 3)
        self.corner_uv = corner_uv
        self.attributes = attributes or {}
        self.groups = groups or {}
        self.split = split


def gather_columns(table: dict[str, np.ndarray], reserved: Collection[str] = frozenset()
                   ) -> tuple[dict[str, np.ndarray], dict[str, np.ndarray]]:
    """Split per-vertex columns into float attributes, 0/1 groups and ``name_0..k`` stacks.

    Parameters
    ----------
    table : dict of str -> (n,) array
    reserved : set of str
        Column names that are neither (positions, normals, colours, UVs).

    Returns
    -------
    attributes : dict of str -> (n,) or (n, k) float64
    groups : dict of str -> (n,) bool
    """
    attributes, groups = {}, {}
    names = [name for name in table if name not in reserved]
    stacked: dict[str, dict[int, str]] = {}
    for name in names:
        match = re.fullmatch(r"(.+)_(\d+)", name)
        if match and not name.startswith("group_"):
            stacked.setdefault(match.group(1), {})[int(match.group(2))] = name
    consumed: set[str] = set()
    for base, parts in stacked.items():
        if sorted(parts) == list(range(len(parts))) and len(parts) > 1 and base not in table:
            attributes[base] = np.column_stack([np.asarray(table[parts[k]], np.float64)
                                                for k in range(len(parts))])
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
                        f"{EXPECTED[Path(path).suffix.lower()]}")
    if encoding != "utf-8-sig":
        report.append(f"{path}: not UTF-8 text; read as {encoding} (names and comments only)")
    return text


def _stl_source(path, data: bytes, report: list):
    """A file object trimesh's STL reader can take: binary as is, ASCII decoded here."""
    if len(data) >= 84:
        n_triangles = int.from_bytes(data[80:84], "little")
        if 84 + 50 * n_triangles == len(data):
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
                            f"expected {EXPECTED['.glb']}")
        return
    try:
        json.loads(data.decode("utf-8-sig"))
    except UnicodeDecodeError as exc:
        raise MeshError(f"{path}: not UTF-8 text (byte {exc.start}); expected "
                        f"{EXPECTED['.gltf']}") from None
    except ValueError as exc:
        raise MeshError(f"{path}: not valid JSON (line {getattr(exc, 'lineno', '?')}, column "
                        f"{getattr(exc, 'colno', '?')}); expected {EXPECTED['.gltf']}") from None


def _scene_parts(scene_or_mesh):
    """(geometry, transform, name) per triangle mesh of a trimesh scene (or the mesh itself)."""
    import trimesh

    if isinstance(scene_or_mesh, trimesh.Trimesh):
        yield scene_or_mesh, np.eye(4), scene_or_mesh.metadata.get("name", "mesh")
        return
    for node in scene_or_mesh.graph.nodes_geometry:
        transform, geometry_name = scene_or_mesh.graph[node]
        geometry = scene_or_mesh.geometry[geometry_name]
        if isinstance(geometry, trimesh.Trimesh):
            yield geometry, transform, geometry_name


def _read_with_trimesh(path, suffix, report):
    import trimesh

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
    attributes, groups = gather_columns({k: v for k, v in flat.items() if np.ndim(v) == 1})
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
    return RawMesh(vertices, faces, corner_uv, attributes, groups, split=split)


def check_mesh_path(path: str | Path) -> str:
    """The lower-case suffix of a readable mesh file; MeshError for another format or no file."""
    path = Path(path)
    suffix = path.suffix.lower()
    if suffix not in LOAD_FORMATS:
        raise MeshError(f"{path}: unsupported mesh format {suffix or '(none)'!r}; expected one of "
                        f"{', '.join(LOAD_FORMATS)}")
    if not path.is_file():
        raise MeshError(f"{path}: mesh file does not exist")
    return suffix


def read_mesh(path: str | Path, report: list[str] | None = None) -> RawMesh:
    """Read a mesh file's arrays (no welding, no checks).

    Parameters
    ----------
    path : str or Path
        ``.obj``, ``.ply``, ``.stl``, ``.glb`` or ``.gltf``.
    report : list of str, optional
        Receives a line for text that was not UTF-8.

    Returns
    -------
    RawMesh
        At least one face.

    Raises
    ------
    MeshError
        Another format, a missing file, a file the parser cannot read (the message names the
        file and what the format should look like, never quoting the file), or no faces.
    """
    path = Path(path)
    suffix = check_mesh_path(path)
    report = [] if report is None else report
    try:
        if suffix == ".ply":
            vertices, faces, corner_uv, table = read_ply(path)
            attributes, groups = gather_columns(table, PLY_RESERVED)
            raw = RawMesh(vertices, faces, corner_uv, attributes, groups)
        else:
            raw = _read_with_trimesh(path, suffix, report)
    except MeshError:
        raise
    except ModuleNotFoundError as exc:
        if exc.name != "charset_normalizer":
            raise
        # trimesh met text that is not UTF-8 and wanted to guess its encoding.
        raise MeshError(f"{path}: not UTF-8 text where the {suffix[1:].upper()} format needs "
                        f"it; expected {EXPECTED[suffix]}") from None
    except (ValueError, KeyError, IndexError, TypeError, OSError, AttributeError) as exc:
        raise MeshError(f"{path}: cannot read the {suffix[1:].upper()} file "
                        f"({parser_reason(exc)}); expected {EXPECTED[suffix]}") from exc
    if len(raw.faces) == 0:
        raise MeshError(f"{path}: the file has no faces; expected a triangle surface")
    return raw
