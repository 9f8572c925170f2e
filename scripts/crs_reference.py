#!/usr/bin/env python3
"""Reference coordinates from pyproj (PROJ) for canopus's CRS tests.

Reads JSON {"CODE": "proj string", ...} on stdin. For each EPSG code it samples a 4 x 4 grid of
longitude/latitude inside the CRS's area of use and writes one JSON object per point:
  code, lon, lat            the point on the CRS's own geodetic datum (degrees)
  x, y                      its grid coordinates, from PROJ's EPSG definition
  wgs_lon, wgs_lat          WGS84 of (lon, lat) through the datum of the given proj string
  named                     true when that datum is a name (+datum=potsdam, OSGB36) that PROJ 9
                            resolves to a grid or to nothing, so its shift is not comparable
  best_lon, best_lat        WGS84 of (x, y) through PROJ's own choice of transformation
  areal, convergence        PROJ's areal scale and meridian convergence (degrees) there
"""
import json
import sys

from pyproj import CRS, Proj, Transformer

WGS84 = "+proj=longlat +datum=WGS84 +no_defs"
DATUM_KEYS = ("+ellps=", "+datum=", "+towgs84=", "+a=", "+b=", "+rf=", "+f=", "+nadgrids=")
SAME_AS_WGS84 = ("+datum=WGS84", "+datum=NAD83")


def datum_of(proj4):
    """The geographic CRS of a proj string's datum, and whether that datum is only a name."""
    keys = [t for t in proj4.split() if t.startswith(DATUM_KEYS)]
    named = any(t.startswith("+datum=") and t not in SAME_AS_WGS84 for t in keys)
    return "+proj=longlat " + " ".join(keys) + " +no_defs", named


def samples(crs):
    a = crs.area_of_use
    w, s, e, n = a.west, a.south, a.east, a.north
    if e < w:  # the area crosses the antimeridian
        e += 360.0
    fx = [0.15, 0.4, 0.6, 0.85]
    for i in fx:
        for j in fx:
            lon = w + (e - w) * i
            yield (lon - 360.0 if lon > 180.0 else lon), s + (n - s) * j


def main():
    defs = json.load(sys.stdin)
    for code, proj4 in defs.items():
        crs = CRS.from_epsg(int(code))
        fwd = Transformer.from_crs(crs.geodetic_crs, crs, always_xy=True)
        geodetic, named = datum_of(proj4)
        own = Transformer.from_crs(CRS.from_proj4(geodetic), WGS84, always_xy=True)
        best = Transformer.from_crs(crs, "EPSG:4326", always_xy=True)
        proj = Proj(crs)
        for lon, lat in samples(crs):
            x, y = fwd.transform(lon, lat)
            wl, wb = own.transform(lon, lat)
            bl, bb = best.transform(x, y)
            f = proj.get_factors(lon, lat)
            row = dict(code=int(code), lon=lon, lat=lat, x=x, y=y, wgs_lon=wl, wgs_lat=wb, named=named,
                       best_lon=bl, best_lat=bb, areal=f.areal_scale, convergence=f.meridian_convergence)
            print(json.dumps(row))


if __name__ == "__main__":
    main()
