#!/usr/bin/env python3
"""Writes a calibration flight of `deptrack simulate` in the layout of the
dissertation's Appendix C1: per row remote x, y, area, master x, y, area,
UTC as a whole-second HH:MM:SS (so five rows share each stamp at the 5 Hz GPS
rate), then the GPS position as ECEF x, y, z metres (or --lla: lat, lon and
MSL feet with --geoid-separation). Each row is a GPS sample; a camera's pixel
is its track linearly interpolated to the sample's time (320, 240, 0 when it
has no detection within 0.1 s). Rows where neither camera sees are left out,
as in the dissertation's flight tables.

  tools/c1_from_sim.py SIM_DIR/calib1 OUT.csv [--header] [--lla --geoid-separation N]
      [--drop-seconds 3]   # drop one row from every third second (logger jitter)

Only the Python standard library is used.
"""

import argparse
import csv
import math
import sys


def parse_utc(text):
    """ISO 8601 UTC stamp -> (day string, seconds of day) with ns precision."""
    day, _, clock = text.rstrip("Z").partition("T")
    h, m, s = clock.split(":")
    whole, _, frac = s.partition(".")
    ns = int((frac + "000000000")[:9]) if frac else 0
    return day, (int(h) * 3600 + int(m) * 60 + int(whole)) * 10**9 + ns


def read_track(path):
    out = []
    with open(path, newline="") as f:
        for row in csv.DictReader(f):
            if row.get("state", "detected") == "none":
                continue
            _, t = parse_utc(row["utc"])
            out.append((t, float(row["u_px"]), float(row["v_px"]), float(row["area_px"])))
    out.sort()
    return out


def pixel_at(track, t, max_gap_ns=100_000_000):
    lo, hi = 0, len(track)
    while lo < hi:  # first index with time >= t
        mid = (lo + hi) // 2
        if track[mid][0] < t:
            lo = mid + 1
        else:
            hi = mid
    if lo < len(track) and track[lo][0] == t:
        return track[lo][1:]
    if lo == 0 or lo == len(track):
        return None
    a, b = track[lo - 1], track[lo]
    if t - a[0] > max_gap_ns or b[0] - t > max_gap_ns:
        return None
    w = (t - a[0]) / (b[0] - a[0])
    return tuple(a[k] + w * (b[k] - a[k]) for k in (1, 2, 3))


def ecef(lat_deg, lon_deg, h_m):
    a, f = 6378137.0, 1 / 298.257223563
    e2 = f * (2 - f)
    lat, lon = math.radians(lat_deg), math.radians(lon_deg)
    n = a / math.sqrt(1 - e2 * math.sin(lat) ** 2)
    return ((n + h_m) * math.cos(lat) * math.cos(lon), (n + h_m) * math.cos(lat) * math.sin(lon),
            (n * (1 - e2) + h_m) * math.sin(lat))


def main():
    ap = argparse.ArgumentParser(description=__doc__.split("\n\n")[0])
    ap.add_argument("flight", help="prefix of the simulate outputs, e.g. out/sim/calib1")
    ap.add_argument("out")
    ap.add_argument("--header", action="store_true", help="write a header row")
    ap.add_argument("--lla", action="store_true", help="truth as lat, lon, MSL feet")
    ap.add_argument("--geoid-separation", type=float, default=0.0, help="N, m (MSL = h - N)")
    ap.add_argument("--drop-seconds", type=int, default=0,
                    help="drop the last row of every k-th second (0 = none)")
    a = ap.parse_args()
    master, remote = read_track(a.flight + "_master.csv"), read_track(a.flight + "_remote.csv")
    rows, detections = [], [0, 0]
    with open(a.flight + "_truth.csv", newline="") as f:
        for row in csv.DictReader(f):
            _, t = parse_utc(row["utc"])
            pm, pr = pixel_at(master, t), pixel_at(remote, t)
            if pm is None and pr is None:
                continue
            detections[0] += pm is not None
            detections[1] += pr is not None
            sec = t // 10**9
            stamp = f"{sec // 3600:02d}:{sec // 60 % 60:02d}:{sec % 60:02d}"
            lat, lon, h = float(row["lat_deg"]), float(row["lon_deg"]), float(row["h_ellipsoid_m"])
            if a.lla:
                truth = [f"{lat:.9f}", f"{lon:.9f}", f"{(h - a.geoid_separation) / 0.3048:.2f}"]
            else:
                truth = [f"{c:.3f}" for c in ecef(lat, lon, h)]
            px = [f"{v:.2f}" for v in (pr or (320, 240, 0))] + \
                 [f"{v:.2f}" for v in (pm or (320, 240, 0))]
            rows.append((sec, px + [stamp] + truth))
    if a.drop_seconds > 0:
        kept, seconds = [], sorted({s for s, _ in rows})
        drop = {s for i, s in enumerate(seconds) if i % a.drop_seconds == a.drop_seconds - 1}
        for i, (s, r) in enumerate(rows):
            last_of_second = i + 1 == len(rows) or rows[i + 1][0] != s
            if not (s in drop and last_of_second):
                kept.append((s, r))
        rows = kept
    with open(a.out, "w", newline="") as f:
        w = csv.writer(f)
        if a.header:
            w.writerow(["Remote X", "Remote Y", "Remote Area", "Master X", "Master Y",
                        "Master Area", "UTC"] +
                       (["lat_deg", "lon_deg", "h_msl_ft"] if a.lla else
                        ["x_ecef_m", "y_ecef_m", "z_ecef_m"]))
        for _, r in rows:
            w.writerow(r)
    print(f"{a.out}: {len(rows)} rows over {len({s for s, _ in rows})} whole-second stamps; "
          f"{detections[0]} master and {detections[1]} remote detections before any drop",
          file=sys.stderr)


if __name__ == "__main__":
    main()
