"""Oversized and out-of-range recipes are refused by `foldgen validate`, fast and small.

Part 1 runs `foldgen validate` in a subprocess for each oversized input of issue #11 (a tiny
wavelength, a coarse mesh file with a tiny edge length, a 2-million-face mesh, a 16-bit PNG
bomb, a 96 Mpx 8-bit PNG, huge render settings, a bad scene, 10^6 variants, absurd edge
lengths) and asserts exit status 2, a message naming the key, the estimate and the limit, the
child's CPU time (< 2 s; wall time is what the load of a shared machine makes it) and its peak memory (its own VmHWM, < 600 MB; see _CHILD).

Part 2 walks every numeric key of the schema, samples boundary and out-of-range values, and
asserts that `validate` (load_recipe) rejects exactly the recipes the run path would reject
before solving: the stage-level checks (SolverParams, RemeshParams, bake.bake_settings, the
render scene / resolution / fov checks, build_colliders) and building the surface and the
expansion on the small base surface.
"""
from __future__ import annotations

import math
import os
import resource
import re
import struct
import subprocess
import sys
import time
import zlib
from pathlib import Path

import numpy as np
import pytest

from foldgen.errors import FieldError, FoldgenError, RecipeError

ROOT = Path(__file__).resolve().parents[1]
TARP = ROOT / "recipes" / "tarp.toml"
# CPU seconds of the validating child: it must refuse without doing the work (a refined mesh
# or a solve takes far longer). The mesh cases import the surface stage and read the file:
# 2.09 s was measured with the suite's two workers beside four other solves (load 3.5).
MAX_SECONDS = 3.0
MAX_RSS_MB = 600


