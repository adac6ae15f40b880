"""Λ against the ridge coherence length on the tarp (issue #12: "Λ is a switch, not a control").

    .venv/bin/python benchmarks/regularity.py [--wavelength 0.1] [--ratios 0.5,1,2,5,10]
                                              [--seeds 0,1] [--drive] [--png DIR]
                                              [--drive-set NAME=VALUE] [--filter current]
                                              [--gains] [--side-field white]
                                              [--set KEY=VALUE] [--no-warmup] [--out table.md]

Runs recipes/robustness/sheet.toml (the 1 m tarp, ×1.5 along x, left/right edges pinned, the
grid at λ/8, remesh off: at λ = 0.1 the robustness matrix's ``angle00-lr-refoff`` case, and
recipes/tarp.toml at Λ = 0.5 λ) in this process, one solve at a time, at λ = --wavelength and
Λ = ratio × λ for each ratio and seed (after one discarded warm-up solve, numba's compilation,
unless --no-warmup), and prints:

- per run: Λ/λ, seed, iterations, seconds, residual, the material-frame λ, the ridge
  coherence length (foldgen.analysis.coherence, along the ridges = perpendicular to the
  growth; "≥" when it reaches the measuring window, a lower bound), its correlation at the
  window, coherence / Λ, the area gain, the old ``regularity`` with its ``saturated`` flag,
  and the Pearson correlation of the per-vertex heights with the previous Λ at the same seed;
- per Λ, the seed means, and whether the coherence grows with Λ at every step;
- with --gains, the fold filter's gains along the ridges (analytic symbol and measured by
  applying the filter to plane waves on the tarp mesh), for docs/regularity.md.

--drive turns the fold filter's Λ drive on (``BandPassFilter.with_drive(seed)``, seeded like
the side bias: what ``Solver`` builds once solve.py passes it its seed); --drive-set changes
one of its constants (DRIVE_WEIGHT, TEMPLATE_RIDGE, TEMPLATE_BAND, TEMPLATE_ROUNDS,
ENVELOPE_RADIUS) in this process. --png writes each run's height map (foldgen's diverging
colours, ±3 rms of the detrended heights). --filter picks the fold filter: ``current``
(foldgen.solver.diffusion.BandPassFilter as it is) or one of the earlier proposals of
docs/regularity.md (``FILTERS``; ``rebuilt`` is the current filter rebuilt here, the same
matrix to the last bit); the filter is swapped in by assigning
``foldgen.solver.solve.BandPassFilter`` in this process only. --side-field replaces the
recipe's random side bias (k_pi's sign) by a frozen field: ``ridge-correlated`` or ``target``
(see their functions). A solve takes 10-30 s at λ = 0.1 and 1-5 min at λ = 0.05 (26k
vertices) on the 2-core development machine, depending on its load.
"""
from __future__ import annotations

import argparse
import math
import sys
import time
from pathlib import Path

import numpy as np
import scipy.sparse as sp
import scipy.sparse.linalg as spla

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))

from foldgen.solver import diffusion as D  # noqa: E402

RECIPE = ROOT / "recipes" / "robustness" / "sheet.toml"


# --------------------------------------------------------------------------- filters
GRADED_POWER = 0.77          # β = (2Λ/λ)^p: 1 at Λ = λ/2, 10 at Λ = 10 λ


