"""Blender 4.5 cloth on the tarp of benchmarks/solve.py: the peer row of the solve benchmark.

    .venv-interop/bin/python benchmarks/blender_cloth.py --cells 224 [--frames 10] [--json]

The same sheet as ``benchmarks/solve.tarp``: foldgen's ``grid`` (1 m × 1 m, ``cells`` cells
per side, checkerboard triangles, the same vertices and faces), the left and right edges pinned
(Blender's pin group at weight 1) and the rest lengths of the ×1.5 growth along x, the same rest
edge lengths as the benchmark's ``rest``. Blender takes its spring rest lengths from the mesh
it first sees (its "rest shape key" setting had no effect in bpy 4.5.18: bit-identical frames
with and without it), so the mesh is the grown sheet (x × 1.5) and a shape key, animated from 0
at frame 1 to 1 at the end of the warm-up, moves it to the flat 1 m sheet: the pinned edges,
which follow the animated mesh, end where foldgen's are, and the cloth keeps the grown lengths.
Everything else is the cloth modifier's defaults (quality 5 steps per frame, 0.3 kg per vertex,
gravity on, which also breaks the flat sheet's symmetry as foldgen's seeded start does, so the
sheet hangs between its pins rather than folding in place; self-collision off, as foldgen's row
with self-contact off, unless ``--self-collision``).

Blender has no equilibrium solve: it integrates in time. So it is timed per frame: frame 1 is
the rest state, ``--warmup`` frames are stepped untimed (the first evaluation builds the
springs and the solver's matrices), then ``--frames`` frames one by one with
``scene.frame_set`` (wall seconds, and CPU seconds of all Blender's threads together). After
each frame the evaluated positions are read back (outside the timer) to say whether the sheet
has settled: the largest vertex displacement over the last frame against ``--settle-tol``
(metres per frame). The area gain (foldgen's equilibrium: 1.5; here the
sheet starts at it) says whether the cloth kept its rest lengths, and the pins are checked to
end on the flat sheet.

Why a separate script in another venv: Blender as a Python module (``bpy`` 4.5 LTS) needs
Python 3.11 and numpy 1.26, so it lives in ``.venv-interop`` (``make test-interop``, pinned by
requirements-interop.lock); ``benchmarks/solve.py --blender`` runs this file there in a
subprocess and reads the ``--json`` line. Only ``foldgen.surface.primitives`` is imported from
foldgen (numpy only), so no numba or Mitsuba library shares the process with Blender's.
"""
from __future__ import annotations

import argparse
import json
import os
import sys
import time

import numpy as np

from foldgen.surface.primitives import grid


def sheet(cells):
    """The benchmark's tarp: vertices (V, 3), triangles (F, 3), pinned vertex indices (P,)."""
    surface = grid(edge_length=1.0 / cells, size=(1.0, 1.0))
    pins = surface.vertex_groups["left"] | surface.vertex_groups["right"]
    return (np.asarray(surface.vertices, float), np.asarray(surface.faces, np.int64),
            np.flatnonzero(pins))


def build(bpy, vertices, faces, pins, *, growth, ramp, self_collision, quality):
    """The tarp with the cloth modifier in an empty scene; returns the object.

    vertices : (V, 3) float, the flat sheet; faces : (F, 3) int; pins : (P,) int vertex indices.
    The cloth's rest lengths are those of ``vertices`` with x scaled by ``growth``; the mesh
    reaches the flat ``vertices`` (where the pins stay) at frame ``1 + ramp``.
    """
    bpy.ops.wm.read_factory_settings(use_empty=True)
    scene = bpy.context.scene
    grown = vertices.copy()
    grown[:, 0] *= growth
    mesh = bpy.data.meshes.new("tarp")
    # foreach_set, not from_pydata: Python lists of 400k vertices cost seconds for nothing.
    mesh.vertices.add(len(vertices))
    mesh.vertices.foreach_set("co", grown.astype(np.float32).ravel())
    mesh.loops.add(faces.size)
    mesh.loops.foreach_set("vertex_index", faces.astype(np.int32).ravel())
    mesh.polygons.add(len(faces))
    mesh.polygons.foreach_set("loop_start", np.arange(0, faces.size, 3, dtype=np.int32))
    mesh.update(calc_edges=True)
    if mesh.validate():
        raise RuntimeError("blender_cloth: Blender had to correct the tarp mesh (expected a valid "
                           f"triangle mesh of {len(vertices)} vertices, {len(faces)} faces)")
    obj = bpy.data.objects.new("tarp", mesh)
    scene.collection.objects.link(obj)
    group = obj.vertex_groups.new(name="pins")
    group.add(pins.tolist(), 1.0, "REPLACE")
    cloth = obj.modifiers.new("cloth", "CLOTH")
    cloth.settings.vertex_group_mass = "pins"
    cloth.settings.quality = quality
    cloth.collision_settings.use_self_collision = self_collision
    if growth != 1.0:
        obj.shape_key_add(name="Basis")
        flat = obj.shape_key_add(name="flat", from_mix=False)
        flat.data.foreach_set("co", vertices.astype(np.float32).ravel())
        flat.value = 0.0
        flat.keyframe_insert("value", frame=1)
        flat.value = 1.0
        flat.keyframe_insert("value", frame=1 + ramp)
    return obj


