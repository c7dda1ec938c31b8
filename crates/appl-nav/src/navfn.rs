//! navfn: the Dijkstra global planner of ROS 1 (spec §2), in f32 as the C++ computes it.
//!
//! The potential grows **from the robot cell** until it reaches the goal cell; the path is then
//! extracted by gradient descent from the goal and reversed. Three exact speed-ups, each checked
//! against the straightforward computation (`reference` mode, and fresh instances): working arrays
//! are reset only where a plan touched them; the translated costs are kept and re-translated only
//! in the costmap's changed window; and a plan is reused while the costs, the robot cell and the
//! goal cell are all unchanged (the plan is a pure function of them).

use crate::costmap::{Costmap2D, FREE};

const COST_NEUTRAL: u8 = 50;
const COST_OBS: u8 = 254;
const POT_HIGH: f32 = 1.0e10;
const PRIORITY_BUF_SIZE: usize = 10_000;
const PRI_INC: f32 = 2.0 * COST_NEUTRAL as f32;
/// navfn's own truncated literal, not `FRAC_1_SQRT_2`: the potentials depend on it.
#[allow(clippy::approx_constant)]
const INVSQRT2: f64 = 0.707106781;
const PATH_STEP: f32 = 0.5;

/// A plan pose in the costmap frame: position and yaw.
pub type PlanPose = [f64; 3];

/// Why navfn produced no plan.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum PlanError {
    RobotOffMap,
    GoalOffMap,
    /// The goal cell never received a potential.
    NoPotentialAtGoal,
}

/// Work counters of a [`NavFn`], for benchmarks.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub struct NavFnStats {
    /// Plans answered from the cache.
    pub reused: u64,
    pub propagations: u64,
    pub cell_updates: u64,
}

/// navfn's reusable state.
#[derive(Clone, Debug, Default)]
pub struct NavFn {
    nx: usize,
    ny: usize,
    pot: Vec<f32>,
    gradx: Vec<f32>,
    grady: Vec<f32>,
    pending: Vec<bool>,
    /// navfn costs (`setCostmap` translation with an obstacle border), kept in sync with the
    /// costmap through its dirty windows.
    costarr: Vec<u8>,
    /// `(robot cell, goal cell)` of the last successful propagation, valid while `costarr` is
    /// unchanged: the plan is a pure function of the three, so it is reused.
    cached: Option<(usize, usize)>,
    /// Statistics: plans reused, propagations run and the cell updates (`updateCell` calls)
    /// they made.
    pub stats: NavFnStats,
    /// Straightforward mode for equivalence tests: translate the whole map, reset every array and
    /// propagate afresh on every call, as navfn does.
    pub reference: bool,
    /// The index range `[lo, hi]` holding every potential written since the last reset: the
    /// reset fills it, which is much cheaper than remembering each written cell.
    pot_written: (usize, usize),
    /// Cells whose gradient was written (a plan writes few: those along its path).
    grad_touched: Vec<u32>,
    cur: Vec<u32>,
    next: Vec<u32>,
    over: Vec<u32>,
    /// Extracted path in fractional cells (goal → robot), for tests and drawings.
    pub path_cells: Vec<[f32; 2]>,
    /// The fast tier's departure (0 = off, navfn's own order): a pushed cell waits in OVER by
    /// its potential plus `focus · COST_NEUTRAL ·` its Euclidean cell distance to the goal, so
    /// the wavefront runs ahead toward the goal (A*-like) and stops before it has filled the
    /// disc behind and beside the robot. The updates are navfn's own; only the order changes.
    /// Free space costs about COST_NEUTRAL per cell, so below 1 the term stays under the
    /// potential still to go.
    pub focus: f32,
    /// The focus term per cell, and the (nx, ny, goal cell, focus) it was computed for.
    heuristic: Vec<f32>,
    heuristic_for: Option<(usize, usize, usize, u32)>,
}

impl NavFn {
    pub fn new() -> Self {
        Self::default()
    }

    fn resize(&mut self, nx: usize, ny: usize) {
        if self.nx != nx || self.ny != ny {
            self.nx = nx;
            self.ny = ny;
            self.pot = vec![POT_HIGH; nx * ny];
            self.gradx = vec![0.0; nx * ny];
            self.grady = vec![0.0; nx * ny];
            self.pending = vec![false; nx * ny];
            self.costarr = vec![COST_OBS; nx * ny];
            self.pot_written = (usize::MAX, 0);
            self.grad_touched.clear();
        }
    }

