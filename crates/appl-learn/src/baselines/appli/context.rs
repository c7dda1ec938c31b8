//! APPLI's contexts, produced in simulation.
//!
//! In APPLI a context is a place where a person corrected the robot and tied it to one library set
//! (curve → θ2, narrow_corridor → θ3, open_space → θ4, narrow_entrance → θ5, normal_1 → θ6,
//! normal_2 → θ7). Here a documented geometric rule plays the person: it reads the true world (as
//! someone watching would see it) around the robot and along the next metre of the plan the robot
//! is following:
//!
//! - `c0`: clearance at the robot, the distance from `base_link` to the nearest cylinder surface (m);
//! - `c1`: the least clearance along the next [`ContextRule::lookahead_m`] of the global plan (m);
//! - `width`: the free width across the plan at half the look-ahead, the sum of the two
//!   perpendicular free distances (each capped at 2 m);
//! - `turn`: the plan's net heading change over the look-ahead, from the direction of its first
//!   0.3 m to that of its last 0.3 m (rad).
//!
//! The first of these that holds names the context (the defaults are in [`ContextRule`]):
//!
//! 1. **open_space**: `c0 ≥ open_c0` and `c1 ≥ open_c1` (nothing near, nothing ahead);
//! 2. **narrow_entrance**: `c1 < entrance_c1` and `c0 ≥ c1 + entrance_margin` (a gap ahead,
//!    clearly tighter than here);
//! 3. **narrow_corridor**: `c0 < corridor_c0`, `c1 < corridor_c1`, `width < corridor_width`
//!    and `turn < corridor_turn` (tight on both sides and straight);
//! 4. **curve**: `turn ≥ curve_turn` (the path bends hard);
//! 5. **normal_1**: `normal_c0_min ≤ c0 < normal_c0_max`, `normal_c1_min ≤ c1 < normal_c1_max`
//!    and `turn < normal_turn` (moderate clearance here and ahead, going straight);
//! 6. **normal_2**: `c0 ≥ normal2_c0`, `normal_c1_min ≤ c1 < normal_c1_max` and
//!    `turn < normal_turn` (room here, an obstacle near the path ahead);
//!
//! and otherwise no context holds (a person would not have corrected the robot there). The two
//! normal contexts are boxes with a gap to every other context (no point of one is a hair from a
//! point of another), because the classifier sees only the scan: a first version that gave every
//! leftover place a normal context made the neighbours indistinguishable (held-out accuracy 51 %,
//! 0.6 % of scans confident). The APPLI code names θ6 and θ7 only "normal_1" and "normal_2"; which
//! ordinary place each stands for is our choice, read from the sets: θ6 keeps away from obstacles
//! (occdist 0.95) at a walking pace, θ7 follows the path (goal bias 0.22) with fine angular
//! sampling. The six-context rule is chosen with `contexts = 6`; four stays the default, and
//! models written before the normal contexts existed (no `contexts` field) read as four
//! ([`ContextRule::contexts`]).
//! All six contexts are left–right symmetric, so the mirror of a context is itself.

use appl_world::World;
use serde::{Deserialize, Serialize};

/// A context and the library set APPLI ties to it.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize, PartialOrd, Ord)]
#[serde(rename_all = "snake_case")]
pub enum Context {
    Curve,
    NarrowCorridor,
    OpenSpace,
    NarrowEntrance,
    #[serde(rename = "normal_1")]
    Normal1,
    #[serde(rename = "normal_2")]
    Normal2,
}

impl Context {
    /// Class order of the classifier: class `k` selects library set `k + 1` (θ2…θ7).
    pub const ALL: [Context; 6] = [
        Context::Curve,
        Context::NarrowCorridor,
        Context::OpenSpace,
        Context::NarrowEntrance,
        Context::Normal1,
        Context::Normal2,
    ];

    /// The library set's name (θ2…θ5 of the paper's Table 1).
    pub fn set_name(self) -> &'static str {
        match self {
            Context::Curve => "curve",
            Context::NarrowCorridor => "narrow_corridor",
            Context::OpenSpace => "open_space",
            Context::NarrowEntrance => "narrow_entrance",
            Context::Normal1 => "normal_1",
            Context::Normal2 => "normal_2",
        }
    }

    pub fn index(self) -> usize {
        Context::ALL.iter().position(|&c| c == self).expect("listed")
    }
}

