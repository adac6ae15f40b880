"""The render stage's comparison settings: render.compare_spp and render.difference_spp."""
import pytest
from pydantic import ValidationError

from foldgen.pipeline.produce import COMPARE_DISTANCE, COMPARE_RESOLUTION, compare_spp
from foldgen.settings.render import RenderSettings


@pytest.mark.parametrize("keys, expected", [
    ({"spp": 16}, 16),                         # denoised: the recipe's spp (low-discrepancy)
    ({"spp": 16, "denoise": False}, 32),       # plain panels keep at least 32
    ({"spp": 64, "denoise": False}, 64),
    ({"spp": 16, "compare_spp": 64}, 64),      # the key wins
])
def test_compare_spp(keys, expected):
    assert compare_spp(RenderSettings(**keys)) == expected


def test_difference_defaults_to_the_panels():
    s = RenderSettings()
    assert s.difference_spp == 0 and s.compare_spp is None
    # The panels are averaged over distance x distance pixels: it has to divide them.
    assert all(n % COMPARE_DISTANCE == 0 for n in COMPARE_RESOLUTION)
    with pytest.raises(ValidationError):
        RenderSettings(difference_spp=-1)
    with pytest.raises(ValidationError):
        RenderSettings(compare_spp=0)


def test_recipe_budget_counts_the_comparison_samples_the_render_stage_renders():
    """foldgen.recipe.budget counts the sheet with the render stage's own spp rule: four panels
    and two more panel-sized renders, or the separate difference renders at a third of the size."""
    from foldgen.pipeline.produce import compare_spp
    from foldgen.recipe.budget import _compare_samples
    from foldgen.settings.render import RenderSettings

    px = 384 * 384
    denoised = RenderSettings(spp=16, denoise=True)
    assert compare_spp(denoised) == 16
    assert _compare_samples(denoised) == 6 * px * 16
    plain = RenderSettings(spp=16, denoise=False)
    assert compare_spp(plain) == 32 and _compare_samples(plain) == 6 * px * 32
    separate = RenderSettings(spp=16, denoise=True, difference_spp=64)
    assert _compare_samples(separate) == 4 * px * 16 + 5 * px / 9 * 64
    assert _compare_samples(RenderSettings(spp=16, compare_spp=8)) == 6 * px * 8
