"""What a waypoint's depth means over long distances: prints the two tables of
docs/missions.md ("Geodetic missions"). Run: python docs/scripts/geodetic_depth.py (needs
the geo extra; about a second).

1. A point at constant depth, d north of the origin: its NED z minus its depth (pymap3d),
   against d^2 / (2 M), M the meridian's radius of curvature at the origin.
2. A rest-to-rest leg of length L between two waypoints at one depth: the compiled path is
   the chord in NED; the depth (ned2geodetic) at its middle minus the waypoints' depth,
   against L^2 / (8 M).
"""

from __future__ import annotations

import math

import numpy as np

from auvtrack.guidance.geodetic import GeodeticOrigin, geodetic_to_ned, ned_to_geodetic

LAT0, LON0, DEPTH = 78.23, 15.40, 25.0
A, F = 6378137.0, 1.0 / 298.257223563
E2 = F * (2.0 - F)


def main() -> None:
    origin = GeodeticOrigin(LAT0, LON0, 0.0)
    s = math.sin(math.radians(LAT0))
    m_radius = A * (1 - E2) / (1 - E2 * s * s) ** 1.5
    print(f"origin {LAT0} N {LON0} E; depth {DEPTH} m; meridian radius M = {m_radius:.0f} m")
    print()
    print("| d [km] | z - depth [m] | d^2 / (2 M) [m] |")
    print("|---|---|---|")
    for d_km in (0.1, 1.0, 2.0, 5.0, 10.0, 20.0, 50.0):
        lat = LAT0 + math.degrees(d_km * 1e3 / m_radius)
        p = geodetic_to_ned([lat], [LON0], [DEPTH], origin)[0]
        print(f"| {d_km:g} | {p[2] - DEPTH:.4g} | {(d_km * 1e3) ** 2 / (2 * m_radius):.4g} |")
    print()
    print("| leg L [km] | depth at mid-leg - waypoint depth [m] | L^2 / (8 M) [m] |")
    print("|---|---|---|")
    for l_km in (0.5, 1.0, 2.0, 5.0, 10.0, 20.0):
        half = math.degrees(0.5 * l_km * 1e3 / m_radius)
        ends = geodetic_to_ned([LAT0 - half, LAT0 + half], [LON0, LON0], [DEPTH, DEPTH], origin)
        mid = ends.mean(axis=0)
        _, _, h = ned_to_geodetic(mid[None, :], origin)
        sag = float(-h[0]) - DEPTH
        print(f"| {l_km:g} | {sag:.4g} | {(l_km * 1e3) ** 2 / (8 * m_radius):.4g} |")
    assert np.isfinite(sag)


if __name__ == "__main__":
    main()
