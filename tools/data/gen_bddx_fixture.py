"""Writes a tiny BDD-X-format data set under fixtures/data/bddx/ (run by hand, never by tests).

    /opt/refenv/bin/python tools/data/gen_bddx_fixture.py

Files: annotations.csv (BDD-X-Annotations_v1.csv layout), info/{video}.json (BDD100K
info layout: startTime + 1 Hz locations), videos/{video}.mov (empty placeholders: the
importer only needs them to exist), and expected.json: the 8-value signals of each
importable segment, computed here with NumPy from ADAPT's formulas (`lla2flat`,
`get_equally_spaced_points`, `compute_curvature`, `preprocess_course`, `np.gradient`)
and the importer's documented resampling (np.interp at linspace(start, end, 32)[::4]).

Cases: a turning, accelerating drive across north (two good segments, one running past
the end of the track, one incomplete, one after the track), a video without info file,
a video without video file, a track with one location, a row without video, and a
repeated row.
"""
import csv
import json
import math
import pathlib

import numpy as np

OUT = pathlib.Path(__file__).resolve().parents[2] / "fixtures" / "data" / "bddx"
START_MS = 1_500_000_000_000


def lla2flat(lat, lon, lat0, lon0):
    R, f = 6378137.0, 0.00335281066474748071
    lat_p, lon_p, lat_o, lon_o = map(math.radians, (lat, lon, lat0, lon0))
    ff = 2.0 * f - f ** 2
    s = math.sin(lat_o)
    rn = R / math.sqrt(1 - ff * s ** 2)
    rm = rn * ((1 - ff) / (1 - ff * s ** 2))
    d_north = (lat_p - lat_o) / math.atan2(1, rm)
    d_east = (lon_p - lon_o) / math.atan2(1, rn * math.cos(lat_o))
    return d_north, -d_east


def curvature_along(xs, ys):
    d = np.diff(np.array([xs, ys]), axis=1)
    cum = np.concatenate(([0], (np.hypot(d[0], d[1]) + 0.001).cumsum()))
    steps = np.concatenate((range(int(np.floor(cum[-1])) + 1), [cum[-1]]))
    px, py = np.interp(steps, cum, xs), np.interp(steps, cum, ys)
    dx, dy = np.gradient(px), np.gradient(py)
    ddx, ddy = np.gradient(dx), np.gradient(dy)
    denom = np.sqrt(dx * dx + dy * dy) ** 3
    raw = np.where(denom <= 0.001, 0.0, (dx * ddy - ddx * dy) / np.maximum(denom, 0.001))
    return np.interp(cum, steps, raw)


def unwrap(course):
    c = np.array(course, dtype=float)
    for i in range(1, len(c)):
        if c[i] - c[i - 1] > 180:
            c[i:] -= 360
        elif c[i] - c[i - 1] < -180:
            c[i:] += 360
    return c


def drive(seconds):
    """A drive that speeds up from 2 to 12 m/s while turning right across north."""
    lat, lon = 37.7749, -122.4194
    locations = []
    heading = 340.0
    for t in range(seconds):
        speed = 2.0 + 10.0 * t / (seconds - 1)
        locations.append({"timestamp": START_MS + 1000 * t + 120, "latitude": lat, "longitude": lon,
                          "course": round(heading % 360.0, 3), "speed": round(speed, 3), "accuracy": 5.0})
        heading += 2.5 if t < seconds // 2 else -1.0
        dist = speed
        lat += dist * math.cos(math.radians(heading)) / 111_111.0
        lon += dist * math.sin(math.radians(heading)) / (111_111.0 * math.cos(math.radians(lat)))
    return {"startTime": START_MS, "endTime": START_MS + 1000 * seconds, "locations": locations}


def expected_signals(info, start, end):
    locs = info["locations"]
    t = np.array([(l["timestamp"] - info["startTime"]) / 1000.0 for l in locs])
    speed = np.array([l["speed"] for l in locs])
    accel = np.gradient(speed, t)
    course = unwrap([l["course"] for l in locs])
    lat0, lon0 = locs[0]["latitude"], locs[0]["longitude"]
    xs, ys = zip(*[lla2flat(l["latitude"], l["longitude"], lat0, lon0) for l in locs])
    curv = curvature_along(np.array(xs), np.array(ys))
    times = np.linspace(start, end, 32)[::4]
    heading = np.interp(times, t, course)
    dcourse = [0.0] + [((b - a + 180.0) % 360.0) - 180.0 for a, b in zip(heading[:-1], heading[1:])]
    return {"speed": np.interp(times, t, speed).tolist(), "curvature": np.interp(times, t, curv).tolist(),
            "acceleration": np.interp(times, t, accel).tolist(), "course": dcourse}


def main():
    (OUT / "info").mkdir(parents=True, exist_ok=True)
    (OUT / "videos").mkdir(parents=True, exist_ok=True)
    url = "https://s3-us-west-2.amazonaws.com/sq8geewpqu/samples-1k/{}.mov"
    turning = drive(40)
    infos = {"0001a-turning": turning, "0003c-novideo": drive(12), "0004d-onefix": {"startTime": START_MS, "locations": turning["locations"][:1]}}
    for name, info in infos.items():
        (OUT / "info" / f"{name}.json").write_text(json.dumps(info))
    for name in ["0001a-turning", "0002b-noinfo", "0004d-onefix"]:
        (OUT / "videos" / f"{name}.mov").write_bytes(b"")

    header = ["HITId", "Input.Video"] + [f"Answer.{k}{f}" for k in range(1, 16) for f in ("start", "end", "action", "justification")]
    def row(video, segments):
        r = {"HITId": "H" + video[:4], "Input.Video": url.format(video) if video else ""}
        for k, (s, e, a, j) in segments.items():
            r.update({f"Answer.{k}start": s, f"Answer.{k}end": e, f"Answer.{k}action": a, f"Answer.{k}justification": j})
        return r
    rows = [
        row("0001a-turning", {
            1: ("0", "8", "The car accelerates", "because the road is clear, and the light is green"),
            2: ("10", "20", "The car turns right", "to follow the road"),
            3: ("35", "45", "The car keeps speeding up", "because traffic is moving"),
            4: ("", "30", "The car slows", "because of a pedestrian"),
            5: ("50", "55", "The car stops", "because the light is red"),
        }),
        row("0002b-noinfo", {1: ("0", "5", "The car is stopped", "because it is parked")}),
        row("0003c-novideo", {1: ("1", "6", "The car drives forward", "because the lane is free")}),
        row("0004d-onefix", {1: ("0", "4", "The car waits", "for the light")}),
        row("", {1: ("0", "4", "The car waits", "for the light")}),
        row("0001a-turning", {1: ("0", "8", "duplicate", "duplicate")}),
    ]
    with open(OUT / "annotations.csv", "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=header)
        writer.writeheader()
        writer.writerows(rows)
    expected = {"0001a-turning_1": expected_signals(turning, 0, 8), "0001a-turning_2": expected_signals(turning, 10, 20),
                "0001a-turning_3": expected_signals(turning, 35, 45)}
    (OUT / "expected.json").write_text(json.dumps(expected, indent=1))
    print("wrote", OUT)


if __name__ == "__main__":
    main()
