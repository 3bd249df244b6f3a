//! The named scenarios: their worlds and routes.

use nalgebra::{Point2, Vector2};

use crate::config::Scenario;
use crate::noise::{self, STREAM_WORLD};
use crate::route::{Route, Stop};
use crate::world::{Agent, AgentKind, Landmark, LandmarkKind, Segment, SegmentKind, World};

/// Nominal speed on straight legs (m/s); with the corner blend the peak is below 1.5 m/s.
pub(crate) const SPEED_M_S: f64 = 1.2;
/// Half the duration of a corner blend (s); a right-angle corner then peaks near 2 rad/s.
pub(crate) const BLEND_HALF_S: f64 = 2.3;

fn p(x: f64, y: f64) -> Point2<f64> {
    Point2::new(x, y)
}

/// A straight wall from `a` to `b` with doorway gaps: `(distance of the gap's start from a,
/// width)`, in increasing order.
fn wall(out: &mut Vec<Segment>, a: Point2<f64>, b: Point2<f64>, gaps: &[(f64, f64)]) {
    let length = (b - a).norm();
    let dir = (b - a) / length;
    let mut start = 0.0;
    for &(gap_start, width) in gaps {
        out.push(Segment { a: a + dir * start, b: a + dir * gap_start, kind: SegmentKind::Wall });
        start = gap_start + width;
    }
    out.push(Segment { a: a + dir * start, b, kind: SegmentKind::Wall });
}

/// A closed rectangle of walls.
fn rectangle(out: &mut Vec<Segment>, x0: f64, y0: f64, x1: f64, y1: f64) {
    wall(out, p(x0, y0), p(x1, y0), &[]);
    wall(out, p(x1, y0), p(x1, y1), &[]);
    wall(out, p(x1, y1), p(x0, y1), &[]);
    wall(out, p(x0, y1), p(x0, y0), &[]);
}

/// A block of two rooms `[x0, x1] × [y0, y1]` split at the middle, each with a 1 m doorway in
/// the side `y = door_y` (which is `y0` or `y1`) and its door leaf open 90° into the room.
fn room_block(out: &mut Vec<Segment>, x0: f64, y0: f64, x1: f64, y1: f64, door_y: f64) {
    let xm = 0.5 * (x0 + x1);
    let half = xm - x0;
    let door_w = 1.0;
    let g1 = 0.5 * half - 0.5 * door_w;
    let g2 = half + 0.5 * half - 0.5 * door_w;
    let (other_y, inward) = if door_y == y1 { (y0, -1.0) } else { (y1, 1.0) };
    wall(out, p(x0, door_y), p(x1, door_y), &[(g1, door_w), (g2, door_w)]);
    wall(out, p(x0, other_y), p(x1, other_y), &[]);
    wall(out, p(x0, y0), p(x0, y1), &[]);
    wall(out, p(x1, y0), p(x1, y1), &[]);
    wall(out, p(xm, y0), p(xm, y1), &[]);
    for g in [g1, g2] {
        let hinge = p(x0 + g, door_y);
        out.push(Segment {
            a: hinge,
            b: hinge + Vector2::new(0.0, inward * 0.9),
            kind: SegmentKind::Door,
        });
    }
}

/// The office floor: 40 m × 30 m, a ring corridor and a central cross of 3 m corridors around
/// four blocks of two rooms, pillars along the corridors.
fn office_world() -> World {
    let mut segments = Vec::new();
    rectangle(&mut segments, 0.0, 0.0, 40.0, 30.0);
    room_block(&mut segments, 3.0, 3.0, 18.5, 13.5, 13.5);
    room_block(&mut segments, 21.5, 3.0, 37.0, 13.5, 13.5);
    room_block(&mut segments, 3.0, 16.5, 18.5, 27.0, 16.5);
    room_block(&mut segments, 21.5, 16.5, 37.0, 27.0, 16.5);
    let pole = |x, y| Landmark { center: p(x, y), radius_m: 0.15, kind: LandmarkKind::Pole };
    let landmarks = vec![
        pole(10.0, 0.4),
        pole(30.0, 0.4),
        pole(10.0, 29.6),
        pole(30.0, 29.6),
        pole(0.4, 8.0),
        pole(39.6, 22.0),
        pole(18.85, 8.0),
        pole(21.15, 22.0),
        pole(10.0, 16.15),
        pole(30.0, 13.85),
    ];
    World { segments, landmarks, agents: Vec::new() }
}

