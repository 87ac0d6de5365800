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
        self.ego_path.pose_at(self.ego_s0 + self.ego_speed.distance(t))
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
        self.ego_path.pose_at(self.ego_s0 + self.ego_speed.distance(t))
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::actor::Prop;
    use crate::domain::Domain;
    use crate::geom::Vec2;
    use crate::road::{CAR_LENGTH, EGO_NOSE};
    use crate::CLIP_SECONDS;

    /// Position of `p` in the ego frame: (lateral, forward).
    fn ego_frame(ego: Pose, p: Vec2) -> (f32, f32) {
        let rel = p - ego.pos;
        (rel.dot(Vec2::right_of(ego.heading)), rel.dot(Vec2::heading(ego.heading)))
    }

    #[test]
    fn ego_stays_on_the_road_and_never_touches_anyone() {
        for domain in Domain::ALL {
            for kind in Kind::ALL {
                for seed in 0..300 {
                    let mut rng = Rng::new(seed);
                    let scene = build(kind, domain.style(), &mut rng);
                    for step in 0..=35 {
                        let t = CLIP_SECONDS * step as f32 / 35.0;
                        let ego = scene.ego_pose(t);
                        let on_road = scene.roads.iter().any(|r| r.on_carriageway(r.centre.locate(ego.pos).1));
                        assert!(on_road, "{domain:?} {kind} seed {seed}: ego off the road at t={t}");
                        for actor in &scene.actors {
                            let (x, z) = ego_frame(ego, actor.motion.state_at(t, &scene.roads).pos);
                            let (half_width, behind, ahead) = match actor.prop {
                                Prop::Car { .. } => (1.9, CAR_LENGTH, EGO_NOSE + CAR_LENGTH / 2.0),
                                Prop::Pedestrian { .. } => (1.2, CAR_LENGTH - EGO_NOSE + 0.3, EGO_NOSE + 0.3),
                                _ => (1.0, CAR_LENGTH - EGO_NOSE, EGO_NOSE),
                            };
                            let hit = x.abs() < half_width && z > -behind && z < ahead;
                            assert!(!hit, "{domain:?} {kind} seed {seed} t={t}: {:?} at ({x:.2}, {z:.2})", actor.prop);
                        }
                    }
                }
            }
        }
    }
}
