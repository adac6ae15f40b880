"""Mitsuba variant choice: preference order, fallback reasons, cache, unknown names."""
import logging
import os
import subprocess
import sys
import textwrap

import pytest

import foldgen  # noqa: F401  (sets DRJIT_LIBLLVM_PATH first)
import mitsuba as mi
from foldgen.errors import RenderError
from foldgen.render import variants
from foldgen.render.variants import (
    DEFAULT_PREFERENCES,
    choose_variant,
    clear_variant_cache,
    use_variant,
    variant_scope,
)


@pytest.fixture(autouse=True)
def fresh_cache():
    previous = mi.variant()
    clear_variant_cache()
    yield
    clear_variant_cache()
    if previous is not None:
        mi.set_variant(previous)


def _llvm_or_skip():
    try:
        return use_variant("llvm_ad_rgb")
    except RenderError as exc:
        pytest.skip(f"llvm_ad_rgb cannot load in this environment: {exc}")


def test_default_choice_is_a_preference_and_active():
    chosen = choose_variant()
    assert chosen in DEFAULT_PREFERENCES
    assert mi.variant() == chosen


def test_llvm_ad_rgb_loads_here():
    assert _llvm_or_skip() == "llvm_ad_rgb"
    assert mi.variant() == "llvm_ad_rgb"
    # It really runs: a JIT-compiled array operation evaluates.
    assert (mi.Float([1.0, 2.0]) * 3.0).numpy().tolist() == [3.0, 6.0]


def test_cuda_fallback_logs_one_line_with_reason(caplog):
    _llvm_or_skip()
    with caplog.at_level(logging.INFO, logger="foldgen.mitsuba"):
        chosen = choose_variant(("cuda_ad_rgb", "llvm_ad_rgb"))
    if chosen == "cuda_ad_rgb":
        pytest.skip("a CUDA device is present, so there is no fallback to observe")
    assert chosen == "llvm_ad_rgb"
    fallbacks = [r.getMessage() for r in caplog.records if "unavailable" in r.getMessage()]
    assert len(fallbacks) == 1
    assert "cuda_ad_rgb" in fallbacks[0] and "CUDA" in fallbacks[0]
    assert "trying llvm_ad_rgb" in fallbacks[0]


def _fake_set_variant(monkeypatch, failing):
    calls = []
    real = mi.set_variant

    def fake(name, *args, **kwargs):
        calls.append(name)
        if name in failing:
            raise ImportError(failing[name])
        return real(name, *args, **kwargs)

    monkeypatch.setattr(mi, "set_variant", fake)
    return calls


def test_every_fallback_is_logged_and_choice_cached(monkeypatch, caplog):
    calls = _fake_set_variant(monkeypatch, {
        "cuda_ad_rgb": "jit_init_thread_state(): the CUDA backend hasn't been initialized",
        "llvm_ad_rgb": 'the LLVM shared library ("libLLVM.so") could not be found!',
    })
    with caplog.at_level(logging.INFO, logger="foldgen.mitsuba"):
        assert choose_variant() == "scalar_rgb"
    lines = [r.getMessage() for r in caplog.records if "unavailable" in r.getMessage()]
    assert len(lines) == 2
    assert "no usable CUDA device" in lines[0]
    assert "LLVM library not found" in lines[1] and "DRJIT_LIBLLVM_PATH" in lines[1]
    assert calls == ["cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb"]
    # Cached: a second call neither retries the failures nor logs again.
    caplog.clear()
    calls.clear()
    assert choose_variant() == "scalar_rgb"
    assert "cuda_ad_rgb" not in calls and "llvm_ad_rgb" not in calls
    assert not [r for r in caplog.records if "unavailable" in r.getMessage()]


def test_nothing_loads_raises_with_every_reason(monkeypatch):
    _fake_set_variant(monkeypatch, {
        "cuda_ad_rgb": "no CUDA driver",
        "scalar_rgb": "broken build",
    })
    with pytest.raises(RenderError) as info:
        choose_variant(("cuda_ad_rgb", "scalar_rgb"))
    msg = str(info.value)
    assert "cuda_ad_rgb" in msg and "no CUDA driver" in msg
    assert "scalar_rgb" in msg and "broken build" in msg


def test_unknown_variant_lists_the_builds_variants():
    with pytest.raises(RenderError) as info:
        choose_variant(("cuda_ad_rgb", "vulkan_rgb"))
    msg = str(info.value)
    assert "'vulkan_rgb'" in msg
    for name in mi.variants():
        assert name in msg
    with pytest.raises(RenderError, match="scalar_rgb"):
        use_variant("nope")
    with pytest.raises(RenderError, match="at least one"):
        choose_variant(())


def test_variant_scope_restores_the_previous_variant():
    _llvm_or_skip()
    with variant_scope("scalar_rgb") as name:
        assert name == "scalar_rgb" and mi.variant() == "scalar_rgb"
    assert mi.variant() == "llvm_ad_rgb"


def test_missing_libllvm_falls_back_to_scalar_with_a_clear_reason(tmp_path):
    # A fresh process is the only way to see drjit start without its LLVM library.
    script = textwrap.dedent("""
        import logging, sys
        logging.basicConfig(level=logging.INFO, stream=sys.stdout, format="%(message)s")
        from foldgen.render.variants import choose_variant
        print("CHOSEN", choose_variant(("llvm_ad_rgb", "scalar_rgb")))
    """)
    env = dict(os.environ, DRJIT_LIBLLVM_PATH=str(tmp_path / "libLLVM-missing.so"))
    out = subprocess.run([sys.executable, "-c", script], env=env, capture_output=True, text=True,
                         timeout=60, check=True).stdout
    assert "CHOSEN scalar_rgb" in out
    assert "llvm_ad_rgb unavailable (LLVM library not found" in out
    assert variants.DEFAULT_PREFERENCES[-1] == "scalar_rgb"
