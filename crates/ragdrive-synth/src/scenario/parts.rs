//! Building blocks shared by the behaviours: roads, junctions, signals, vehicles.

use super::Plan;
use crate::actor::{Actor, CarUse, LightState, Motion, Prop, SpeedProfile, View};
use crate::domain::Style;
use crate::geom::{Path, Vec2};
use crate::kind::{Cue, Facts, Kind};
use crate::rng::Rng;
use crate::road::{Approach, Road, CAR_LENGTH, EGO_NOSE, KERB_WIDTH};
use crate::{CLIP_SECONDS, FRAMES, FRAME_INTERVAL};

/// Index of the ego's road in `Plan::roads`.
pub const MAIN: usize = 0;

/// A road with `lanes_fwd` forward lanes and a domain-typical rest.
pub fn road(style: &Style, rng: &mut Rng, lanes_fwd: u8, centre: Path) -> Road {
    Road {
        centre,
        lanes_fwd,
        lanes_back: 1 + rng.below(style.max_lanes as usize) as u8,
        parking: rng.chance(style.parking_chance),
        approach: None,
    }
}

/// A plan on a straight main road along +y whose arc length equals `y`, the ego at
/// the origin in forward lane `ego_lane`.
pub fn straight_plan(style: &Style, rng: &mut Rng, lanes_fwd: u8, ego_lane: u8, kind: Kind) -> Plan {
    let mut main = road(style, rng, lanes_fwd, Path::straight(Vec2::new(0.0, 0.0), 0.0));
    let x_centre = -main.lane_offset(ego_lane);
    main.centre = Path::straight(Vec2::new(x_centre, 0.0), 0.0);
    Plan {
        roads: vec![main],
        ego_path: Path::straight(Vec2::new(0.0, 0.0), 0.0),
        ego_s0: 0.0,
        ego_speed: SpeedProfile::constant(0.0),
        actors: Vec::new(),
        facts: Facts { kind, cue: Cue::ClearRoad, from_standstill: false, standing: false },
        no_oncoming: false,
    }
}

/// Lateral offset of the ego lane from the main road's centre line.
pub fn ego_offset(plan: &Plan) -> f32 {
    -plan.roads[MAIN].centre.pose_at(0.0).pos.x
}

/// A cross road with the same number of lanes both ways; its centre line is placed
/// by [`attach_cross_road`].
pub fn cross_road(style: &Style, rng: &mut Rng) -> Road {
    let lanes = 1 + rng.below(style.max_lanes as usize) as u8;
    let mut cross = road(style, rng, lanes, Path::straight(Vec2::new(0.0, 0.0), 0.0));
    cross.lanes_back = lanes;
    cross
}

/// Lays `cross` across the straight main road so that its carriageway starts at
/// `approach.junction_s`. Returns the `y` of the cross road's centre line.
pub fn attach_cross_road(plan: &mut Plan, mut cross: Road, approach: Approach) -> f32 {
    // Heading +x: the near side (smaller y) is the cross road's right (+d) side.
    let y_centre = approach.junction_s + cross.carriageway_edge(1.0);
    cross.centre = Path::straight(Vec2::new(-400.0, y_centre), std::f32::consts::FRAC_PI_2);
    plan.roads[MAIN].approach = Some(approach);
    plan.roads.push(cross);
    y_centre
}

/// Adds a junction with a new cross road (see [`attach_cross_road`]).
pub fn add_junction(plan: &mut Plan, style: &Style, rng: &mut Rng, approach: Approach) -> f32 {
    let cross = cross_road(style, rng);
    attach_cross_road(plan, cross, approach)
}

/// A signal head over the forward lanes at the far side of the junction, on a mast
/// arm from the far right corner.
pub fn add_traffic_light(plan: &mut Plan, states: [LightState; FRAMES]) {
    let main = &plan.roads[MAIN];
    let cross = &plan.roads[plan.roads.len() - 1];
    let x_centre = main.centre.pose_at(0.0).pos.x;
    let y_far = cross.centre.pose_at(0.0).pos.y + cross.carriageway_edge(-1.0) + 1.0;
    let head_x = x_centre + main.lanes_edge(1.0) * 0.5;
    let pole_x = x_centre + main.carriageway_edge(1.0) + KERB_WIDTH + 0.6;
    let arm_elevation = 5.6;
    plan.actors.push(Actor {
        prop: Prop::Bar { width: 0.22, height: arm_elevation + 0.2 },
        motion: Motion::Fixed { pos: Vec2::new(pole_x, y_far), elevation: 0.0 },
    });
    plan.actors.push(Actor {
        prop: Prop::Bar { width: pole_x - head_x, height: 0.16 },
        motion: Motion::Fixed { pos: Vec2::new(0.5 * (pole_x + head_x), y_far), elevation: arm_elevation },
    });
    let (_, head_h) = Prop::TrafficLight { states }.size();
    plan.actors.push(Actor {
        prop: Prop::TrafficLight { states },
        motion: Motion::Fixed { pos: Vec2::new(head_x, y_far - 0.1), elevation: arm_elevation - head_h + 0.1 },
    });
}

/// Light states: `first` before frame `change`, `then` from it on.
pub fn light_sequence(first: LightState, then: LightState, change: usize) -> [LightState; FRAMES] {
    std::array::from_fn(|i| if i < change { first } else { then })
}

/// Time of frame `i`.
pub fn frame_time(i: usize) -> f32 {
    i as f32 * FRAME_INTERVAL
}

pub fn car_colour(style: &Style, rng: &mut Rng) -> [f32; 3] {
    *rng.pick(style.car_colours)
}

/// A vehicle driving in the ego's lane, its centre `gap` metres ahead of the ego's
/// front bumper plus half a car length.
pub fn lead_vehicle(plan: &Plan, style: &Style, rng: &mut Rng, gap: f32, profile: SpeedProfile) -> Actor {
    let offset = ego_offset(plan);
    Actor {
        prop: Prop::Car {
            body: car_colour(style, rng),
            view: View::Rear,
            van: rng.chance(0.2),
            usage: CarUse::Traffic,
        },
        motion: Motion::OnRoad {
            road: MAIN,
            offset,
            s0: plan.ego_s0 + EGO_NOSE + gap + CAR_LENGTH / 2.0,
            profile,
            reverse: false,
        },
    }
}

/// The smallest bumper-to-bumper gap between the ego and a vehicle ahead in its lane
/// over the clip (both on the straight main road).
pub fn min_gap(plan: &Plan, lead_s0: f32, lead: &SpeedProfile) -> f32 {
    (0..=70)
        .map(|i| {
            let t = CLIP_SECONDS * i as f32 / 70.0;
            lead_s0 + lead.distance(t) - CAR_LENGTH / 2.0 - (plan.ego_s0 + plan.ego_speed.distance(t) + EGO_NOSE)
        })
        .fold(f32::INFINITY, f32::min)
}

/// A pedestrian crossing the main road along `y`, from the right kerb (`from_side` =
/// +1) or the left one (-1), who is `at_x` when the clip is `t_ref` seconds in.
pub fn crossing_pedestrian(style: &Style, rng: &mut Rng, y: f32, from_side: f32, at_x: f32, t_ref: f32) -> Actor {
    let speed = rng.range(1.1, 1.6);
    Actor {
        prop: Prop::Pedestrian { shirt: *rng.pick(style.clothes), trousers: *rng.pick(style.clothes) },
        motion: Motion::Walk { at_ref: Vec2::new(at_x, y), t_ref, velocity: Vec2::new(-from_side * speed, 0.0) },
    }
}