    /// Re-translates the costs inside `window` (`[x0, y0, xn, yn)`), border cells staying
    /// obstacles; any actual change invalidates the cached plan.
    fn sync_costs(&mut self, costmap: &Costmap2D, window: [usize; 4]) {
        let (nx, ny) = (self.nx, self.ny);
        let data = costmap.data();
        let mut changed = false;
        for y in window[1]..window[3] {
            for x in window[0]..window[2] {
                let k = y * nx + x;
                let border = x == 0 || y == 0 || x + 1 == nx || y + 1 == ny;
                let c = if border { COST_OBS } else { COST_LUT[data[k] as usize] };
                changed |= self.costarr[k] != c;
                self.costarr[k] = c;
            }
        }
        if changed {
            self.cached = None;
        }
    }

    /// Back to the state of a fresh instance. `pending` needs nothing: a cell is pending only
    /// while it sits in a buffer, and a plan empties its buffers.
    fn reset_touched(&mut self) {
        let (lo, hi) = self.pot_written;
        if lo <= hi {
            self.pot[lo..=hi].fill(POT_HIGH);
        }
        self.pot_written = (usize::MAX, 0);
        for &k in &self.grad_touched {
            self.gradx[k as usize] = 0.0;
            self.grady[k as usize] = 0.0;
        }
        self.grad_touched.clear();
        debug_assert!(!self.pending.iter().any(|&p| p), "navfn left cells pending");
    }

    /// `makePlan` from the robot position to `goal` (position + yaw). Writes `FREE` into the robot
    /// cell of `costmap` first, as NavfnROS does to the live global costmap **[quirk]**.
    ///
    /// `changed` is the window of `costmap` written since the previous call (`None`: nothing);
    /// the first call on a map of a new size translates the whole map.
    pub fn make_plan(
        &mut self,
        costmap: &mut Costmap2D,
        changed: Option<[usize; 4]>,
        robot: [f64; 2],
        goal: PlanPose,
    ) -> Result<Vec<PlanPose>, PlanError> {
        let (rx, ry) = costmap.world_to_map(robot[0], robot[1]).ok_or(PlanError::RobotOffMap)?;
        costmap.set_cost(rx, ry, FREE);
        let (nx, ny) = (costmap.size_x(), costmap.size_y());
        let fresh = self.nx != nx || self.ny != ny || self.reference;
        self.resize(nx, ny);
        if self.reference {
            self.cached = None;
            self.pot.fill(POT_HIGH);
            self.gradx.fill(0.0);
            self.grady.fill(0.0);
            self.pending.fill(false);
        }
        if fresh {
            self.sync_costs(costmap, [0, 0, nx, ny]);
        } else if let Some(w) = changed {
            self.sync_costs(costmap, w);
        }
        self.sync_costs(costmap, [rx, ry, rx + 1, ry + 1]);
        let (gx, gy) = costmap.world_to_map(goal[0], goal[1]).ok_or(PlanError::GoalOffMap)?;
        let key = (ry * nx + rx, gy * nx + gx);
        if self.cached == Some(key) {
            self.stats.reused += 1;
        } else {
            self.cached = None;
            self.reset_touched();
            self.stats.propagations += 1;
            let costarr = std::mem::take(&mut self.costarr);
            let result = self.plan_with(&Costs { costarr: &costarr, nx, ny }, key.0, key.1);
            self.costarr = costarr;
            result?;
            self.cached = Some(key);
        }
        let (o, r) = (costmap.origin(), costmap.resolution());
        // Corner-referenced world points, reversed (robot first), yaw 0; then the goal pose.
        let mut plan: Vec<PlanPose> =
            self.path_cells.iter().rev().map(|p| [o[0] + p[0] as f64 * r, o[1] + p[1] as f64 * r, 0.0]).collect();
        plan.push(goal);
        Ok(plan)
    }

