//! The closed set of behaviours (the "kind" of a clip's action) and the visual cues that
//! justify them.

use std::fmt;

/// What the ego car does during a clip. Written to the manifest as [`Kind::name`].
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord)]
pub enum Kind {
    Accelerate,
    Decelerate,
    Stop,
    Keep,
    TurnLeft,
    TurnRight,
    LaneLeft,
    LaneRight,
}

impl Kind {
    pub const ALL: [Kind; 8] = [
        Kind::Accelerate,
        Kind::Decelerate,
        Kind::Stop,
        Kind::Keep,
        Kind::TurnLeft,
        Kind::TurnRight,
        Kind::LaneLeft,
        Kind::LaneRight,
    ];

    pub fn name(self) -> &'static str {
        match self {
            Kind::Accelerate => "accelerate",
            Kind::Decelerate => "decelerate",
            Kind::Stop => "stop",
            Kind::Keep => "keep",
            Kind::TurnLeft => "turn_left",
            Kind::TurnRight => "turn_right",
            Kind::LaneLeft => "lane_left",
            Kind::LaneRight => "lane_right",
        }
    }

    /// The same behaviour seen in a mirror (left-hand traffic is the mirrored world).
    pub fn mirrored(self) -> Kind {
        match self {
            Kind::TurnLeft => Kind::TurnRight,
            Kind::TurnRight => Kind::TurnLeft,
            Kind::LaneLeft => Kind::LaneRight,
            Kind::LaneRight => Kind::LaneLeft,
            other => other,
        }
    }

    /// +1 for behaviours that bend to the right, -1 to the left, 0 otherwise.
    pub fn side(self) -> f32 {
        match self {
            Kind::TurnRight | Kind::LaneRight => 1.0,
            Kind::TurnLeft | Kind::LaneLeft => -1.0,
            _ => 0.0,
        }
    }
}

impl fmt::Display for Kind {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// The visible reason for a behaviour; the justification sentence describes it.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Cue {
    ClearRoad,
    /// The light ahead is green; `changed`: it turned green during the clip.
    GreenLight {
        changed: bool,
    },
    LeadMovingAway,
    FollowingTraffic,
    LeadSlowing,
    YellowLight,
    PedestrianNearRoad,
    /// The light ahead is red; `changed`: it turned red during the clip.
    RedLight {
        changed: bool,
    },
    StopSign,
    PedestrianCrossing,
    LeadStopped,
    RoadCurves,
    IntersectionTurn,
    BlockedLane,
    SlowVehicle,
}

/// Everything the caption grammar needs to know about a clip.
#[derive(Debug, Clone, Copy, PartialEq)]
pub struct Facts {
    pub kind: Kind,
    pub cue: Cue,
    /// The ego car stands still at the first frame.
    pub from_standstill: bool,
    /// The ego car stands still during the whole clip.
    pub standing: bool,
}
