//! navfn written as plainly as spec §2 reads it: fresh arrays for every plan, bounds-checked
//! reads, three FIFO buffers, ROS's loop order. No caches, no unchecked reads, no branch-free
//! tricks — this is what the product's navfn is compared against.
//!
//! Where the spec leaves a precision open it follows the C++ types: potentials and costs are
//! f32, the quadratic's coefficients and `INVSQRT2` are double literals, `hypot` is taken in
//! double (as `calcPath`'s `hypot(x, y)` of two floats resolves to in navfn.cpp).

/// Deliberate defects, to show that the comparison catches each kind of mistake.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Mutation {
    #[default]
    None,
    /// The quadratic and the straight update swapped (`δ < h` taken as the straight case).
    SwappedQuadraticBranch,
    /// A priority buffer holding one entry fewer than 10 000.
    BufferLimitOffByOne,
    /// Neighbours pushed up/down before left/right.
    PushOrder,
    /// The bilinear weights of the gradient taken along the wrong axes.
    SwappedInterpolationWeights,
    /// Grid-following only on oscillation, not next to cells without a potential.
    NoFallbackNearUnreached,
}

pub const POT_HIGH: f32 = 1.0e10;
const COST_NEUTRAL: u8 = 50;
const COST_OBS: u8 = 254;
const PRIORITY_BUF_SIZE: usize = 10_000;
const PRI_INC: f32 = 100.0;
#[allow(clippy::approx_constant)]
const INVSQRT2: f64 = 0.707106781;

/// What one reference plan produced.
pub struct Plan {
    pub potentials: Vec<f32>,
    /// The extracted path in fractional cells, from the goal cell toward the robot (calcPath's
    /// order), or `None` when propagation never reached the goal.
    pub path: Option<Vec<[f32; 2]>>,
    /// Pushes refused because the target buffer was full (the 10 000 limit at work).
    pub dropped_pushes: usize,
}

/// §2.3: costmap value → navfn cost.
pub fn translate(v: u8) -> u8 {
    if v <= 252 {
        let c = (50.0 + 0.8 * v as f64) as i64;
        if c >= COST_OBS as i64 { COST_OBS - 1 } else { c as u8 }
    } else if v == 255 {
        COST_OBS - 1
    } else {
        COST_OBS
    }
}

struct State {
    nx: usize,
    ns: usize,
    cost: Vec<u8>,
    pot: Vec<f32>,
    gradx: Vec<f32>,
    grady: Vec<f32>,
    pending: Vec<bool>,
    dropped: usize,
    mutation: Mutation,
}

/// Plans on the costmap values `map` (row-major, `nx` wide) from the robot cell to the goal
/// cell. The caller has already written FREE into the robot cell (the NavfnROS side effect).
pub fn plan(map: &[u8], nx: usize, ny: usize, robot: (usize, usize), goal: (usize, usize), mutation: Mutation) -> Plan {
    let ns = nx * ny;
    // §2.3 and §2.4: translate, then force the border to obstacles.
    let mut cost: Vec<u8> = map.iter().map(|&v| translate(v)).collect();
    for x in 0..nx {
        cost[x] = COST_OBS;
        cost[(ny - 1) * nx + x] = COST_OBS;
    }
    for y in 0..ny {
        cost[y * nx] = COST_OBS;
        cost[y * nx + nx - 1] = COST_OBS;
    }
    let mut s = State {
        nx,
        ns,
        cost,
        pot: vec![POT_HIGH; ns],
        gradx: vec![0.0; ns],
        grady: vec![0.0; ns],
        pending: vec![false; ns],
        dropped: 0,
        mutation,
    };
    let robot_k = robot.1 * nx + robot.0;
    let goal_k = goal.1 * nx + goal.0;

    // Seed: the robot cell at 0, its four neighbours into CUR.
    s.pot[robot_k] = 0.0;
    let mut cur = Vec::new();
    let mut next = Vec::new();
    let mut over = Vec::new();
    let r = robot_k as i64;
    for n in [r + 1, r - 1, r - nx as i64, r + nx as i64] {
        s.push(&mut cur, n);
    }

    // §2.5 propagation.
    let mut threshold = COST_OBS as f32;
    let cycles = (ns / 20).max(nx + ny);
    for _ in 0..cycles {
        if cur.is_empty() && next.is_empty() {
            break;
        }
        for &n in &cur {
            s.pending[n] = false;
        }
        for &n in &cur {
            s.update(n, threshold, &mut next, &mut over);
        }
        cur = std::mem::take(&mut next);
        if cur.is_empty() {
            threshold += PRI_INC;
            cur = std::mem::take(&mut over);
        }
        if s.pot[goal_k] < POT_HIGH {
            break;
        }
    }
    if s.pot[goal_k] >= POT_HIGH {
        return Plan { potentials: s.pot, path: None, dropped_pushes: s.dropped };
    }
    let path = s.calc_path(goal_k, robot_k);
    Plan { potentials: s.pot, path: Some(path), dropped_pushes: s.dropped }
}