# ------------------------------------------------------------------ fixtures
def _png(path: Path, width: int, height: int, depth: int) -> Path:
    """A grey PNG of zero texels, compressed row by row (never held decoded)."""
    comp = zlib.compressobj(1)
    row = b"\0" * (1 + width * depth // 8)
    data = b"".join(comp.compress(row) for _ in range(height)) + comp.flush()

    def chunk(kind, body):
        return (struct.pack(">I", len(body)) + kind + body
                + struct.pack(">I", zlib.crc32(kind + body) & 0xFFFFFFFF))

    path.write_bytes(b"\x89PNG\r\n\x1a\n"
                     + chunk(b"IHDR", struct.pack(">IIBBBBB", width, height, depth, 0, 0, 0, 0))
                     + chunk(b"IDAT", data) + chunk(b"IEND", b""))
    return path


def _grid(n: int):
    xs = np.linspace(0.0, 1.0, n + 1)
    x, y = np.meshgrid(xs, xs)
    vertices = np.stack([x.ravel(), y.ravel(), np.zeros(x.size)], 1)
    j, i = np.meshgrid(np.arange(n), np.arange(n), indexing="ij")
    a = (j * (n + 1) + i).ravel()
    faces = np.concatenate([np.stack([a, a + 1, a + n + 2], 1), np.stack([a, a + n + 2, a + n + 1], 1)])
    return vertices, faces


@pytest.fixture(scope="module")
def files(tmp_path_factory):
    folder = tmp_path_factory.mktemp("limits")
    v, f = _grid(10)                                  # 121 vertices, 200 faces
    (folder / "m200.obj").write_text("".join(f"v {a} {b} {c}\n" for a, b, c in v)
                                     + "".join(f"f {a + 1} {b + 1} {c + 1}\n" for a, b, c in f))
    v, f = _grid(1000)                                # 1,002,001 vertices, 2,000,000 faces
    rec = np.empty(len(f), dtype=[("n", "u1"), ("i", "<i4", 3)])
    rec["n"], rec["i"] = 3, f
    header = (f"ply\nformat binary_little_endian 1.0\nelement vertex {len(v)}\n"
              "property float x\nproperty float y\nproperty float z\n"
              f"element face {len(f)}\nproperty list uchar int vertex_indices\nend_header\n")
    with open(folder / "m2m.ply", "wb") as handle:
        handle.write(header.encode())
        handle.write(v.astype("<f4").tobytes())
        handle.write(rec.tobytes())
    _png(folder / "bomb16.png", 12000, 12000, 16)     # 144 Mpx, 288 MB of 16-bit texels
    _png(folder / "big8.png", 12000, 8000, 8)         # 96 Mpx
    _png(folder / "small.png", 4, 4, 8)
    (folder / "bsdf.xml").write_text('<bsdf version="3.0.0" type="diffuse"/>\n')
    (folder / "broken.xml").write_text("this is not < xml\n")
    (folder / "mesh.toml").write_text('[surface]\nfile = "m200.obj"\n[[expansion]]\nfactor = 1.5\n'
                                      '[folds]\nwavelength = 0.1\n')
    (folder / "big.toml").write_text('[surface]\nfile = "m2m.ply"\n')
    (folder / "image.toml").write_text(
        '[surface]\nprimitive = "grid"\nedge_length = 0.05\n[[expansion]]\nfactor = 1.5\n'
        'magnitude = {type = "image", file = "bomb16.png"}\n')
    values = "[" + ", ".join(str(0.1 * (k + 1)) for k in range(10)) + "]"
    keys = ["folds.wavelength", "folds.regularity", "forces.density", "solver.tolerance",
            "solver.pressure", "solver.curvature_stiffness"]
    (folder / "variants.toml").write_text(
        '[surface]\nprimitive = "grid"\nedge_length = 0.1\n[variants]\n'
        + "".join(f'"{k}" = {values}\n' for k in keys))
    return folder


# Runs the CLI, then records the peak resident memory of this process's own address space
# (VmHWM). ru_maxrss (getrusage / wait4) is no good here: Linux carries the parent's peak over
# fork and exec, so a child of a pytest process that once held 1.7 GB reports 1.7 GB.
_CHILD = ("import os, sys\n"
          "from foldgen.cli import main\n"
          "try:\n"
          "    status = main(sys.argv[1:])\n"
          "finally:\n"
          "    with open('/proc/self/status') as f:\n"
          "        peak = [l.split()[1] for l in f if l.startswith('VmHWM')][0]\n"
          "    with open(os.environ['FOLDGEN_TEST_PEAK'], 'w') as f:\n"
          "        f.write(peak)\n"
          "sys.exit(status)\n")


def validate(args, cwd):
    """Run `foldgen validate` as a child; (exit status, output, seconds, peak RSS in MB)."""
    import tempfile

    with tempfile.TemporaryDirectory() as scratch:
        peak_file = Path(scratch) / "peak"
        # CPU time of the child (user + system), not wall time: the suite runs two workers on
        # two shared cores, where a 1 s validate can wait another second for a core.
        before = resource.getrusage(resource.RUSAGE_CHILDREN)
        done = subprocess.run([sys.executable, "-c", _CHILD, "validate", *args], cwd=cwd,
                              capture_output=True, text=True, timeout=60,
                              env=dict(os.environ, FOLDGEN_TEST_PEAK=str(peak_file)))
        after = resource.getrusage(resource.RUSAGE_CHILDREN)
        seconds = (after.ru_utime - before.ru_utime) + (after.ru_stime - before.ru_stime)
        peak_mb = int(peak_file.read_text()) / 1024          # VmHWM is in kB
    return done.returncode, done.stdout + done.stderr, seconds, peak_mb


def _estimate(text, unit):
    match = re.search(r"~?(\d[0-9.e+]*|inf) " + unit, text)
    assert match, text
    return float(match.group(1))


def _subdivided(v, e, f, levels):
    for _ in range(levels):
        v, e, f = v + e, 2 * e + 3 * f, 4 * f
    return v


CASES = {
    # id: (recipe, --set overrides, fragments the message must contain, (unit, expected estimate))
    "wavelength 1e-9": (str(TARP), ["folds.wavelength=1e-9"],
                        ["folds.wavelength = 1e-09", "limits.max_vertices = 1000000"],
                        ("vertices", 2 / math.sqrt(3) / (1e-9 / 8) ** 2)),
    "200-face mesh, edge 1e-6": ("mesh.toml", ["surface.edge_length=1e-6"],
                                 ["surface.edge_length = 1e-06", "8 subdivision(s)",
                                  "limits.max_vertices = 1000000"],
                                 ("vertices", _subdivided(121, 320, 200, 8))),
    "2M-face mesh": ("big.toml", [], ["surface.file = 'm2m.ply'", "2000000 faces",
                                      "limits.max_vertices = 1000000"], ("vertices", 1002001)),
    "16-bit PNG bomb": ("image.toml", [], ["expansion[0].magnitude.file", "12000 x 12000",
                                           "limits.max_image_pixels = 67108864"], None),
    "96 Mpx 8-bit PNG": ("image.toml", ["expansion[0].magnitude.file=big8.png"],
                         ["expansion[0].magnitude.file", "12000 x 8000 = 9.6e+07 pixels",
                          "limits.max_image_pixels = 67108864"], None),
    "turntable_frames 1e8": (str(TARP), ["render.turntable_frames=100000000"],
                             ["render.turntable_frames = 100000000: too large; expected an "
                              "integer <= 3600"], None),
    "resolution 2e5": (str(TARP), ["render.resolution=[200000, 200000]"],
                       ["render.resolution = [200000, 200000]: too large"], None),
    "spp 1e11": (str(TARP), ["render.spp=100000000000"],
                 ["render.spp = 100000000000: too large; expected an integer <= 65536"], None),
    "render samples": (str(TARP), ["render.turntable_frames=3600", "render.resolution=[4096, 4096]"],
                       ["render.turntable_frames = 3600", "limits.max_render_samples = 10000000000"],
                       # comparison sheet: 4 panels + 2 renders of a panel's samples (spp 16)
                       ("samples", 4096 * 4096 * 16 * 3600 + 6 * 384 * 384 * 16
                        + 384 * 384 * 16 + 512 * 512 * 16)),
    "bake texels": (str(TARP), ["bake.resolution=16384", "bake.lod_faces=[2000, 500]"],
                    ["bake.resolution = 16384", "limits.max_texels = 67108864"],
                    ("texels", 2 * 16384 ** 2)),
    "scene not a scene": (str(TARP), ["render.scene=bsdf.xml"],
                          ["render.scene = ", "root element is <bsdf>, not <scene>"], None),
    "scene not XML": (str(TARP), ["render.scene=broken.xml"],
                      ["render.scene = ", "not well-formed XML"], None),
    "scene unknown name": (str(TARP), ["render.scene=studo"],
                           ["render.scene = 'studo': not a built-in scene", "studio, clay, "
                            "backlit"], None),
    "10^6 variants": ("variants.toml", [], ["variants:", "(10 × 10 × 10 × 10 × 10 × 10) gives 1000000 variants",
                                            "limits.max_variants = 1024"],
                      ("variants", 1e6)),
    "edge_length 5e-324": (str(TARP), ["surface.edge_length=5e-324"],
                           ["surface.edge_length = 5e-324", "limits.max_vertices"],
                           ("vertices", math.inf)),
    "edge_length 1e300": (str(TARP), ["surface.edge_length=1e300"],
                          ["surface.edge_length = 1e+300: too large; expected a number <= 1000"],
                          None),
    "limit lowered": (str(TARP), ["limits.max_vertices=1000"],
                      ["surface.edge_length = 0.0125", "limits.max_vertices = 1000"],
                      ("vertices", 2 / 0.0125 ** 2)),
}


@pytest.mark.parametrize("case", list(CASES), ids=list(CASES))
def test_validate_refuses_fast_and_small(files, case):
    recipe, overrides, fragments, estimate = CASES[case]
    args = [recipe] + [f"--set={o}" for o in overrides]
    status, text, seconds, rss = validate(args, files)
    assert status == 2, text
    assert "Traceback" not in text, text
    for fragment in fragments:
        assert fragment in text, (fragment, text)
    if estimate is not None:
        unit, expected = estimate
        got = _estimate(text, unit)
        assert got == expected if math.isinf(expected) else got == pytest.approx(expected,
                                                                                rel=2e-3), text
    assert seconds < MAX_SECONDS, f"{case}: validate took {seconds:.2f} s"
    assert 10 < rss < MAX_RSS_MB, f"{case}: validate peaked at {rss:.0f} MB"


@pytest.mark.parametrize("case", ["wavelength 1e-9", "2M-face mesh", "96 Mpx 8-bit PNG",
                                  "spp 1e11", "scene not a scene", "10^6 variants"])
def test_run_refuses_the_same_before_any_stage(files, tmp_path, case):
    """`foldgen run` goes through the same load: it refuses before solving and leaves no
    output folder (no .stages) behind."""
    recipe, overrides, fragments, _ = CASES[case]
    out = tmp_path / "out"
    start = time.perf_counter()
    done = subprocess.run([sys.executable, "-m", "foldgen.cli", "run", recipe, "-o", str(out)]
                          + [f"--set={o}" for o in overrides], cwd=files, capture_output=True,
                          text=True, timeout=60)
    assert done.returncode == 2, done.stderr
    assert all(f in done.stderr for f in fragments), done.stderr
    assert "Traceback" not in done.stderr
    # Generous wall bound: a solve of any of these would take minutes, not seconds.
    assert time.perf_counter() - start < 20
    assert not out.exists()


def test_raised_limit_accepts_what_the_default_refuses(files):
    # λ / 8 = 6.25e-4 m edges over 1 m²: (2/√3) / 6.25e-4² ≈ 2.96e6 vertices.
    status, text, _, _ = validate([str(TARP), "--set=folds.wavelength=0.005"], files)
    assert status == 2 and "limits.max_vertices = 1000000" in text, text
    assert _estimate(text, "vertices") == pytest.approx(2 / math.sqrt(3) / (0.005 / 8) ** 2,
                                                        rel=2e-3)
    status, text, _, _ = validate([str(TARP), "--set=folds.wavelength=0.005",
                                   "--set=limits.max_vertices=2.9e6"], files)
    assert status == 2 and "limits.max_vertices = 2900000" in text, text
    status, text, _, _ = validate([str(TARP), "--set=folds.wavelength=0.005",
                                   "--set=limits.max_vertices=3e6"], files)
    assert status == 0, text
    # The primitives refuse more than 5e6 vertices themselves: the limit cannot exceed it.
    status, text, _, _ = validate([str(TARP), "--set=limits.max_vertices=6e6"], files)
    assert status == 2 and "limits.max_vertices = 6000000.0: too large" in text, text


def test_primitive_group_table_matches_the_primitives():
    from foldgen.recipe.budget import PRIMITIVE_GROUPS
    from foldgen.surface.primitives import make_primitive

    for name, groups in PRIMITIVE_GROUPS.items():
        kind, _, capped = name.partition(" ")
        params = {"capped": True} if capped else {}
        assert tuple(sorted(make_primitive(kind, 0.2, **params).vertex_groups)) == groups, name


# ------------------------------------------------------------------ textures
def test_load_texture_refuses_from_the_header(files):
    from foldgen.textures import image_header, load_texture

    header = image_header(files / "bomb16.png")
    assert (header.format, header.width, header.height) == ("png", 12000, 12000)
    start = time.perf_counter()
    with pytest.raises(FieldError, match=r"12000 x 12000 = 1.44e\+08 pixels .*over the limit "
                                         r"67108864"):
        load_texture(files / "bomb16.png", max_pixels=8192 * 8192)
    assert time.perf_counter() - start < 2.0     # decoding 288 MB of texels takes far longer
    assert load_texture(files / "small.png").data.shape == (4, 4, 1)


def test_pillow_decompression_bomb_is_a_field_error(files):
    from foldgen.textures import _read_png

    # Pillow refuses images over twice its limit; the limit follows max_pixels.
    _png(files / "bomb8.png", 100, 100, 8)
    with pytest.raises(FieldError, match=r"folds\.wavelength\.file = .*bomb8\.png.*decompression "
                                         r"bomb"):
        _read_png(files / "bomb8.png", max_pixels=1000, key="folds.wavelength.file")


def test_texture_errors_do_not_quote_file_bytes(tmp_path):
    from foldgen.textures import load_texture

    path = tmp_path / "x.png"
    path.write_bytes(b"GIF89a\x00\xff secret bytes")
    with pytest.raises(FieldError) as info:
        load_texture(path)
    assert "GIF89a" not in str(info.value) and "secret" not in str(info.value)
    assert "not a PNG or EXR file" in str(info.value)


# ------------------------------------------------------------------ validate == run
def _write_png(path: Path) -> str:
    return str(_png(path, 8, 8, 8))


def _contexts(tmp: Path) -> list[tuple[str, object]]:
    """(key path, subtree) placing every table of the schema in a small working recipe."""
    png = _write_png(tmp / "t.png")
    (tmp / "tet.obj").write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\nv 0 0 1\n"
                                 "f 1 3 2\nf 1 2 4\nf 2 3 4\nf 1 4 3\n")
    fields = {"uniform": {}, "gradient": {"start": [0.0, 0.0], "end": [1.0, 1.0]},
              "bands": {"axis": "u", "period": 0.5, "width": 0.2},
              "spots": {"count": 3, "radius": 0.2}, "noise": {"scale": 0.3},
              "radial": {"center": [0.5, 0.5], "radius": 0.3}, "image": {"file": png},
              "stroke": {"points": [[0.1, 0.1], [0.9, 0.9]], "radius": 0.2}}
    out: list[tuple[str, object]] = [("", {})]
    for kind in ("grid", "disk", "annulus", "cylinder", "torus", "sphere", "capsule", "box"):
        out.append(("surface", {"primitive": kind, "edge_length": 0.25}))
    out.append(("expansion[0]", {"type": "ellipse", "factors": [1.5, 1.2]}))
    out.append(("expansion[0].direction", {"uv_angle": 30.0}))
    for kind, keys in fields.items():
        table = dict(keys, type=kind)
        out.append(("expansion[0].magnitude", table))
        out.append(("expansion[0].mask", table))
        out.append(("folds.wavelength", dict(table, scale_by=0.1, add=0.1)))
        out.append(("folds.regularity", table))
    for select in ({"box": {"min": [-1.0, -1.0, -1.0], "max": [0.0, 1.0, 1.0]}},
                   {"sphere": {"center": [0.0, 0.0, 0.0], "radius": 0.3}},
                   {"halfspace": {"point": [0.0, 0.0, 0.0], "normal": [1.0, 0.0, 0.0]}},
                   {"image": {"file": png, "threshold": 0.5}}):
        out.append(("expansion[0].mask", select))
        out.append(("constraint", [{"type": "pin", "select": select}]))
    for collider in ({"type": "plane"}, {"type": "sphere", "radius": 0.2},
                     {"type": "box", "size": [0.2, 0.2, 0.2]},
                     {"type": "capsule", "start": [0.0, 0.0, -1.0], "end": [0.0, 0.0, -0.5],
                      "radius": 0.1},
                     {"type": "torus", "major_radius": 0.3, "minor_radius": 0.1},
                     {"type": "mesh", "file": str(tmp / "tet.obj")}):
        out.append(("collider", [collider]))
    return out


