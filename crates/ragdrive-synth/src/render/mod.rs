//! Rendering of one ego-camera frame: sky and background, the ground plane, billboard
//! props in depth order with their lights (glows, and wet-road reflections in rain),
//! rain streaks and the ego car's bonnet. Rendered supersampled and box-filtered down
//! so that it stays clean from 32 to 224 px; left-hand-traffic domains are the
//! canonical world mirrored, so their frames are mirrored at the end.

mod camera;
mod canvas;
mod ground;
mod sky;
mod sprites;

use crate::actor::{ActorState, Prop};
use crate::domain::{Rgb, Style};
use crate::geom::Pose;
use crate::rng::{derive_seed, Rng};
use crate::scenario::Scene;
use crate::FRAME_INTERVAL;
use camera::Camera;
use canvas::{mix, scale, Canvas};
use ground::{Ground, MAX_ROADS};
use sprites::{Glow, Look};

/// Supersampling factor per axis for an output size: at least 2, and enough for about
/// 192 rendered pixels across small outputs.
fn supersampling(size: usize) -> usize {
    192usize.div_ceil(size).clamp(2, 4)
}

/// Renders frame `frame` of `scene` seen from `pose` as `size` x `size` RGB8 bytes.
pub fn render_frame(scene: &Scene, style: &Style, frame: usize, pose: Pose, size: usize) -> Vec<u8> {
    assert!(scene.roads.len() <= MAX_ROADS, "a scene has at most {MAX_ROADS} roads");
    let factor = supersampling(size);
    let cam = Camera::new(pose, size * factor);
    let t = frame as f32 * FRAME_INTERVAL;
    let states: Vec<ActorState> = scene.actors.iter().map(|a| a.motion.state_at(t, &scene.roads)).collect();
    let ground = Ground {
        roads: &scene.roads,
        style,
        texture_seed: scene.texture_seed,
        lamps: nearby_lamps(scene, &states, &cam, style),
    };
    let mut canvas = Canvas::new(cam.size);
    background(&mut canvas, &cam, &ground, style, scene.texture_seed);
    draw_props(&mut canvas, &cam, scene, &states, style, frame);
    if style.rain {
        rain(&mut canvas, derive_seed(scene.texture_seed, frame as u64));
    }
    bonnet(&mut canvas, &cam, style);
    canvas.downsample(factor, style.left_hand)
}

/// Lit street lamps close enough to light the visible ground.
fn nearby_lamps(scene: &Scene, states: &[ActorState], cam: &Camera, style: &Style) -> Vec<crate::geom::Vec2> {
    if !style.lamps_lit {
        return Vec::new();
    }
    scene
        .actors
        .iter()
        .zip(states)
        .filter(|(a, _)| matches!(a.prop, Prop::StreetLamp { .. }))
        .map(|(_, s)| s.pos)
        .filter(|&p| {
            let (x, z) = cam.camera_offset(p);
            z > -12.0 && z < 90.0 && x.abs() < z.max(0.0) + 15.0
        })
        .collect()
}

fn background(canvas: &mut Canvas, cam: &Camera, ground: &Ground, style: &Style, seed: u64) {
    let clouds = sky::clouds(style, seed);
    let columns: Vec<sky::Column> =
        (0..cam.size).map(|u| sky::column(style, seed, &clouds, cam.azimuth(u as f32 + 0.5))).collect();
    for v in 0..cam.size {
        let vc = v as f32 + 0.5;
        let ground_row = cam.ground_distance(vc).map(|z| ground.row(z));
        for (u, column) in columns.iter().enumerate() {
            let uc = u as f32 + 0.5;
            *canvas.at(u, v) = match &ground_row {
                Some(row) => {
                    let (p, x) = cam.ground_point(uc, vc);
                    ground.shade(p, row, x)
                }
                None => sky::shade(style, seed, column, (cam.cy - vc) / cam.focal),
            };
        }
    }
}

/// Light falling on an unlit surface at camera offset (x, z).
fn surface_light(style: &Style, x: f32, z: f32) -> f32 {
    if !style.night {
        return 1.0;
    }
    let across = (x.abs() - (0.35 * z + 1.2)).max(0.0);
    style.ambient + 1.6 * (-z / 25.0).exp() * (-across * across / 2.0).exp()
}

fn draw_props(canvas: &mut Canvas, cam: &Camera, scene: &Scene, states: &[ActorState], style: &Style, frame: usize) {
    let mut visible: Vec<(f32, f32, usize)> = states
        .iter()
        .enumerate()
        .filter_map(|(i, s)| {
            let (x, z) = cam.camera_offset(s.pos);
            (z > 1.0).then_some((z, x, i))
        })
        .collect();
    visible.sort_by(|a, b| b.0.total_cmp(&a.0).then(a.2.cmp(&b.2)));
    for (z, x, i) in visible {
        let actor = &scene.actors[i];
        let look = Look { style, frame, state: states[i] };
        draw_billboard(canvas, cam, &actor.prop, &look, x, z);
        for glow in sprites::glows(&actor.prop, &look) {
            draw_glow(canvas, cam, &glow, x, z, style.rain);
        }
    }
}