class ProposedFilter(D.BandPassFilter):
    """A fold filter of docs/regularity.md, built from the solver filter's own FEM pieces.

    With a the anisotropy (1 unidirectional), k_d across the ridges (along the growth d),
    k_r along them, ν = λ/2π, ν_r = Λ/2π, T the band strength, the symbol is

        A(k) = 1 + T (1 − ν² k_b²)² + ridge(k_r)

    with k_b² = |k|² (``across = "isotropic"``, as the solver's filter) or
    k_b² = a k_d² + (1 − a) |k|² (``across = "growth"``: the band along d only where the
    growth is unidirectional), and ridge(k_r) one of

        "current":  c a ν_r² k_r²                 (the solver's filter: c = 1)
        "quartic":  T a² ν_r⁴ k_r⁴                (the band's strength and order;
                                                  damping only)
        "band":     T_r a² (1 − ν_r² k_r²)²       (the paper's second band-pass, ν1(Λ): a
                                                  modulation of wavelength Λ along the ridges
                                                  passes, straight ridges are damped
                                                  1/(1 + T_r))
        "graded":   a β(Λ) ν² k_r²,  β = (2Λ/λ)^0.77
                                                  (the current form with Λ's weight remapped:
                                                  β 1 at Λ = λ/2 ... 10 at 10 λ, where the tarp
                                                  goes from bent to straight ridges, instead
                                                  of (Λ/λ)² 0.25 ... 100)

    Discretely: M the lumped mass, K_b, K_r the FEM stiffness of the tensors ν² B and
    ν_r² a (I − d dᵀ), M_a = a M; A = M + T P M⁻¹ P + R with P = M − K_b and R = K_r,
    T K_r M⁻¹ K_r, or T_r (M_a − K_r) M⁻¹ (M_a − K_r).
    """

    across = "isotropic"
    ridge = "current"
    ridge_strength = 1.0          # T_r / T for ridge = "band"
    ridge_scale = 1.0             # c for ridge = "current": c a ν_r² k_r²

    def __init__(self, vertices, faces, vertex_direction, vertex_wavelength, vertex_regularity,
                 vertex_anisotropy=None, strength=D.BAND_STRENGTH):
        vertices, faces = np.asarray(vertices, np.float64), np.asarray(faces, np.int64)
        nv = len(vertices)
        d = np.asarray(vertex_direction, np.float64).reshape(nv, 3)

        def per_vertex(values):
            return np.broadcast_to(np.asarray(values, np.float64), (nv,))

        aniso = ((np.linalg.norm(d, axis=1) > 0).astype(np.float64) if vertex_anisotropy is None
                 else np.clip(per_vertex(vertex_anisotropy), 0.0, 1.0))
        normal, dirf, aniso_f, area = D._face_tensors(vertices, faces, d, aniso)
        # ν², ν_r² per face, as the solver's filter averages them
        nu2, nur2 = ((per_vertex(x) / (2 * np.pi))[faces].mean(axis=1) ** 2
                     for x in (vertex_wavelength, vertex_regularity))
        tangent = np.eye(3)[None] - np.einsum("ma,mb->mab", normal, normal)
        q = np.einsum("ma,mb->mab", dirf, dirf)
        a = aniso_f[:, None, None]
        mass = np.zeros(nv)
        for k in range(3):
            mass += np.bincount(faces[:, k], weights=area / 3.0, minlength=nv)
        M = sp.diags(mass)
        Minv = sp.diags(1.0 / mass)
        if self.across == "isotropic":
            band = nu2[:, None, None] * tangent
        else:
            band = nu2[:, None, None] * (a * q + (1.0 - a) * tangent)
        Kb = D._stiffness(vertices, faces, normal, area, lambda: band)
        if self.ridge == "graded":
            nur2 = nu2 * (2.0 * np.sqrt(nur2 / nu2)) ** GRADED_POWER
        Kr = D._stiffness(vertices, faces, normal, area,
                          lambda: (nur2 * aniso_f)[:, None, None] * (tangent - q))
        P = (M - Kb).tocsr()
        A = M + strength * (P @ Minv @ P)
        if self.ridge in ("current", "graded"):
            A = A + self.ridge_scale * Kr
        elif self.ridge == "quartic":
            A = A + strength * (Kr @ Minv @ Kr)
        elif self.ridge == "band":
            Pr = (sp.diags(mass * aniso) - Kr).tocsr()
            A = A + self.ridge_strength * strength * (Pr @ Minv @ Pr)
        else:
            raise ValueError(self.ridge)
        self.matrix = A.tocsr()
        self.mass = mass
        self.strength = float(strength)
        self._lu = spla.splu(A.tocsc(), permc_spec="MMD_ATA")


def _proposal(name, **attrs):
    return type(name, (ProposedFilter,), attrs)


FILTERS = {
    "current": None,
    # the solver's filter rebuilt here (a check that the rebuild is faithful)
    "rebuilt": _proposal("Rebuilt"),
    "ridge-strong": _proposal("RidgeStrong", ridge_scale=D.BAND_STRENGTH),
    "ridge-graded": _proposal("RidgeGraded", ridge="graded"),
    "ridge-quartic": _proposal("RidgeQuartic", ridge="quartic"),
    "ridge-band": _proposal("RidgeBand", ridge="band"),
    "ridge-band-weak": _proposal("RidgeBandWeak", ridge="band", ridge_strength=0.1),
    "growth-band": _proposal("GrowthBand", across="growth", ridge="band"),
    "growth-band-weak": _proposal("GrowthBandWeak", across="growth", ridge="band",
                                  ridge_strength=0.1),
}


