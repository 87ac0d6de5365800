//! BDD-X-style action and justification sentences from a varied grammar: subject
//! variants, synonymous verb phrases, optional adverbs and place phrases, and
//! justifications as "because/since/as" clauses or purpose phrases. The behaviour is
//! always recoverable from the action sentence (see the test at the bottom), the cue
//! from the justification. No trailing full stop, like BDD-X.

use crate::kind::{Cue, Facts, Kind};
use crate::rng::Rng;

const SUBJECTS: [&str; 4] = ["The car", "The car", "The ego car", "It"];
const CONNECTORS: [&str; 4] = ["because", "because", "since", "as"];

/// (action, justification) for a clip; `facts` are in the rendered (possibly
/// mirrored) frame, so "left" and "right" match the frames.
pub fn caption(facts: &Facts, rng: &mut Rng) -> (String, String) {
    (action(facts, rng), justification(facts, rng))
}

fn action(facts: &Facts, rng: &mut Rng) -> String {
    let dir = direction(facts.kind);
    let (verbs, adverbs, places): (&[&str], &[&str], &[&str]) = match facts.kind {
        Kind::Accelerate if facts.from_standstill => (
            &[
                "starts moving forward",
                "begins to accelerate",
                "pulls away",
                "accelerates from a standstill",
                "starts to move",
            ],
            &[" slowly", " smoothly"],
            &[],
        ),
        Kind::Accelerate => (
            &["accelerates", "speeds up", "is accelerating", "picks up speed", "accelerates forward", "gains speed"],
            &[" gradually", " steadily", " smoothly"],
            &[],
        ),
        Kind::Decelerate => (
            &["slows down", "decelerates", "is slowing down", "reduces its speed", "slows", "begins to slow down"],
            &[" gradually", " slightly", " carefully"],
            &[],
        ),
        Kind::Stop if facts.standing => (
            &["is stopped", "remains stopped", "stays stopped", "waits", "is waiting", "remains stationary"],
            &[],
            stop_places(facts.cue),
        ),
        Kind::Stop => (
            &[
                "stops",
                "comes to a stop",
                "is stopping",
                "slows to a stop",
                "brakes to a stop",
                "comes to a complete stop",
            ],
            &[],
            stop_places(facts.cue),
        ),
        Kind::Keep => (
            &[
                "drives forward",
                "keeps its speed",
                "is driving at a steady speed",
                "cruises down the road",
                "continues forward",
                "maintains its speed",
                "moves forward at a constant speed",
                "drives down the street",
            ],
            &[],
            &[],
        ),
        Kind::TurnLeft | Kind::TurnRight => (
            &["turns {dir}", "is turning {dir}", "makes a {dir} turn", "steers to the {dir}"],
            &[],
            if facts.cue == Cue::IntersectionTurn {
                &[" at the intersection", " onto the cross street", " at the corner"]
            } else {
                &[" along the road", " with the curve", " following the bend"]
            },
        ),
        Kind::LaneLeft | Kind::LaneRight => (
            &[
                "changes lanes to the {dir}",
                "merges into the {dir} lane",
                "moves into the {dir} lane",
                "switches to the {dir} lane",
                "moves over to the {dir} lane",
            ],
            &[],
            &[],
        ),
    };
    let mut sentence = format!("{} {}", rng.pick(&SUBJECTS), rng.pick(verbs).replace("{dir}", dir));
    if !adverbs.is_empty() && rng.chance(0.3) {
        let adverb = *rng.pick(adverbs);
        sentence.push_str(adverb);
    }
    if !places.is_empty() && rng.chance(0.5) {
        let place = *rng.pick(places);
        sentence.push_str(place);
    }
    sentence
}

fn stop_places(cue: Cue) -> &'static [&'static str] {
    match cue {
        Cue::RedLight { .. } => &[" at the intersection", " at the red light", " at the traffic light"],
        Cue::StopSign => &[" at the stop sign", " at the intersection"],
        Cue::PedestrianCrossing => &[" at the crosswalk", " before the crosswalk"],
        Cue::LeadStopped => &[" behind the car in front", " behind a stopped car", " in traffic"],
        _ => &[],
    }
}

fn direction(kind: Kind) -> &'static str {
    if kind.side() < 0.0 {
        "left"
    } else {
        "right"
    }
}

