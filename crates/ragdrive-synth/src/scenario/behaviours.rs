//! One scene builder per behaviour. Each picks a cue, lays out the roads and actors
//! that show it and gives the ego car a path and speed profile consistent with it, so
//! that the last control-signal value follows from the cue and the history.

use super::parts::*;
use super::Plan;
use crate::actor::{Actor, CarUse, LightState, Motion, Prop, SpeedProfile};
use crate::domain::Style;
use crate::geom::{Path, Segment, Vec2};
use crate::kind::{Cue, Kind};
use crate::rng::Rng;
use crate::road::{Approach, CAR_LENGTH, EGO_NOSE, KERB_WIDTH, LANE_WIDTH};
use crate::CLIP_SECONDS;
use std::f32::consts::FRAC_PI_2;

/// A straight-road plan in a random forward lane.
fn any_lane_plan(style: &Style, rng: &mut Rng, kind: Kind) -> Plan {
    let lanes = 1 + rng.below(style.max_lanes as usize) as u8;
    let lane = rng.below(lanes as usize) as u8;
    straight_plan(style, rng, lanes, lane, kind)
}

/// Arc length (= y) where the ego's nose is at the end of the clip.
fn nose_at_end(plan: &Plan) -> f32 {
    plan.ego_s0 + plan.ego_speed.distance(CLIP_SECONDS) + EGO_NOSE
}

/// Adds a vehicle ahead in the ego lane, pushing it further ahead until the gap over
/// the clip never falls below `min` metres.
fn add_lead(plan: &mut Plan, style: &Style, rng: &mut Rng, mut gap: f32, profile: SpeedProfile, min: f32) -> usize {
    let base = plan.ego_s0 + EGO_NOSE + CAR_LENGTH / 2.0;
    while min_gap(plan, base + gap, &profile) < min {
        gap += 1.0;
    }
    let lead = lead_vehicle(plan, style, rng, gap, profile);
    plan.actors.push(lead);
    plan.actors.len() - 1
}

pub fn accelerate(style: &Style, rng: &mut Rng) -> Plan {
    let mut plan = any_lane_plan(style, rng, Kind::Accelerate);
    let accel = rng.range(1.2, 2.4);
    plan.facts.cue = match rng.below(3) {
        0 => {
            let change = 1 + rng.below(3);
            let approach = Approach::with_stop_line(EGO_NOSE + rng.range(0.3, 1.2), rng.chance(0.7));
            add_junction(&mut plan, style, rng, approach);
            add_traffic_light(&mut plan, light_sequence(LightState::Red, LightState::Green, change));
            plan.ego_speed = SpeedProfile::ramp(0.0, accel, frame_time(change) + rng.range(0.1, 0.4));
            Cue::GreenLight { changed: true }
        }
        1 => {
            plan.ego_speed = SpeedProfile::ramp(rng.range(1.0, 8.0), accel, 0.0);
            Cue::ClearRoad
        }
        _ => {
            let v0 = if rng.chance(0.4) { 0.0 } else { rng.range(1.0, 5.0) };
            let t_start = if v0 == 0.0 { rng.range(0.3, 1.0) } else { 0.0 };
            plan.ego_speed = SpeedProfile::ramp(v0, accel, t_start);
            let lead = SpeedProfile::ramp(v0 + rng.range(0.5, 2.0), accel + rng.range(0.3, 0.8), 0.0);
            let gap = rng.range(4.0, 9.0);
            add_lead(&mut plan, style, rng, gap, lead, 2.5);
            Cue::LeadMovingAway
        }
    };
    plan.facts.from_standstill = plan.ego_speed.v0 == 0.0;
    plan
}