def use_filter(name, drive_seed=None):
    """Swap the solver's fold filter for ``FILTERS[name]`` in this process, with the Λ drive
    of ``drive_seed`` on (``BandPassFilter.with_drive``) unless it is None."""
    import importlib

    # (``foldgen.solver.solve`` as an attribute is the function the package re-exports)
    S = importlib.import_module("foldgen.solver.solve")
    cls = FILTERS[name]
    cls = D.BandPassFilter if cls is None else cls
    S.BandPassFilter = cls if drive_seed is None else cls.with_drive(drive_seed)


# --------------------------------------------------------------------------- runs
def ridge_correlated_side(vertices, direction, wavelength, regularity, seed):
    """A frozen ±1 side field (k_pi's sign) whose sign flips about every Λ along the ridges
    and every λ/2 across them: white noise on a grid of λ/16, Gaussian-smoothed with
    σ_r = Λ/2 along the ridges and σ_d = λ/8 along d, read at the vertices, its sign."""
    from scipy import ndimage

    d = np.asarray(direction, float)[:2] / np.linalg.norm(np.asarray(direction, float)[:2])
    t = np.array([-d[1], d[0]])
    u, w = vertices[:, :2] @ d, vertices[:, :2] @ t
    h = wavelength / 16
    gu = np.arange(u.min() - 4 * h, u.max() + 4 * h, h)
    gw = np.arange(w.min() - 4 * h, w.max() + 4 * h, h)
    noise = np.random.default_rng(1000 + seed).normal(size=(len(gw), len(gu)))
    field = ndimage.gaussian_filter(noise, (0.5 * regularity / h, 0.125 * wavelength / h),
                                    mode="wrap")
    val = ndimage.map_coordinates(field, [(w - gw[0]) / h, (u - gu[0]) / h], order=1)
    return np.where(val >= 0, 1, -1).astype(np.int8)


def target_side(vertices, direction, wavelength, regularity, seed, count=200):
    """A frozen ±1 side field with the pattern Λ asks for: the sign of a sum of ``count``
    random-phase waves of wavelength λ across the ridges whose wave vectors spread along the
    ridges by σ_k = 1/(√2 π Λ) cycles/m (Gaussian), so that its correlation along the ridges
    falls to 1/e at Λ."""
    d = np.asarray(direction, float)[:2] / np.linalg.norm(np.asarray(direction, float)[:2])
    t = np.array([-d[1], d[0]])
    u, w = vertices[:, :2] @ d, vertices[:, :2] @ t
    rng = np.random.default_rng(2000 + seed)
    kr = rng.normal(0.0, 1.0 / (math.sqrt(2.0) * math.pi * regularity), count)
    kd = np.sqrt(np.maximum(1.0 / wavelength ** 2 - kr ** 2, 0.0))
    phase = rng.uniform(0.0, 2 * math.pi, count)
    val = np.cos(2 * math.pi * (np.outer(u, kd) + np.outer(w, kr)) + phase).sum(axis=1)
    return np.where(val >= 0, 1, -1).astype(np.int8)