    fn plan_with(&mut self, cost: &Costs, robot_k: usize, goal_k: usize) -> Result<(), PlanError> {
        let nx = self.nx as i64;
        // Set-up: seed the robot cell, push its four neighbours.
        self.set_pot(robot_k, 0.0);
        for buf in [&mut self.cur, &mut self.next, &mut self.over] {
            buf.clear();
            buf.reserve(PRIORITY_BUF_SIZE + 1);
        }
        let r = robot_k as i64;
        for n in [r + 1, r - 1, r - nx, r + nx] {
            push(&mut self.cur, &mut self.pending, cost, n);
        }
        self.propagate(cost, robot_k, goal_k);
        // A cell is pending exactly while it sits in a buffer: clear what the early stop left.
        for &n in self.cur.iter().chain(&self.next).chain(&self.over) {
            self.pending[n as usize] = false;
        }
        if self.pot[goal_k] >= POT_HIGH {
            return Err(PlanError::NoPotentialAtGoal);
        }
        // NavfnROS ignores `calcPath`'s failure and returns the points traced so far (reversed,
        // plus the goal pose) as a successful plan **[quirk]**.
        let _complete = self.calc_path(goal_k, robot_k, 4 * self.nx);
        Ok(())
    }

    /// Every potential write goes through here, which widens the range the next reset fills.
    #[inline]
    fn set_pot(&mut self, k: usize, p: f32) {
        widen(&mut self.pot_written, k);
        self.pot[k] = p;
    }

    fn propagate(&mut self, cost: &Costs, robot_k: usize, goal_k: usize) {
        if self.focus > 0.0 {
            self.fill_heuristic(goal_k);
            let h = std::mem::take(&mut self.heuristic);
            self.propagate_with::<true>(cost, &h, COST_OBS as f32 + h[robot_k], goal_k);
            self.heuristic = h;
        } else {
            self.propagate_with::<false>(cost, &[], COST_OBS as f32, goal_k);
        }
    }

    /// The focus term of [`NavFn::focus`] toward `goal_k`, computed once per map size and goal.
    fn fill_heuristic(&mut self, goal_k: usize) {
        let (nx, ny) = (self.nx, self.ny);
        let key = (nx, ny, goal_k, self.focus.to_bits());
        if self.heuristic_for == Some(key) {
            return;
        }
        let (gx, gy) = ((goal_k % nx) as f32, (goal_k / nx) as f32);
        let per_cell = self.focus * COST_NEUTRAL as f32;
        self.heuristic.clear();
        self.heuristic.extend((0..nx * ny).map(|k| per_cell * ((k % nx) as f32 - gx).hypot((k / nx) as f32 - gy)));
        self.heuristic_for = Some(key);
    }

    /// navfn's propagation loop; with `FOCUS`, a pushed cell waits in OVER when its potential
    /// plus `h` reaches the threshold (which then starts at the robot's heuristic).
    fn propagate_with<const FOCUS: bool>(&mut self, cost: &Costs, h: &[f32], start: f32, goal_k: usize) {
        let (nx, ny) = (self.nx, self.ny);
        let cycles = (nx * ny / 20).max(nx + ny);
        let mut threshold = start;
        for _ in 0..cycles {
            if self.cur.is_empty() && self.next.is_empty() {
                break;
            }
            for &n in &self.cur {
                self.pending[n as usize] = false;
            }
            let cur = std::mem::take(&mut self.cur);
            self.stats.cell_updates += cur.len() as u64;
            let mut wave = Wave {
                pot: &mut self.pot,
                pending: &mut self.pending,
                next: &mut self.next,
                over: &mut self.over,
                cost: cost.costarr,
                h,
                nx,
                written: &mut self.pot_written,
            };
            for &n in &cur {
                wave.update_cell::<FOCUS>(n as usize, threshold);
            }
            self.cur = cur;
            self.cur.clear();
            std::mem::swap(&mut self.cur, &mut self.next);
            if self.cur.is_empty() {
                threshold += PRI_INC;
                std::mem::swap(&mut self.cur, &mut self.over);
            }
            if self.pot[goal_k] < POT_HIGH {
                break;
            }
        }
    }

