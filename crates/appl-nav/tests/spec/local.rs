//! base_local_planner written as plainly as spec §3.1–§3.2 reads it: the footprint outline cost
//! walked afresh at every point, both MapGrid fields searched to completion before any rollout,
//! and `createTrajectories`' sample loops in the spec's order. No shortcut blocks, no outline
//! cache, no lazy search.

use super::Grid;

pub const LETHAL: u8 = 254;
pub const INSCRIBED: u8 = 253;
pub const UNKNOWN: u8 = 255;

/// Deliberate defects, to show that the comparison catches each kind of mistake.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Mutation {
    #[default]
    None,
    /// The outline without its closing edge.
    OpenOutline,
    /// The line iterator's numerator starting at 0 instead of den / 2.
    LineNumeratorZero,
    /// The robot's own cells not exempt from the path field's obstacle test.
    NoRobotExemption,
    /// Unknown cells (255) passable in the distance fields.
    UnknownPassable,
    /// The local goal taken as the last inside cell of the whole plan.
    LastInsideGoal,
}

/// The planner settings the reference needs (a subset of `PlannerConfig`, by value).
#[derive(Clone, Debug)]
pub struct Settings {
    pub acc_lim: [f64; 3],
    pub max_vel_x: f64,
    pub min_vel_x: f64,
    pub max_vel_theta: f64,
    pub min_vel_theta: f64,
    pub min_in_place_vel_theta: f64,
    pub escape_vel: f64,
    pub sim_time: f64,
    pub sim_granularity: f64,
    pub angular_sim_granularity: f64,
    pub vx_samples: usize,
    pub vtheta_samples: usize,
    pub weights: [f64; 3],
    pub heading_lookahead: f64,
    pub sim_period: f64,
}

/// One rollout as the reference scores it.
#[derive(Clone, Debug, PartialEq)]
pub struct Rollout {
    pub vx: f64,
    pub vth: f64,
    pub cost: f64,
    pub points: Vec<[f64; 3]>,
}

/// §3.1.3's line iterator: both endpoints, `den + 1` cells.
pub fn line(a: (i64, i64), b: (i64, i64), mutation: Mutation) -> Vec<(i64, i64)> {
    let (dx, dy) = ((b.0 - a.0).abs(), (b.1 - a.1).abs());
    let sx = if b.0 >= a.0 { 1 } else { -1 };
    let sy = if b.1 >= a.1 { 1 } else { -1 };
    let x_major = dx >= dy;
    let (den, numadd) = if x_major { (dx, dy) } else { (dy, dx) };
    let mut num = if mutation == Mutation::LineNumeratorZero { 0 } else { den / 2 };
    let (mut x, mut y) = a;
    let mut cells = Vec::new();
    for _ in 0..=den {
        cells.push((x, y));
        num += numadd;
        if num >= den {
            num -= den;
            if x_major {
                y += sy;
            } else {
                x += sx;
            }
        }
        if x_major {
            x += sx;
        } else {
            y += sy;
        }
    }
    cells
}

/// The oriented footprint's vertices in world coordinates.
fn vertices(footprint: &[[f64; 2]], x: f64, y: f64, th: f64) -> Vec<[f64; 2]> {
    let (s, c) = th.sin_cos();
    footprint.iter().map(|p| [x + p[0] * c - p[1] * s, y + p[0] * s + p[1] * c]).collect()
}

/// §3.1.3 `footprintCost`: −3 off the map, −1 on a lethal outline cell, −2 on an unknown one,
/// else the outline's maximum cost.
pub fn footprint_cost(map: &Grid, footprint: &[[f64; 2]], x: f64, y: f64, th: f64, mutation: Mutation) -> f64 {
    let Some(centre) = map.world_to_map(x, y) else { return -3.0 };
    if footprint.len() < 3 {
        return match map.at(centre) {
            UNKNOWN => -2.0,
            LETHAL | INSCRIBED => -1.0,
            v => v as f64,
        };
    }
    let v = vertices(footprint, x, y, th);
    let n = v.len();
    let edges = if mutation == Mutation::OpenOutline { n - 1 } else { n };
    let mut worst = 0u8;
    for i in 0..edges {
        let (Some(a), Some(b)) =
            (map.world_to_map(v[i][0], v[i][1]), map.world_to_map(v[(i + 1) % n][0], v[(i + 1) % n][1]))
        else {
            return -3.0;
        };
        for (cx, cy) in line((a.0 as i64, a.1 as i64), (b.0 as i64, b.1 as i64), mutation) {
            match map.at((cx as usize, cy as usize)) {
                UNKNOWN => return -2.0,
                LETHAL => return -1.0,
                c => worst = worst.max(c),
            }
        }
    }
    worst as f64
}