/// The thresholds of the rule (metres and radians).
#[derive(Clone, Copy, Debug, PartialEq, Serialize, Deserialize)]
#[serde(deny_unknown_fields)]
pub struct ContextRule {
    pub lookahead_m: f64,
    pub open_c0: f64,
    pub open_c1: f64,
    pub entrance_c1: f64,
    /// How much roomier it must be here than at the gap ahead.
    pub entrance_margin: f64,
    pub corridor_c0: f64,
    pub corridor_c1: f64,
    pub corridor_width: f64,
    pub corridor_turn: f64,
    pub curve_turn: f64,
    /// How many contexts the rule names: 4 (θ2…θ5, the default, and what models written before
    /// the normal contexts existed read as) or 6 (all of θ2…θ7). Six is not the default yet: with
    /// them the classifier reaches 77 % held-out accuracy (88 % with four) and only 1.7 % of scans
    /// clear the 0.8 confidence gate (31 % with four), so deployed APPLI would keep θ1 nearly
    /// always (README, "Where the paper is silent").
    #[serde(default = "four_contexts")]
    pub contexts: usize,
    #[serde(default = "normal_defaults::c0_min")]
    pub normal_c0_min: f64,
    #[serde(default = "normal_defaults::c0_max")]
    pub normal_c0_max: f64,
    #[serde(default = "normal_defaults::c1_min")]
    pub normal_c1_min: f64,
    #[serde(default = "normal_defaults::c1_max")]
    pub normal_c1_max: f64,
    #[serde(default = "normal_defaults::normal2_c0")]
    pub normal2_c0: f64,
    #[serde(default = "normal_defaults::turn")]
    pub normal_turn: f64,
}

fn four_contexts() -> usize {
    4
}

/// The normal contexts' thresholds, also what a saved rule without them reads as.
mod normal_defaults {
    pub fn c0_min() -> f64 {
        0.6
    }
    pub fn c0_max() -> f64 {
        0.85
    }
    pub fn c1_min() -> f64 {
        0.45
    }
    pub fn c1_max() -> f64 {
        0.6
    }
    pub fn normal2_c0() -> f64 {
        0.95
    }
    pub fn turn() -> f64 {
        0.5
    }
}

impl Default for ContextRule {
    /// Set from the distributions of the four quantities along Default DWA's drives through
    /// BARN worlds 0–39 and 200–239 (`examples/contexts.rs` prints the resulting class counts);
    /// the two normal thresholds from where no other context held along every fifth training
    /// world (`examples/context_geometry.rs` prints each look's quantities).
    fn default() -> Self {
        ContextRule {
            lookahead_m: 1.0,
            open_c0: 0.9,
            open_c1: 0.7,
            entrance_c1: 0.35,
            entrance_margin: 0.25,
            corridor_c0: 0.5,
            corridor_c1: 0.4,
            corridor_width: 1.5,
            corridor_turn: 0.5,
            curve_turn: 0.8,
            contexts: 4,
            normal_c0_min: normal_defaults::c0_min(),
            normal_c0_max: normal_defaults::c0_max(),
            normal_c1_min: normal_defaults::c1_min(),
            normal_c1_max: normal_defaults::c1_max(),
            normal2_c0: normal_defaults::normal2_c0(),
            normal_turn: normal_defaults::turn(),
        }
    }
}