pub fn decelerate(style: &Style, rng: &mut Rng) -> Plan {
    let mut plan = any_lane_plan(style, rng, Kind::Decelerate);
    let v0 = rng.range(8.0, 14.0);
    let cue = rng.below(3);
    let change = 1 + rng.below(2);
    let t_start = if cue == 1 { frame_time(change) + rng.range(0.2, 0.4) } else { rng.range(0.0, 0.6) };
    // Still moving at the end: at least 2.5 m/s.
    let accel = rng.range(-2.2, -1.0).max(-(v0 - 2.5) / (CLIP_SECONDS - t_start));
    plan.ego_speed = SpeedProfile::ramp(v0, accel, t_start);
    let clear_ahead = nose_at_end(&plan) + 8.0;
    plan.facts.cue = match cue {
        0 => {
            let lead = SpeedProfile {
                v_min: 1.5,
                ..SpeedProfile::ramp(v0 - rng.range(0.0, 2.0), accel - rng.range(0.3, 1.0), 0.0)
            };
            let gap = rng.range(10.0, 20.0);
            add_lead(&mut plan, style, rng, gap, lead, 4.0);
            Cue::LeadSlowing
        }
        1 => {
            let stop_line = rng.range(35.0, 55.0).max(clear_ahead);
            let approach = Approach::with_stop_line(stop_line, rng.chance(0.6));
            add_junction(&mut plan, style, rng, approach);
            add_traffic_light(&mut plan, light_sequence(LightState::Green, LightState::Yellow, change));
            Cue::YellowLight
        }
        _ => {
            let approach = Approach::with_stop_line(rng.range(28.0, 45.0).max(clear_ahead), true);
            let (a, b) = approach.crosswalk_span();
            plan.roads[MAIN].approach = Some(approach);
            let main = &plan.roads[MAIN];
            let x_centre = -ego_offset(&plan);
            let kerb_x = x_centre + main.carriageway_edge(1.0) + KERB_WIDTH + 0.5;
            let t_ref = rng.range(0.5, 2.5);
            let walker = crossing_pedestrian(style, rng, 0.5 * (a + b), 1.0, kerb_x, t_ref);
            plan.actors.push(slowed(walker, rng.range(0.25, 0.5)));
            if rng.chance(0.5) {
                let far_x = x_centre - main.carriageway_edge(-1.0) - KERB_WIDTH - 1.0;
                plan.actors.push(crossing_pedestrian(style, rng, 0.5 * (a + b) + 0.8, -1.0, far_x, 1.0));
            }
            Cue::PedestrianNearRoad
        }
    };
    plan
}

/// The same walker, hesitating: walking at `factor` of its speed.
fn slowed(mut walker: Actor, factor: f32) -> Actor {
    if let Motion::Walk { velocity, .. } = &mut walker.motion {
        *velocity = *velocity * factor;
    }
    walker
}

pub fn stop(style: &Style, rng: &mut Rng) -> Plan {
    let mut plan = any_lane_plan(style, rng, Kind::Stop);
    let cue = rng.below(4);
    let standing = cue != 1 && rng.chance(0.3);
    let t_stop = rng.range(2.0, 3.2);
    if !standing {
        let v0 = rng.range(4.0, 11.0);
        plan.ego_speed = SpeedProfile::ramp(v0, -v0 / t_stop, 0.0);
    }
    let stop_nose = plan.ego_speed.distance(CLIP_SECONDS) + EGO_NOSE;
    plan.facts.standing = standing;
    plan.facts.from_standstill = standing;
    plan.facts.cue = match cue {
        0 => {
            let changed = !standing && rng.chance(0.6);
            let change = if changed { 1 + rng.below(2) } else { 0 };
            let approach = Approach::with_stop_line(stop_nose + rng.range(0.2, 1.0), rng.chance(0.6));
            add_junction(&mut plan, style, rng, approach);
            add_traffic_light(&mut plan, light_sequence(LightState::Yellow, LightState::Red, change));
            if rng.chance(0.6) {
                add_cross_traffic(&mut plan, style, rng);
            }
            Cue::RedLight { changed }
        }
        1 => {
            let approach = Approach::with_stop_line(stop_nose + rng.range(0.2, 0.8), rng.chance(0.4));
            add_junction(&mut plan, style, rng, approach);
            let main = &plan.roads[MAIN];
            let corner_x = -ego_offset(&plan) + main.carriageway_edge(1.0) + KERB_WIDTH + 0.5;
            let y = approach.stop_line_s() - 0.3;
            plan.actors.push(Actor {
                prop: Prop::Bar { width: 0.08, height: 2.4 },
                motion: Motion::Fixed { pos: Vec2::new(corner_x, y), elevation: 0.0 },
            });
            plan.actors.push(Actor {
                prop: Prop::StopSign,
                motion: Motion::Fixed { pos: Vec2::new(corner_x, y - 0.05), elevation: 1.7 },
            });
            Cue::StopSign
        }
        2 => {
            let approach = Approach::with_stop_line(stop_nose + rng.range(0.3, 1.0), true);
            if rng.chance(0.5) {
                add_junction(&mut plan, style, rng, approach);
            } else {
                plan.roads[MAIN].approach = Some(approach);
            }
            let (a, b) = approach.crosswalk_span();
            let from_side = if rng.chance(0.5) { 1.0 } else { -1.0 };
            let t_ref = if standing { rng.range(0.5, 3.0) } else { t_stop * rng.range(0.7, 1.1) };
            let (y, x) = (rng.range(a + 0.5, b - 0.5), rng.range(-1.0, 1.0));
            let walker = crossing_pedestrian(style, rng, y, from_side, x, t_ref);
            plan.actors.push(walker);
            if rng.chance(0.4) {
                let (y, x) = (rng.range(a + 0.5, b - 0.5), rng.range(1.0, 3.0) * from_side);
                let second = crossing_pedestrian(style, rng, y, from_side, x, t_ref);
                plan.actors.push(second);
            }
            Cue::PedestrianCrossing
        }
        _ => {
            let gap = stop_nose - EGO_NOSE + rng.range(2.0, 4.0);
            add_lead(&mut plan, style, rng, gap, SpeedProfile::constant(0.0), 1.5);
            Cue::LeadStopped
        }
    };
    plan
}