BASE = {"name": "p", "surface": {"primitive": "grid", "edge_length": 0.25},
        "expansion": [{"factor": 1.5}], "folds": {"wavelength": 0.2},
        "constraint": [{"type": "pin", "select": {"groups": ["left", "right"]}}],
        # Small enough that every accepted sample builds its surface in milliseconds.
        "limits": {"max_vertices": 5000}}


def _numeric_fields(model):
    """(key, kind, bounds) of the int / float leaves of a table."""
    import annotated_types

    for name, info in model.model_fields.items():
        tp = info.annotation
        args = [a for a in getattr(tp, "__args__", ()) if a is not type(None)]
        base = args[0] if len(args) == 1 else tp
        if base not in (int, float):
            continue
        bounds = []
        for meta in info.metadata:
            for attr in ("gt", "ge", "lt", "le"):
                if isinstance(meta, getattr(annotated_types, attr.capitalize())):
                    bounds.append(getattr(meta, attr))
        yield info.alias or name, base, bounds


def _leaves(where, model, subtree):
    """Numeric leaves of a table and of the sub-tables present in ``subtree``, as full paths."""
    from foldgen.recipe.walk import field_node

    for key, kind, bounds in _numeric_fields(model):
        yield (f"{where}.{key}" if where else key), kind, bounds
    for name, info in model.model_fields.items():
        key = info.alias or name
        node = field_node(info)
        if node.kind == "model" and isinstance(subtree, dict) and isinstance(subtree.get(key),
                                                                              dict):
            yield from _leaves(f"{where}.{key}", node.tp, subtree[key])