/// `getFootprintCells(fill = true)` (§3.2.2 step 2): the outline cells, sorted by x with an
/// exchange sort, then each column filled from its lowest cell up to, not including, its highest,
/// taking the column's first two cells at the cursor and any more of that column after them.
/// Partial (outline edges so far, unfilled) when a vertex is off the map.
pub fn filled_footprint(map: &Grid, footprint: &[[f64; 2]], pose: [f64; 3]) -> Vec<(usize, usize)> {
    let v = vertices(footprint, pose[0], pose[1], pose[2]);
    let n = v.len();
    let mut cells: Vec<(i64, i64)> = Vec::new();
    for i in 0..n {
        let (Some(a), Some(b)) =
            (map.world_to_map(v[i][0], v[i][1]), map.world_to_map(v[(i + 1) % n][0], v[(i + 1) % n][1]))
        else {
            return cells.iter().map(|&(x, y)| (x as usize, y as usize)).collect();
        };
        cells.extend(line((a.0 as i64, a.1 as i64), (b.0 as i64, b.1 as i64), Mutation::None));
    }
    let mut i = 0;
    while i + 1 < cells.len() {
        if cells[i].0 > cells[i + 1].0 {
            cells.swap(i, i + 1);
            i = i.saturating_sub(1);
        } else {
            i += 1;
        }
    }
    let outline = cells.len();
    let mut filled = cells.clone();
    let mut i = 0;
    for x in cells[0].0..=cells[outline - 1].0 {
        if i + 1 >= outline {
            break;
        }
        let (mut lo, mut hi) =
            if cells[i].1 < cells[i + 1].1 { (cells[i], cells[i + 1]) } else { (cells[i + 1], cells[i]) };
        i += 2;
        while i < outline && cells[i].0 == x {
            if cells[i].1 < lo.1 {
                lo = cells[i];
            } else if cells[i].1 > hi.1 {
                hi = cells[i];
            }
            i += 1;
        }
        for y in lo.1..hi.1 {
            filled.push((x, y));
        }
    }
    filled.iter().map(|&(x, y)| (x as usize, y as usize)).collect()
}

/// §3.1.2 `adjustPlanResolution`: `ceil(|pq| / r) − 1` evenly spaced points between points
/// farther apart than one cell.
pub fn densify(plan: &[[f64; 3]], r: f64) -> Vec<[f64; 2]> {
    let mut out: Vec<[f64; 2]> = Vec::new();
    let Some(first) = plan.first() else { return out };
    out.push([first[0], first[1]]);
    for w in plan.windows(2) {
        let (p, q) = (w[0], w[1]);
        let d2 = (q[0] - p[0]).powi(2) + (q[1] - p[1]).powi(2);
        if d2 > r * r {
            let steps = (d2.sqrt() / r).ceil() as i64;
            let (sx, sy) = ((q[0] - p[0]) / steps as f64, (q[1] - p[1]) / steps as f64);
            for j in 1..steps {
                out.push([p[0] + j as f64 * sx, p[1] + j as f64 * sy]);
            }
        }
        out.push([q[0], q[1]]);
    }
    out
}

/// A MapGrid field searched to completion: the hop distance of every cell (N for obstacle cells
/// the search reached, N + 1 where it never arrived).
pub struct Field {
    pub dist: Vec<f64>,
}

