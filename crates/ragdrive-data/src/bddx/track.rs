//! A BDD-X/BDD100K info JSON: the vehicle's GPS track, and the per-sample signals derived
//! from it the way ADAPT's BDD-X preprocessing (`prep_cap.py` and `utils.py`,
//! which RAG-Driver's data builds on) derives them.
//!
//! Info JSON: `{"startTime": ms, "locations": [{"timestamp": ms, "latitude": deg,
//! "longitude": deg, "course": deg, "speed": m/s, ...}, ...]}`.
//! - Time zero is `startTime` when present (the video's start), else the first location's
//!   timestamp; sample times are seconds from there.
//! - Acceleration: `np.gradient(speed, t)` (m/s^2; ADAPT's `np.gradient(speed)` per sample
//!   is the same for the usual 1 Hz tracks).
//! - Curvature: ADAPT's `compute_curvature` on the track converted to flat-earth metres
//!   (`lla2flat` with psi 0, i.e. x north, y west) and resampled at 1 m steps along the path
//!   (`get_equally_spaced_points`), then interpolated back to the samples by path distance.
//!   The resampled path is a polyline through the GPS fixes, so with fixes several metres
//!   apart the turn is concentrated at the fixes, where the value exceeds the geometric
//!   curvature (1.6x to 2.2x for 4 m hops); this is ADAPT's behaviour and is kept.
//! - Course: the recorded heading unwrapped across 0/360 (`preprocess_course`).
//!
//! A track is refused when a location is not a place on Earth (latitude beyond +-90,
//! longitude beyond +-180, non-finite values), when its path is longer than
//! [`MAX_PATH_M`] (the 1 m resampling would otherwise allocate a point per metre of a
//! glitched track), or when a derived value is not finite.

use super::numeric::{gradient, interp};
use crate::textfile::read_text;
use anyhow::{bail, Context, Result};
use serde::Deserialize;
use std::path::Path;

/// The longest path a track may have, in metres: a 40 s BDD-X clip at 100 m/s covers
/// 4 km, so a longer track holds wrong locations.
pub const MAX_PATH_M: f64 = 100_000.0;

/// Per-sample series of one video's track, all of one length (>= 2).
#[derive(Debug, Clone, PartialEq)]
pub struct Track {
    /// Seconds from the video start, strictly increasing.
    pub time: Vec<f64>,
    pub speed: Vec<f64>,
    /// Heading in degrees, unwrapped (continuous across 0/360).
    pub course: Vec<f64>,
    pub acceleration: Vec<f64>,
    pub curvature: Vec<f64>,
}

#[derive(Deserialize)]
struct InfoFile {
    #[serde(rename = "startTime")]
    start_time: Option<f64>,
    locations: Vec<Location>,
}

#[derive(Deserialize)]
struct Location {
    timestamp: f64,
    latitude: f64,
    longitude: f64,
    course: f64,
    speed: f64,
}

/// Reads and derives the track of one info JSON file.
pub fn read_track(path: &Path) -> Result<Track> {
    let text = read_text(path, "info file")?;
    let info: InfoFile =
        serde_json::from_str(&text).with_context(|| format!("info file {} is malformed", path.display()))?;
    track_from_locations(&info).with_context(|| format!("info file {}", path.display()))
}