def run(wavelength, ratio, seed, extra=(), side_field="white", filter_name="current",
        drive=False, png=None):
    """One tarp solve; returns a dict of figures plus the per-vertex heights. ``drive``: the
    fold filter's Λ drive on, seeded like the side bias; ``png``: a path to write the height
    map to (heights over the base, diverging colours, ±3 rms)."""
    from foldgen.analysis import (FoldSpectrum, coherence_metrics, height_field,
                                  mean_direction, ridge_coherence)
    from foldgen.analysis.metrics import area_gain
    from foldgen.pipeline.stages import (build_constraints, build_expansion, build_surface,
                                         forces_of, solver_params)
    from foldgen.recipe import load_recipe
    from foldgen.solver.solve import solve
    from foldgen.surface.topology import mesh_edges, vertex_normals

    reg = ratio * wavelength
    recipe = load_recipe(RECIPE, [f"folds.wavelength={wavelength}", f"folds.regularity={reg}",
                                  f"surface.edge_length={wavelength / 8:g}",
                                  f"seed={seed}", "remesh.enabled=false",
                                  "solver.allow_unconverged=true", *extra])
    model = recipe.model
    surface, _ = build_surface(model.surface)
    expansion = build_expansion(surface, model)
    if side_field != "white":
        import dataclasses

        axis = mean_direction(expansion.vertex_direction, expansion.vertex_anisotropy)
        make = ridge_correlated_side if side_field == "ridge-correlated" else target_side
        expansion = dataclasses.replace(expansion, vertex_side=make(
            surface.vertices, axis, wavelength, reg, seed))
    edges, _ = mesh_edges(surface.faces)
    rest = np.linalg.norm(surface.vertices[edges[:, 1]] - surface.vertices[edges[:, 0]],
                          axis=1) * expansion.edge_growth
    use_filter(filter_name, model.seed if drive else None)
    t0 = time.perf_counter()
    res = solve(surface.vertices, surface.faces, rest,
                vertex_direction=expansion.vertex_direction,
                vertex_wavelength=expansion.vertex_wavelength,
                vertex_regularity=expansion.vertex_regularity,
                vertex_side=expansion.vertex_side, vertex_anisotropy=expansion.vertex_anisotropy,
                params=solver_params(model), constraints=build_constraints(surface, model),
                colliders=None, forces=forces_of(model), seed=model.seed)
    seconds = time.perf_counter() - t0
    folded = res.vertex_position
    direction = mean_direction(expansion.vertex_direction, expansion.vertex_anisotropy)
    field = height_field(surface.vertices, surface.faces, folded)
    spec = FoldSpectrum(field)
    coh = ridge_coherence(field, direction, spectrum=spec)
    m = coherence_metrics(coh, reg)
    normals = vertex_normals(surface.vertices, surface.faces)
    height = np.einsum("ij,ij->i", folded - surface.vertices, normals)
    lam_mat = spec.dominant_wavelength(direction)
    old_len, old_sat = spec.coherence_length()
    lam_radial = spec.dominant_wavelength()
    if png is not None:
        write_height_png(field, png)
    return {"ratio": ratio, "regularity": reg, "seed": seed, "iterations": int(res.iterations),
            "seconds": seconds, "residual": float(res.residual), "converged": bool(res.converged),
            "wavelength": lam_mat, "coherence": m["ridge_coherence_length"],
            "saturated": m["ridge_coherence_saturated"], "window": m["ridge_coherence_window"],
            "c_window": coh.correlation_at_window,
            "over_regularity": m["ridge_coherence_over_regularity"],
            "old_regularity": old_len / lam_radial if np.isfinite(lam_radial) else math.nan,
            "old_saturated": old_sat, "height": height,
            "height_rms": float(np.sqrt(np.mean(height ** 2))),
            "area_gain": float(area_gain(surface.vertices, folded, surface.faces))}


def write_height_png(field, path):
    """A height field as an 8-bit sRGB PNG (foldgen's own diverging map, ±3 rms of the
    detrended heights; outside the sheet grey), row 0 at the top (largest y)."""
    from foldgen.analysis.spectrum import _detrend
    from foldgen.io.png import write_png
    from foldgen.render.colormap import colormap

    z = _detrend(field.height, field.valid, 3)
    rms = float(np.sqrt(np.mean(z[field.valid] ** 2))) or 1.0
    rgb = colormap(z.ravel(), -3 * rms, 3 * rms, name="diverging").reshape(z.shape + (3,))
    rgb[~field.valid] = 0.5
    write_png(path, rgb[::-1], bits=8, linear=False)


def _f(x, fmt):
    return "—" if x is None or (isinstance(x, float) and not math.isfinite(x)) else format(x, fmt)