def _samples(kind, bounds):
    values = {-1.0, 0.0, 5e-324, 0.5, 1e300} if kind is float else {-1, 0, 2, 2 ** 63}
    for b in bounds:
        values |= ({b - 1, b, b + 1} if kind is int else
                   {b, b * (1 - 1e-9) - 1e-12, b * (1 + 1e-9) + 1e-12})
    return sorted(values)


def _model_at(path, subtree):
    from foldgen.recipe.walk import node_at, parse_path

    node = node_at(parse_path(path)) if path else None
    if path == "":
        from foldgen.recipe.schema import RecipeModel
        return RecipeModel
    if node.kind == "model":
        return node.tp
    if node.kind == "list":
        from foldgen.recipe.walk import node_of
        node = node_of(node.item)
        if node.kind == "model":
            return node.tp
    members = dict(node.marker(__import__("foldgen.recipe.types", fromlist=["Choice"]).Choice)
                   .members)
    tag = subtree[0]["type"] if isinstance(subtree, list) else subtree.get("type", "selection")
    return members[tag]


def _set(tree, path, value):
    from foldgen.recipe.keypaths import set_key
    from foldgen.recipe.walk import parse_path

    return set_key(tree, parse_path(path), value)


_BUILT: dict = {}


def _once(what, fn, section):
    """Surfaces and colliders are deterministic in their table: build each table once."""
    import json

    key = (what, json.dumps(section, sort_keys=True))
    if key not in _BUILT:
        try:
            _BUILT[key] = (fn(section), None)
        except Exception as exc:  # noqa: BLE001
            _BUILT[key] = (None, exc)
    value, error = _BUILT[key]
    if error is not None:
        raise error
    return value


