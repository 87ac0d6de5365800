//! Control signals of a clip, sampled at the frames from the ego simulation, following
//! the conventions of RAG-Driver's processed BDD-X (docs/signals.md):
//! - `speed`: m/s at each frame;
//! - `acceleration`: the gradient of speed (m/s^2), as `numpy.gradient(speed, dt)`:
//!   central differences inside, one-sided differences at both ends;
//! - `course`: heading change from the previous frame in degrees (first value 0),
//!   wrapped to +-180, positive to the right (clockwise, like compass headings);
//! - `curvature`: signed curvature of the driven path at the frame (1/m), same sign
//!   convention as course.

use crate::geom::Pose;
use crate::scenario::Scene;
use crate::{FRAMES, FRAME_INTERVAL};

#[derive(Debug, Clone, PartialEq)]
pub struct Signals {
    pub speed: [f32; FRAMES],
    pub curvature: [f32; FRAMES],
    pub acceleration: [f32; FRAMES],
    pub course: [f32; FRAMES],
}

/// The ego poses at the frames and the signals they give.
pub fn simulate(scene: &Scene) -> ([Pose; FRAMES], Signals) {
    let times: [f32; FRAMES] = std::array::from_fn(|i| i as f32 * FRAME_INTERVAL);
    let poses = times.map(|t| scene.ego_pose(t));
    let speed = times.map(|t| scene.ego_speed.speed(t));
    let signals = Signals {
        speed,
        curvature: poses.map(|p| p.curvature),
        acceleration: gradient(&speed, FRAME_INTERVAL),
        course: std::array::from_fn(|i| {
            if i == 0 {
                0.0
            } else {
                heading_change_deg(poses[i - 1].heading, poses[i].heading)
            }
        }),
    };
    (poses, signals)
}

impl Signals {
    /// The signals of the mirrored world (left-hand traffic): turns change sign.
    pub fn mirrored(&self) -> Signals {
        Signals {
            speed: self.speed,
            curvature: self.curvature.map(|k| -k),
            acceleration: self.acceleration,
            course: self.course.map(|c| -c),
        }
    }
}

fn gradient(v: &[f32; FRAMES], dt: f32) -> [f32; FRAMES] {
    std::array::from_fn(|i| match i {
        0 => (v[1] - v[0]) / dt,
        i if i == FRAMES - 1 => (v[i] - v[i - 1]) / dt,
        i => (v[i + 1] - v[i - 1]) / (2.0 * dt),
    })
}

fn heading_change_deg(from: f32, to: f32) -> f32 {
    let d = (to - from).to_degrees();
    (d + 180.0).rem_euclid(360.0) - 180.0
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn gradient_matches_numpy() {
        let v = [0.0, 1.0, 4.0, 9.0, 16.0, 25.0, 36.0, 49.0];
        // numpy.gradient(v, 0.5)
        let expected = [2.0, 4.0, 8.0, 12.0, 16.0, 20.0, 24.0, 26.0];
        assert_eq!(gradient(&v, 0.5), expected);
    }

    #[test]
    fn heading_change_wraps() {
        assert!((heading_change_deg(3.1, -3.1) - (std::f32::consts::TAU - 6.2).to_degrees()).abs() < 0.01);
        assert!((heading_change_deg(0.0, 0.1) - 5.7296).abs() < 0.001);
    }
}