impl State {
    fn push(&mut self, buf: &mut Vec<usize>, n: i64) {
        if n < 0 || n >= self.ns as i64 {
            return;
        }
        let n = n as usize;
        let limit =
            if self.mutation == Mutation::BufferLimitOffByOne { PRIORITY_BUF_SIZE - 1 } else { PRIORITY_BUF_SIZE };
        if self.pending[n] || self.cost[n] >= COST_OBS {
            return;
        }
        if buf.len() >= limit {
            self.dropped += 1;
            return;
        }
        buf.push(n);
        self.pending[n] = true;
    }

    /// `updateCell(n)`.
    fn update(&mut self, n: usize, threshold: f32, next: &mut Vec<usize>, over: &mut Vec<usize>) {
        let nx = self.nx;
        let l = self.pot[n - 1];
        let r = self.pot[n + 1];
        let u = self.pot[n - nx];
        let d = self.pot[n + nx];
        let tc = if l < r { l } else { r };
        let ta = if u < d { u } else { d };
        if self.cost[n] >= COST_OBS {
            return;
        }
        let h = self.cost[n] as f32;
        let a = if tc < ta { tc } else { ta };
        let delta = (tc - ta).abs();
        let straight = if self.mutation == Mutation::SwappedQuadraticBranch { delta < h } else { delta >= h };
        let p = if straight {
            a + h
        } else {
            let q = (delta / h) as f64;
            let v = (-0.2301 * q * q + 0.5307 * q + 0.7040) as f32;
            a + h * v
        };
        if p < self.pot[n] {
            self.pot[n] = p;
            let mut neighbours = [(n - 1, l), (n + 1, r), (n - nx, u), (n + nx, d)];
            if self.mutation == Mutation::PushOrder {
                neighbours = [neighbours[2], neighbours[3], neighbours[0], neighbours[1]];
            }
            for (m, pot_m) in neighbours {
                let edge = (INVSQRT2 * self.cost[m] as f64) as f32;
                if pot_m > p + edge {
                    let target = if p < threshold { &mut *next } else { &mut *over };
                    self.push(target, m as i64);
                }
            }
        }
    }

