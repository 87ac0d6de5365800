//! Ground-plane geometry of the canonical world: `x` to the right of the ego's initial
//! heading, `y` forward along it, metres. Headings are radians measured from `+y`,
//! clockwise positive (like a compass), so a right turn increases the heading and a
//! positive curvature bends to the right.

use std::ops::{Add, Mul, Sub};

#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Vec2 {
    pub x: f32,
    pub y: f32,
}

impl Vec2 {
    pub const fn new(x: f32, y: f32) -> Self {
        Vec2 { x, y }
    }
    pub fn dot(self, o: Vec2) -> f32 {
        self.x * o.x + self.y * o.y
    }
    pub fn length(self) -> f32 {
        self.dot(self).sqrt()
    }
    /// Unit vector of travel for a heading.
    pub fn heading(theta: f32) -> Vec2 {
        Vec2::new(theta.sin(), theta.cos())
    }
    /// Unit vector pointing to the right of a heading.
    pub fn right_of(theta: f32) -> Vec2 {
        Vec2::new(theta.cos(), -theta.sin())
    }
}

impl Add for Vec2 {
    type Output = Vec2;
    fn add(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x + o.x, self.y + o.y)
    }
}
impl Sub for Vec2 {
    type Output = Vec2;
    fn sub(self, o: Vec2) -> Vec2 {
        Vec2::new(self.x - o.x, self.y - o.y)
    }
}
impl Mul<f32> for Vec2 {
    type Output = Vec2;
    fn mul(self, k: f32) -> Vec2 {
        Vec2::new(self.x * k, self.y * k)
    }
}

/// A point on a path: position, heading and signed curvature (1/m, + = right).
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Pose {
    pub pos: Vec2,
    pub heading: f32,
    pub curvature: f32,
}

impl Pose {
    /// The point `forward` metres ahead and `right` metres to the right of this pose.
    pub fn offset(&self, forward: f32, right: f32) -> Vec2 {
        self.pos + Vec2::heading(self.heading) * forward + Vec2::right_of(self.heading) * right
    }
}

/// One piece of a path. Arcs have a non-zero signed curvature (+ = right).
#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Segment {
    Straight { length: f32 },
    Arc { length: f32, curvature: f32 },
}

impl Segment {
    fn length(&self) -> f32 {
        match *self {
            Segment::Straight { length } | Segment::Arc { length, .. } => length,
        }
    }
}

/// A tangent-continuous path of straights and arcs. It extends as a straight line
/// before its start (negative arc length) and after its last segment.
#[derive(Debug, Clone, PartialEq)]
pub struct Path {
    start: Frame,
    pieces: Vec<Piece>,
    end: Frame,
    total: f32,
}

/// A pose with its unit vectors, precomputed because [`Path::locate`] runs per pixel.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Frame {
    pose: Pose,
    dir: Vec2,
    right: Vec2,
}

impl Frame {
    fn new(pose: Pose) -> Self {
        Frame { pose, dir: Vec2::heading(pose.heading), right: Vec2::right_of(pose.heading) }
    }
}

/// One segment with the frame and arc length where it begins.
#[derive(Debug, Clone, Copy, PartialEq)]
struct Piece {
    seg: Segment,
    at: Frame,
    s0: f32,
}

impl Path {
    pub fn new(pos: Vec2, heading: f32, segments: &[Segment]) -> Path {
        let start = Pose { pos, heading, curvature: 0.0 };
        let mut pieces = Vec::with_capacity(segments.len());
        let mut at = start;
        let mut s = 0.0;
        for &seg in segments {
            pieces.push(Piece { seg, at: Frame::new(at), s0: s });
            at = advance(at, seg, seg.length());
            at.curvature = 0.0;
            s += seg.length();
        }
        Path { start: Frame::new(start), pieces, end: Frame::new(at), total: s }
    }

    /// A single infinite straight line.
    pub fn straight(pos: Vec2, heading: f32) -> Path {
        Path::new(pos, heading, &[])
    }

    /// The pose at arc length `s` (any real number).
    pub fn pose_at(&self, s: f32) -> Pose {
        let straight = Segment::Straight { length: 0.0 };
        if s <= 0.0 {
            return advance(self.start.pose, straight, s);
        }
        for p in &self.pieces {
            if s < p.s0 + p.seg.length() {
                return advance(p.at.pose, p.seg, s - p.s0);
            }
        }
        advance(self.end.pose, straight, s - self.total)
    }