/// The office route: a figure-of-eight through the corridors, crossing itself at (20, 15).
fn office_route() -> Route {
    let w = [
        (1.5, 1.5),
        (20.0, 1.5),
        (20.0, 15.0),
        (38.5, 15.0),
        (38.5, 28.5),
        (20.0, 28.5),
        (20.0, 15.0),
        (1.5, 15.0),
    ];
    Route::new(w.iter().map(|&(x, y)| p(x, y)).collect(), SPEED_M_S, BLEND_HALF_S)
}

/// The fast route: the office's figure-of-eight at 1.8 m/s with corner blends of ±1.4 s
/// (a right-angle corner peaks at `4.375/1.4 = 3.1 rad/s`), and an in-place spin on the first
/// leg (counter-clockwise) and on the fourth (clockwise): one turn in 3 s after a 1 s
/// braking ramp.
fn fast_route() -> Route {
    let office = office_route();
    let route = Route::new(office.waypoints().to_vec(), 1.8, 1.4);
    // route times: leg 0 is (1.5, 1.5) → (20, 1.5), 18.5 m; leg 3 (38.5, 15) → (38.5, 28.5)
    let leg = |metres: f64| metres / 1.8;
    let spin = |route_s, spin_rad| Stop { route_s, ramp_s: 1.0, spin_s: 3.0, spin_rad };
    let (l0, l1, l2) = (leg(18.5), leg(13.5), leg(18.5));
    route.with_stops(vec![
        spin(0.5 * l0, core::f64::consts::TAU),
        spin(l0 + l1 + l2 + 0.5 * leg(13.5), -core::f64::consts::TAU),
    ])
}

/// The free corridor rectangles of the office (where agents walk).
const OFFICE_CORRIDORS: [(f64, f64, f64, f64); 6] = [
    (0.0, 0.0, 40.0, 3.0),
    (0.0, 27.0, 40.0, 30.0),
    (0.0, 0.0, 3.0, 30.0),
    (37.0, 0.0, 40.0, 30.0),
    (18.5, 0.0, 21.5, 30.0),
    (0.0, 13.5, 40.0, 16.5),
];

/// 20 agents (carts are numbers 7 and 15), each on a Lissajous path inside one corridor,
/// walking along it at 0.8–1.3 m/s and drifting across it.
fn crowd_agents(seed: u64) -> Vec<Agent> {
    let mut rng = noise::stream(seed, STREAM_WORLD);
    (0..20)
        .map(|i| {
            let (x0, y0, x1, y1) = OFFICE_CORRIDORS[i % OFFICE_CORRIDORS.len()];
            let (kind, radius_m) = if i == 7 || i == 15 {
                (AgentKind::Cart, 0.4)
            } else {
                (AgentKind::Pedestrian, 0.25)
            };
            let half = Vector2::new(0.5 * (x1 - x0), 0.5 * (y1 - y0)).add_scalar(-(radius_m + 0.1));
            let long_is_x = half.x > half.y;
            let along_speed = noise::uniform(&mut rng, 0.8, 1.3);
            let across_omega = noise::uniform(&mut rng, 0.2, 0.5);
            let (a_long, a_across) = if long_is_x { (half.x, half.y) } else { (half.y, half.x) };
            let (w_long, w_across) = (along_speed / a_long, across_omega);
            let a_across = a_across.min(0.4 / w_across);
            let phase = Vector2::new(
                noise::uniform(&mut rng, 0.0, core::f64::consts::TAU),
                noise::uniform(&mut rng, 0.0, core::f64::consts::TAU),
            );
            let (amplitude_m, omega_rad_s) = if long_is_x {
                (Vector2::new(a_long, a_across), Vector2::new(w_long, w_across))
            } else {
                (Vector2::new(a_across, a_long), Vector2::new(w_across, w_long))
            };
            Agent {
                kind,
                radius_m,
                center: p(0.5 * (x0 + x1), 0.5 * (y0 + y1)),
                amplitude_m,
                omega_rad_s,
                phase_rad: phase,
            }
        })
        .collect()
}