    /// `calcPath`: gradient descent from `start` (the goal cell) toward the robot cell.
    fn calc_path(&mut self, start: usize, robot: usize, max_cycles: usize) -> Option<()> {
        let nx = self.nx;
        let ns = self.nx * self.ny;
        self.path_cells.clear();
        let mut stc = start;
        let (mut dx, mut dy) = (0.0f32, 0.0f32);
        for _ in 0..max_cycles {
            let nearest =
                (stc as i64 + dx.round() as i64 + (nx as f64 * dy.round() as f64) as i64).clamp(0, ns as i64 - 1);
            if self.pot[nearest as usize] < COST_NEUTRAL as f32 {
                self.path_cells.push([(robot % nx) as f32, (robot / nx) as f32]);
                return Some(());
            }
            if stc < nx || stc > ns - nx {
                return None;
            }
            self.path_cells.push([(stc % nx) as f32 + dx, (stc / nx) as f32 + dy]);
            let np = self.path_cells.len();
            let oscillation = np > 2 && self.path_cells[np - 1] == self.path_cells[np - 3];
            let (up, down) = (stc + nx, stc - nx);
            let p = &self.pot;
            let near_high =
                [stc, stc + 1, stc - 1, up, up + 1, up - 1, down, down + 1, down - 1].iter().any(|&k| p[k] >= POT_HIGH);
            if near_high || oscillation {
                // Follow the grid to the lowest 8-neighbour. The running minimum is an `int` in
                // the C++ (`int minp`), so it is truncated again after every win **[quirk]**.
                let mut minc = stc;
                let mut minp = c_float_to_int(p[stc]);
                for k in [down - 1, down, down + 1, stc - 1, stc + 1, up - 1, up, up + 1] {
                    if p[k] < minp as f32 {
                        minp = c_float_to_int(p[k]);
                        minc = k;
                    }
                }
                stc = minc;
                dx = 0.0;
                dy = 0.0;
                if self.pot[stc] >= POT_HIGH {
                    return None;
                }
            } else {
                for k in [stc, stc + 1, up, up + 1] {
                    self.grad_cell(k);
                }
                let (gx, gy) = (&self.gradx, &self.grady);
                let interp = |a: f32, b: f32, t: f32| ((1.0 - t as f64) * a as f64 + (t * b) as f64) as f32;
                let x1 = interp(gx[stc], gx[stc + 1], dx);
                let x2 = interp(gx[up], gx[up + 1], dx);
                let x = interp(x1, x2, dy);
                let y1 = interp(gy[stc], gy[stc + 1], dx);
                let y2 = interp(gy[up], gy[up + 1], dx);
                let y = interp(y1, y2, dy);
                if x == 0.0 && y == 0.0 {
                    return None;
                }
                let ss = (PATH_STEP as f64 / (x as f64).hypot(y as f64)) as f32;
                dx += x * ss;
                dy += y * ss;
                if dx > 1.0 {
                    stc += 1;
                    dx -= 1.0;
                }
                if dx < -1.0 {
                    stc -= 1;
                    dx += 1.0;
                }
                if dy > 1.0 {
                    stc += nx;
                    dy -= 1.0;
                }
                if dy < -1.0 {
                    stc -= nx;
                    dy += 1.0;
                }
            }
        }
        None
    }

    /// `gradCell`: the normalised downhill gradient, cached once its components sum positive.
    fn grad_cell(&mut self, n: usize) {
        let nx = self.nx;
        let ns = nx * self.ny;
        if self.gradx[n] + self.grady[n] > 0.0 {
            return;
        }
        if n < nx || n > ns - nx {
            return;
        }
        let p = &self.pot;
        let cv = p[n];
        let (mut dx, mut dy) = (0.0f32, 0.0f32);
        if cv >= POT_HIGH {
            if p[n - 1] < POT_HIGH {
                dx = -(COST_OBS as f32);
            } else if p[n + 1] < POT_HIGH {
                dx = COST_OBS as f32;
            }
            if p[n - nx] < POT_HIGH {
                dy = -(COST_OBS as f32);
            } else if p[n + nx] < POT_HIGH {
                dy = COST_OBS as f32;
            }
        } else {
            if p[n - 1] < POT_HIGH {
                dx += p[n - 1] - cv;
            }
            if p[n + 1] < POT_HIGH {
                dx += cv - p[n + 1];
            }
            if p[n - nx] < POT_HIGH {
                dy += p[n - nx] - cv;
            }
            if p[n + nx] < POT_HIGH {
                dy += cv - p[n + nx];
            }
        }
        let norm = (dx as f64).hypot(dy as f64) as f32;
        if norm > 0.0 {
            let inv = (1.0 / norm as f64) as f32;
            self.grad_touched.push(n as u32);
            self.gradx[n] = inv * dx;
            self.grady[n] = inv * dy;
        }
    }