fn draw_billboard(canvas: &mut Canvas, cam: &Camera, prop: &Prop, look: &Look, x: f32, z: f32) {
    let (w, h) = prop.size();
    let elevation = look.state.elevation;
    let (u0, u1) = (cam.column(x - w / 2.0, z), cam.column(x + w / 2.0, z));
    let (v0, v1) = (cam.row(elevation + h, z), cam.row(elevation, z));
    let n = cam.size as f32;
    if u1 <= 0.0 || u0 >= n || v1 <= 0.0 || v0 >= n {
        return;
    }
    let style = look.style;
    let light = surface_light(style, x, z);
    let fog = 1.0 - (-z / style.fog_distance).exp();
    let metres_per_px = z / cam.focal;
    for v in v0.max(0.0).floor() as usize..(v1.min(n).ceil() as usize) {
        let py = (v as f32 + 0.5 - v0) * metres_per_px;
        if py < 0.0 || py >= h {
            continue;
        }
        for u in u0.max(0.0).floor() as usize..(u1.min(n).ceil() as usize) {
            let px = (u as f32 + 0.5 - u0) * metres_per_px - w / 2.0;
            if px < -w / 2.0 || px >= w / 2.0 {
                continue;
            }
            if let Some(texel) = sprites::texel(prop, px, py, look) {
                let (rgb, haze) = if texel.emissive { (texel.rgb, 0.4 * fog) } else { (scale(texel.rgb, light), fog) };
                *canvas.at(u, v) = mix(rgb, style.haze, haze);
            }
        }
    }
}

/// Additive Gaussian glow of a light, plus its streaky reflection on a wet road.
fn draw_glow(canvas: &mut Canvas, cam: &Camera, glow: &Glow, x: f32, z: f32, wet: bool) {
    let x = x + glow.x;
    let (uc, vc) = (cam.column(x, z), cam.row(glow.height, z));
    let true_sigma = cam.focal * glow.radius / z;
    let min_sigma = cam.size as f32 / 160.0;
    let sigma = true_sigma.max(min_sigma);
    let amplitude = glow.intensity * (true_sigma / sigma).max(0.4);
    splat(canvas, uc, vc, sigma, sigma, glow.colour, amplitude);
    if wet && glow.height > 0.3 {
        let (top, bottom) = (cam.row(0.0, z), cam.row(-glow.height, z));
        let length = (bottom - top).max(1.0);
        splat(canvas, uc, top + 0.6 * length, 0.7 * sigma, 0.6 * length, glow.colour, 0.3 * amplitude);
    }
}

/// Adds an axis-aligned Gaussian blob centred at (uc, vc).
fn splat(canvas: &mut Canvas, uc: f32, vc: f32, su: f32, sv: f32, colour: Rgb, amplitude: f32) {
    let n = canvas.size as f32;
    let (u0, u1) = ((uc - 3.0 * su).max(0.0), (uc + 3.0 * su).min(n));
    let (v0, v1) = ((vc - 3.0 * sv).max(0.0), (vc + 3.0 * sv).min(n));
    if u0 >= u1 || v0 >= v1 {
        return;
    }
    for v in v0 as usize..v1.ceil() as usize {
        let dv = (v as f32 + 0.5 - vc) / sv;
        for u in u0 as usize..u1.ceil() as usize {
            let du = (u as f32 + 0.5 - uc) / su;
            let k = (-0.5 * (du * du + dv * dv)).exp();
            if k > 0.01 {
                canvas.add(u, v, colour, amplitude * k);
            }
        }
    }
}

/// Slanted rain streaks, different in every frame.
fn rain(canvas: &mut Canvas, seed: u64) {
    let mut rng = Rng::new(seed);
    let n = canvas.size as f32;
    let thickness = (canvas.size / 220).max(1);
    for _ in 0..110 {
        let (x0, y0) = (rng.unit() * n, rng.unit() * n);
        let length = rng.range(0.03, 0.08) * n;
        let amount = rng.range(0.10, 0.28);
        let steps = (length * 1.5) as usize;
        for k in 0..steps {
            let t = k as f32 / steps as f32;
            let (x, y) = (x0 - 0.22 * length * t, y0 + length * t);
            if x < 0.0 || y >= n {
                break;
            }
            for dx in 0..thickness {
                let u = x as usize + dx;
                if u < canvas.size {
                    canvas.add(u, y as usize, [0.55, 0.6, 0.7], amount);
                }
            }
        }
    }
}

/// The ego car's bonnet along the bottom edge.
fn bonnet(canvas: &mut Canvas, cam: &Camera, style: &Style) {
    let n = cam.size as f32;
    let colour = scale([0.16, 0.17, 0.19], if style.night { 0.4 } else { 1.0 });
    for u in 0..cam.size {
        let c = (u as f32 + 0.5 - cam.cx) / cam.cx;
        let top = n * (0.93 + 0.04 * c * c);
        for v in (top as usize).min(cam.size)..cam.size {
            let sheen = if (v as f32) < top + 0.01 * n { 1.6 } else { 1.0 };
            *canvas.at(u, v) = scale(colour, sheen);
        }
    }
}