impl ContextRule {
    pub fn validate(&self) -> Result<(), String> {
        let fields = [
            ("lookahead_m", self.lookahead_m),
            ("open_c0", self.open_c0),
            ("open_c1", self.open_c1),
            ("entrance_c1", self.entrance_c1),
            ("entrance_margin", self.entrance_margin),
            ("corridor_c0", self.corridor_c0),
            ("corridor_c1", self.corridor_c1),
            ("corridor_width", self.corridor_width),
            ("corridor_turn", self.corridor_turn),
            ("curve_turn", self.curve_turn),
            ("normal_c0_min", self.normal_c0_min),
            ("normal_c0_max", self.normal_c0_max),
            ("normal_c1_min", self.normal_c1_min),
            ("normal_c1_max", self.normal_c1_max),
            ("normal2_c0", self.normal2_c0),
            ("normal_turn", self.normal_turn),
        ];
        for (name, v) in fields {
            if !(v.is_finite() && v > 0.0) {
                return Err(format!("context_rule.{name} is {v}, expected a finite number > 0"));
            }
        }
        if self.contexts != 4 && self.contexts != Context::ALL.len() {
            return Err(format!("context_rule.contexts is {}, expected 4 (θ2…θ5) or 6 (θ2…θ7)", self.contexts));
        }
        for (lo, hi, (lo_name, hi_name)) in [
            (self.normal_c0_min, self.normal_c0_max, ("normal_c0_min", "normal_c0_max")),
            (self.normal_c1_min, self.normal_c1_max, ("normal_c1_min", "normal_c1_max")),
        ] {
            if lo >= hi {
                return Err(format!("context_rule.{lo_name} is {lo}, expected less than {hi_name} ({hi})"));
            }
        }
        Ok(())
    }

    /// The contexts the rule names, in class order.
    pub fn classes(&self) -> &'static [Context] {
        &Context::ALL[..self.contexts.min(Context::ALL.len())]
    }

    /// The context at the robot's `pose` ([x, y, yaw], world frame) with `plan` ([x, y] points,
    /// world frame, from the robot on), or `None`.
    pub fn label(&self, world: &World, pose: [f64; 3], plan: &[[f64; 2]]) -> Option<Context> {
        let g = Geometry::measure(world, pose, plan, self.lookahead_m)?;
        if g.c0 >= self.open_c0 && g.c1 >= self.open_c1 {
            Some(Context::OpenSpace)
        } else if g.c1 < self.entrance_c1 && g.c0 >= g.c1 + self.entrance_margin {
            Some(Context::NarrowEntrance)
        } else if g.c0 < self.corridor_c0
            && g.c1 < self.corridor_c1
            && g.width < self.corridor_width
            && g.turn < self.corridor_turn
        {
            Some(Context::NarrowCorridor)
        } else if g.turn >= self.curve_turn {
            Some(Context::Curve)
        } else if self.contexts < 6
            || g.turn >= self.normal_turn
            || !(self.normal_c1_min..self.normal_c1_max).contains(&g.c1)
        {
            None
        } else if (self.normal_c0_min..self.normal_c0_max).contains(&g.c0) {
            Some(Context::Normal1)
        } else if g.c0 >= self.normal2_c0 {
            Some(Context::Normal2)
        } else {
            None
        }
    }
}

/// The measured quantities of the rule.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Geometry {
    pub c0: f64,
    pub c1: f64,
    pub width: f64,
    pub turn: f64,
}

/// Radius of the disc swept to measure free width, m.
const PROBE_M: f64 = 0.05;

/// Distance from `p` to the nearest cylinder surface (negative inside one).
pub fn clearance(world: &World, p: [f64; 2]) -> f64 {
    world.obstacles.iter().map(|c| ((p[0] - c.x).hypot(p[1] - c.y)) - c.r).fold(f64::INFINITY, f64::min)
}

/// Free distance from `o` along unit `d`, up to `max`, for a probe disc of radius `probe` (a thin
/// ray would slip through the few-centimetre gaps between a wall's cylinders).
fn free_distance(world: &World, o: [f64; 2], d: [f64; 2], max: f64, probe: f64) -> f64 {
    // Ray–circle intersections against every cylinder: a few hundred, cheap at 4 Hz.
    let mut best = max;
    for c in &world.obstacles {
        let (fx, fy) = (o[0] - c.x, o[1] - c.y);
        let b = fx * d[0] + fy * d[1];
        let r = c.r + probe;
        let disc = b * b - (fx * fx + fy * fy - r * r);
        if disc >= 0.0 {
            let t = -b - disc.sqrt();
            if t >= 0.0 && t < best {
                best = t;
            } else if t < 0.0 && -b + disc.sqrt() >= 0.0 {
                return 0.0; // o inside a cylinder
            }
        }
    }
    best
}