/// A car crossing the junction on the cross road, from the left or from the right.
fn add_cross_traffic(plan: &mut Plan, style: &Style, rng: &mut Rng) {
    let cross_index = plan.roads.len() - 1;
    let cross = &plan.roads[cross_index];
    let from_left = rng.chance(0.5);
    let speed = rng.range(7.0, 12.0);
    // Cross-road arc length is x + 400; cross the main road around mid-clip.
    let x_mid = rng.range(-3.0, 3.0);
    let travelled = speed * rng.range(0.8, 2.6);
    let (offset, s0, reverse) = if from_left {
        (cross.lane_offset(0), 400.0 + x_mid - travelled, false)
    } else {
        (cross.oncoming_offset(0), 400.0 + x_mid + travelled, true)
    };
    let view = crate::actor::View::Rear;
    plan.actors.push(Actor {
        prop: Prop::Car { body: car_colour(style, rng), view, van: rng.chance(0.2), usage: CarUse::Traffic },
        motion: Motion::OnRoad { road: cross_index, offset, s0, profile: SpeedProfile::constant(speed), reverse },
    });
}

pub fn keep(style: &Style, rng: &mut Rng) -> Plan {
    let mut plan = any_lane_plan(style, rng, Kind::Keep);
    let v = rng.range(6.0, 14.0);
    plan.ego_speed = SpeedProfile::constant(v);
    plan.facts.cue = match rng.below(3) {
        0 => Cue::ClearRoad,
        1 => {
            let gap = rng.range(8.0, 22.0);
            add_lead(&mut plan, style, rng, gap, SpeedProfile::constant(v), 3.0);
            Cue::FollowingTraffic
        }
        _ => {
            let ahead = nose_at_end(&plan) + rng.range(6.0, 30.0);
            let approach = Approach::with_stop_line(ahead, rng.chance(0.5));
            add_junction(&mut plan, style, rng, approach);
            add_traffic_light(&mut plan, light_sequence(LightState::Green, LightState::Green, 0));
            Cue::GreenLight { changed: false }
        }
    };
    plan
}

pub fn turn(kind: Kind, style: &Style, rng: &mut Rng) -> Plan {
    if rng.chance(0.5) {
        follow_curve(kind, style, rng)
    } else {
        turn_at_junction(kind, style, rng)
    }
}

/// The road bends; the ego follows its lane around the bend.
fn follow_curve(kind: Kind, style: &Style, rng: &mut Rng) -> Plan {
    let side = kind.side();
    let mut plan = any_lane_plan(style, rng, kind);
    let d_ego = ego_offset(&plan);
    let v = rng.range(6.0, 12.0);
    let radius = rng.range(25.0, 60.0);
    let lead_in = 40.0;
    let bend_start = rng.range(-8.0, v * 1.5);
    let sweep = 150f32.to_radians();
    let ego_radius = radius - side * d_ego;
    plan.roads[MAIN].centre = Path::new(
        Vec2::new(-d_ego, -lead_in),
        0.0,
        &[
            Segment::Straight { length: lead_in + bend_start },
            Segment::Arc { length: sweep * radius, curvature: side / radius },
        ],
    );
    plan.ego_path = Path::new(
        Vec2::new(0.0, -lead_in),
        0.0,
        &[
            Segment::Straight { length: lead_in + bend_start },
            Segment::Arc { length: sweep * ego_radius, curvature: side / ego_radius },
        ],
    );
    plan.ego_s0 = lead_in;
    plan.ego_speed = SpeedProfile::constant(v);
    plan.facts.cue = Cue::RoadCurves;
    plan
}

