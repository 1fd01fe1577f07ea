"""Appearance measures (core.validation.appearance) on synthetic lesions with known answers."""
import numpy as np
import pytest

from core.validation import appearance as ap


def ramp_disk(n=120, radius=30.0, width=6.0, depth=-10.0):
    """ΔL* of a disk whose border falls linearly from depth to 0 over ``width`` pixels."""
    y, x = np.mgrid[:n, :n] - n / 2 + 0.5
    r = np.hypot(y, x)
    frac = np.clip((radius + width / 2 - r) / width, 0.0, 1.0)
    return depth * frac


@pytest.mark.parametrize("sigma", [1.0, 2.0, 3.0, 5.0])   # below 1 px it reads up to 30 % wide
def test_edge_ramp_is_the_10_90_width_of_a_blurred_edge(sigma):
    # a step blurred with a Gaussian of σ: 10–90 % width 2.563 σ
    from scipy import ndimage as ndi
    d = ndi.gaussian_filter(ramp_disk(width=0.01), sigma)
    assert ap.edge_ramp(d) == pytest.approx(2.563 * sigma, rel=0.12)
    assert ap.edge_ramp(ramp_disk(width=8.0)) == pytest.approx(8.0, rel=0.12)   # linear: w


def erf_disk(sigma, n=120, radius=30.3, cy=-0.21, cx=0.37, depth=-10.0):
    """A disk off the pixel grid with an error-function border of σ (σ = 0: area-sampled step)."""
    from scipy.special import erf
    if sigma == 0:
        s = 8
        yy, xx = (np.mgrid[:n * s, :n * s] + 0.5) / s - n / 2
        return depth * (np.hypot(yy - cy, xx - cx) <= radius).reshape(n, s, n, s).mean((1, 3))
    y, x = np.mgrid[:n, :n] - n / 2 + 0.5
    return depth * 0.5 * (1 + erf((radius - np.hypot(y - cy, x - cx)) / (sigma * np.sqrt(2))))


def test_edge_ramp_measures_edges_sharper_than_two_pixels():
    # central differences read every edge sharper than 2 px as 2 px (and σ = 1 px as 3.07);
    # the bilinear reconstruction reads an anti-aliased step as ~1.4 px and σ = 1 px as 2.56 σ
    assert ap.edge_ramp(erf_disk(0.0)) < 1.5
    assert ap.edge_ramp(erf_disk(0.5)) < 1.8
    assert ap.edge_ramp(erf_disk(1.0)) == pytest.approx(2.563, rel=0.1)
    assert ap.edge_ramp(erf_disk(0.5)) < ap.edge_ramp(erf_disk(0.8)) < ap.edge_ramp(erf_disk(1.0))


def test_edge_ramp_ignores_a_variegated_interior():
    d = ramp_disk(width=4.0)
    y, x = np.mgrid[:120, :120]
    patchy = d * (1.0 + 0.3 * np.sin(x / 3.0) * (np.abs(d) > 9.9))   # shades inside only
    assert ap.edge_ramp(patchy) == pytest.approx(ap.edge_ramp(d), rel=0.25)
    with pytest.raises(ValueError, match="no lesion"):
        ap.edge_ramp(np.zeros((20, 20)))


def test_interior_ring_sigma_shades_and_centre():
    L = np.full((80, 80), 65.0)
    mask = np.zeros((80, 80), bool)
    mask[20:60, 20:60] = True
    L[20:60, 20:33] = 60.0          # three even shades 5 L* apart
    L[20:60, 33:46] = 55.0
    L[20:60, 46:60] = 50.0
    assert ap.shade_count(L, mask) == 3
    assert ap.shade_count(np.where(mask, 55.0, 65.0), mask) == 1
    assert ap.interior_sigma(L, mask) == pytest.approx(np.std(L[22:58, 22:58]), rel=0.05)
    assert ap.ring_sigma(L, mask) == 0.0                       # flat skin around
    dL = L - 65.0
    assert ap.centre_delta(dL, mask, core_share=0.3) == pytest.approx(-15.0)