/// The path field (`setTargetCells`, with the robot's filled footprint exempt from the obstacle
/// test) or the goal field (`setLocalGoal`, no exemption).
pub fn field(
    map: &Grid,
    plan: &[[f64; 3]],
    within_robot: &[(usize, usize)],
    goal_field: bool,
    mutation: Mutation,
) -> Field {
    let (nx, ny) = (map.nx, map.ny);
    let n = (nx * ny) as f64;
    let mut dist = vec![n + 1.0; nx * ny];
    let mut mark = vec![false; nx * ny];
    let mut exempt = vec![false; nx * ny];
    if mutation != Mutation::NoRobotExemption {
        for &(x, y) in within_robot {
            exempt[y * nx + x] = true;
        }
    }
    let mut queue = std::collections::VecDeque::new();
    let inside = |p: &[f64; 2]| map.world_to_map(p[0], p[1]).filter(|&c| map.at(c) != UNKNOWN);
    let mut goal = None;
    let mut started = false;
    for p in densify(plan, map.resolution) {
        match inside(&p) {
            Some(c) if goal_field => {
                goal = Some(c);
                started = true;
            }
            Some((x, y)) => {
                let k = y * nx + x;
                dist[k] = 0.0;
                mark[k] = true;
                queue.push_back(k);
                started = true;
            }
            None if started && mutation != Mutation::LastInsideGoal => break,
            None => {}
        }
    }
    if let Some((x, y)) = goal {
        let k = y * nx + x;
        dist[k] = 0.0;
        mark[k] = true;
        queue.push_back(k);
    }
    while let Some(c) = queue.pop_front() {
        let (cx, cy) = (c % nx, c / nx);
        let mut neighbours = Vec::with_capacity(4);
        for (ox, oy) in [(-1, 0), (1, 0), (0, -1), (0, 1)] {
            let (x, y) = (cx as i64 + ox, cy as i64 + oy);
            if x >= 0 && y >= 0 && (x as usize) < nx && (y as usize) < ny {
                neighbours.push(y as usize * nx + x as usize);
            }
        }
        for m in neighbours {
            if mark[m] {
                continue;
            }
            mark[m] = true;
            let v = map.data[m];
            let blocked = v == LETHAL || v == INSCRIBED || (v == UNKNOWN && mutation != Mutation::UnknownPassable);
            if !exempt[m] && blocked {
                dist[m] = n;
                continue;
            }
            dist[m] = dist[m].min(dist[c] + 1.0);
            queue.push_back(m);
        }
    }
    Field { dist }
}

/// Everything one `findBestPath` call works with.
pub struct Scene<'a> {
    pub map: &'a Grid,
    pub footprint: &'a [[f64; 2]],
    pub plan: &'a [[f64; 3]],
    pub pose: [f64; 3],
    pub vel: [f64; 3],
    pub settings: &'a Settings,
}

/// `findBestPath` on a fresh planner (no oscillation flags, not escaping): every rollout in the
/// order generated, and the chosen one.
pub fn find_best_path(scene: &Scene, mutation: Mutation) -> (Vec<Rollout>, Rollout) {
    let s = scene.settings;
    let within_robot = filled_footprint(scene.map, scene.footprint, scene.pose);
    // The goal field has no within_robot exemption (§3.2.4's [quirk]).
    let path = field(scene.map, scene.plan, &within_robot, false, mutation);
    let goal = field(scene.map, scene.plan, &[], true, mutation);
    let [x, y, _] = scene.pose;
    let [vx, _, vth] = scene.vel;

    // §3.2.3 dynamic window.
    let mut vmax = s.max_vel_x;
    if let Some(last) = scene.plan.last() {
        vmax = vmax.min((last[0] - x).hypot(last[1] - y) / s.sim_time);
    }
    let h = s.sim_period;
    let vx_hi = vmax.min(vx + s.acc_lim[0] * h).max(s.min_vel_x);
    let vx_lo = s.min_vel_x.max(vx - s.acc_lim[0] * h);
    let w_hi = s.max_vel_theta.min(vth + s.acc_lim[2] * h);
    let w_lo = s.min_vel_theta.max(vth - s.acc_lim[2] * h);
    let dvx = (vx_hi - vx_lo) / (s.vx_samples as f64 - 1.0);
    let dw = (w_hi - w_lo) / (s.vtheta_samples as f64 - 1.0);

    let mut all = Vec::new();
    let mut best: Option<Rollout> = None;
    let roll = |sx: f64, sw: f64, all: &mut Vec<Rollout>| {
        let r = rollout(scene, &path, &goal, sx, sw, mutation);
        all.push(r.clone());
        r
    };
    // §3.2.5 A: forward samples; ω = w_hi is never tried here.
    let mut sx = vx_lo;
    for _ in 0..s.vx_samples {
        let r = roll(sx, 0.0, &mut all);
        if r.cost >= 0.0 && best.as_ref().is_none_or(|b| r.cost < b.cost) {
            best = Some(r);
        }
        let mut sw = w_lo;
        for _ in 0..s.vtheta_samples.saturating_sub(1) {
            let r = roll(sx, sw, &mut all);
            if r.cost >= 0.0 && best.as_ref().is_none_or(|b| r.cost < b.cost) {
                best = Some(r);
            }
            sw += dw;
        }
        sx += dvx;
    }
    // B: in-place rotations, judged by the goal field a look-ahead past their end.
    let mut heading_best = f64::MAX;
    let mut sw = w_lo;
    for _ in 0..s.vtheta_samples {
        let w = if sw > 0.0 { sw.max(s.min_in_place_vel_theta) } else { sw.min(-s.min_in_place_vel_theta) };
        let r = roll(0.0, w, &mut all);
        let candidate = r.cost >= 0.0 && best.as_ref().is_none_or(|b| r.cost <= b.cost) && (sw > dw || sw < -dw);
        if candidate {
            let end = *r.points.last().unwrap();
            let ahead = [end[0] + s.heading_lookahead * end[2].cos(), end[1] + s.heading_lookahead * end[2].sin()];
            // A fresh planner has no stuck flags, so either turning direction may win.
            if let Some((cx, cy)) = scene.map.world_to_map(ahead[0], ahead[1]) {
                let g = goal.dist[cy * scene.map.nx + cx];
                if g < heading_best && sw != 0.0 {
                    heading_best = g;
                    best = Some(r);
                }
            }
        }
        sw += dw;
    }
    // E: no valid rollout: back up, a collision cost becoming +1.
    let chosen = match best {
        Some(b) => b,
        None => {
            let mut r = roll(s.escape_vel, 0.0, &mut all);
            if r.cost == -1.0 {
                r.cost = 1.0;
            }
            r
        }
    };
    (all, chosen)
}

