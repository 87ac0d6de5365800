//! Billboard artwork: what each prop looks like at a point of its billboard, in metres
//! from the billboard's top centre (`x` to the right, `y` downwards), plus the light
//! sources it carries (drawn as glows).

use super::canvas::wrap;
use crate::actor::{ActorState, CarUse, LightState, Prop, View};
use crate::domain::{Rgb, StopSignStyle, Style};
use crate::rng::hash_unit;

pub struct Texel {
    pub rgb: Rgb,
    /// Emits light: not darkened at night.
    pub emissive: bool,
}

fn lit(rgb: Rgb) -> Option<Texel> {
    Some(Texel { rgb, emissive: true })
}
fn paint(rgb: Rgb) -> Option<Texel> {
    Some(Texel { rgb, emissive: false })
}

/// Per-frame context of a prop's appearance.
pub struct Look<'a> {
    pub style: &'a Style,
    pub frame: usize,
    pub state: ActorState,
}

/// A light source on a prop: at `x` metres right of the prop's centre and `height`
/// metres above the ground.
pub struct Glow {
    pub x: f32,
    pub height: f32,
    pub radius: f32,
    pub colour: Rgb,
    pub intensity: f32,
}

const RED_ON: Rgb = [1.0, 0.12, 0.08];
const AMBER_ON: Rgb = [1.0, 0.62, 0.08];
const GREEN_ON: Rgb = [0.15, 1.0, 0.45];
const HEADLIGHT: Rgb = [1.0, 0.97, 0.85];
const LAMP: Rgb = [1.0, 0.85, 0.55];
const GLASS: Rgb = [0.16, 0.19, 0.24];
const TYRE: Rgb = [0.04, 0.04, 0.04];
const SKIN: Rgb = [0.85, 0.65, 0.5];
const POLE: Rgb = [0.38, 0.38, 0.40];
const WHITE: Rgb = [0.95, 0.95, 0.95];
const SIGN_RED: Rgb = [0.8, 0.08, 0.08];

/// The lights a car shows this frame.
#[derive(Clone, Copy)]
struct CarLights {
    /// Rear lamps (or head lamps for a front view) brightness: 0 off, 1 running, 2 braking.
    main: u8,
    hazard: bool,
}

fn car_lights(usage: CarUse, look: &Look) -> CarLights {
    match usage {
        CarUse::Parked => CarLights { main: 0, hazard: false },
        CarUse::Hazard => CarLights { main: 0, hazard: look.frame.is_multiple_of(2) },
        CarUse::Traffic => {
            let braking = look.state.accel < -0.3 || look.state.speed < 0.1;
            let main = if braking { 2 } else { u8::from(look.style.night) };
            CarLights { main, hazard: false }
        }
    }
}

fn light_colour(state: LightState) -> Rgb {
    match state {
        LightState::Red => RED_ON,
        LightState::Yellow => AMBER_ON,
        LightState::Green => GREEN_ON,
    }
}

const SIGNAL_STATES: [LightState; 3] = [LightState::Red, LightState::Yellow, LightState::Green];
const SIGNAL_LAMP_RADIUS: f32 = 0.2;

/// Row centre (metres from the top of the head) of a signal lamp.
fn lamp_row(state: LightState) -> f32 {
    match state {
        LightState::Red => 0.27,
        LightState::Yellow => 0.75,
        LightState::Green => 1.23,
    }
}

pub fn texel(prop: &Prop, x: f32, y: f32, look: &Look) -> Option<Texel> {
    let (w, h) = prop.size();
    match *prop {
        Prop::Car { body, view, van, usage } => {
            car(body, view, van, car_lights(usage, look), x / w + 0.5, y / h, look.style.night)
        }
        Prop::Pedestrian { shirt, trousers } => pedestrian(shirt, trousers, x, y, look.state.stride),
        Prop::TrafficLight { states } => {
            if x.abs() > w / 2.0 - 0.02 {
                return None;
            }
            let on = states[look.frame];
            for state in SIGNAL_STATES {
                let cy = lamp_row(state);
                let r2 = x * x + (y - cy) * (y - cy);
                if r2 < SIGNAL_LAMP_RADIUS * SIGNAL_LAMP_RADIUS {
                    let c = light_colour(state);
                    return if state == on { lit(c) } else { paint([c[0] * 0.18, c[1] * 0.18, c[2] * 0.18]) };
                }
            }
            paint(look.style.light_housing)
        }
        Prop::Bar { .. } => paint(POLE),
        Prop::StopSign => stop_sign(look.style.stop_sign, x / w * 2.0, (y / h - 0.5) * 2.0),
        Prop::StreetLamp { .. } => {
            if y < 0.28 {
                if x.abs() > 0.38 {
                    return None;
                }
                return if y > 0.16 && look.style.lamps_lit { lit(LAMP) } else { paint([0.25, 0.25, 0.27]) };
            }
            (x.abs() < 0.07).then_some(Texel { rgb: POLE, emissive: false })
        }
        Prop::House { wall, roof, width, height, seed } => house(wall, roof, width, height, seed, x, y),
        Prop::Building { wall, width, height, seed } => building(wall, width, height, seed, x, y, look.style.night),
        Prop::Tree { width, height, seed } => tree(width, height, seed, x, y),
    }
}