def runs_table(rows) -> str:
    head = ("| Λ/λ | Λ m | seed | iterations | solve s | residual | λ mat. m | coherence m | "
            "C(window) | coherence/Λ | area gain | old regularity | height corr. with previous Λ |\n"
            "|---|---|---|---|---|---|---|---|---|---|---|---|---|\n")
    out = []
    for r in rows:
        coh = ("≥ " if r["saturated"] else "") + _f(r["coherence"], ".3f")
        out.append(
            f"| {r['ratio']:g} | {r['regularity']:.3f} | {r['seed']} | {r['iterations']:,} | "
            f"{r['seconds']:.1f} | {r['residual']:.2g}{'' if r['converged'] else ' (unconv.)'} | "
            f"{_f(r['wavelength'], '.4f')} | {coh} | {_f(r['c_window'], '.2f')} | "
            f"{('≥ ' if r['saturated'] else '') + _f(r['over_regularity'], '.2f')} | "
            f"{_f(r.get('area_gain'), '.3f')} | "
            f"{_f(r['old_regularity'], '.2f')}{' sat.' if r['old_saturated'] else ''} | "
            f"{_f(r.get('corr_prev'), '.3f')} |")
    return head + "\n".join(out)


def summary_table(rows, ratios) -> str:
    head = ("| Λ/λ | coherence m (mean over seeds) | any saturated | coherence/Λ | "
            "height corr. with previous Λ (mean) |\n|---|---|---|---|---|\n")
    out = []
    for ratio in ratios:
        rs = [r for r in rows if r["ratio"] == ratio]
        coh = [r["coherence"] for r in rs if r["coherence"] is not None]
        sat = any(r["saturated"] for r in rs)
        corr = [r["corr_prev"] for r in rs if r.get("corr_prev") is not None]
        mean = float(np.mean(coh)) if coh else math.nan
        out.append(f"| {ratio:g} | {('≥ ' if sat else '') + _f(mean, '.3f')} | "
                   f"{'yes' if sat else 'no'} | {_f(mean / rs[0]['regularity'], '.2f')} | "
                   f"{_f(float(np.mean(corr)) if corr else None, '.3f')} |")
    return head + "\n".join(out)


FLAT = 0.10          # a step of Λ that moves the seed-mean coherence by less counts as flat


def monotone_verdict(rows, ratios) -> str:
    """Whether the seed-mean coherence grows at every step of Λ; steps whose two ends both
    reach the measuring window (lower bounds) cannot be told apart and are named as such."""
    means, sats = [], []
    for ratio in ratios:
        rs = [r for r in rows if r["ratio"] == ratio and r["coherence"] is not None]
        means.append(float(np.mean([r["coherence"] for r in rs])) if rs else math.nan)
        sats.append(bool(rs) and all(r["saturated"] for r in rs))
    up, window, bad = [], [], []
    for i in range(len(ratios) - 1):
        step = f"{ratios[i]:g}→{ratios[i + 1]:g} ({means[i]:.3f}→{means[i + 1]:.3f} m)"
        if sats[i] and sats[i + 1]:
            window.append(step)
        elif means[i + 1] > (1.0 + FLAT) * means[i]:
            up.append(step)
        else:
            bad.append(step)
    text = ("coherence grows with Λ at " + (", ".join(up) if up else "no step")
            + "; at the window (both lower bounds, not distinguishable): "
            + (", ".join(window) if window else "none")
            + f"; flat (within {FLAT:.0%}) or falling: " + (", ".join(bad) if bad else "none"))
    return ("monotone where measurable: " if not bad else "NOT monotone: ") + text