/// §3.2.4 `generateTrajectory` of sample `(sx, 0, sw)`.
fn rollout(scene: &Scene, path: &Field, goal: &Field, sx: f64, sw: f64, mutation: Mutation) -> Rollout {
    let s = scene.settings;
    let map = scene.map;
    let impossible = (map.nx * map.ny) as f64;
    let mut n =
        ((sx.hypot(0.0) * s.sim_time / s.sim_granularity).max(sw.abs() / s.angular_sim_granularity) + 0.5) as i64;
    n = n.max(1);
    let dt = s.sim_time / n as f64;
    let [mut x, mut y, mut th] = scene.pose;
    let [mut vx, mut vy, mut vth] = scene.vel;
    let (mut p, mut g, mut o) = (0.0f64, 0.0f64, 0.0f64);
    let mut points = Vec::new();
    let invalid = |cost: f64, points: Vec<[f64; 3]>| Rollout { vx: sx, vth: sw, cost, points };
    for _ in 0..n {
        let Some(cell) = map.world_to_map(x, y) else { return invalid(-1.0, points) };
        let f = footprint_cost(map, scene.footprint, x, y, th, mutation);
        if f < 0.0 {
            return invalid(-1.0, points);
        }
        o = o.max(f).max(map.at(cell) as f64);
        let k = cell.1 * map.nx + cell.0;
        p = path.dist[k];
        g = goal.dist[k];
        if p >= impossible || g >= impossible {
            return invalid(-2.0, points);
        }
        points.push([x, y, th]);
        let ramp =
            |target: f64, v: f64, a: f64| if target >= v { target.min(v + a * dt) } else { target.max(v - a * dt) };
        vx = ramp(sx, vx, s.acc_lim[0]);
        vy = ramp(0.0, vy, s.acc_lim[1]);
        vth = ramp(sw, vth, s.acc_lim[2]);
        // As base_local_planner writes it: the lateral term through cos/sin(π/2 + θ).
        x += (vx * th.cos() + vy * (std::f64::consts::FRAC_PI_2 + th).cos()) * dt;
        y += (vx * th.sin() + vy * (std::f64::consts::FRAC_PI_2 + th).sin()) * dt;
        th += vth * dt;
    }
    let [bp, bg, so] = s.weights;
    Rollout { vx: sx, vth: sw, cost: bp * p + bg * g + so * o, points }
}
