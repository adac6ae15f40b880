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