# --------------------------------------------------------------------------- gains
def gain_tables(wavelength, ratios, strength=D.BAND_STRENGTH, edges_per_lambda=8):
    """Gains along the ridges: analytic symbol, and measured on the tarp mesh."""
    from foldgen.pipeline.stages import build_surface
    from foldgen.recipe import load_recipe

    T = strength
    h = wavelength / edges_per_lambda
    lines = ["Analytic symbol, k_d = 2π/λ (on the fold band across the ridges), variation along "
             "the ridges of wavelength w (k_r = 2π/w); terms relative to the 1 of the resolvent:",
             "",
             "| Λ/λ | w | band term T(νk_r)⁴ | ridge term (Λ/w)² | gain | gain on the ring "
             "(tilted wave, band term 0) |",
             "|---|---|---|---|---|---|"]
    for ratio in ratios:
        lam_r = ratio * wavelength
        for label, w in ((f"Λ = {lam_r:.3f}", lam_r), (f"2h = {2 * h:.4f} (mesh)", 2 * h),
                         (f"λ = {wavelength:.3f}", wavelength)):
            band = T * (wavelength / w) ** 4
            ridge = (lam_r / w) ** 2
            ring = 1.0 / (1.0 + ridge) if w >= wavelength else math.nan
            lines.append(f"| {ratio:g} | {label} | {band:.3g} | {ridge:.3g} | "
                         f"{1.0 / (1.0 + band + ridge):.3g} | {_f(ring, '.3g')} |")
    lines.append("")
    # measured: apply the real filter to cos(2πx/λ)·cos(2πy/w) on the tarp mesh, read the
    # amplitude over the central half of the sheet (pins and free edges away)
    recipe = load_recipe(RECIPE, [f"folds.wavelength={wavelength}", "remesh.enabled=false",
                                  f"surface.edge_length={h}"])
    surface, _ = build_surface(recipe.model.surface)
    v, f = surface.vertices, surface.faces
    n = len(v)
    direction = np.tile([1.0, 0.0, 0.0], (n, 1))
    centre = (np.abs(v[:, 0]) < 0.25) & (np.abs(v[:, 1]) < 0.25)
    lines += ["Measured on the tarp mesh (foldgen.solver.diffusion.BandPassFilter, "
              f"{n:,} vertices, h = λ/{edges_per_lambda}): gain of cos(2πx/λ)·cos(2πy/w), "
              "least-squares amplitude over the central 0.5 m × 0.5 m:", "",
              "| Λ/λ | w = Λ | w = 2Λ | w = λ | w = 2h (mesh) | w = ∞ (straight) |",
              "|---|---|---|---|---|---|"]
    for ratio in ratios:
        lam_r = ratio * wavelength
        filt = D.BandPassFilter(v, f, direction, np.full(n, wavelength), np.full(n, lam_r),
                                np.ones(n), strength)
        cells = []
        for w in (lam_r, 2 * lam_r, wavelength, 2 * h, math.inf):
            u = np.cos(2 * np.pi * v[:, 0] / wavelength)
            if math.isfinite(w):
                u = u * np.cos(2 * np.pi * v[:, 1] / w)
            out = filt.apply(u)
            g = float(np.dot(out[centre], u[centre]) / np.dot(u[centre], u[centre]))
            cells.append(f"{g:.3f}")
        lines.append(f"| {ratio:g} | " + " | ".join(cells) + " |")
    return "\n".join(lines)


# --------------------------------------------------------------------------- template
def template_table(wavelength, ratios, seeds):
    """The Λ drive's template alone (no solve): its ridge coherence / Λ and the λ read along
    the growth, on the tarp grid (h = λ/8), for docs/regularity.md."""
    from foldgen.analysis import FoldSpectrum, height_field, ridge_coherence
    from foldgen.pipeline.stages import build_surface
    from foldgen.recipe import load_recipe

    recipe = load_recipe(RECIPE, [f"folds.wavelength={wavelength}", "remesh.enabled=false",
                                  f"surface.edge_length={wavelength / 8:g}"])
    surface, _ = build_surface(recipe.model.surface)
    v, f = surface.vertices, surface.faces
    d = np.tile([1.0, 0.0, 0.0], (len(v), 1))
    lines = [f"Template of the Λ drive alone, tarp grid at λ = {wavelength} ({len(v):,} "
             f"vertices), seeds {seeds} (\"s\": saturated, a lower bound):", "",
             "| Λ/λ | coherence / Λ per seed | mean | λ read along d (m) per seed |",
             "|---|---|---|---|"]
    for ratio in ratios:
        cells, lams = [], []
        for seed in seeds:
            filt = D.BandPassFilter(v, f, d, wavelength, ratio * wavelength, np.ones(len(v)),
                                    drive_seed=seed)
            x = v.copy()
            x[:, 2] += 1e-3 * filt.drive.template
            field = height_field(v, f, x)
            spec = FoldSpectrum(field)
            coh = ridge_coherence(field, [1.0, 0.0, 0.0], spectrum=spec)
            cells.append((coh.length / (ratio * wavelength), coh.saturated))
            lams.append(spec.dominant_wavelength([1.0, 0.0, 0.0]))
        lines.append(f"| {ratio:g} | " + ", ".join(("≥ " if sat else "") + f"{c:.2f}"
                                                  for c, sat in cells)
                     + f" | {np.mean([c for c, _ in cells]):.2f} | "
                     + ", ".join(f"{x:.4f}" for x in lams) + " |")
    return "\n".join(lines)


