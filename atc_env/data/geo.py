"""A local east-north-up (ENU) frame on the WGS-84 ellipsoid, built on pyproj.

The frame is the tangent plane at a reference point (an airport): x east, y north, up along
the ellipsoid normal, metres. pyproj does the work offline through a PROJ pipeline
(geodetic -> geocentric Cartesian -> topocentric), which converts about 1e6 points in 0.1 s.

Note for callers: the topocentric `up` is NOT the height above the airport. The tangent plane
drops away from the Earth (about 950 m at 110 km), so the data pipeline takes z as altitude
minus the airport elevation and uses only x, y from here (docs/architecture.md, "Design facts").
"""

from __future__ import annotations

import numpy as np
from pyproj import Transformer


class ENUFrame:
    """East-north-up frame at (lat0_deg, lon0_deg, h0_m); h0 is the ellipsoidal height."""

    def __init__(self, lat0_deg: float, lon0_deg: float, h0_m: float = 0.0) -> None:
        lat0_deg, lon0_deg, h0_m = float(lat0_deg), float(lon0_deg), float(h0_m)
        if not (np.isfinite(lat0_deg) and -90.0 <= lat0_deg <= 90.0):
            raise ValueError(f"ENUFrame: latitude {lat0_deg} is not in [-90, 90] degrees")
        if not (np.isfinite(lon0_deg) and -180.0 <= lon0_deg <= 360.0):
            raise ValueError(f"ENUFrame: longitude {lon0_deg} is not in [-180, 360] degrees")
        if not np.isfinite(h0_m):
            raise ValueError(f"ENUFrame: reference height {h0_m} is not finite")
        self.lat0_deg = lat0_deg
        self.lon0_deg = lon0_deg
        self.h0_m = h0_m
        self.pipeline = (
            "+proj=pipeline +step +proj=cart +ellps=WGS84 "
            f"+step +proj=topocentric +ellps=WGS84 +lat_0={lat0_deg!r} +lon_0={lon0_deg!r} "
            f"+h_0={h0_m!r}"
        )
        self._transformer = Transformer.from_pipeline(self.pipeline)

    def __repr__(self) -> str:
        return f"ENUFrame(lat0_deg={self.lat0_deg}, lon0_deg={self.lon0_deg}, h0_m={self.h0_m})"

    def __reduce__(self):  # the pyproj transformer is rebuilt, not pickled
        return (ENUFrame, (self.lat0_deg, self.lon0_deg, self.h0_m))

    def forward(self, lat_deg, lon_deg, h_m=0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Geodetic (degrees, metres) -> ENU (x, y, up) metres; any broadcastable shapes."""
        lat, lon, h = np.broadcast_arrays(
            np.asarray(lat_deg, dtype=np.float64),
            np.asarray(lon_deg, dtype=np.float64),
            np.asarray(h_m, dtype=np.float64),
        )
        # PROJ takes longitude first for this pipeline; copies because pyproj may write in place.
        x, y, up = self._transformer.transform(lon.copy(), lat.copy(), h.copy())
        return (
            np.asarray(x, dtype=np.float64),
            np.asarray(y, dtype=np.float64),
            np.asarray(up, dtype=np.float64),
        )

    def inverse(self, x_m, y_m, up_m=0.0) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """ENU (x, y, up) metres -> geodetic (lat_deg, lon_deg, h_m); any broadcastable shapes."""
        x, y, up = np.broadcast_arrays(
            np.asarray(x_m, dtype=np.float64),
            np.asarray(y_m, dtype=np.float64),
            np.asarray(up_m, dtype=np.float64),
        )
        lon, lat, h = self._transformer.transform(
            x.copy(), y.copy(), up.copy(), direction="INVERSE"
        )
        return (
            np.asarray(lat, dtype=np.float64),
            np.asarray(lon, dtype=np.float64),
            np.asarray(h, dtype=np.float64),
        )
