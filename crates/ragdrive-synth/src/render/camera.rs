//! The ego camera: a pinhole at the ego position looking along its heading, with the
//! horizon at a fixed row (no pitch), square pixels.

use crate::geom::{Pose, Vec2};

/// Camera height above the road (m).
pub const CAMERA_HEIGHT: f32 = 1.4;
/// Focal length as a fraction of the image width (about 67 degrees horizontal field).
const FOCAL: f32 = 0.75;
/// Row of the horizon as a fraction of the image height from the top.
const HORIZON: f32 = 0.45;

#[derive(Debug, Clone, Copy)]
pub struct Camera {
    pub pose: Pose,
    /// Image side in pixels.
    pub size: usize,
    pub focal: f32,
    pub cx: f32,
    pub cy: f32,
}

impl Camera {
    pub fn new(pose: Pose, size: usize) -> Self {
        let s = size as f32;
        Camera { pose, size, focal: FOCAL * s, cx: 0.5 * s, cy: HORIZON * s }
    }

    /// Forward distance of the road seen at row `v`, if the row is below the horizon.
    pub fn ground_distance(&self, v: f32) -> Option<f32> {
        let dv = (v - self.cy) / self.focal;
        (dv > 0.0).then(|| CAMERA_HEIGHT / dv)
    }

    /// For a pixel position below the horizon: the world point of the road seen there
    /// and its lateral offset from the camera.
    pub fn ground_point(&self, u: f32, v: f32) -> (Vec2, f32) {
        let z = CAMERA_HEIGHT * self.focal / (v - self.cy);
        let x = (u - self.cx) / self.focal * z;
        (self.pose.offset(z, x), x)
    }

    /// Lateral offset and forward distance of a world point in the camera frame.
    pub fn camera_offset(&self, p: Vec2) -> (f32, f32) {
        let rel = p - self.pose.pos;
        (rel.dot(Vec2::right_of(self.pose.heading)), rel.dot(Vec2::heading(self.pose.heading)))
    }

    /// Pixel column of lateral offset `x` at forward distance `z`.
    pub fn column(&self, x: f32, z: f32) -> f32 {
        self.cx + self.focal * x / z
    }

    /// Pixel row of a point `height` metres above the road at forward distance `z`.
    pub fn row(&self, height: f32, z: f32) -> f32 {
        self.cy + self.focal * (CAMERA_HEIGHT - height) / z
    }

    /// World heading (radians, clockwise from +y) of the ray through column `u`.
    pub fn azimuth(&self, u: f32) -> f32 {
        self.pose.heading + ((u - self.cx) / self.focal).atan()
    }
}