def positions(bpy, obj):
    """Evaluated (cloth) vertex positions, (V, 3) float."""
    evaluated = obj.evaluated_get(bpy.context.evaluated_depsgraph_get())
    co = np.empty(len(evaluated.data.vertices) * 3)
    evaluated.data.vertices.foreach_get("co", co)
    return co.reshape(-1, 3)


def area(x, faces):
    """Total triangle area of positions x (V, 3) over faces (F, 3)."""
    a, b, c = x[faces[:, 0]], x[faces[:, 1]], x[faces[:, 2]]
    return 0.5 * float(np.linalg.norm(np.cross(b - a, c - a), axis=1).sum())


def run(cells, *, frames=10, warmup=1, growth=1.5, self_collision=False, quality=5,
        settle_tol=1e-4):
    """Time ``frames`` cloth frames after ``warmup`` untimed ones; returns a dict (the JSON row)."""
    import bpy

    vertices, faces, pins = sheet(cells)
    t = time.perf_counter()
    obj = build(bpy, vertices, faces, pins, growth=growth, ramp=max(1, warmup),
                self_collision=self_collision, quality=quality)
    scene = bpy.context.scene
    scene.frame_start, scene.frame_end = 1, 1 + warmup + frames
    obj.modifiers["cloth"].point_cache.frame_end = scene.frame_end
    scene.frame_set(1)
    setup = time.perf_counter() - t
    area0 = area(vertices, faces)
    t = time.perf_counter()
    for frame in range(2, 2 + warmup):
        scene.frame_set(frame)
    warm = time.perf_counter() - t
    previous = positions(bpy, obj)
    seconds, cpu, moved = [], [], []
    for frame in range(2 + warmup, 2 + warmup + frames):
        t, c = time.perf_counter(), time.process_time()
        scene.frame_set(frame)
        seconds.append(time.perf_counter() - t)
        cpu.append(time.process_time() - c)     # all of Blender's threads
        x = positions(bpy, obj)
        moved.append(float(np.linalg.norm(x - previous, axis=1).max()))
        previous = x
    if not np.isfinite(previous).all():
        raise RuntimeError("blender_cloth: the cloth positions are not finite after "
                           f"{warmup + frames} frames (expected a finite sheet)")
    pin_error = float(np.abs(previous[pins] - vertices[pins]).max())
    if pin_error > 1e-5:
        raise RuntimeError("blender_cloth: the pinned edges ended off the flat sheet by "
                           f"{pin_error:.2e} m (expected them on it, within 1e-5 m)")
    return {
        "blender": bpy.app.version_string, "vertices": len(vertices), "faces": len(faces),
        "pins": len(pins), "growth": growth, "quality": quality,
        "self_collision": self_collision, "fps": scene.render.fps,
        "cores": len(os.sched_getaffinity(0)), "setup_s": setup, "warmup_frames": warmup,
        "warmup_s": warm, "frames": frames, "seconds": seconds,
        "s_per_frame": float(np.mean(seconds)), "s_per_frame_median": float(np.median(seconds)),
        "cpu_s_per_frame": float(np.mean(cpu)),
        "max_move_last": moved[-1], "max_move_first": moved[0], "max_move": moved,
        "area_gain": area(previous, faces) / area0, "settle_tol": settle_tol,
        "settled": moved[-1] < settle_tol,
    }


def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--cells", type=int, default=224, help="grid cells per side, as solve.py")
    ap.add_argument("--frames", type=int, default=10, help="timed frames")
    ap.add_argument("--warmup", type=int, default=1, help="untimed frames before them")
    ap.add_argument("--growth", type=float, default=1.5,
                    help="rest length scale along x (the tarp's ×1.5; 1: a plain sheet)")
    ap.add_argument("--quality", type=int, default=5, help="cloth steps per frame (default 5)")
    ap.add_argument("--self-collision", action="store_true")
    ap.add_argument("--settle-tol", type=float, default=1e-4,
                    help="settled when no vertex moved more than this (m) in the last frame")
    ap.add_argument("--json", action="store_true", help="print the row as one JSON line")
    args = ap.parse_args(argv)
    if args.cells < 1 or args.frames < 1 or args.warmup < 0:
        ap.error(f"expected --cells >= 1, --frames >= 1, --warmup >= 0; got {args.cells}, "
                 f"{args.frames}, {args.warmup}")
    row = run(args.cells, frames=args.frames, warmup=args.warmup, growth=args.growth,
              self_collision=args.self_collision, quality=args.quality,
              settle_tol=args.settle_tol)
    if args.json:
        print(json.dumps(row), flush=True)
    else:
        print(f"Blender {row['blender']} cloth, {row['vertices']} vertices, {row['cores']} cores: "
              f"{row['s_per_frame']:.3f} s per frame over {row['frames']} frames after "
              f"{row['warmup_frames']} warm-up ({row['warmup_s']:.2f} s); last frame moved "
              f"{row['max_move_last']:.2e} m, area gain {row['area_gain']:.3f}, "
              f"{'settled' if row['settled'] else 'not settled'}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
