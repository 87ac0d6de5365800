//! Roadside dressing and background traffic: houses or buildings, trees, street lamps,
//! parked cars, oncoming cars and people on the sidewalks. Nothing here touches the
//! ego's lane, so it never changes what the clip's cue means.

use super::parts::{car_colour, MAIN};
use super::Plan;
use crate::actor::{Actor, CarUse, Motion, Prop, SpeedProfile, View};
use crate::domain::{Roadside, Style};
use crate::geom::Vec2;
use crate::rng::Rng;
use crate::road::{Road, KERB_WIDTH, SIDEWALK_WIDTH};
use crate::CLIP_SECONDS;

const SIDES: [f32; 2] = [-1.0, 1.0];

pub fn dress(plan: &mut Plan, style: &Style, rng: &mut Rng) {
    for road in 0..plan.roads.len() {
        let (from, to) = dressed_span(plan, road);
        for side in SIDES {
            match style.roadside {
                Roadside::Houses => houses_and_trees(plan, style, rng, road, side, from, to),
                Roadside::Buildings => buildings(plan, style, rng, road, side, from, to),
            }
            street_lamps(plan, style, rng, road, side, from, to);
            if plan.roads[road].parking {
                parked_cars(plan, style, rng, road, side, from, to);
            }
        }
    }
    if !plan.no_oncoming && rng.chance(style.traffic_chance) {
        oncoming_traffic(plan, style, rng);
    }
    for _ in 0..rng.below(style.max_walkers + 1) {
        sidewalk_walker(plan, style, rng);
    }
}

/// The stretch of a road worth dressing: ahead of the ego on the main road, around
/// the junction on a cross road (whose arc length is x + 400).
fn dressed_span(plan: &Plan, road: usize) -> (f32, f32) {
    if road == MAIN {
        (plan.ego_s0 - 15.0, plan.ego_s0 + 160.0)
    } else {
        (400.0 - 90.0, 400.0 + 90.0)
    }
}

/// Whether a footprint of `radius` at `p` stays off every other road (with `margin`)
/// and off the ego's path.
fn is_free(plan: &Plan, own: usize, p: Vec2, radius: f32, margin: f32) -> bool {
    let off_roads = plan.roads.iter().enumerate().filter(|&(i, _)| i != own).all(|(_, road)| {
        let (_, d) = road.centre.locate(p);
        d.abs() > road.outer_edge(d.signum()) + radius + margin
    });
    let (_, d_ego) = plan.ego_path.locate(p);
    off_roads && d_ego.abs() > radius + 2.5
}

/// Arc lengths from `from` to `to` with random steps drawn by `step`.
fn stations(rng: &mut Rng, from: f32, to: f32, mut step: impl FnMut(&mut Rng) -> f32) -> Vec<f32> {
    let mut out = Vec::new();
    let mut s = from + step(rng) * rng.unit();
    while s < to {
        out.push(s);
        s += step(rng);
    }
    out
}

fn place(plan: &mut Plan, road: usize, s: f32, d: f32, radius: f32, margin: f32, prop: Prop) {
    let p = plan.roads[road].centre.pose_at(s).offset(0.0, d);
    if is_free(plan, road, p, radius, margin) {
        plan.actors.push(Actor { prop, motion: Motion::Fixed { pos: p, elevation: 0.0 } });
    }
}

fn houses_and_trees(plan: &mut Plan, style: &Style, rng: &mut Rng, road: usize, side: f32, from: f32, to: f32) {
    let edge = plan.roads[road].outer_edge(side);
    for s in stations(rng, from, to, |r| r.range(14.0, 24.0)) {
        let width = rng.range(8.0, 13.0);
        let house = Prop::House {
            wall: *rng.pick(style.wall_colours),
            roof: *rng.pick(style.roof_colours),
            width,
            height: rng.range(4.5, 7.0),
            seed: rng.next_u64(),
        };
        let d = side * (edge + rng.range(4.0, 9.0) + width / 2.0);
        place(plan, road, s, d, width / 2.0, 1.0, house);
        if rng.chance(0.7) {
            let tree = Prop::Tree { width: rng.range(2.5, 4.5), height: rng.range(4.5, 8.0), seed: rng.next_u64() };
            let d = side * (edge + rng.range(0.8, 2.5));
            place(plan, road, s + rng.range(6.0, 10.0), d, 1.5, 0.5, tree);
        }
    }
}