/// A car seen from behind or in front; `a`, `b` in [0, 1] across and down.
fn car(body: Rgb, view: View, van: bool, lights: CarLights, a: f32, b: f32, night: bool) -> Option<Texel> {
    let c = (a - 0.5).abs();
    let roof_line = if van { 0.0 } else { 0.06 };
    let waist = if van { 0.5 } else { 0.42 };
    if b < waist {
        let half = if van { 0.47 } else { 0.33 + 0.13 * ((b - roof_line) / (waist - roof_line)).max(0.0) };
        if b < roof_line || c > half {
            return None;
        }
        let window = if van { b > 0.1 && b < 0.35 && c < 0.4 } else { b > roof_line + 0.05 && c < half - 0.05 };
        let glass = if night { [0.05, 0.05, 0.07] } else { GLASS };
        return paint(if window { glass } else { body });
    }
    if b > 0.86 {
        let wheel = (c > 0.25 && c < 0.43) && b > 0.88;
        return if wheel {
            paint(TYRE)
        } else if c < 0.47 {
            paint([0.06, 0.06, 0.06])
        } else {
            None
        };
    }
    if c > 0.49 {
        return None;
    }
    let lamp_row = b > 0.48 && b < 0.6;
    let lamp_col = c > 0.31 && c < 0.46;
    if lamp_row && lamp_col {
        if lights.hazard && c > 0.4 {
            return lit(AMBER_ON);
        }
        return match view {
            View::Rear => match lights.main {
                2 => lit(RED_ON),
                1 => lit([0.7, 0.07, 0.05]),
                _ => paint([0.45, 0.06, 0.05]),
            },
            View::Front => match lights.main {
                0 => paint([0.75, 0.75, 0.72]),
                _ => lit(HEADLIGHT),
            },
        };
    }
    if b > 0.62 && b < 0.71 && c < 0.11 {
        return paint([0.85, 0.85, 0.8]);
    }
    if view == View::Front && b > 0.52 && b < 0.62 && c < 0.22 {
        return paint([0.1, 0.1, 0.1]);
    }
    if b > 0.76 {
        return paint([body[0] * 0.45, body[1] * 0.45, body[2] * 0.45]);
    }
    paint(body)
}

/// A walker, 1.75 m tall; legs swing with the distance walked.
fn pedestrian(shirt: Rgb, trousers: Rgb, x: f32, y: f32, stride: f32) -> Option<Texel> {
    let head = x * x + (y - 0.13) * (y - 0.13) < 0.11 * 0.11;
    if head {
        return paint(SKIN);
    }
    if y > 0.25 && y < 0.92 {
        let arms = y < 0.85 && x.abs() < 0.28;
        return (x.abs() < 0.19 || arms).then_some(Texel { rgb: shirt, emissive: false });
    }
    if y >= 0.92 {
        let swing = 0.22 * (stride * std::f32::consts::PI / 0.75).sin();
        let t = (y - 0.92) / 0.83;
        let left = -0.07 - swing * t;
        let right = 0.07 + swing * t;
        let leg = (x - left).abs() < 0.065 || (x - right).abs() < 0.065;
        return leg.then_some(Texel { rgb: trousers, emissive: false });
    }
    None
}

/// A stop sign at `u`, `v` in [-1, 1] from its centre.
fn stop_sign(style: StopSignStyle, u: f32, v: f32) -> Option<Texel> {
    let r = match style {
        StopSignStyle::Octagon => u.abs().max(v.abs()).max((u.abs() + v.abs()) / std::f32::consts::SQRT_2),
        StopSignStyle::Disc => (u * u + v * v).sqrt(),
    };
    if r > 1.0 {
        return None;
    }
    let rim = if style == StopSignStyle::Disc { 0.78 } else { 0.86 };
    let bar = v.abs() < 0.16 && u.abs() < 0.6;
    paint(if r > rim || bar { WHITE } else { SIGN_RED })
}

