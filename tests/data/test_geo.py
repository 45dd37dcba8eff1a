"""atc_env.data.geo.ENUFrame against a closed-form WGS-84 -> ECEF -> ENU rotation, and round
trips."""

from __future__ import annotations

import numpy as np
import pytest

from atc_env.data.geo import ENUFrame

A = 6378137.0  # WGS-84 semi-major axis, m
F = 1.0 / 298.257223563
E2 = F * (2.0 - F)


def ecef(lat_deg, lon_deg, h):
    """Closed-form geodetic -> Earth-centred Earth-fixed, m.  (N,) -> (N, 3)"""
    lat, lon = np.radians(lat_deg), np.radians(lon_deg)
    n = A / np.sqrt(1.0 - E2 * np.sin(lat) ** 2)
    return np.stack(
        [
            (n + h) * np.cos(lat) * np.cos(lon),
            (n + h) * np.cos(lat) * np.sin(lon),
            (n * (1.0 - E2) + h) * np.sin(lat),
        ],
        axis=-1,
    )


def enu_closed_form(lat0, lon0, h0, lat, lon, h):
    """ENU by rotating the ECEF offset into the local east, north, up axes.  (N,) -> (N, 3)"""
    phi, lam = np.radians(lat0), np.radians(lon0)
    rot = np.array(
        [
            [-np.sin(lam), np.cos(lam), 0.0],
            [-np.sin(phi) * np.cos(lam), -np.sin(phi) * np.sin(lam), np.cos(phi)],
            [np.cos(phi) * np.cos(lam), np.cos(phi) * np.sin(lam), np.sin(phi)],
        ]
    )
    d = ecef(lat, lon, h) - ecef(np.array([lat0]), np.array([lon0]), np.array([h0]))
    return d @ rot.T


REFERENCES = [
    (49.0128, 2.55, 119.48),  # Paris-CDG
    (47.449889, -122.311778, 131.77),  # Seattle
    (-33.9461, 151.1772, 6.4),  # Sydney: southern hemisphere, east
    (64.13, -21.94, 52.0),  # Reykjavik: high latitude
    (0.5, 179.9, 10.0),  # equator by the antimeridian
]


@pytest.mark.parametrize("lat0, lon0, h0", REFERENCES)
def test_forward_matches_closed_form_to_millimetres(lat0, lon0, h0):
    rng = np.random.default_rng(abs(int(lat0 * 1000)))
    n = 5000
    # Points within ~2 degrees (~220 km) and 0-15 km up: the terminal area and beyond.
    lat = lat0 + rng.uniform(-2.0, 2.0, n)
    lon = lon0 + rng.uniform(-2.0, 2.0, n)
    h = rng.uniform(-100.0, 15000.0, n)
    frame = ENUFrame(lat0, lon0, h0)
    x, y, up = frame.forward(lat, lon, h)
    expected = enu_closed_form(lat0, lon0, h0, lat, lon, h)
    assert np.max(np.abs(np.column_stack([x, y, up]) - expected)) < 1e-3


@pytest.mark.parametrize("lat0, lon0, h0", REFERENCES)
def test_round_trip(lat0, lon0, h0):
    rng = np.random.default_rng(7)
    frame = ENUFrame(lat0, lon0, h0)
    x, y, up = (
        rng.uniform(-150e3, 150e3, 2000),
        rng.uniform(-150e3, 150e3, 2000),
        rng.uniform(-2e3, 12e3, 2000),
    )
    lat, lon, h = frame.inverse(x, y, up)
    x2, y2, up2 = frame.forward(lat, lon, h)
    assert (
        np.max(np.abs(np.column_stack([x2 - x, y2 - y, up2 - up]))) < 1e-5
    )  # PROJ inverts the geocentric step iteratively (~2 um)
    # and geodetic -> ENU -> geodetic
    lat3, lon3, h3 = frame.inverse(*frame.forward(lat, lon, h))
    assert np.max(np.abs(lat3 - lat)) < 1e-10
    assert np.max(np.abs(((lon3 - lon) + 180) % 360 - 180)) < 1e-10
    assert np.max(np.abs(h3 - h)) < 1e-5


def test_reference_point_is_origin_and_axes_point_east_north():
    frame = ENUFrame(49.0, 2.5, 100.0)
    x, y, up = frame.forward(49.0, 2.5, 100.0)
    assert abs(x) < 1e-6 and abs(y) < 1e-6 and abs(up) < 1e-6
    x, y, _ = frame.forward(49.0, 2.51, 100.0)  # a little east
    assert x > 0 and abs(y) < 1.0
    x, y, _ = frame.forward(49.01, 2.5, 100.0)  # a little north
    assert y > 0 and abs(x) < 1e-6


def test_shapes_broadcast_and_scalars():
    frame = ENUFrame(49.0, 2.5, 0.0)
    lat = np.full((3, 4), 49.1)
    x, y, up = frame.forward(lat, 2.6, 0.0)
    assert x.shape == y.shape == up.shape == (3, 4)
    assert np.all(x == x[0, 0])
    lat2, lon2, h2 = frame.inverse(x, y, up)
    assert lat2.shape == (3, 4) and np.allclose(lat2, 49.1)
    # scalars in, 0-d arrays out, the same values as the broadcast call
    xs, ys, ups = frame.forward(49.1, 2.6, 0.0)
    assert np.ndim(xs) == np.ndim(ys) == np.ndim(ups) == 0
    assert float(xs) == x[0, 0] and float(ys) == y[0, 0]
    assert np.allclose(lon2, 2.6) and np.allclose(h2, 0.0, atol=1e-6)


@pytest.mark.parametrize(
    "args",
    [(91.0, 0.0, 0.0), (float("nan"), 0.0, 0.0), (0.0, 400.0, 0.0), (0.0, 0.0, float("inf"))],
)
def test_bad_reference_point(args):
    with pytest.raises(ValueError):
        ENUFrame(*args)
