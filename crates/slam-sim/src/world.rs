//! The 2D world: static segments (walls, door leaves), static circles (poles, trees) and moving
//! circular agents (pedestrians, carts) with smooth seeded motion; exact ray casting against
//! all of them.

use nalgebra::{Point2, Vector2};

/// What a static segment is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum SegmentKind {
    /// A wall (rooms and corridors are built of these; doorways are gaps between them).
    Wall,
    /// An open door leaf standing in a doorway.
    Door,
}

/// A static line segment from `a` to `b`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Segment {
    /// One end (m, world frame).
    pub a: Point2<f64>,
    /// The other end.
    pub b: Point2<f64>,
    /// What it is.
    pub kind: SegmentKind,
}

/// What a static circle is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum LandmarkKind {
    /// A pillar or pole.
    Pole,
    /// A tree trunk.
    Tree,
}

/// A static circular landmark.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Landmark {
    /// Centre (m, world frame).
    pub center: Point2<f64>,
    /// Radius (m).
    pub radius_m: f64,
    /// What it is.
    pub kind: LandmarkKind,
}

/// What a moving agent is.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum AgentKind {
    /// A walking person (a circle of 0.25 m).
    Pedestrian,
    /// A pushed cart (a circle of 0.4 m).
    Cart,
}

/// A moving circle on a Lissajous path, smooth to every order:
/// `p(t) = c + (A_x sin(w_x t + φ_x), A_y sin(w_y t + φ_y))`, confined to the box `c ± A`.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Agent {
    /// What it is.
    pub kind: AgentKind,
    /// Radius (m).
    pub radius_m: f64,
    /// Centre of its motion (m).
    pub center: Point2<f64>,
    /// Amplitudes `A` (m).
    pub amplitude_m: Vector2<f64>,
    /// Angular frequencies `w` (rad/s).
    pub omega_rad_s: Vector2<f64>,
    /// Phases `φ` (rad).
    pub phase_rad: Vector2<f64>,
}

impl Agent {
    /// Position at `t_s` seconds.
    pub fn position_at(&self, t_s: f64) -> Point2<f64> {
        let a = &self.amplitude_m;
        let w = &self.omega_rad_s;
        let f = &self.phase_rad;
        self.center + Vector2::new(a.x * (w.x * t_s + f.x).sin(), a.y * (w.y * t_s + f.y).sin())
    }
    /// Velocity at `t_s` seconds.
    pub fn velocity_at(&self, t_s: f64) -> Vector2<f64> {
        let a = &self.amplitude_m;
        let w = &self.omega_rad_s;
        let f = &self.phase_rad;
        Vector2::new(a.x * w.x * (w.x * t_s + f.x).cos(), a.y * w.y * (w.y * t_s + f.y).cos())
    }
    /// An upper bound of its speed.
    pub fn max_speed_m_s(&self) -> f64 {
        self.amplitude_m.component_mul(&self.omega_rad_s).norm()
    }
}

/// Everything in the world.
#[derive(Clone, Debug, Default)]
pub struct World {
    /// Static segments; a return's object id `w<i>` is an index here.
    pub segments: Vec<Segment>,
    /// Static circles; object id `l<i>`.
    pub landmarks: Vec<Landmark>,
    /// Moving agents; object id `a<i>`.
    pub agents: Vec<Agent>,
}

/// What a ray hit.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Hit {
    /// Nothing (within the caster's reach).
    Nothing,
    /// Static segment `i`.
    Segment(u32),
    /// Static landmark `i`.
    Landmark(u32),
    /// Moving agent `i`.
    Agent(u32),
}

impl Hit {
    /// Whether the object hit moves.
    pub fn is_moving(self) -> bool {
        matches!(self, Hit::Agent(_))
    }
    /// Whether the object hit is static.
    pub fn is_static(self) -> bool {
        matches!(self, Hit::Segment(_) | Hit::Landmark(_))
    }
}

fn cross(a: &Vector2<f64>, b: &Vector2<f64>) -> f64 {
    a.x * b.y - a.y * b.x
}

/// Distance along the ray `o + r·d` (`d` unit) to segment `a b`, if it crosses it at `r > 0`.
/// Solves `o + r d = a + u (b − a)` by Cramer's rule.
pub fn ray_segment(
    o: &Point2<f64>,
    d: &Vector2<f64>,
    a: &Point2<f64>,
    b: &Point2<f64>,
) -> Option<f64> {
    let e = b - a;
    let denom = cross(d, &e);
    if denom == 0.0 {
        return None;
    }
    let w = a - o;
    let r = cross(&w, &e) / denom;
    let u = cross(&w, d) / denom;
    (r > 0.0 && (0.0..=1.0).contains(&u)).then_some(r)
}

/// Distance along the ray `o + r·d` (`d` unit) to the circle `(c, ρ)` from outside; `None` when
/// it misses or `o` is inside. The near root is taken as `cc/(−b + √disc)` to avoid cancellation.
pub fn ray_circle(o: &Point2<f64>, d: &Vector2<f64>, c: &Point2<f64>, radius: f64) -> Option<f64> {
    let w = o - c;
    let b = d.dot(&w);
    let cc = w.norm_squared() - radius * radius;
    if cc <= 0.0 || b >= 0.0 {
        return None;
    }
    let disc = b * b - cc;
    if disc < 0.0 {
        return None;
    }
    Some(cc / (-b + disc.sqrt()))
}

impl World {
    /// The nearest hit of the ray from `o` along unit `d` at time `t_s` (agents where they are
    /// then), by testing every object; the reference the culled caster is checked against.
    pub fn cast(
        &self,
        o: &Point2<f64>,
        d: &Vector2<f64>,
        t_s: f64,
        with_agents: bool,
    ) -> (f64, Hit) {
        let mut best = (f64::INFINITY, Hit::Nothing);
        for (i, s) in self.segments.iter().enumerate() {
            if let Some(r) = ray_segment(o, d, &s.a, &s.b)
                && r < best.0
            {
                best = (r, Hit::Segment(i as u32));
            }
        }
        for (i, l) in self.landmarks.iter().enumerate() {
            if let Some(r) = ray_circle(o, d, &l.center, l.radius_m)
                && r < best.0
            {
                best = (r, Hit::Landmark(i as u32));
            }
        }
        if with_agents {
            for (i, a) in self.agents.iter().enumerate() {
                if let Some(r) = ray_circle(o, d, &a.position_at(t_s), a.radius_m)
                    && r < best.0
                {
                    best = (r, Hit::Agent(i as u32));
                }
            }
        }
        best
    }

    /// Distance from `p` to the surface of the object `hit` at time `t_s` (for checks).
    pub fn distance_to_surface(&self, p: &Point2<f64>, hit: Hit, t_s: f64) -> Option<f64> {
        match hit {
            Hit::Nothing => None,
            Hit::Segment(i) => {
                let s = self.segments.get(i as usize)?;
                let e = s.b - s.a;
                let u = (p - s.a).dot(&e) / e.norm_squared();
                let q = s.a + e * u.clamp(0.0, 1.0);
                Some((p - q).norm())
            }
            Hit::Landmark(i) => {
                let l = self.landmarks.get(i as usize)?;
                Some(((p - l.center).norm() - l.radius_m).abs())
            }
            Hit::Agent(i) => {
                let a = self.agents.get(i as usize)?;
                Some(((p - a.position_at(t_s)).norm() - a.radius_m).abs())
            }
        }
    }
}