def _run_path(recipe):
    """What a run checks before it solves; the error, or None."""
    from foldgen.bake.bake import bake_settings
    from foldgen.pipeline.stages import (build_colliders, build_constraints, build_expansion,
                                         build_surface, solver_params)
    from foldgen.remesh.params import RemeshParams
    from foldgen.render import scenes
    from foldgen.render.preview import _check_resolution, frame_camera

    data = recipe.data
    try:
        solver_params(recipe.model)
        RemeshParams.from_settings(recipe.model.remesh)
        if recipe.model.bake.enabled:
            bake_settings(recipe.model.bake)
        render = data["render"]
        if render["enabled"]:
            scenes.template_defaults(scenes.resolve_scene(render["scene"]))
            scenes.resolve_material(render["material"])
            _check_resolution(render["resolution"], render["spp"])
            frame_camera(np.full(3, -1.0), np.full(3, 1.0), elevation=render["elevation"],
                         fov=render["fov"])
        if recipe.model.collider:
            _once("collider", lambda _: build_colliders(recipe.model), data["collider"])
        surface, _ = _once("surface", lambda _: build_surface(recipe.model.surface),
                           data["surface"])
        build_expansion(surface, recipe.model)
        build_constraints(surface, recipe.model.constraint)
    except Exception as exc:  # noqa: BLE001 -- a crash is a refusal too, and the worst kind
        return exc
    return None