# --------------------------------------------------------------------------- main
def main(argv=None):
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--wavelength", type=float, default=0.1)
    ap.add_argument("--ratios", default="0.5,1,2,5,10", help="Λ/λ values, comma-separated")
    ap.add_argument("--seeds", default="0,1")
    ap.add_argument("--filter", default="current", choices=sorted(FILTERS))
    ap.add_argument("--side-field", default="white",
                    choices=("white", "ridge-correlated", "target"),
                    help="k_pi's sign: the recipe's white random field, a field correlated "
                         "over Λ along the ridges (ridge_correlated_side), or the sign of "
                         "a random wave pattern of coherence Λ (target_side)")
    ap.add_argument("--set", action="append", default=[], metavar="KEY=VALUE",
                    help="extra recipe override for every run (e.g. folds.side_bias=0.2)")
    ap.add_argument("--drive", action="store_true",
                    help="the fold filter's Λ drive on (BandPassFilter.with_drive(seed))")
    ap.add_argument("--drive-set", action="append", default=[], metavar="NAME=VALUE",
                    help="set a constant of foldgen.solver.diffusion for this process "
                         "(DRIVE_WEIGHT, TEMPLATE_RIDGE, TEMPLATE_BAND, ENVELOPE_RADIUS)")
    ap.add_argument("--png", default=None, metavar="DIR",
                    help="write each run's height map to DIR/regularity-<λ>-<Λ/λ>-<seed>.png")
    ap.add_argument("--no-warmup", action="store_true",
                    help="skip the discarded first solve (timings then include compilation)")
    ap.add_argument("--gains", action="store_true", help="print the filter gain tables")
    ap.add_argument("--template", action="store_true",
                    help="print the Λ drive's template table (no solve)")
    ap.add_argument("--no-runs", action="store_true", help="only the gain tables")
    ap.add_argument("--out", default=None)
    args = ap.parse_args(argv)
    for item in args.drive_set:
        name, value = item.split("=", 1)
        if not hasattr(D, name):
            ap.error(f"--drive-set: foldgen.solver.diffusion has no {name!r}")
        setattr(D, name, type(getattr(D, name))(float(value)))
    ratios = [float(x) for x in args.ratios.split(",")]
    seeds = [int(x) for x in args.seeds.split(",")]
    text = []
    if args.gains:
        text.append(gain_tables(args.wavelength, ratios))
        print(text[-1], flush=True)
    if args.template:
        text.append(template_table(args.wavelength, ratios, seeds))
        print(text[-1], flush=True)
    if not args.no_runs:
        label = (f"filter {args.filter}{' + drive' if args.drive else ''}, "
                 f"side field {args.side_field}")
        print(f"# tarp λ = {args.wavelength} m, {label}, seeds {seeds}", flush=True)
        if args.set or args.drive_set:
            label += ", " + " ".join(args.set + args.drive_set)
        if not args.no_warmup:       # numba compiles
            run(args.wavelength, ratios[0], seeds[0], args.set, filter_name=args.filter,
                drive=args.drive)

        rows = []
        for seed in seeds:
            prev = None
            for ratio in ratios:
                png = (None if args.png is None else
                       Path(args.png) / f"regularity-{args.wavelength:g}-{ratio:g}-{seed}.png")
                r = run(args.wavelength, ratio, seed, args.set, side_field=args.side_field,
                        filter_name=args.filter, drive=args.drive, png=png)
                if prev is not None:
                    r["corr_prev"] = float(np.corrcoef(prev, r["height"])[0, 1])
                prev = r["height"]
                rows.append(r)
                print(runs_table([r]).splitlines()[-1], flush=True)
        rows.sort(key=lambda r: (r["ratio"], r["seed"]))
        text += [f"Tarp λ = {args.wavelength} m, {label}, seeds {seeds}", "",
                 runs_table(rows), "", summary_table(rows, ratios), "",
                 monotone_verdict(rows, ratios)]
        print("\n".join(text[-6:]))
    if args.out:
        Path(args.out).write_text("\n\n".join(text) + "\n")
    return 0


if __name__ == "__main__":
    sys.exit(main())