fn justification(facts: &Facts, rng: &mut Rng) -> String {
    // Reasons take a connector ("because ..."); purposes ("to ...") stand alone.
    let (reasons, purposes): (&[&str], &[&str]) = match facts.cue {
        Cue::ClearRoad if facts.kind == Kind::Keep => (
            &[
                "the road ahead is clear",
                "traffic is flowing freely",
                "there are no obstacles ahead",
                "the lane ahead is empty",
            ],
            &["because of the clear road"],
        ),
        Cue::ClearRoad => (
            &[
                "the road ahead is clear",
                "there is no traffic in front of it",
                "the lane ahead is empty",
                "there are no cars ahead of it",
            ],
            &[],
        ),
        Cue::GreenLight { changed: true } => (
            &[
                "the light turned green",
                "the traffic light has turned green",
                "the signal changed to green",
                "the light is now green",
            ],
            &[],
        ),
        Cue::GreenLight { changed: false } => (
            &["the light is green", "the traffic light ahead is green", "it has a green light"],
            &["because of the green light"],
        ),
        Cue::LeadMovingAway => (
            &[
                "the traffic ahead is moving",
                "the car in front is pulling away",
                "traffic in front has started moving",
                "the car ahead is speeding up",
            ],
            &[],
        ),
        Cue::FollowingTraffic => (
            &[
                "it is following the car ahead",
                "the traffic ahead is moving at a steady pace",
                "the car in front is moving at the same speed",
            ],
            &["to keep a safe distance from the car ahead"],
        ),
        Cue::LeadSlowing => (
            &[
                "the car in front is slowing down",
                "the vehicle ahead is braking",
                "traffic ahead is slowing",
                "the car ahead is braking",
            ],
            &["to keep a safe distance from the car in front"],
        ),
        Cue::YellowLight => (
            &["the light turned yellow", "the traffic light is turning yellow", "the signal ahead changed to yellow"],
            &["because of the yellow light"],
        ),
        Cue::PedestrianNearRoad => (
            &[
                "there is a pedestrian near the road ahead",
                "a pedestrian is about to cross",
                "people are waiting to cross the street",
                "a pedestrian is approaching the crosswalk",
            ],
            &[],
        ),
        Cue::RedLight { changed: true } => (
            &["the light turned red", "the traffic light has turned red", "the signal changed to red"],
            &["because of the red light"],
        ),
        Cue::RedLight { changed: false } => (
            &["the light is red", "the traffic light ahead is red", "it has a red light"],
            &["because of the red light", "to obey the red light"],
        ),
        Cue::StopSign => (
            &["there is a stop sign", "there is a stop sign at the intersection", "it has reached a stop sign"],
            &["to obey the stop sign", "because of the stop sign"],
        ),
        Cue::PedestrianCrossing => (
            &[
                "there is a pedestrian crossing the road",
                "a pedestrian is walking across the crosswalk",
                "someone is crossing the street in front of it",
            ],
            &["to let the pedestrian cross", "to yield to a pedestrian"],
        ),
        Cue::LeadStopped => (
            &[
                "the car in front has stopped",
                "traffic ahead is stopped",
                "there is a stopped car ahead",
                "the car ahead is not moving",
            ],
            &["to avoid hitting the car in front"],
        ),
        Cue::RoadCurves => (
            &["the road curves to the {dir}", "the road bends {dir}", "the lane curves {dir}"],
            &["to follow the road", "to stay in its lane"],
        ),
        Cue::IntersectionTurn => (
            &[],
            &[
                "to turn onto the cross street",
                "to follow its route",
                "to enter the side road",
                "to get onto another street",
            ],
        ),
        Cue::BlockedLane => (
            &[
                "there is a parked car blocking its lane",
                "a stopped vehicle is blocking the lane",
                "a car with hazard lights is stopped ahead",
            ],
            &["to get around a stopped car", "to avoid the stopped vehicle"],
        ),
        Cue::SlowVehicle => (
            &["the car ahead is moving slowly", "there is a slow vehicle in its lane"],
            &["to pass a slower car", "to overtake a slow vehicle"],
        ),
    };
    let n = reasons.len() + purposes.len();
    let i = rng.below(n);
    let text = if i < reasons.len() {
        format!("{} {}", rng.pick(&CONNECTORS), reasons[i])
    } else {
        purposes[i - reasons.len()].to_string()
    };
    text.replace("{dir}", direction(facts.kind))
}

#[cfg(test)]
mod tests {
    use super::*;

    /// A keyword reading of an action sentence: the grammar must keep it unambiguous.
    fn kind_of(action: &str) -> Option<Kind> {
        let side = |left, right| {
            if action.contains("left") {
                Some(left)
            } else if action.contains("right") {
                Some(right)
            } else {
                None
            }
        };
        if action.contains("lane") {
            side(Kind::LaneLeft, Kind::LaneRight)
        } else if action.contains("turn") || action.contains("steers") {
            side(Kind::TurnLeft, Kind::TurnRight)
        } else if ["stop", "wait", "stationary"].iter().any(|w| action.contains(w)) {
            Some(Kind::Stop)
        } else if [
            "accelerat",
            "speeds up",
            "picks up speed",
            "gains speed",
            "starts moving",
            "starts to move",
            "pulls away",
        ]
        .iter()
        .any(|w| action.contains(w))
        {
            Some(Kind::Accelerate)
        } else if ["slow", "decelerat", "reduces"].iter().any(|w| action.contains(w)) {
            Some(Kind::Decelerate)
        } else if ["drives", "keeps", "steady", "cruises", "continues", "maintains", "constant"]
            .iter()
            .any(|w| action.contains(w))
        {
            Some(Kind::Keep)
        } else {
            None
        }
    }

    #[test]
    fn kind_is_recoverable_from_every_action_variant() {
        let cues = [
            Cue::ClearRoad,
            Cue::GreenLight { changed: true },
            Cue::RedLight { changed: false },
            Cue::StopSign,
            Cue::PedestrianCrossing,
            Cue::LeadStopped,
            Cue::RoadCurves,
            Cue::IntersectionTurn,
        ];
        let mut rng = Rng::new(3);
        for kind in Kind::ALL {
            for cue in cues {
                for flag in [false, true] {
                    let facts = Facts { kind, cue, from_standstill: flag, standing: flag };
                    for _ in 0..40 {
                        let (action, justification) = caption(&facts, &mut rng);
                        assert_eq!(kind_of(&action), Some(kind), "{action:?}");
                        assert!(!justification.is_empty() && !justification.contains('{'), "{justification:?}");
                    }
                }
            }
        }
    }
}