    /// Arc length and signed lateral offset (+ = right of the direction of travel) of
    /// the nearest point of the path to `p`.
    pub fn locate(&self, p: Vec2) -> (f32, f32) {
        let mut best = locate_straight(&self.start, 0.0, f32::NEG_INFINITY, 0.0, p);
        for piece in &self.pieces {
            let cand = match piece.seg {
                Segment::Straight { length } => locate_straight(&piece.at, piece.s0, 0.0, length, p),
                Segment::Arc { length, curvature } => locate_arc(&piece.at, piece.s0, length, curvature, p),
            };
            if cand.2 < best.2 {
                best = cand;
            }
        }
        let tail = locate_straight(&self.end, self.total, 0.0, f32::INFINITY, p);
        if tail.2 < best.2 {
            best = tail;
        }
        (best.0, best.1)
    }
}

/// Moves `pose` by arc length `t` along `seg` (a straight also works for negative `t`).
fn advance(pose: Pose, seg: Segment, t: f32) -> Pose {
    match seg {
        Segment::Straight { .. } => {
            Pose { pos: pose.pos + Vec2::heading(pose.heading) * t, heading: pose.heading, curvature: 0.0 }
        }
        Segment::Arc { curvature: k, .. } => {
            let h0 = pose.heading;
            let h1 = h0 + k * t;
            let delta = Vec2::new((h0.cos() - h1.cos()) / k, (h1.sin() - h0.sin()) / k);
            Pose { pos: pose.pos + delta, heading: h1, curvature: k }
        }
    }
}

/// (arc length, lateral offset, squared distance to the clamped nearest point).
fn locate_straight(f: &Frame, s0: f32, t_min: f32, t_max: f32, p: Vec2) -> (f32, f32, f32) {
    let rel = p - f.pose.pos;
    let t = rel.dot(f.dir);
    let d = rel.dot(f.right);
    let outside = t - t.clamp(t_min, t_max);
    (s0 + t, d, outside * outside + d * d)
}

fn locate_arc(f: &Frame, s0: f32, length: f32, k: f32, p: Vec2) -> (f32, f32, f32) {
    let radius = 1.0 / k.abs();
    let side = k.signum();
    let centre = f.pose.pos + f.right * (radius * side);
    let q0 = f.pose.pos - centre;
    let q = p - centre;
    let r = q.length();
    // Swept angle from q0 to q in the direction of travel (clockwise for right turns).
    let cross = q0.x * q.y - q0.y * q.x;
    let swept = -side * cross.atan2(q0.dot(q));
    let t = swept * radius;
    let d = side * (radius - r);
    let tc = t.clamp(0.0, length);
    let dist2 = if tc == t {
        d * d
    } else {
        let near = advance(f.pose, Segment::Arc { length, curvature: k }, tc).pos;
        let e = p - near;
        e.dot(e)
    };
    (s0 + t, d, dist2)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn close(a: f32, b: f32) -> bool {
        (a - b).abs() < 1e-3
    }

    #[test]
    fn quarter_right_turn_ends_heading_east() {
        let r = 10.0;
        let quarter = std::f32::consts::FRAC_PI_2 * r;
        let path = Path::new(
            Vec2::new(0.0, 0.0),
            0.0,
            &[Segment::Straight { length: 5.0 }, Segment::Arc { length: quarter, curvature: 1.0 / r }],
        );
        let end = path.pose_at(5.0 + quarter);
        assert!(close(end.pos.x, 10.0) && close(end.pos.y, 15.0), "{end:?}");
        assert!(close(end.heading, std::f32::consts::FRAC_PI_2));
        let after = path.pose_at(5.0 + quarter + 3.0);
        assert!(close(after.pos.x, 13.0) && close(after.pos.y, 15.0));
        assert!(close(path.pose_at(-2.0).pos.y, -2.0));
    }

    #[test]
    fn locate_inverts_offset_poses_on_every_piece() {
        let path = Path::new(
            Vec2::new(1.0, -3.0),
            0.2,
            &[
                Segment::Straight { length: 8.0 },
                Segment::Arc { length: 12.0, curvature: -1.0 / 25.0 },
                Segment::Arc { length: 9.0, curvature: 1.0 / 15.0 },
            ],
        );
        for &s in &[-6.0, 3.0, 10.0, 17.0, 24.0, 35.0] {
            for &d in &[-2.5, 0.0, 1.75] {
                let p = path.pose_at(s).offset(0.0, d);
                let (s2, d2) = path.locate(p);
                assert!(close(s2, s) && close(d2, d), "s {s} d {d} -> {s2} {d2}");
            }
        }
    }
}