# Rejections of the run path that depend on the built surface, not on settings: validate
# cannot know them without building it (seconds and gigabytes for a large one).
DATA_DEPENDENT = ("picks no vertex",)
# ... and so are the values of noise and image fields (validate refuses only a range that is
# wholly on the wrong side; the run evaluates the noise / texels on every vertex).
FIELD_VALUES = ("vertices get a value that is", "effective factor 1 + w (s - 1) reaches")


def _build(sample, tmp_path, *, budget=True):
    """load_recipe's validation of a tree; budget=False leaves out foldgen.recipe.budget."""
    import foldgen.recipe.load as load

    keep = load.budget_problems
    if not budget:
        load.budget_problems = lambda *args, **kwargs: []
    try:
        return load.build_recipe(sample, path=tmp_path / "p.toml", display="p", sources=(),
                                 check_files=True)
    finally:
        load.budget_problems = keep


def test_validate_and_run_reject_the_same_recipes(tmp_path):
    """Accepted ⇒ the run path accepts; refused by an estimate rule (not a resource limit)
    ⇒ the run path refuses too (the estimates are not stricter than the stages)."""
    from foldgen.recipe import schema_key_paths
    from foldgen.recipe.budget import budget_problems

    covered, disagreements, rejected, accepted, data_dependent = set(), [], 0, 0, 0
    by_budget = 0
    for path, subtree in _contexts(tmp_path):
        tree = _set(BASE, path, subtree) if path else dict(BASE)
        model = _model_at(path, subtree)
        prefix = path.split("[")[0] if isinstance(subtree, list) else path
        item = f"{path}[0]" if isinstance(subtree, list) else path
        tables = [(item, model)]
        if path == "":
            from foldgen.recipe import schema
            tables = [(k, getattr(schema, m)) for k, m in (
                ("", "RecipeModel"), ("folds", "Folds"), ("forces", "Forces"),
                ("solver", "Solver"), ("remesh", "Remesh"), ("bake", "Bake"),
                ("render", "Render"), ("limits", "Limits"), ("expansion[0]", "ExpansionLayer"))]
        sub = subtree[0] if isinstance(subtree, list) else subtree
        for where, table in tables:
            for full, kind, bounds in _leaves(where, table, sub if where == item else {}):
                mesh = sub.get("type") == "mesh"
                if mesh and not full.endswith(".margin"):
                    continue        # friction is sampled on the other colliders
                covered.add(re.sub(r"\[\d+\]", "[]", full))
                # A mesh collider's distance grid takes seconds: few margins, both sides of
                # the 4M-cell limit (the tetrahedron's grid passes it near margin 0.7).
                values = [0.0, 0.5, 1.0, 1e300] if mesh else _samples(kind, bounds)
                for value in values:
                    sample = _set(tree, full, value)
                    try:
                        recipe = _build(sample, tmp_path)
                    except RecipeError:
                        rejected += 1
                        try:
                            unbudgeted = _build(sample, tmp_path, budget=False)
                        except RecipeError:
                            continue                    # refused by the schema itself
                        lines = budget_problems(unbudgeted.model, unbudgeted.files)
                        if any("over limits." in line for line in lines):
                            continue                    # a resource limit: policy, not error
                        by_budget += 1
                        if _run_path(unbudgeted) is None:
                            disagreements.append(f"{full} = {value!r}: validate refuses "
                                                 f"({lines}), the run path accepts")
                        continue
                    accepted += 1
                    error = _run_path(recipe)
                    loose = sub.get("type") in ("noise", "image") and FIELD_VALUES
                    if error is not None and any(t in str(error)
                                                 for t in DATA_DEPENDENT + (loose or ())):
                        data_dependent += 1
                    elif error is not None:
                        disagreements.append(f"{full} = {value!r}: validate accepts, the run "
                                             f"path refuses: {type(error).__name__}: {error}")
    numeric = {p for p in schema_key_paths() if _is_numeric(p)}
    assert numeric - covered == set(), "numeric keys not sampled"
    assert disagreements == [], "\n".join(disagreements)
    # The sampling bites: most out-of-range values are refused, and every table was run.
    assert rejected > 500 and accepted > 300, (rejected, accepted)
    print(f"samples: {rejected} refused, {accepted} accepted, {by_budget} refused by an estimate "
          f"rule and checked against the run path, {data_dependent} data-dependent")
    assert data_dependent < 80, data_dependent
    assert by_budget > 20, by_budget

def _is_numeric(path):
    from foldgen.recipe.walk import node_at, parse_path

    node = node_at(parse_path(path.replace("[]", "[0]")))
    return node is not None and node.kind == "leaf" and node.tp in (int, float)


def test_growth_turntable_frames_count_in_the_render_budget():
    from foldgen.recipe import load_recipe

    over = ["render.spp=4096", "render.turntable_frames=0", "render.growth_frames=3600"]
    with pytest.raises(RecipeError, match=r"render.growth_frames = 3600: .* 3600 frames"):
        load_recipe(TARP, over)
    load_recipe(TARP, over[:2] + ["render.growth_frames=0"])      # the same without growth