/// Distance from `q` to the segment `a b`.
fn distance_to_segment(q: &Point2<f64>, a: &Point2<f64>, b: &Point2<f64>) -> f64 {
    let e = b - a;
    let u = ((q - a).dot(&e) / e.norm_squared()).clamp(0.0, 1.0);
    (q - (a + e * u)).norm()
}

/// The park route: the office's figure-of-eight, 80 m × 60 m.
fn park_route() -> Route {
    let w = [
        (5.0, 5.0),
        (40.0, 5.0),
        (40.0, 30.0),
        (75.0, 30.0),
        (75.0, 55.0),
        (40.0, 55.0),
        (40.0, 30.0),
        (5.0, 30.0),
    ];
    Route::new(w.iter().map(|&(x, y)| p(x, y)).collect(), SPEED_M_S, BLEND_HALF_S)
}

/// 60 trees (radius 0.15–0.45 m) scattered over 90 m × 70 m, at least 3 m apart and 2 m from
/// the route.
fn park_world(seed: u64, route: &Route) -> World {
    let mut rng = noise::stream(seed, STREAM_WORLD);
    let wp = route.waypoints();
    let mut landmarks: Vec<Landmark> = Vec::new();
    let mut tries = 0;
    while landmarks.len() < 60 && tries < 100_000 {
        tries += 1;
        let q = p(noise::uniform(&mut rng, -5.0, 85.0), noise::uniform(&mut rng, -5.0, 65.0));
        let radius_m = noise::uniform(&mut rng, 0.15, 0.45);
        let near_route =
            (0..wp.len()).any(|i| distance_to_segment(&q, &wp[i], &wp[(i + 1) % wp.len()]) < 2.0);
        let near_tree = landmarks.iter().any(|l| (l.center - q).norm() < 3.0);
        if !near_route && !near_tree {
            landmarks.push(Landmark { center: q, radius_m, kind: LandmarkKind::Tree });
        }
    }
    World { segments: Vec::new(), landmarks, agents: Vec::new() }
}

/// The corridor ring: 100 m × 12 m outside, 2.5 m wide, no features but its corners.
fn corridor_world() -> World {
    let mut segments = Vec::new();
    rectangle(&mut segments, 0.0, 0.0, 100.0, 12.0);
    rectangle(&mut segments, 2.5, 2.5, 97.5, 9.5);
    World { segments, landmarks: Vec::new(), agents: Vec::new() }
}

fn corridor_route() -> Route {
    let w = [(1.25, 1.25), (98.75, 1.25), (98.75, 10.75), (1.25, 10.75)];
    Route::new(w.iter().map(|&(x, y)| p(x, y)).collect(), SPEED_M_S, BLEND_HALF_S)
}

/// The world and route of `scenario` (the seed places the trees and the agents).
pub(crate) fn build(scenario: Scenario, seed: u64) -> (World, Route) {
    match scenario {
        Scenario::Office => (office_world(), office_route()),
        Scenario::Crowd => {
            let mut world = office_world();
            world.agents = crowd_agents(seed);
            (world, office_route())
        }
        Scenario::Park => {
            let route = park_route();
            (park_world(seed, &route), route)
        }
        Scenario::Corridor => (corridor_world(), corridor_route()),
        Scenario::Fast => (office_world(), fast_route()),
    }
}