/// A 90-degree turn onto a cross road, on a circular arc that clears the inner kerb.
fn turn_at_junction(kind: Kind, style: &Style, rng: &mut Rng) -> Plan {
    let side = kind.side();
    let lanes = 1 + rng.below(style.max_lanes as usize) as u8;
    let lane = if side > 0.0 { lanes - 1 } else { 0 };
    let mut plan = straight_plan(style, rng, lanes, lane, kind);
    let d_ego = ego_offset(&plan);
    let cross = cross_road(style, rng);
    let main = &plan.roads[MAIN];
    let near_edge = cross.carriageway_edge(1.0);
    // a: ego lane to the inner kerb line; e: destination lane to the inner corner.
    let (a, e, dest_offset) = if side > 0.0 {
        let dest = cross.lane_offset(cross.lanes_fwd - 1);
        (main.carriageway_edge(1.0) - d_ego, near_edge - dest, dest)
    } else {
        let dest = -cross.oncoming_offset(0);
        (d_ego + main.carriageway_edge(-1.0), near_edge + dest, -dest)
    };
    // The arc stays off the inner block iff max(a, e) < r < a + e + sqrt(2ae).
    let lo = a.max(e) + 0.8;
    let hi = a + e + (2.0 * a * e).sqrt() - 0.3;
    let radius = if hi > lo { rng.range(lo, hi) } else { lo };
    let v = rng.range(3.5, 6.5);
    let turn_start = rng.range(v * 0.3, v * 1.8);
    let y_end = turn_start + radius;
    let y_cross = y_end + dest_offset;
    attach_cross_road(&mut plan, cross, Approach { junction_s: y_cross - near_edge, crosswalk: rng.chance(0.5) });
    plan.ego_path = Path::new(
        Vec2::new(0.0, 0.0),
        0.0,
        &[
            Segment::Straight { length: turn_start },
            Segment::Arc { length: radius * FRAC_PI_2, curvature: side / radius },
        ],
    );
    plan.ego_speed = SpeedProfile::constant(v);
    if rng.chance(0.5) {
        add_traffic_light(&mut plan, light_sequence(LightState::Green, LightState::Green, 0));
    }
    plan.no_oncoming = side < 0.0;
    plan.facts.cue = Cue::IntersectionTurn;
    plan
}

/// Moves one lane over on an S-shaped pair of arcs, around a blocker in the lane.
pub fn change_lane(kind: Kind, style: &Style, rng: &mut Rng) -> Plan {
    let side = kind.side();
    let lane = if side < 0.0 { 1 } else { 0 };
    let mut plan = straight_plan(style, rng, 2, lane, kind);
    let v = rng.range(7.0, 13.0);
    let start = rng.range(0.2, 1.0) * v;
    let length = v * rng.range(2.0, 2.8);
    // Two arcs of angle theta and radius r: lateral 2r(1 - cos), forward 2r sin.
    let theta = 2.0 * (LANE_WIDTH / length).atan();
    let radius = length / (2.0 * theta.sin());
    let arc = radius * theta;
    plan.ego_path = Path::new(
        Vec2::new(0.0, 0.0),
        0.0,
        &[
            Segment::Straight { length: start },
            Segment::Arc { length: arc, curvature: side / radius },
            Segment::Arc { length: arc, curvature: -side / radius },
        ],
    );
    plan.ego_speed = SpeedProfile::constant(v);
    let (profile, usage, cue) = if rng.chance(0.5) {
        (SpeedProfile::constant(0.0), CarUse::Hazard, Cue::BlockedLane)
    } else {
        (SpeedProfile::constant(v * rng.range(0.35, 0.55)), CarUse::Traffic, Cue::SlowVehicle)
    };
    let mut gap = rng.range(8.0, 16.0);
    while !passes_clear(&plan, gap, &profile) {
        gap += 1.0;
    }
    let mut blocker = lead_vehicle(&plan, style, rng, gap, profile);
    if let Prop::Car { usage: u, van, .. } = &mut blocker.prop {
        *u = usage;
        *van |= usage == CarUse::Hazard && rng.chance(0.5);
    }
    plan.actors.push(blocker);
    plan.facts.cue = cue;
    plan
}

/// Whether the ego is at least 2.3 m to the side of a lane blocker (`gap` ahead at the
/// start, moving with `profile`) whenever the two overlap lengthwise.
fn passes_clear(plan: &Plan, gap: f32, profile: &SpeedProfile) -> bool {
    let lead_s0 = plan.ego_s0 + EGO_NOSE + gap + CAR_LENGTH / 2.0;
    (0..=70).all(|i| {
        let t = CLIP_SECONDS * i as f32 / 70.0;
        let ego = plan.ego_pose_at(t);
        let lead_y = lead_s0 + profile.distance(t);
        let nose = ego.pos.y + EGO_NOSE;
        let overlapping = nose > lead_y - CAR_LENGTH / 2.0 - 1.0 && nose - CAR_LENGTH < lead_y + CAR_LENGTH / 2.0;
        !overlapping || ego.pos.x.abs() > 2.3
    })
}