fn buildings(plan: &mut Plan, style: &Style, rng: &mut Rng, road: usize, side: f32, from: f32, to: f32) {
    let edge = plan.roads[road].outer_edge(side);
    for s in stations(rng, from, to, |r| r.range(9.0, 16.0)) {
        let width = rng.range(9.0, 18.0);
        let building = Prop::Building {
            wall: *rng.pick(style.wall_colours),
            width,
            height: rng.range(10.0, 36.0),
            seed: rng.next_u64(),
        };
        place(plan, road, s, side * (edge + 0.8 + width / 2.0), width / 2.0, 0.5, building);
    }
}

fn street_lamps(plan: &mut Plan, style: &Style, rng: &mut Rng, road: usize, side: f32, from: f32, to: f32) {
    let (spacing, chance) = if style.lamps_lit { ((20.0, 28.0), 1.0) } else { ((35.0, 50.0), 0.5) };
    if !rng.chance(chance) {
        return;
    }
    let d = side * (plan.roads[road].carriageway_edge(side) + KERB_WIDTH + 0.5);
    for s in stations(rng, from, to, |r| r.range(spacing.0, spacing.1)) {
        place(plan, road, s, d, 0.3, 0.5, Prop::StreetLamp { height: rng.range(6.5, 8.0) });
    }
}

/// Parked cars in the parking strips, kept clear of junctions and crosswalks.
fn parked_cars(plan: &mut Plan, style: &Style, rng: &mut Rng, road: usize, side: f32, from: f32, to: f32) {
    let r: &Road = &plan.roads[road];
    let d = r.parking_offset(side);
    let no_parking = r.approach.map(|a| (a.stop_line_s() - 10.0, a.junction_s + 2.0));
    let view = if side > 0.0 { View::Rear } else { View::Front };
    for s in stations(rng, from, to, |r| r.range(5.5, 9.0)) {
        if no_parking.is_some_and(|(a, b)| s > a && s < b) || rng.chance(0.35) {
            continue;
        }
        let car = Prop::Car { body: car_colour(style, rng), view, van: rng.chance(0.15), usage: CarUse::Parked };
        place(plan, road, s, d, 1.2, 6.0, car);
    }
}

/// One to three cars coming the other way on the main road, already past any junction.
fn oncoming_traffic(plan: &mut Plan, style: &Style, rng: &mut Rng) {
    let main = &plan.roads[MAIN];
    let far = main.approach.map_or(plan.ego_s0 + 110.0, |a| a.stop_line_s() - 2.0);
    let near = plan.ego_s0 + 15.0;
    if far <= near {
        return;
    }
    for _ in 0..1 + rng.below(3) {
        let lane = rng.below(main.lanes_back as usize) as u8;
        let actor = Actor {
            prop: Prop::Car {
                body: car_colour(style, rng),
                view: View::Front,
                van: rng.chance(0.15),
                usage: CarUse::Traffic,
            },
            motion: Motion::OnRoad {
                road: MAIN,
                offset: main.oncoming_offset(lane),
                s0: rng.range(near, far),
                profile: SpeedProfile::constant(rng.range(6.0, 12.0)),
                reverse: true,
            },
        };
        plan.actors.push(actor);
    }
}

fn sidewalk_walker(plan: &mut Plan, style: &Style, rng: &mut Rng) {
    let side = *rng.pick(&SIDES);
    let main = &plan.roads[MAIN];
    let d = side * (main.carriageway_edge(side) + KERB_WIDTH + rng.range(0.6, SIDEWALK_WIDTH - 0.6));
    let pose = main.centre.pose_at(plan.ego_s0 + rng.range(6.0, 60.0));
    let direction = if rng.chance(0.5) { 1.0 } else { -1.0 };
    let velocity = Vec2::heading(pose.heading) * (direction * rng.range(1.0, 1.5));
    let start = pose.offset(0.0, d);
    // Stay on this sidewalk for the whole clip: never step onto another road.
    let end = start + velocity * CLIP_SECONDS;
    if !(is_free(plan, MAIN, start, 0.5, 1.0) && is_free(plan, MAIN, end, 0.5, 1.0)) {
        return;
    }
    plan.actors.push(Actor {
        prop: Prop::Pedestrian { shirt: *rng.pick(style.clothes), trousers: *rng.pick(style.clothes) },
        motion: Motion::Walk { at_ref: start, t_ref: 0.0, velocity },
    });
}
