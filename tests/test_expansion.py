import cv2
import numpy as np
import pytest
from hypothesis import given
from hypothesis import strategies as st

from riskland.config import ExpansionConfig
from riskland.risk.expansion import RiskExpansion, gaussian_blur


def _hazard_disc(radius_px: int, shape: tuple[int, int] = (181, 321)) -> np.ndarray:
    levels = np.zeros(shape, np.uint8)
    cv2.circle(levels, (shape[1] // 2, shape[0] // 2), radius_px, 4, -1)
    return levels


def _profile_right_of_centre(field: np.ndarray) -> np.ndarray:
    h, w = field.shape
    return field[h // 2, w // 2 :]


def test_dilation_radius_shrinks_from_high_at_the_switch_to_low_at_the_ground() -> None:
    expansion = RiskExpansion(ExpansionConfig(switch_altitude_m=30, dilation_high_m=1.5, dilation_low_m=0.3))
    radii = [expansion.dilation_radius_m(z) for z in (0, 5, 15, 29.9, 30)]
    assert radii[0] == pytest.approx(0.3) and radii[-1] == pytest.approx(1.5)
    assert all(a < b for a, b in zip(radii, radii[1:]))


def test_below_the_switch_a_hazard_grows_by_kd_metres() -> None:
    config = ExpansionConfig(switch_altitude_m=30, moderate_sigma_m=0.0, dilation_high_m=1.5, dilation_low_m=0.5)
    expansion = RiskExpansion(config)
    gsd = 0.1
    field = expansion(_hazard_disc(10), altitude_m=15.0, gsd_m=gsd)
    grown_px = round(expansion.dilation_radius_m(15.0) / gsd)  # 1.0 m = 10 px
    profile = _profile_right_of_centre(field)
    assert (profile[: 10 + grown_px + 1] == 4).all()
    assert (profile[10 + grown_px + 2 :] == 0).all()


@pytest.mark.parametrize("altitude_m", [2.0, 10.0, 25.0])
def test_with_the_defaults_a_hedge_wide_strip_is_no_spot_at_any_height_and_a_lawn_is(altitude_m: float) -> None:
    """A safe strip 2.5 m wide between paving and a roof (the gates hedge) keeps no ground at
    risk 0 below the switch altitude; one 6 m wide keeps its middle."""
    gsd = 0.1
    expansion = RiskExpansion(ExpansionConfig())
    for width_m, kept in ((2.5, False), (6.0, True)):
        levels = np.full((101, 201), 2, np.uint8)
        half = round(width_m / gsd / 2)
        levels[:, 100 - half : 100 + half + 1] = 0
        field = expansion(levels, altitude_m=altitude_m, gsd_m=gsd)
        assert bool(field[50, 100] < 0.5) is kept, (width_m, float(field[50, 100]))


def test_above_the_switch_there_is_no_dilation_only_the_large_gaussian() -> None:
    config = ExpansionConfig(switch_altitude_m=30, large_sigma_m=1.0, dilation_high_m=3.0)
    field = RiskExpansion(config)(_hazard_disc(40), altitude_m=45.0, gsd_m=0.1)
    profile = _profile_right_of_centre(field)
    assert profile[40] == pytest.approx(2.0, abs=0.3)  # half-way down at the disc's edge: no growth
    assert np.all(np.diff(profile[30:]) <= 1e-4)  # falls off monotonically
    assert profile[40 + 40] < 0.01  # 4 σ away: gone


@given(st.sampled_from([0.05, 0.1, 0.2]), st.sampled_from([0.05, 0.1, 0.2]))
def test_kernel_sizes_are_metres_whatever_the_pixel_size(gsd_a: float, gsd_b: float) -> None:
    """The same ground seen at two pixel sizes gives the same metric risk profile."""
    config = ExpansionConfig(switch_altitude_m=30, moderate_sigma_m=0.6, dilation_high_m=1.2, dilation_low_m=1.2)
    expansion = RiskExpansion(config)
    metres = np.linspace(0.0, 4.0, 9)
    profiles = []
    for gsd in (gsd_a, gsd_b):
        radius_px = round(1.0 / gsd)
        field = expansion(_hazard_disc(radius_px, shape=(2 * round(8 / gsd) + 1,) * 2), altitude_m=10.0, gsd_m=gsd)
        profile = _profile_right_of_centre(field)
        profiles.append(np.interp(metres / gsd, np.arange(profile.size), profile))
    np.testing.assert_allclose(profiles[0], profiles[1], atol=0.35)


@given(st.floats(3.5, 40.0))
def test_the_fast_blur_matches_a_direct_gaussian(sigma_px: float) -> None:
    rng = np.random.default_rng(0)
    image = cv2.resize((rng.random((24, 40)) * 4).astype(np.float32), (640, 360), interpolation=cv2.INTER_NEAREST)
    reference = cv2.GaussianBlur(image, (0, 0), sigma_px, borderType=cv2.BORDER_REPLICATE)
    assert np.abs(gaussian_blur(image, sigma_px) - reference).max() < 0.25
    assert np.abs(gaussian_blur(image, sigma_px) - reference).mean() < 0.03