/// The points of `plan` up to `length` metres of arc from its start, resampled every `step` m.
fn resample(plan: &[[f64; 2]], length: f64, step: f64) -> Vec<[f64; 2]> {
    let mut out = vec![plan[0]];
    let (mut s, mut next) = (0.0, step);
    for w in plan.windows(2) {
        let seg = (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1]);
        while seg > 0.0 && next <= s + seg && next <= length + 1e-9 {
            let f = (next - s) / seg;
            out.push([w[0][0] + f * (w[1][0] - w[0][0]), w[0][1] + f * (w[1][1] - w[0][1])]);
            next += step;
        }
        s += seg;
        if s > length {
            break;
        }
    }
    out
}

impl Geometry {
    /// `None` when the plan is shorter than one 0.1 m chord (nothing to judge).
    pub fn measure(world: &World, pose: [f64; 3], plan: &[[f64; 2]], lookahead: f64) -> Option<Geometry> {
        if plan.len() < 2 {
            return None;
        }
        let c0 = clearance(world, [pose[0], pose[1]]);
        let fine = resample(plan, lookahead, 0.05);
        let c1 = fine.iter().map(|&p| clearance(world, p)).fold(f64::INFINITY, f64::min);
        let chords = resample(plan, lookahead, 0.1);
        if chords.len() < 2 {
            return None;
        }
        // Net heading change between the plan's first and last 0.3 m (navfn's small wiggles cancel).
        let k = (chords.len() - 1).min(3);
        let heading = |a: [f64; 2], b: [f64; 2]| (b[1] - a[1]).atan2(b[0] - a[0]);
        let last = chords.len() - 1;
        let turn =
            appl_world::geometry::wrap_angle(heading(chords[last - k], chords[last]) - heading(chords[0], chords[k]))
                .abs();
        let mid = chords.len() / 2;
        let (a, b) = (chords[mid.saturating_sub(1)], chords[mid]);
        let len = (b[0] - a[0]).hypot(b[1] - a[1]).max(1e-9);
        let n = [-(b[1] - a[1]) / len, (b[0] - a[0]) / len];
        let width = free_distance(world, b, n, 2.0, PROBE_M)
            + free_distance(world, b, [-n[0], -n[1]], 2.0, PROBE_M)
            + 2.0 * PROBE_M;
        Some(Geometry { c0, c1, width, turn })
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use appl_world::Grid;

    fn empty_world() -> World {
        let text = vec![".".repeat(30); 30].join("\n");
        let grid = Grid::from_text(&text).expect("a 30×30 grid");
        World::new("test", grid, vec![(0, 0)]).expect("a world")
    }

    #[test]
    fn open_ground_is_open_space_and_a_right_angle_bend_turns_a_quarter() {
        let empty = empty_world();
        let rule = ContextRule::default();
        // Far above the field (y > 10 m), moving up: nothing near but the corridor walls.
        let straight: Vec<[f64; 2]> = (0..40).map(|i| [-2.25, 11.0 + 0.05 * i as f64]).collect();
        let g = Geometry::measure(&empty, [-2.25, 11.0, 1.57], &straight, 1.0).unwrap();
        assert!(g.turn < 1e-9 && g.c0 > 0.9, "{g:?}");
        assert_eq!(rule.label(&empty, [-2.25, 11.0, 1.57], &straight), Some(Context::OpenSpace));
        // A right-angle bend within the metre ahead is a curve unless something else holds first.
        let bend: Vec<[f64; 2]> = (0..10)
            .map(|i| [-2.25, 11.0 + 0.05 * i as f64])
            .chain((0..10).map(|i| [-2.25 + 0.05 * i as f64, 11.45]))
            .collect();
        let g = Geometry::measure(&empty, [-2.25, 11.0, 1.57], &bend, 1.0).unwrap();
        assert!((g.turn - std::f64::consts::FRAC_PI_2).abs() < 0.05, "{g:?}");
    }

    #[test]
    fn moderate_clearance_and_room_with_an_obstacle_ahead_are_the_normal_contexts() {
        let empty = empty_world();
        let rule = ContextRule { contexts: 6, ..ContextRule::default() };
        let post =
            |x: f64, y: f64| World { obstacles: vec![appl_world::geometry::Circle { x, y, r: 0.25 }], ..empty.clone() };
        // Straight on from (−2.25, 11) upward, far above BARN's field.
        let straight: Vec<[f64; 2]> = (0..40).map(|i| [-2.25, 11.0 + 0.05 * i as f64]).collect();
        let pose = [-2.25, 11.0, 1.57];
        let at = |w: &World| (rule.label(w, pose, &straight), Geometry::measure(w, pose, &straight, 1.0).unwrap());
        // A post 0.65 m from the robot and 0.5 m from the path half a metre ahead: normal_1.
        let (context, g) = at(&post(-1.5, 11.5));
        assert!((0.6..0.85).contains(&g.c0) && (0.45..0.6).contains(&g.c1) && g.turn < 1e-9, "{g:?}");
        assert_eq!(context, Some(Context::Normal1));
        // A post 0.5 m from the path a metre ahead, nothing near the robot: normal_2.
        let (context, g) = at(&post(-1.5, 12.0));
        assert!(g.c0 >= 0.95 && (0.45..0.6).contains(&g.c1), "{g:?}");
        assert_eq!(context, Some(Context::Normal2));
        // In the gaps between the boxes no context holds: c1 of 0.4 (entrance needs < 0.35) …
        let (context, g) = at(&post(-1.6, 12.0));
        assert!((g.c1 - 0.4).abs() < 1e-9 && g.c0 > 0.9, "{g:?}");
        assert_eq!(context, None);
        // … and c0 of 0.88 with c1 0.5 (normal_1 ends at 0.85, normal_2 starts at 0.95).
        let (context, g) = at(&post(-1.5, 11.85));
        assert!((0.85..0.95).contains(&g.c0) && (0.45..0.6).contains(&g.c1), "{g:?}");
        assert_eq!(context, None);
        // The four-context rule of older models never names them.
        let four = ContextRule { contexts: 4, ..rule };
        assert_eq!(four.label(&post(-1.5, 11.5), pose, &straight), None);
        assert_eq!(four.label(&post(-1.5, 12.0), pose, &straight), None);
        assert_eq!(four.classes(), &Context::ALL[..4]);
        assert_eq!(rule.classes(), &Context::ALL[..]);
    }

    #[test]
    fn a_rule_saved_before_the_normal_contexts_reads_as_four() {
        let mut old = serde_json::to_value(ContextRule::default()).unwrap();
        for k in [
            "contexts",
            "normal_c0_min",
            "normal_c0_max",
            "normal_c1_min",
            "normal_c1_max",
            "normal2_c0",
            "normal_turn",
        ] {
            old.as_object_mut().unwrap().remove(k);
        }
        let rule: ContextRule = serde_json::from_value(old).unwrap();
        assert_eq!(rule, ContextRule::default(), "the four-context rule, the default");
        assert!(ContextRule { contexts: 5, ..rule }.validate().unwrap_err().contains("context_rule.contexts"));
        let e = ContextRule { normal_c1_min: 0.7, ..ContextRule::default() }.validate().unwrap_err();
        assert!(e.contains("context_rule.normal_c1_min") && e.contains("normal_c1_max"), "{e}");
        assert_eq!(serde_json::to_value(Context::Normal1).unwrap(), "normal_1");
        assert_eq!(Context::Normal2.set_name(), "normal_2");
        assert_eq!(Context::Normal2.index() + 1, 6, "normal_2 selects θ7");
    }

    #[test]
    fn clearance_and_free_distance_match_hand_computation() {
        let empty = empty_world();
        let w = World { obstacles: vec![appl_world::geometry::Circle { x: 1.0, y: 0.0, r: 0.25 }], ..empty };
        assert!((clearance(&w, [0.0, 0.0]) - 0.75).abs() < 1e-12);
        assert!((free_distance(&w, [0.0, 0.0], [1.0, 0.0], 2.0, 0.0) - 0.75).abs() < 1e-12);
        assert_eq!(free_distance(&w, [0.0, 0.0], [-1.0, 0.0], 2.0, 0.0), 2.0);
        assert_eq!(free_distance(&w, [1.0, 0.0], [1.0, 0.0], 2.0, 0.0), 0.0);
        assert!((free_distance(&w, [0.0, 0.0], [1.0, 0.0], 2.0, 0.05) - 0.70).abs() < 1e-12);
    }
}