fn track_from_locations(info: &InfoFile) -> Result<Track> {
    let locations = &info.locations;
    if locations.len() < 2 {
        bail!("track too short: {} location(s), need at least 2", locations.len());
    }
    let t0 = info.start_time.unwrap_or(locations[0].timestamp);
    let time: Vec<f64> = locations.iter().map(|l| (l.timestamp - t0) / 1000.0).collect();
    if let Some(i) = time.iter().position(|t| !t.is_finite()) {
        bail!("locations[{i}]: timestamp {} (start {t0}) is not a finite time", locations[i].timestamp);
    }
    if let Some(i) = (1..time.len()).find(|&i| time[i] <= time[i - 1]) {
        bail!("location timestamps are not increasing at locations[{i}]");
    }
    for (i, l) in locations.iter().enumerate() {
        if ![l.latitude, l.longitude, l.course, l.speed].iter().all(|v| v.is_finite()) {
            bail!("locations[{i}] has a non-finite value");
        }
        if l.latitude.abs() > 90.0 || l.longitude.abs() > 180.0 {
            bail!("locations[{i}]: latitude {} / longitude {} is not a place on Earth", l.latitude, l.longitude);
        }
    }
    let speed: Vec<f64> = locations.iter().map(|l| l.speed).collect();
    let acceleration = gradient(&speed, Some(&time));
    let course = unwrap_course(locations.iter().map(|l| l.course));
    let (lat0, lon0) = (locations[0].latitude, locations[0].longitude);
    let (xs, ys): (Vec<f64>, Vec<f64>) =
        locations.iter().map(|l| lla2flat(l.latitude, l.longitude, lat0, lon0)).unzip();
    let curvature = path_curvature(&xs, &ys)?;
    for (name, series) in [("acceleration", &acceleration), ("course", &course), ("curvature", &curvature)] {
        if let Some(i) = series.iter().position(|v| !v.is_finite()) {
            bail!("locations[{i}]: the derived {name} is not finite (timestamps too close or locations too far apart)");
        }
    }
    Ok(Track { time, speed, course, acceleration, curvature })
}

/// `preprocess_course`: whenever consecutive headings jump by more than 180 degrees, the
/// rest of the series is shifted by 360 so it stays continuous.
fn unwrap_course(course: impl Iterator<Item = f64>) -> Vec<f64> {
    let mut out: Vec<f64> = Vec::new();
    let mut offset = 0.0;
    let mut previous_raw: Option<f64> = None;
    for raw in course {
        if let Some(prev) = previous_raw {
            let jump = raw - prev;
            if jump > 180.0 {
                offset -= 360.0;
            } else if jump < -180.0 {
                offset += 360.0;
            }
        }
        out.push(raw + offset);
        previous_raw = Some(raw);
    }
    out
}

/// ADAPT's `lla2flat((lat, lon, alt), (lat0, lon0), psio = 0, href)` x/y in metres:
/// WGS84 radii of curvature at the reference latitude; returns (north, -east).
fn lla2flat(lat: f64, lon: f64, lat0: f64, lon0: f64) -> (f64, f64) {
    const R: f64 = 6378137.0;
    #[allow(clippy::excessive_precision)] // digits as ADAPT spells them
    const F: f64 = 0.00335281066474748071;
    let (lat_r, lon_r) = (lat.to_radians(), lon.to_radians());
    let (lat0_r, lon0_r) = (lat0.to_radians(), lon0.to_radians());
    let ff = 2.0 * F - F * F;
    let sin_lat = lat0_r.sin();
    let rn = R / (1.0 - ff * sin_lat * sin_lat).sqrt();
    let rm = rn * ((1.0 - ff) / (1.0 - ff * sin_lat * sin_lat));
    let d_north = (lat_r - lat0_r) / 1f64.atan2(rm);
    let d_east = (lon_r - lon0_r) / 1f64.atan2(rn * lat0_r.cos());
    (d_north, -d_east)
}

/// Curvature at each track sample: `get_equally_spaced_points` (1 m steps along the path,
/// each hop lengthened by 1 mm as in ADAPT), `compute_curvature` there, then linear
/// interpolation back to the samples' path distances. Refuses a path longer than
/// [`MAX_PATH_M`] (or of no finite length).
fn path_curvature(xs: &[f64], ys: &[f64]) -> Result<Vec<f64>> {
    let mut cumulative = vec![0.0];
    for i in 1..xs.len() {
        let hop = (xs[i] - xs[i - 1]).hypot(ys[i] - ys[i - 1]) + 0.001;
        cumulative.push(cumulative[i - 1] + hop);
    }
    let total = cumulative[cumulative.len() - 1];
    if !total.is_finite() || total > MAX_PATH_M {
        bail!(
            "the GPS track is {total:.0} m long, more than the {MAX_PATH_M} m a clip's track can cover; \
             its locations are wrong"
        );
    }
    let mut steps: Vec<f64> = (0..=total.floor() as usize).map(|d| d as f64).collect();
    steps.push(total);
    let px: Vec<f64> = steps.iter().map(|d| interp(*d, &cumulative, xs)).collect();
    let py: Vec<f64> = steps.iter().map(|d| interp(*d, &cumulative, ys)).collect();
    let raw = compute_curvature(&px, &py);
    Ok(cumulative.iter().map(|d| interp(*d, &steps, &raw)).collect())
}