    /// The potential of a cell after the last plan (1e10 where none).
    pub fn potential(&self, mx: usize, my: usize) -> f32 {
        self.pot[my * self.nx + mx]
    }
}

/// C's float → int conversion on x86-64 (`cvttss2si`): truncation, and `INT_MIN` when the value
/// does not fit (as happens for the 1e10 "no potential" marker).
fn c_float_to_int(v: f32) -> i32 {
    if v.is_finite() && v > -2_147_483_648.0 && v < 2_147_483_648.0 { v as i32 } else { i32::MIN }
}

/// `setCostmap`'s translation: 0…252 → trunc(50 + 0.8·v); 253, 254 → 254 (impassable);
/// 255 → 253 (`allow_unknown`).
static COST_LUT: [u8; 256] = {
    let mut lut = [COST_OBS; 256];
    let mut v = 0;
    while v < 253 {
        let t = (COST_NEUTRAL as f64 + 0.8 * v as f64) as i32;
        lut[v] = if t >= COST_OBS as i32 { COST_OBS - 1 } else { t as u8 };
        v += 1;
    }
    lut[255] = COST_OBS - 1;
    lut
};

/// The translated navfn costs.
struct Costs<'a> {
    costarr: &'a [u8],
    nx: usize,
    ny: usize,
}

impl Costs<'_> {
    #[inline]
    fn at(&self, k: usize) -> u8 {
        self.costarr[k]
    }
}

/// Widens the written index range `[lo, hi]` to cover `k`.
#[inline(always)]
fn widen(range: &mut (usize, usize), k: usize) {
    range.0 = range.0.min(k);
    range.1 = range.1.max(k);
}

/// One propagation cycle's view of navfn's arrays: `updateCell` without bounds checks.
///
/// Only interior cells ever enter the buffers: the border is translated to `COST_OBS` and `push`
/// refuses such cells. So for a cell `n` taken from a buffer, `n ± 1` and `n ± nx` lie inside
/// every array (all have `nx · ny` entries), which is what makes the unchecked reads sound.
struct Wave<'a> {
    pot: &'a mut [f32],
    pending: &'a mut [bool],
    next: &'a mut Vec<u32>,
    over: &'a mut Vec<u32>,
    cost: &'a [u8],
    /// The focus heuristic per cell (empty unless focused).
    h: &'a [f32],
    nx: usize,
    written: &'a mut (usize, usize),
}

