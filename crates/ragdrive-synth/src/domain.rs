//! Visual domains: the same behaviours rendered with a visible shift (in the spirit of
//! BDD-X -> Spoken-SAX): palette, lighting, weather, roadside, sign styles and traffic side.

use clap::ValueEnum;

/// Linear-ish RGB in [0, 1] (written to PNG as sRGB bytes without conversion).
pub type Rgb = [f32; 3];

#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, ValueEnum)]
pub enum Domain {
    /// Sunny suburb, right-hand traffic, green verges, houses and trees.
    Suburb,
    /// Rainy city at night, left-hand traffic, street lights, lit buildings.
    CityNight,
}

impl Domain {
    pub const ALL: [Domain; 2] = [Domain::Suburb, Domain::CityNight];

    pub fn name(self) -> &'static str {
        match self {
            Domain::Suburb => "suburb",
            Domain::CityNight => "city-night",
        }
    }

    pub fn style(self) -> &'static Style {
        match self {
            Domain::Suburb => &SUBURB,
            Domain::CityNight => &CITY_NIGHT,
        }
    }
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum CentreLine {
    DoubleYellow,
    WhiteDashed,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum Roadside {
    Houses,
    Buildings,
}

#[derive(Debug, Clone, Copy, PartialEq)]
pub enum StopSignStyle {
    /// Red octagon with a white rim and a white word bar.
    Octagon,
    /// Red disc with a white ring and a white bar.
    Disc,
}

/// Everything that differs between domains.
#[derive(Debug, Clone, PartialEq)]
pub struct Style {
    /// Traffic keeps left: the canonical (right-hand) world is rendered mirrored.
    pub left_hand: bool,
    pub night: bool,
    pub rain: bool,
    pub sky_top: Rgb,
    pub sky_horizon: Rgb,
    /// Colour that distant ground and objects fade to.
    pub haze: Rgb,
    /// Distance (m) at which haze reaches 63%.
    pub fog_distance: f32,
    /// Light falling on unlit surfaces (1 = full daylight).
    pub ambient: f32,
    pub asphalt: Rgb,
    pub marking: Rgb,
    pub centre_line: CentreLine,
    pub kerb: Rgb,
    pub sidewalk: Rgb,
    pub verge: Rgb,
    pub roadside: Roadside,
    /// Street lamps are lit (and light the ground around them).
    pub lamps_lit: bool,
    pub stop_sign: StopSignStyle,
    pub light_housing: Rgb,
    pub car_colours: &'static [Rgb],
    pub wall_colours: &'static [Rgb],
    pub roof_colours: &'static [Rgb],
    pub clothes: &'static [Rgb],
    /// Probability that a road has parking strips.
    pub parking_chance: f32,
    /// Largest number of lanes per direction on ordinary roads.
    pub max_lanes: u8,
    /// Probability of oncoming traffic.
    pub traffic_chance: f32,
    /// Largest number of people walking along the sidewalks.
    pub max_walkers: usize,
}

static SUBURB: Style = Style {
    left_hand: false,
    night: false,
    rain: false,
    sky_top: [0.30, 0.52, 0.86],
    sky_horizon: [0.72, 0.84, 0.95],
    haze: [0.74, 0.82, 0.90],
    fog_distance: 260.0,
    ambient: 1.0,
    asphalt: [0.36, 0.36, 0.38],
    marking: [0.93, 0.93, 0.90],
    centre_line: CentreLine::DoubleYellow,
    kerb: [0.72, 0.72, 0.70],
    sidewalk: [0.66, 0.64, 0.60],
    verge: [0.33, 0.55, 0.22],
    roadside: Roadside::Houses,
    lamps_lit: false,
    stop_sign: StopSignStyle::Octagon,
    light_housing: [0.80, 0.68, 0.12],
    car_colours: &[
        [0.75, 0.10, 0.10],
        [0.12, 0.28, 0.70],
        [0.92, 0.92, 0.92],
        [0.62, 0.64, 0.67],
        [0.10, 0.45, 0.25],
        [0.15, 0.15, 0.17],
        [0.85, 0.55, 0.15],
    ],
    wall_colours: &[[0.90, 0.86, 0.74], [0.80, 0.86, 0.90], [0.92, 0.80, 0.72], [0.86, 0.88, 0.80], [0.96, 0.95, 0.92]],
    roof_colours: &[[0.55, 0.20, 0.15], [0.30, 0.30, 0.34], [0.45, 0.32, 0.22]],
    clothes: &[[0.80, 0.20, 0.20], [0.20, 0.40, 0.80], [0.95, 0.85, 0.30], [0.25, 0.60, 0.35], [0.90, 0.90, 0.90]],
    parking_chance: 0.35,
    max_lanes: 1,
    traffic_chance: 0.4,
    max_walkers: 2,
};

static CITY_NIGHT: Style = Style {
    left_hand: true,
    night: true,
    rain: true,
    sky_top: [0.02, 0.02, 0.06],
    sky_horizon: [0.12, 0.10, 0.16],
    haze: [0.10, 0.09, 0.13],
    fog_distance: 70.0,
    ambient: 0.22,
    asphalt: [0.17, 0.17, 0.19],
    marking: [0.85, 0.85, 0.85],
    centre_line: CentreLine::WhiteDashed,
    kerb: [0.36, 0.36, 0.38],
    sidewalk: [0.28, 0.27, 0.30],
    verge: [0.30, 0.29, 0.31],
    roadside: Roadside::Buildings,
    lamps_lit: true,
    stop_sign: StopSignStyle::Disc,
    light_housing: [0.08, 0.08, 0.09],
    car_colours: &[
        [0.95, 0.78, 0.10],
        [0.55, 0.58, 0.62],
        [0.10, 0.10, 0.12],
        [0.45, 0.05, 0.25],
        [0.05, 0.30, 0.35],
        [0.90, 0.90, 0.92],
    ],
    wall_colours: &[[0.30, 0.27, 0.26], [0.22, 0.24, 0.30], [0.35, 0.30, 0.24], [0.26, 0.26, 0.26]],
    roof_colours: &[[0.12, 0.12, 0.14]],
    clothes: &[[0.10, 0.10, 0.12], [0.35, 0.10, 0.10], [0.15, 0.20, 0.35], [0.60, 0.60, 0.20], [0.40, 0.40, 0.42]],
    parking_chance: 0.6,
    max_lanes: 2,
    traffic_chance: 0.8,
    max_walkers: 4,
};