fn house(wall: Rgb, roof: Rgb, width: f32, height: f32, seed: u64, x: f32, y: f32) -> Option<Texel> {
    let roof_h = 0.4 * height;
    if y < roof_h {
        let half = (y / roof_h) * (width / 2.0 + 0.4);
        return (x.abs() < half).then_some(Texel { rgb: roof, emissive: false });
    }
    if x.abs() > width / 2.0 - 0.3 {
        return None;
    }
    let door_x = (hash_unit(seed, 0, 0) - 0.5) * width * 0.5;
    if (x - door_x).abs() < 0.5 && y > height - 2.1 {
        return paint([0.35, 0.22, 0.14]);
    }
    let floor_y = y - roof_h;
    let window_row = floor_y > 0.6 && floor_y < 1.8;
    let wx = wrap(x + width / 2.0, 3.0);
    if window_row && wx > 0.9 && wx < 2.1 && (x - door_x).abs() > 1.2 {
        return paint(GLASS);
    }
    paint(wall)
}

fn building(wall: Rgb, width: f32, height: f32, seed: u64, x: f32, y: f32, night: bool) -> Option<Texel> {
    if x.abs() > width / 2.0 {
        return None;
    }
    let from_ground = height - y;
    if from_ground < 3.5 {
        // Shop front: a lit window band over a dark base.
        let shop = from_ground > 0.6 && from_ground < 3.0 && wrap(x + width / 2.0, 5.0) > 0.6;
        if shop {
            let tint = hash_unit(seed, (x / 5.0).floor() as i64, 99);
            let c = [0.9, 0.75 + 0.2 * tint, 0.5 + 0.4 * tint];
            return if night { lit(c) } else { paint([0.25, 0.3, 0.35]) };
        }
        return paint([wall[0] * 0.6, wall[1] * 0.6, wall[2] * 0.6]);
    }
    let col = ((x + width / 2.0) / 2.4).floor() as i64;
    let row = (y / 3.2).floor() as i64;
    let wx = wrap(x + width / 2.0, 2.4);
    let wy = wrap(y, 3.2);
    if y > 0.6 && wx > 0.5 && wx < 1.8 && wy > 0.9 && wy < 2.4 {
        let on = hash_unit(seed, col, row);
        return if night && on > 0.5 { lit([0.95, 0.8, 0.45 + 0.3 * (on - 0.5)]) } else { paint(GLASS) };
    }
    paint(wall)
}

fn tree(width: f32, height: f32, seed: u64, x: f32, y: f32) -> Option<Texel> {
    let crown_cy = 0.4 * height;
    let (rx, ry) = (width / 2.0, 0.4 * height);
    let (nx, ny) = (x / rx, (y - crown_cy) / ry);
    let angle = ny.atan2(nx);
    let bump = 0.85 + 0.15 * hash_unit(seed, ((angle + 4.0) * 3.0).floor() as i64, 0);
    if nx * nx + ny * ny < bump * bump {
        let shade = 0.75 + 0.35 * hash_unit(seed, (x * 2.0).floor() as i64, (y * 2.0).floor() as i64) - 0.2 * ny;
        return paint([0.16 * shade, 0.38 * shade, 0.12 * shade]);
    }
    (y > crown_cy && x.abs() < 0.16).then_some(Texel { rgb: [0.33, 0.22, 0.12], emissive: false })
}

/// Light sources carried by a prop this frame.
pub fn glows(prop: &Prop, look: &Look) -> Vec<Glow> {
    let night = look.style.night;
    match *prop {
        Prop::TrafficLight { states } => {
            let on = states[look.frame];
            let (_, h) = prop.size();
            let height = look.state.elevation + h - lamp_row(on);
            vec![Glow {
                x: 0.0,
                height,
                radius: 0.55,
                colour: light_colour(on),
                intensity: if night { 1.0 } else { 0.45 },
            }]
        }
        Prop::StreetLamp { height } if look.style.lamps_lit => {
            vec![Glow { x: 0.0, height: height - 0.22, radius: 0.9, colour: LAMP, intensity: 0.8 }]
        }
        Prop::Car { view, van, usage, .. } => {
            let lights = car_lights(usage, look);
            let (w, h) = prop.size();
            let height = h * (1.0 - 0.54);
            let xs = [-0.38 * w, 0.38 * w];
            let mut out = Vec::new();
            if lights.hazard {
                out.extend(xs.map(|x| Glow { x: x * 1.1, height, radius: 0.35, colour: AMBER_ON, intensity: 0.9 }));
            }
            let (colour, radius, intensity) = match (view, lights.main) {
                (_, 0) => return out,
                (View::Rear, 2) => (RED_ON, 0.35, if night { 0.9 } else { 0.5 }),
                (View::Rear, _) => (RED_ON, 0.25, 0.45),
                (View::Front, _) => (HEADLIGHT, if van { 0.55 } else { 0.45 }, 1.0),
            };
            if night || lights.main == 2 {
                out.extend(xs.map(|x| Glow { x, height, radius, colour, intensity }));
            }
            out
        }
        _ => Vec::new(),
    }
}