impl Wave<'_> {
    #[inline(always)]
    fn update_cell<const FOCUS: bool>(&mut self, n: usize, threshold: f32) {
        let nx = self.nx;
        let len = self.pot.len();
        assert!(self.cost.len() == len && self.pending.len() == len);
        // Checked in release too (two well-predicted compares), so the unchecked reads below stay
        // in bounds even if the border invariant were ever broken; the row check is logic only.
        assert!(nx >= 1 && n >= nx && n + nx < len, "cell {n} outside navfn's interior");
        debug_assert!(!n.is_multiple_of(nx) && n % nx != nx - 1, "border cell {n} in a buffer");
        // SAFETY: `nx ≤ n` and `n + nx < len`, so n ± 1 and n ± nx are all below `len`.
        let at = |a: &[u8], k: usize| unsafe { *a.get_unchecked(k) };
        let c = at(self.cost, n);
        if c >= COST_OBS {
            return;
        }
        // SAFETY: as above.
        let (l, r, u, d) = unsafe {
            let p = &*self.pot;
            (*p.get_unchecked(n - 1), *p.get_unchecked(n + 1), *p.get_unchecked(n - nx), *p.get_unchecked(n + nx))
        };
        let tc = if l < r { l } else { r };
        let mut ta = if u < d { u } else { d };
        let hf = c as f32;
        let mut dc = tc - ta;
        if dc < 0.0 {
            dc = -dc;
            ta = tc;
        }
        // Both branches computed and one selected: which applies is unpredictable, and the
        // quadratic is cheaper than a mispredicted branch (hf ≥ 50, so the quotient is finite).
        let q = (dc / hf) as f64;
        let v = (-0.2301 * q * q + 0.5307 * q + 0.7040) as f32;
        let pot = if dc >= hf { ta + hf } else { ta + hf * v };
        // SAFETY: `n < len`.
        let old = unsafe { self.pot.get_unchecked_mut(n) };
        if pot < *old {
            *old = pot;
            widen(self.written, n);
            let key = if FOCUS { pot + self.h[n] } else { pot };
            let target = if key < threshold { &mut *self.next } else { &mut *self.over };
            // Branch-free pushes (which neighbours qualify is unpredictable): write the slot
            // past the end, keep it only when the neighbour qualifies. The buffers always have
            // room for one more than PRIORITY_BUF_SIZE, and never grow past it.
            assert!(target.capacity() > PRIORITY_BUF_SIZE);
            let slots = target.as_mut_ptr();
            let mut len = target.len();
            for (k, neighbour_pot) in [(n - 1, l), (n + 1, r), (n - nx, u), (n + nx, d)] {
                let ck = at(self.cost, k);
                // SAFETY: `k` is n ± 1 or n ± nx, below `len` by the assertion above.
                let pending = unsafe { self.pending.get_unchecked_mut(k) };
                let take = (neighbour_pot > pot + DIAG_COST[ck as usize])
                    & !*pending
                    & (ck < COST_OBS)
                    & (len < PRIORITY_BUF_SIZE);
                // SAFETY: `len ≤ PRIORITY_BUF_SIZE < capacity`.
                unsafe { *slots.add(len) = k as u32 };
                len += take as usize;
                *pending |= take;
            }
            // SAFETY: the slots below `len` were written above or before.
            unsafe { target.set_len(len) };
        }
    }
}

/// `INVSQRT2 · c` rounded to f32, as `updateCell` computes the edge costs of the four neighbours.
static DIAG_COST: [f32; 256] = {
    let mut lut = [0.0f32; 256];
    let mut c = 0;
    while c < 256 {
        lut[c] = (INVSQRT2 * c as f64) as f32;
        c += 1;
    }
    lut
};

