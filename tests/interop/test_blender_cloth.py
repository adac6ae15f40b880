"""The Blender peer row of benchmarks/solve.py (issue #15), run by `make test-interop`.

* benchmarks/blender_cloth.py builds foldgen's tarp in Blender 4.5 (same vertex, face and pin
  counts) and its cloth keeps the ×1.5 rest lengths (area gain ≈ 1.5 while the pins end on the
  flat sheet; the script fails otherwise), where the plain sheet (``--growth 1``) stays near 1;
  it times the frames asked for.
* benchmarks/solve.py --blender prints the peer row with the ratio of its own solve's seconds to
  Blender's seconds per frame, and without the interop Python says so and still prints its row.

Both run in subprocesses: Blender's libraries and numba never share this process.
"""
from __future__ import annotations

import json
import re
import subprocess
import sys
from pathlib import Path

import pytest

pytestmark = pytest.mark.interop

ROOT = Path(__file__).resolve().parents[2]
CLOTH = ROOT / "benchmarks" / "blender_cloth.py"
SOLVE = ROOT / "benchmarks" / "solve.py"


def cloth(*args):
    done = subprocess.run([sys.executable, str(CLOTH), "--json", *args], capture_output=True,
                          text=True, timeout=600)
    assert done.returncode == 0, done.stderr[-3000:]
    return json.loads([line for line in done.stdout.splitlines() if line.startswith("{")][-1])


def test_cloth_sheet_matches_the_tarp_and_keeps_the_grown_lengths():
    row = cloth("--cells", "20", "--frames", "3")
    assert (row["vertices"], row["faces"], row["pins"]) == (21 * 21, 2 * 20 * 20, 2 * 21)
    assert row["blender"].startswith("4.5")
    assert len(row["seconds"]) == 3 and all(s > 0 for s in row["seconds"])
    assert row["s_per_frame"] == pytest.approx(sum(row["seconds"]) / 3)
    assert abs(row["area_gain"] - 1.5) < 0.05, row["area_gain"]
    assert row["max_move_last"] > 0 and not row["settled"]       # 4 frames in, still moving

    plain = cloth("--cells", "20", "--frames", "3", "--growth", "1")
    assert plain["area_gain"] < 1.1, plain["area_gain"]


def test_solve_benchmark_prints_the_peer_row_and_its_ratio():
    done = subprocess.run([sys.executable, str(SOLVE), "--sizes", "20", "--self-contact", "off",
                           "--blender", "--blender-frames", "2",
                           "--blender-python", sys.executable],
                          capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stderr[-3000:]
    lines = done.stdout.splitlines()
    solve_row = next(line for line in lines if line.split()[:1] == ["441"])
    seconds = float(solve_row.split()[4])
    peer = next(line for line in lines if line.startswith("# Blender 4.5"))
    per_frame = float(re.search(r"([\d.]+) s per frame", peer).group(1))
    frames = float(re.search(r"foldgen \(sc off\) = ([\d.]+) Blender frames", peer).group(1))
    # the printed figures are rounded (0.1 s, 1 ms, 0.1 frame): the ratio within that rounding
    low = max(seconds - 0.05, 0.0) / (per_frame + 0.0005)
    high = (seconds + 0.05) / max(per_frame - 0.0005, 1e-9)
    assert low - 0.05 <= frames <= high + 0.05, (seconds, per_frame, frames)
    assert "441 vertices" in peer and "mean of 2 after 1 warm-up" in peer


def test_solve_benchmark_without_the_interop_python_says_so():
    done = subprocess.run([sys.executable, str(SOLVE), "--sizes", "8", "--self-contact", "off",
                           "--blender", "--blender-python", "/nonexistent/bin/python"],
                          capture_output=True, text=True, timeout=1200)
    assert done.returncode == 0, done.stderr[-3000:]
    assert any(line.split()[:1] == ["81"] for line in done.stdout.splitlines()), done.stdout
    assert "# no Blender row: /nonexistent/bin/python not found" in done.stdout