    /// §2.6 `calcPath` from the goal cell; the points gathered, whatever the outcome (NavfnROS
    /// returns a failed extraction's points as the plan).
    fn calc_path(&mut self, start: usize, robot: usize) -> Vec<[f32; 2]> {
        let nx = self.nx;
        let ns = self.ns;
        let mut path: Vec<[f32; 2]> = Vec::new();
        let mut k = start;
        let (mut dx, mut dy) = (0.0f32, 0.0f32);
        for _ in 0..4 * nx {
            let nearest = (k as i64 + dx.round() as i64 + nx as i64 * dy.round() as i64).clamp(0, ns as i64 - 1);
            if self.pot[nearest as usize] < COST_NEUTRAL as f32 {
                path.push([(robot % nx) as f32, (robot / nx) as f32]);
                return path;
            }
            if k < nx || k > ns - nx {
                return path;
            }
            path.push([(k % nx) as f32 + dx, (k / nx) as f32 + dy]);
            let m = path.len();
            let oscillation = m > 2 && path[m - 1] == path[m - 3];
            let around = [k - nx - 1, k - nx, k - nx + 1, k - 1, k, k + 1, k + nx - 1, k + nx, k + nx + 1];
            let near_unreached =
                self.mutation != Mutation::NoFallbackNearUnreached && around.iter().any(|&c| self.pot[c] >= POT_HIGH);
            if oscillation || near_unreached {
                // The 8-neighbour with the lowest potential; the running minimum is an int.
                let mut best = k;
                let mut min_int = float_to_int(self.pot[k]);
                for c in [k - nx - 1, k - nx, k - nx + 1, k - 1, k + 1, k + nx - 1, k + nx, k + nx + 1] {
                    if self.pot[c] < min_int as f32 {
                        min_int = float_to_int(self.pot[c]);
                        best = c;
                    }
                }
                k = best;
                dx = 0.0;
                dy = 0.0;
                if self.pot[k] >= POT_HIGH {
                    return path;
                }
            } else {
                for c in [k, k + 1, k + nx, k + nx + 1] {
                    self.grad(c);
                }
                let (gx, gy) = (&self.gradx, &self.grady);
                // C++: `(1.0 - dx) * g0 + dx * g1` — a double product plus a float product.
                let mix = |g0: f32, g1: f32, t: f32| ((1.0 - t as f64) * g0 as f64 + (t * g1) as f64) as f32;
                let (wx, wy) = if self.mutation == Mutation::SwappedInterpolationWeights { (dy, dx) } else { (dx, dy) };
                let x = mix(mix(gx[k], gx[k + 1], wx), mix(gx[k + nx], gx[k + nx + 1], wx), wy);
                let y = mix(mix(gy[k], gy[k + 1], wx), mix(gy[k + nx], gy[k + nx + 1], wx), wy);
                if x == 0.0 && y == 0.0 {
                    return path;
                }
                let step = (0.5 / (x as f64).hypot(y as f64)) as f32;
                dx += x * step;
                dy += y * step;
                if dx > 1.0 {
                    k += 1;
                    dx -= 1.0;
                }
                if dx < -1.0 {
                    k -= 1;
                    dx += 1.0;
                }
                if dy > 1.0 {
                    k += nx;
                    dy -= 1.0;
                }
                if dy < -1.0 {
                    k -= nx;
                    dy += 1.0;
                }
            }
        }
        path
    }

    /// `gradCell(n)`, cached once its components sum positive.
    fn grad(&mut self, n: usize) {
        let nx = self.nx;
        if self.gradx[n] + self.grady[n] > 0.0 || n < nx || n > self.ns - nx {
            return;
        }
        let p = &self.pot;
        let cv = p[n];
        let (mut gx, mut gy) = (0.0f32, 0.0f32);
        let finite = |v: f32| v < POT_HIGH;
        if cv >= POT_HIGH {
            if finite(p[n - 1]) {
                gx = -(COST_OBS as f32);
            } else if finite(p[n + 1]) {
                gx = COST_OBS as f32;
            }
            if finite(p[n - nx]) {
                gy = -(COST_OBS as f32);
            } else if finite(p[n + nx]) {
                gy = COST_OBS as f32;
            }
        } else {
            if finite(p[n - 1]) {
                gx += p[n - 1] - cv;
            }
            if finite(p[n + 1]) {
                gx += cv - p[n + 1];
            }
            if finite(p[n - nx]) {
                gy += p[n - nx] - cv;
            }
            if finite(p[n + nx]) {
                gy += cv - p[n + nx];
            }
        }
        let norm = (gx as f64).hypot(gy as f64) as f32;
        if norm > 0.0 {
            let inv = (1.0 / norm as f64) as f32;
            self.gradx[n] = inv * gx;
            self.grady[n] = inv * gy;
        }
    }
}

/// x86's `cvttss2si`: truncation, and `INT_MIN` for values that do not fit (the 1e10 marker).
fn float_to_int(v: f32) -> i32 {
    if v.abs() < 2_147_483_648.0 { v.trunc() as i32 } else { i32::MIN }
}
