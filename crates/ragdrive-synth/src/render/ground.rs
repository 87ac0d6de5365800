//! Shading of the ground plane: asphalt with lane markings, stop lines and zebra
//! crossings, kerbs, sidewalks and verges, with night lighting (headlights, street
//! lamp pools) and distance haze.

use super::canvas::{mix, scale, wrap};
use crate::domain::{CentreLine, Rgb, Style};
use crate::geom::Vec2;
use crate::rng::hash_unit;
use crate::road::{Road, KERB_WIDTH, LANE_WIDTH};

const YELLOW: Rgb = [0.92, 0.75, 0.15];
const LINE_HALF: f32 = 0.07;

/// Most roads a scene has (main road and one cross road, with room to spare).
pub const MAX_ROADS: usize = 4;

/// What the ground shader needs for one frame; at most [`MAX_ROADS`] roads.
pub struct Ground<'a> {
    pub roads: &'a [Road],
    pub style: &'a Style,
    pub texture_seed: u64,
    /// Lit lamps near the camera (ground positions).
    pub lamps: Vec<Vec2>,
}

/// Radius (m) of the pool of light under a street lamp.
const LAMP_REACH: f32 = 12.0;

/// Per-row terms of the ground shading (they depend only on the distance).
pub struct Row {
    z: f32,
    fog: f32,
    headlights: f32,
}

enum Surface {
    Asphalt { marking: Option<Rgb> },
    Kerb,
    Sidewalk,
    Verge,
}

impl Ground<'_> {
    /// The terms of a ground row at forward distance `z`.
    pub fn row(&self, z: f32) -> Row {
        Row { z, fog: 1.0 - (-z / self.style.fog_distance).exp(), headlights: (-z / 20.0).exp() }
    }

    /// Colour of world point `p` in ground row `row`, at lateral offset `x`.
    pub fn shade(&self, p: Vec2, row: &Row, x: f32) -> Rgb {
        let style = self.style;
        let grain = hash_unit(self.texture_seed, (p.x * 3.0).floor() as i64, (p.y * 3.0).floor() as i64) - 0.5;
        let (base, retroreflective) = match self.surface(p) {
            Surface::Asphalt { marking: Some(colour) } => (colour, true),
            Surface::Asphalt { marking: None } => (scale(style.asphalt, 1.0 + 0.07 * grain), false),
            Surface::Kerb => (style.kerb, false),
            Surface::Sidewalk => {
                let slab = hash_unit(self.texture_seed ^ 1, (p.x * 0.7).floor() as i64, (p.y * 0.7).floor() as i64);
                (scale(style.sidewalk, 0.94 + 0.1 * slab), false)
            }
            Surface::Verge => (scale(style.verge, 1.0 + 0.25 * grain), false),
        };
        let light = if style.night { self.night_light(p, row, x, retroreflective) } else { 1.0 };
        mix(scale(base, light), style.haze, row.fog)
    }

    fn surface(&self, p: Vec2) -> Surface {
        let mut located = [(0.0f32, 0.0f32); MAX_ROADS];
        let mut first_on = None;
        let mut on_count = 0;
        for (i, road) in self.roads.iter().enumerate() {
            located[i] = road.centre.locate(p);
            if road.on_carriageway(located[i].1) {
                on_count += 1;
                first_on.get_or_insert(i);
            }
        }
        if let Some(i) = first_on {
            let (s, d) = located[i];
            // Inside a junction box the asphalt is plain.
            let marking = if on_count > 1 { None } else { marking(&self.roads[i], self.style, s, d) };
            return Surface::Asphalt { marking };
        }
        let mut best = Surface::Verge;
        for (road, &(_, d)) in self.roads.iter().zip(&located) {
            let side = if d >= 0.0 { 1.0 } else { -1.0 };
            let beyond = d.abs() - road.carriageway_edge(side);
            if beyond < KERB_WIDTH {
                return Surface::Kerb;
            }
            if d.abs() < road.outer_edge(side) {
                best = Surface::Sidewalk;
            }
        }
        best
    }

    /// Light reaching the ground at night: ambient, the ego headlights, street lamps.
    fn night_light(&self, p: Vec2, row: &Row, x: f32, retroreflective: bool) -> f32 {
        let beam_half_width = 0.35 * row.z + 1.2;
        let across = (x.abs() - beam_half_width).max(0.0);
        let headlights = if across > 0.0 { row.headlights * (-across * across / 2.0).exp() } else { row.headlights };
        // Lamp pools: a smooth bump of radius LAMP_REACH around each lamp.
        let lamps: f32 = self
            .lamps
            .iter()
            .map(|&l| {
                let e = p - l;
                let falloff = 1.0 - e.dot(e) / (LAMP_REACH * LAMP_REACH);
                if falloff > 0.0 {
                    0.55 * falloff * falloff
                } else {
                    0.0
                }
            })
            .sum();
        let boost = if retroreflective { 1.8 } else { 1.0 };
        self.style.ambient + boost * headlights + lamps
    }
}

fn dashed(s: f32, dash: f32, period: f32) -> bool {
    wrap(s, period) < dash
}

/// Paint at road coordinates (s, d), if any.
fn marking(road: &Road, style: &Style, s: f32, d: f32) -> Option<Rgb> {
    let white = style.marking;
    if let Some(approach) = road.approach {
        let stop = approach.stop_line_s();
        if s >= stop && s < stop + 0.45 && d >= 0.0 && d <= road.lanes_edge(1.0) {
            return Some(white);
        }
        let (a, b) = approach.crosswalk_span();
        if approach.crosswalk && s >= a && s < b {
            return ((d / 0.6).floor() as i64 % 2 == 0).then_some(white);
        }
        if s >= stop && s < approach.junction_s {
            return None;
        }
    }
    let centre = match style.centre_line {
        CentreLine::DoubleYellow => ((d.abs() - 0.15).abs() < LINE_HALF).then_some(YELLOW),
        CentreLine::WhiteDashed => (d.abs() < LINE_HALF && dashed(s, 3.0, 7.0)).then_some(white),
    };
    if centre.is_some() {
        return centre;
    }
    let side = if d >= 0.0 { 1.0 } else { -1.0 };
    let lanes = if side > 0.0 { road.lanes_fwd } else { road.lanes_back };
    let a = d.abs();
    if (a - road.lanes_edge(side)).abs() < LINE_HALF + 0.02 {
        return Some(white);
    }
    let lane_pos = a / LANE_WIDTH;
    let nearest = lane_pos.round();
    if nearest >= 1.0 && nearest < lanes as f32 && (a - nearest * LANE_WIDTH).abs() < LINE_HALF && dashed(s, 3.0, 8.0) {
        return Some(white);
    }
    None
}
