//! Things in the world besides roads: what they look like ([`Prop`]) and how they move
//! ([`Motion`]) over the clip.

use crate::domain::Rgb;
use crate::geom::Vec2;
use crate::road::Road;
use crate::FRAMES;

/// Speed over time: `v0` until `t_start`, then constant acceleration until the speed
/// reaches `v_min` (braking) or `v_max` (accelerating), then constant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct SpeedProfile {
    pub v0: f32,
    pub accel: f32,
    pub t_start: f32,
    pub v_min: f32,
    pub v_max: f32,
}

impl SpeedProfile {
    pub fn constant(v: f32) -> Self {
        SpeedProfile { v0: v, accel: 0.0, t_start: 0.0, v_min: v, v_max: v }
    }

    pub fn ramp(v0: f32, accel: f32, t_start: f32) -> Self {
        SpeedProfile { v0, accel, t_start, v_min: 0.0, v_max: 30.0 }
    }

    /// Time after `t_start` at which the speed saturates.
    fn ramp_time(&self) -> f32 {
        if self.accel > 0.0 {
            (self.v_max - self.v0).max(0.0) / self.accel
        } else if self.accel < 0.0 {
            (self.v_min - self.v0).min(0.0) / self.accel
        } else {
            0.0
        }
    }

    pub fn speed(&self, t: f32) -> f32 {
        let tau = (t - self.t_start).clamp(0.0, self.ramp_time());
        self.v0 + self.accel * tau
    }

    pub fn accel_at(&self, t: f32) -> f32 {
        let tau = t - self.t_start;
        if tau >= 0.0 && tau < self.ramp_time() {
            self.accel
        } else {
            0.0
        }
    }

    /// Distance travelled from time 0 to `t`.
    pub fn distance(&self, t: f32) -> f32 {
        let before = self.v0 * t.min(self.t_start);
        let tau = (t - self.t_start).max(0.0);
        let ramp = tau.min(self.ramp_time());
        let after = tau - ramp;
        before + self.v0 * ramp + 0.5 * self.accel * ramp * ramp + self.speed(t) * after
    }
}

#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum LightState {
    Red,
    Yellow,
    Green,
}

/// Which side of a vehicle faces the camera.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum View {
    Rear,
    Front,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CarUse {
    /// Parked: all lights off.
    Parked,
    /// In traffic: brake lights when braking or standing, lights on at night.
    Traffic,
    /// Stopped in a lane with blinking hazard lights.
    Hazard,
}

#[derive(Debug, Clone, PartialEq)]
pub enum Prop {
    Car {
        body: Rgb,
        view: View,
        van: bool,
        usage: CarUse,
    },
    Pedestrian {
        shirt: Rgb,
        trousers: Rgb,
    },
    /// A signal head; the state for each frame.
    TrafficLight {
        states: [LightState; FRAMES],
    },
    /// A plain vertical or horizontal bar (poles, mast arms).
    Bar {
        width: f32,
        height: f32,
    },
    StopSign,
    StreetLamp {
        height: f32,
    },
    House {
        wall: Rgb,
        roof: Rgb,
        width: f32,
        height: f32,
        seed: u64,
    },
    Building {
        wall: Rgb,
        width: f32,
        height: f32,
        seed: u64,
    },
    Tree {
        width: f32,
        height: f32,
        seed: u64,
    },
}

impl Prop {
    /// World width and height in metres of the prop's billboard.
    pub fn size(&self) -> (f32, f32) {
        match *self {
            Prop::Car { van: false, .. } => (1.85, 1.5),
            Prop::Car { van: true, .. } => (2.1, 2.5),
            Prop::Pedestrian { .. } => (0.6, 1.75),
            // Signal heads and signs are drawn about 1.5x life size so that they stay
            // legible at 32-64 px.
            Prop::TrafficLight { .. } => (0.6, 1.5),
            Prop::Bar { width, height } => (width, height),
            Prop::StopSign => (1.0, 1.0),
            Prop::StreetLamp { height } => (0.8, height),
            Prop::House { width, height, .. }
            | Prop::Building { width, height, .. }
            | Prop::Tree { width, height, .. } => (width, height),
        }
    }
}

/// Where an actor is over time. Times are seconds from the first frame.
#[derive(Debug, Clone, PartialEq)]
pub enum Motion {
    /// Standing still, the billboard's bottom `elevation` metres above the ground.
    Fixed { pos: Vec2, elevation: f32 },
    /// Driving along `roads[road]` at lateral offset `offset`, starting at arc length
    /// `s0`; `reverse` drives towards decreasing arc length (oncoming traffic).
    OnRoad { road: usize, offset: f32, s0: f32, profile: SpeedProfile, reverse: bool },
    /// Walking in a straight line; at time `t_ref` the walker is at `at_ref`.
    Walk { at_ref: Vec2, t_ref: f32, velocity: Vec2 },
}

#[derive(Debug, Clone, PartialEq)]
pub struct Actor {
    pub prop: Prop,
    pub motion: Motion,
}

/// An actor's situation at one instant.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct ActorState {
    pub pos: Vec2,
    pub elevation: f32,
    pub speed: f32,
    pub accel: f32,
    /// Distance walked (drives the walking animation).
    pub stride: f32,
}

impl Motion {
    pub fn state_at(&self, t: f32, roads: &[Road]) -> ActorState {
        match *self {
            Motion::Fixed { pos, elevation } => ActorState { pos, elevation, speed: 0.0, accel: 0.0, stride: 0.0 },
            Motion::OnRoad { road, offset, s0, profile, reverse } => {
                let dir = if reverse { -1.0 } else { 1.0 };
                let s = s0 + dir * profile.distance(t);
                let pos = roads[road].centre.pose_at(s).offset(0.0, offset);
                ActorState { pos, elevation: 0.0, speed: profile.speed(t), accel: profile.accel_at(t), stride: 0.0 }
            }
            Motion::Walk { at_ref, t_ref, velocity } => ActorState {
                pos: at_ref + velocity * (t - t_ref),
                elevation: 0.0,
                speed: velocity.length(),
                accel: 0.0,
                stride: velocity.length() * t,
            },
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn braking_profile_stops_and_integrates() {
        let p = SpeedProfile::ramp(10.0, -4.0, 0.5);
        assert_eq!(p.speed(0.2), 10.0);
        assert!((p.speed(1.5) - 6.0).abs() < 1e-5);
        assert_eq!(p.speed(10.0), 0.0);
        // 5 m before braking, then 10^2 / (2 * 4) = 12.5 m of braking.
        assert!((p.distance(10.0) - 17.5).abs() < 1e-4);
        assert_eq!(p.accel_at(1.0), -4.0);
        assert_eq!(p.accel_at(4.0), 0.0);
        let c = SpeedProfile::constant(3.0);
        assert!((c.distance(2.0) - 6.0).abs() < 1e-6);
    }
}