#[inline]
fn push(buf: &mut Vec<u32>, pending: &mut [bool], cost: &Costs, n: i64) {
    let ns = (cost.nx * cost.ny) as i64;
    if n < 0 || n >= ns {
        return;
    }
    let n = n as usize;
    if pending[n] || cost.at(n) >= COST_OBS || buf.len() >= PRIORITY_BUF_SIZE {
        return;
    }
    buf.push(n as u32);
    pending[n] = true;
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::costmap::LETHAL;

    fn open_map(n: usize) -> Costmap2D {
        Costmap2D::new(n, n, 0.05, [0.0, 0.0], FREE)
    }

    #[test]
    fn straight_line_plan_on_an_empty_map_is_corner_referenced() {
        let mut map = open_map(40);
        let mut nf = NavFn::new();
        // Robot at the centre of cell (5, 20), goal at the centre of (30, 20).
        let plan = nf.make_plan(&mut map, None, [0.275, 1.025], [1.525, 1.025, 0.3]).unwrap();
        let first = plan[0];
        assert!((first[0] - 0.25).abs() < 1e-9 && (first[1] - 1.0).abs() < 1e-9, "{first:?}");
        assert_eq!(*plan.last().unwrap(), [1.525, 1.025, 0.3]);
        // Along the row, points about half a cell apart, all with yaw 0.
        for w in plan[..plan.len() - 1].windows(2) {
            assert!((w[1][1] - 1.0).abs() < 1e-6);
            assert!(w[0][2] == 0.0);
        }
        assert!(plan.len() > 45 && plan.len() < 55, "{}", plan.len());
        // Potential along the row grows by one neutral cost (50) per cell.
        assert!((nf.potential(6, 20) - 50.0).abs() < 1e-3);
        assert!((nf.potential(10, 20) - 250.0).abs() < 1e-3);
    }

    #[test]
    fn plan_goes_around_a_wall_and_fails_when_blocked() {
        let mut map = open_map(40);
        for y in 5..35 {
            map.set_cost(20, y, LETHAL);
        }
        let mut nf = NavFn::new();
        let plan = nf.make_plan(&mut map, None, [0.525, 1.025], [1.525, 1.025, 0.0]).unwrap();
        // It must pass the wall's end (y ≥ 35 or y < 5 cells).
        let detour = plan.iter().any(|p| p[1] / 0.05 >= 34.0 || p[1] / 0.05 <= 5.0);
        assert!(detour);
        for p in &plan {
            let (mx, my) = map.world_to_map(p[0] + 0.025, p[1] + 0.025).unwrap();
            assert_ne!(map.cost(mx, my), LETHAL, "plan crosses the wall at {p:?}");
        }
        for y in 0..40 {
            map.set_cost(20, y, LETHAL);
        }
        assert_eq!(
            nf.make_plan(&mut map, Some([20, 0, 21, 40]), [0.525, 1.025], [1.525, 1.025, 0.0]),
            Err(PlanError::NoPotentialAtGoal)
        );
    }

    #[test]
    fn robot_cell_is_cleared_in_the_costmap() {
        let mut map = open_map(40);
        map.set_cost(5, 20, 200);
        let mut nf = NavFn::new();
        nf.make_plan(&mut map, None, [0.275, 1.025], [1.525, 1.025, 0.0]).unwrap();
        assert_eq!(map.cost(5, 20), FREE);
    }

    #[test]
    fn repeated_plans_reuse_state_without_leaking_it() {
        let mut map = open_map(60);
        for y in 10..50 {
            map.set_cost(30, y, 180);
        }
        let mut a = NavFn::new();
        let p1 = a.make_plan(&mut map.clone(), None, [0.5, 1.5], [2.5, 1.4, 0.0]).unwrap();
        let _ = a.make_plan(&mut map.clone(), None, [2.0, 0.3], [0.3, 2.6, 0.0]).unwrap();
        let p3 = a.make_plan(&mut map.clone(), None, [0.5, 1.5], [2.5, 1.4, 0.0]).unwrap();
        let fresh = NavFn::new().make_plan(&mut map.clone(), None, [0.5, 1.5], [2.5, 1.4, 0.0]).unwrap();
        assert_eq!(p1, p3);
        assert_eq!(p1, fresh);
    }

    #[test]
    fn cached_plans_equal_fresh_ones_and_changes_invalidate_them() {
        let mut map = open_map(60);
        let mut nf = NavFn::new();
        let a = nf.make_plan(&mut map, None, [0.5, 1.5], [2.5, 1.4, 0.0]).unwrap();
        let b = nf.make_plan(&mut map, Some([0, 0, 60, 60]), [0.5, 1.5], [2.5, 1.4, 0.0]).unwrap();
        assert_eq!((a.clone(), nf.stats.reused), (b, 1));
        for y in 10..50 {
            map.set_cost(30, y, LETHAL);
        }
        let c = nf.make_plan(&mut map, Some([30, 10, 31, 50]), [0.5, 1.5], [2.5, 1.4, 0.0]).unwrap();
        assert_eq!(nf.stats.reused, 1);
        assert_ne!(a, c);
        assert_eq!(c, NavFn::new().make_plan(&mut map.clone(), None, [0.5, 1.5], [2.5, 1.4, 0.0]).unwrap());
    }

    #[test]
    fn grid_following_compares_against_a_truncated_running_minimum() {
        // Centre cell 100.4; scanned neighbours 99.7 then 99.3; the others have no potential.
        let mut nf = NavFn::new();
        nf.resize(5, 5);
        nf.pot[12] = 100.4;
        nf.pot[6] = 99.7;
        nf.pot[7] = 99.3;
        let _ = nf.calc_path(12, 0, 3);
        // ROS keeps 99.7: after that win the minimum is the int 99, and 99.3 is not below it.
        assert_eq!(nf.path_cells[1], [1.0, 1.0]);
    }

    #[test]
    fn float_to_int_matches_x86() {
        assert_eq!(c_float_to_int(1.0e10), i32::MIN);
        assert_eq!(c_float_to_int(123.9), 123);
        assert_eq!(c_float_to_int(-1.5), -1);
    }
}
