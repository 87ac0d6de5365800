//! A clip's world: roads, the ego car's path and speed, and the other actors, built in
//! the canonical right-hand-traffic frame (see [`crate::geom`]) for one behaviour.

mod behaviours;
mod decor;
mod parts;

use crate::actor::{Actor, SpeedProfile};
use crate::domain::Style;
use crate::geom::{Path, Pose};
use crate::kind::{Facts, Kind};
use crate::rng::Rng;
use crate::road::Road;

/// Everything needed to simulate and render one clip.
#[derive(Debug, Clone)]
pub struct Scene {
    pub roads: Vec<Road>,
    pub ego_path: Path,
    /// Arc length along `ego_path` of the ego car at time 0.
    pub ego_s0: f32,
    pub ego_speed: SpeedProfile,
    pub actors: Vec<Actor>,
    /// Behaviour and cue in the canonical (right-hand) frame.
    pub facts: Facts,
    /// Seed for world-fixed textures (asphalt grain, windows, skyline).
    pub texture_seed: u64,
}

impl Scene {
    /// The camera's pose at time `t` (seconds from the first frame).
    pub fn ego_pose(&self, t: f32) -> Pose {
        self.ego_path
            .pose_at(self.ego_s0 + self.ego_speed.distance(t))
    }
}

/// Builds a scene whose ego car performs `kind` (canonical frame).
pub fn build(kind: Kind, style: &Style, rng: &mut Rng) -> Scene {
    let texture_seed = rng.next_u64();
    let mut plan = match kind {
        Kind::Accelerate => behaviours::accelerate(style, rng),
        Kind::Decelerate => behaviours::decelerate(style, rng),
        Kind::Stop => behaviours::stop(style, rng),
        Kind::Keep => behaviours::keep(style, rng),
        Kind::TurnLeft | Kind::TurnRight => behaviours::turn(kind, style, rng),
        Kind::LaneLeft | Kind::LaneRight => behaviours::change_lane(kind, style, rng),
    };
    decor::dress(&mut plan, style, rng);
    Scene {
        roads: plan.roads,
        ego_path: plan.ego_path,
        ego_s0: plan.ego_s0,
        ego_speed: plan.ego_speed,
        actors: plan.actors,
        facts: plan.facts,
        texture_seed,
    }
}

/// A scene under construction.
struct Plan {
    roads: Vec<Road>,
    ego_path: Path,
    ego_s0: f32,
    ego_speed: SpeedProfile,
    actors: Vec<Actor>,
    facts: Facts,
    /// Oncoming traffic would cross the ego's path (left turns): keep those lanes empty.
    no_oncoming: bool,
}

impl Plan {
    fn ego_pose_at(&self, t: f32) -> Pose {
        self.ego_path
            .pose_at(self.ego_s0 + self.ego_speed.distance(t))
    }
}