/// ADAPT's `compute_curvature`: `(x' y'' - x'' y') / |v|^3` with `np.gradient` over the
/// point index; 0 where `|v|^3 <= 0.001`.
fn compute_curvature(x: &[f64], y: &[f64]) -> Vec<f64> {
    let (dx, dy) = (gradient(x, None), gradient(y, None));
    let (ddx, ddy) = (gradient(&dx, None), gradient(&dy, None));
    (0..x.len())
        .map(|i| {
            let denom = (dx[i] * dx[i] + dy[i] * dy[i]).sqrt().powi(3);
            if denom <= 0.001 {
                0.0
            } else {
                (dx[i] * ddy[i] - ddx[i] * dy[i]) / denom
            }
        })
        .collect()
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn course_unwraps_across_north() {
        let c = unwrap_course([350.0, 355.0, 2.0, 10.0, 355.0].into_iter());
        assert_eq!(c, [350.0, 355.0, 362.0, 370.0, 355.0]);
    }

    #[test]
    fn densely_sampled_circle_has_curvature_one_over_radius() {
        // Radius 50 m sampled every 0.5 degrees (0.44 m chords), anticlockwise in (x, y).
        let (xs, ys): (Vec<f64>, Vec<f64>) =
            (0..200).map(|i| (i as f64 * 0.5).to_radians()).map(|a| (50.0 * a.cos(), 50.0 * a.sin())).unzip();
        let k = path_curvature(&xs, &ys).unwrap();
        for v in &k[10..k.len() - 10] {
            assert!((v - 0.02).abs() < 1e-3, "{v}");
        }
        // Straight line: zero curvature.
        let line: Vec<f64> = (0..10).map(|i| i as f64 * 7.0).collect();
        assert!(path_curvature(&line, &[0.0; 10]).unwrap().iter().all(|v| v.abs() < 1e-9));
    }

    #[test]
    fn coarse_samples_concentrate_the_turn_at_the_vertices_as_adapt_does() {
        // 5 degree turns every 4.4 m: the 1 m resampling puts the whole turn at the
        // vertices, where the value is 1.6 to 2.2 times the geometric 0.02.
        let (xs, ys): (Vec<f64>, Vec<f64>) =
            (0..40).map(|i| (i as f64 * 5.0).to_radians()).map(|a| (50.0 * a.cos(), 50.0 * a.sin())).unzip();
        let k = path_curvature(&xs, &ys).unwrap();
        assert!(k[3..37].iter().all(|v| (0.03..0.045).contains(v)), "{k:?}");
    }

    #[test]
    fn a_track_with_impossible_locations_is_refused() {
        let location =
            |t: f64, lat: f64| Location { timestamp: t, latitude: lat, longitude: 10.0, course: 0.0, speed: 1.0 };
        let track = |locations| track_from_locations(&InfoFile { start_time: None, locations });
        let err = track(vec![location(0.0, 10.0), location(1000.0, 95.0)]).unwrap_err().to_string();
        assert!(err.contains("locations[1]") && err.contains("not a place on Earth"), "{err}");
        // Valid places, but a glitch that jumps across the planet and back.
        let err = track(vec![location(0.0, 10.0), location(1000.0, -80.0), location(2000.0, 10.0)]).unwrap_err();
        assert!(err.to_string().contains("m long, more than the 100000 m"), "{err}");
        let err = track(vec![location(-1e308, 10.0), location(1e308, 10.0)]).unwrap_err().to_string();
        assert!(err.contains("not a finite time"), "{err}");
    }

    #[test]
    fn lla2flat_gives_metres_north_and_west() {
        let (x, y) = lla2flat(37.001, -122.0, 37.0, -122.0);
        assert!((x - 111.0).abs() < 0.5, "{x}");
        assert!(y.abs() < 1e-9);
        let (x, y) = lla2flat(37.0, -121.999, 37.0, -122.0);
        assert!(x.abs() < 1e-9 && (y + 88.9).abs() < 0.5, "{y}");
    }
}
