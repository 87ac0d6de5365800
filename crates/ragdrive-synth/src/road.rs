//! Roads: a centre path, lanes on each side of it, optional parking strips, kerbs and
//! sidewalks, and optional intersection-approach markings (stop line, crosswalk).
//!
//! Lateral offsets `d` are measured from the centre line, positive to the right of the
//! road's direction. The "forward" lanes (same direction as the path, right-hand traffic
//! in the canonical world) are at `d > 0`, numbered from the centre line outwards.

use crate::geom::Path;

pub const LANE_WIDTH: f32 = 3.5;
pub const PARKING_WIDTH: f32 = 2.4;
pub const KERB_WIDTH: f32 = 0.3;
pub const SIDEWALK_WIDTH: f32 = 2.8;
/// Car length, used to keep gaps between vehicles realistic.
pub const CAR_LENGTH: f32 = 4.5;
/// Distance from the camera to the front bumper of the ego car.
pub const EGO_NOSE: f32 = 2.2;

#[derive(Debug, Clone, PartialEq)]
pub struct Road {
    pub centre: Path,
    pub lanes_fwd: u8,
    pub lanes_back: u8,
    pub parking: bool,
    pub approach: Option<Approach>,
}

/// Markings where this road meets a cross road. All positions are arc lengths along
/// the road; the cross road's carriageway starts at `junction_s`.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Approach {
    pub junction_s: f32,
    pub crosswalk: bool,
}

impl Approach {
    /// Start of the (0.4 m deep) stop line for the forward lanes.
    pub fn stop_line_s(&self) -> f32 {
        self.junction_s - 5.0
    }
    /// Longitudinal span of the zebra crossing.
    pub fn crosswalk_span(&self) -> (f32, f32) {
        (self.junction_s - 4.0, self.junction_s - 1.0)
    }
    /// The junction whose stop line is at `stop_line_s`.
    pub fn with_stop_line(stop_line_s: f32, crosswalk: bool) -> Approach {
        Approach { junction_s: stop_line_s + 5.0, crosswalk }
    }
}

impl Road {
    /// Offset of forward lane `lane` (0 = next to the centre line).
    pub fn lane_offset(&self, lane: u8) -> f32 {
        (lane as f32 + 0.5) * LANE_WIDTH
    }
    /// Offset of oncoming lane `lane` (0 = next to the centre line).
    pub fn oncoming_offset(&self, lane: u8) -> f32 {
        -(lane as f32 + 0.5) * LANE_WIDTH
    }
    /// Outer edge of the driving lanes on one side (`side` = +1 right, -1 left), unsigned.
    pub fn lanes_edge(&self, side: f32) -> f32 {
        let lanes = if side > 0.0 { self.lanes_fwd } else { self.lanes_back };
        lanes as f32 * LANE_WIDTH
    }
    /// Outer edge of the carriageway (lanes and parking), unsigned.
    pub fn carriageway_edge(&self, side: f32) -> f32 {
        self.lanes_edge(side) + if self.parking { PARKING_WIDTH } else { 0.0 }
    }
    /// Offset of the middle of the parking strip on one side, signed.
    pub fn parking_offset(&self, side: f32) -> f32 {
        side * (self.lanes_edge(side) + 0.5 * PARKING_WIDTH)
    }
    /// Outer edge of the sidewalk, unsigned.
    pub fn outer_edge(&self, side: f32) -> f32 {
        self.carriageway_edge(side) + KERB_WIDTH + SIDEWALK_WIDTH
    }
    /// Whether a lateral offset lies on the carriageway.
    pub fn on_carriageway(&self, d: f32) -> bool {
        d <= self.carriageway_edge(1.0) && d >= -self.carriageway_edge(-1.0)
    }
}
