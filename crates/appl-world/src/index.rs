//! A uniform-grid spatial index over circles, for exact ray casts and proximity queries.
//!
//! Every laser beam and every collision check of the simulator goes through here, so the layout is
//! flat (compressed rows of circle ids per cell) and the ray cast is a grid traversal
//! (Amanatides & Woo) that stops at the first cell whose circles give a hit no farther than the
//! cell's exit. The result equals a brute-force scan over all circles (tested).

use crate::geometry::{Aabb, Circle, ray_circle};

/// Circles bucketed into square cells. Built once per world; queries take `&self`.
#[derive(Clone, Debug)]
pub struct CircleIndex {
    circles: Vec<Circle>,
    origin: [f64; 2],
    cell: f64,
    inv_cell: f64,
    nx: usize,
    ny: usize,
    /// `cell_start[k]..cell_start[k+1]` indexes `items` for cell `k = j·nx + i`.
    cell_start: Vec<u32>,
    items: Vec<u32>,
    /// Circles grouped by the block (`FAN_BLOCK`² cells) holding their centre, each circle once,
    /// for fan casts.
    blocks: Vec<Block>,
    block_nx: usize,
    block_ny: usize,
    block_items: Vec<u32>,
    /// Circles grouped by the cell holding their centre, each circle once (proximity queries).
    home_start: Vec<u32>,
    home_items: Vec<u32>,
    max_radius: f64,
    bounds: Aabb,
}

/// Side of a fan-cast block, in cells.
const FAN_BLOCK: usize = 4;

/// A square of cells with the circles centred in it and a disc enclosing all of them.
#[derive(Clone, Copy, Debug, Default)]
struct Block {
    start: u32,
    end: u32,
    centre: [f64; 2],
    radius: f64,
}

/// An evenly spaced fan of rays, as a laser scanner casts them: ray `i` at angle
/// `angle_min + i·increment` in the fan's own frame.
#[derive(Clone, Debug)]
pub struct Fan {
    pub angle_min: f64,
    pub increment: f64,
    /// Unit direction of each ray in the fan frame.
    pub dirs: Vec<[f64; 2]>,
}

impl Fan {
    pub fn new(angle_min: f64, increment: f64, rays: usize) -> Self {
        let dirs = (0..rays)
            .map(|i| {
                let (s, c) = (angle_min + i as f64 * increment).sin_cos();
                [c, s]
            })
            .collect();
        Self { angle_min, increment, dirs }
    }
}

impl CircleIndex {
    /// Builds the index with square cells of side `cell` metres.
    ///
    /// BARN cylinders sit on a 0.15 m lattice with radius 0.075 m, so `cell = 0.15` puts almost
    /// every cylinder in exactly one cell.
    pub fn new(circles: &[Circle], cell: f64) -> Self {
        assert!(cell > 0.0 && cell.is_finite(), "cell size must be positive");
        let bounds = if circles.is_empty() {
            Aabb { min_x: 0.0, min_y: 0.0, max_x: cell, max_y: cell }
        } else {
            circles.iter().fold(
                Aabb { min_x: f64::INFINITY, min_y: f64::INFINITY, max_x: f64::NEG_INFINITY, max_y: f64::NEG_INFINITY },
                |b, c| Aabb {
                    min_x: b.min_x.min(c.x - c.r),
                    min_y: b.min_y.min(c.y - c.r),
                    max_x: b.max_x.max(c.x + c.r),
                    max_y: b.max_y.max(c.y + c.r),
                },
            )
        };
        let origin = [bounds.min_x, bounds.min_y];
        let nx = (((bounds.max_x - bounds.min_x) / cell).floor() as usize + 1).max(1);
        let ny = (((bounds.max_y - bounds.min_y) / cell).floor() as usize + 1).max(1);
        let mut index = Self {
            circles: circles.to_vec(),
            origin,
            cell,
            inv_cell: 1.0 / cell,
            nx,
            ny,
            cell_start: vec![0; nx * ny + 1],
            items: Vec::new(),
            blocks: Vec::new(),
            block_nx: nx.div_ceil(FAN_BLOCK),
            block_ny: ny.div_ceil(FAN_BLOCK),
            block_items: Vec::new(),
            home_start: vec![0; nx * ny + 1],
            home_items: Vec::new(),
            max_radius: circles.iter().map(|c| c.r).fold(0.0, f64::max),
            bounds,
        };
        // Counting sort into compressed rows.
        let mut counts = vec![0u32; nx * ny];
        for c in circles {
            index.for_cells_overlapping(c, |k| counts[k] += 1);
        }
        let mut acc = 0u32;
        for (k, n) in counts.iter().enumerate() {
            index.cell_start[k] = acc;
            acc += n;
        }
        index.cell_start[nx * ny] = acc;
        index.items = vec![0; acc as usize];
        let mut fill = index.cell_start[..nx * ny].to_vec();
        for (id, c) in circles.iter().enumerate() {
            let mut cells = Vec::new();
            index.for_cells_overlapping(c, |k| cells.push(k));
            for k in cells {
                index.items[fill[k] as usize] = id as u32;
                fill[k] += 1;
            }
        }
        // Home cells and blocks: each circle once, where its centre lies.
        let (bnx, bny) = (index.block_nx, index.block_ny);
        let home_cell: Vec<(usize, usize)> = circles
            .iter()
            .map(|c| {
                (index.cell_range(c.x, c.x, index.origin[0], nx).0, index.cell_range(c.y, c.y, index.origin[1], ny).0)
            })
            .collect();
        let mut by_cell: Vec<(usize, u32)> =
            home_cell.iter().enumerate().map(|(id, &(i, j))| (j * nx + i, id as u32)).collect();
        by_cell.sort_unstable();
        let mut at = 0;
        for k in 0..nx * ny {
            index.home_start[k] = at as u32;
            while at < by_cell.len() && by_cell[at].0 == k {
                at += 1;
            }
        }
        index.home_start[nx * ny] = by_cell.len() as u32;
        index.home_items = by_cell.into_iter().map(|(_, id)| id).collect();
        let mut home: Vec<(usize, u32)> = home_cell
            .iter()
            .enumerate()
            .map(|(id, &(i, j))| ((j / FAN_BLOCK) * bnx + i / FAN_BLOCK, id as u32))
            .collect();
        home.sort_unstable();
        index.blocks = vec![Block::default(); bnx * bny];
        let mut at = 0;
        for (k, block) in index.blocks.iter_mut().enumerate() {
            let start = at;
            while at < home.len() && home[at].0 == k {
                at += 1;
            }
            let members = &home[start..at];
            let (bi, bj) = ((k % bnx) as f64, (k / bnx) as f64);
            let side = cell * FAN_BLOCK as f64;
            let centre = [index.origin[0] + (bi + 0.5) * side, index.origin[1] + (bj + 0.5) * side];
            let radius = members
                .iter()
                .map(|&(_, id)| {
                    let c = &circles[id as usize];
                    (c.x - centre[0]).hypot(c.y - centre[1]) + c.r
                })
                .fold(0.0, f64::max);
            *block = Block { start: start as u32, end: at as u32, centre, radius };
        }
        index.block_items = home.into_iter().map(|(_, id)| id).collect();
        index
    }

    fn cell_range(&self, lo: f64, hi: f64, o: f64, n: usize) -> (usize, usize) {
        let a = ((lo - o) * self.inv_cell).floor().max(0.0) as usize;
        let b = ((hi - o) * self.inv_cell).floor().max(0.0) as usize;
        (a.min(n - 1), b.min(n - 1))
    }

    fn for_cells_overlapping(&self, c: &Circle, mut f: impl FnMut(usize)) {
        let (i0, i1) = self.cell_range(c.x - c.r, c.x + c.r, self.origin[0], self.nx);
        let (j0, j1) = self.cell_range(c.y - c.r, c.y + c.r, self.origin[1], self.ny);
        for j in j0..=j1 {
            for i in i0..=i1 {
                f(j * self.nx + i);
            }
        }
    }

    pub fn circles(&self) -> &[Circle] {
        &self.circles
    }

    /// The bounding box of all circles.
    pub fn bounds(&self) -> Aabb {
        self.bounds
    }

    #[inline]
    fn cell_items(&self, k: usize) -> &[u32] {
        &self.items[self.cell_start[k] as usize..self.cell_start[k + 1] as usize]
    }

    /// First intersection of the ray `o + t·d` (|d| = 1) with any circle, for `t ∈ [t_min, t_max]`.
    pub fn raycast(&self, o: [f64; 2], d: [f64; 2], t_min: f64, t_max: f64) -> Option<f64> {
        // Clip the ray to the index bounds (slab method); outside them there is nothing to hit.
        let b = &self.bounds;
        let mut t0 = t_min;
        let mut t1 = t_max;
        for axis in 0..2 {
            let (lo, hi) = if axis == 0 { (b.min_x, b.max_x) } else { (b.min_y, b.max_y) };
            if d[axis] == 0.0 {
                if o[axis] < lo || o[axis] > hi {
                    return None;
                }
            } else {
                let inv = 1.0 / d[axis];
                let (mut ta, mut tb) = ((lo - o[axis]) * inv, (hi - o[axis]) * inv);
                if ta > tb {
                    std::mem::swap(&mut ta, &mut tb);
                }
                t0 = t0.max(ta);
                t1 = t1.min(tb);
            }
        }
        if t0 > t1 {
            return None;
        }

        // Start cell at the clipped entry point.
        let px = o[0] + d[0] * t0 - self.origin[0];
        let py = o[1] + d[1] * t0 - self.origin[1];
        let mut i = ((px * self.inv_cell).floor().max(0.0) as usize).min(self.nx - 1) as isize;
        let mut j = ((py * self.inv_cell).floor().max(0.0) as usize).min(self.ny - 1) as isize;
        let (step_i, t_delta_x, mut t_next_x) = axis_setup(o[0] - self.origin[0], d[0], i, self.cell);
        let (step_j, t_delta_y, mut t_next_y) = axis_setup(o[1] - self.origin[1], d[1], j, self.cell);

        loop {
            let k = j as usize * self.nx + i as usize;
            let cell_exit = t_next_x.min(t_next_y);
            let mut best = f64::INFINITY;
            for &id in self.cell_items(k) {
                if let Some(t) = ray_circle(o, d, &self.circles[id as usize], t_min) {
                    best = best.min(t);
                }
            }
            if best <= cell_exit.min(t_max) {
                return Some(best);
            }
            if cell_exit > t1 {
                return None;
            }
            if t_next_x < t_next_y {
                i += step_i;
                t_next_x += t_delta_x;
            } else {
                j += step_j;
                t_next_y += t_delta_y;
            }
            if i < 0 || j < 0 || i >= self.nx as isize || j >= self.ny as isize {
                return None;
            }
        }
    }

    /// Calls `f` once for every circle whose bounding box overlaps `query`, stopping early (and
    /// returning `true`) as soon as `f` does.
    #[inline]
    pub fn any_near(&self, query: Aabb, mut f: impl FnMut(&Circle) -> bool) -> bool {
        let r = self.max_radius;
        let grown =
            Aabb { min_x: query.min_x - r, min_y: query.min_y - r, max_x: query.max_x + r, max_y: query.max_y + r };
        if grown.max_x < self.bounds.min_x
            || grown.min_x > self.bounds.max_x
            || grown.max_y < self.bounds.min_y
            || grown.min_y > self.bounds.max_y
        {
            return false;
        }
        let (i0, i1) = self.cell_range(grown.min_x, grown.max_x, self.origin[0], self.nx);
        let (j0, j1) = self.cell_range(grown.min_y, grown.max_y, self.origin[1], self.ny);
        for j in j0..=j1 {
            let row = j * self.nx;
            let items = &self.home_items[self.home_start[row + i0] as usize..self.home_start[row + i1 + 1] as usize];
            for &id in items {
                let c = &self.circles[id as usize];
                let overlaps = c.x + c.r >= query.min_x
                    && c.x - c.r <= query.max_x
                    && c.y + c.r >= query.min_y
                    && c.y - c.r <= query.max_y;
                if overlaps && f(c) {
                    return true;
                }
            }
        }
        false
    }

    /// Casts a whole fan from `pose` (fan frame = pose) and writes the first hit of each ray in
    /// `[t_min, t_max]` into `out` (`f64::INFINITY` for no hit).
    ///
    /// Instead of marching each ray, this visits blocks of cells in rings around the origin (near
    /// first), skips blocks hidden behind nearer hits, maps each remaining circle to the few rays
    /// its angular extent can touch (a conservative interval, padded by one ray), and runs the
    /// exact ray–circle test only for rays not already blocked nearer. The result is the per-ray minimum over all circles, whatever the visiting
    /// order; it equals [`CircleIndex::raycast_brute_force`] ray by ray to rounding (tested; the
    /// maths runs in the fan's frame instead of the world's).
    pub fn cast_fan(&self, fan: &Fan, pose: &crate::Pose2, t_min: f64, t_max: f64, out: &mut Vec<f64>) {
        let n = fan.dirs.len();
        out.clear();
        out.resize(n, f64::INFINITY);
        if n == 0 {
            return;
        }
        let (s, c) = pose.yaw.sin_cos();
        let o = [pose.x, pose.y];
        let inv_inc = if fan.increment > 0.0 { 1.0 / fan.increment } else { 0.0 };
        let last = (n - 1) as isize;
        let visit = |id: u32, out: &mut Vec<f64>| {
            let circle = &self.circles[id as usize];
            // Circle centre in the fan frame; the rays start at its origin.
            let (dx, dy) = (circle.x - o[0], circle.y - o[1]);
            let bx = c * dx + s * dy;
            let by = -s * dx + c * dy;
            let d2 = bx * bx + by * by;
            let k = d2 - circle.r * circle.r;
            let near = (d2.sqrt() - circle.r).max(0.0);
            if near > t_max {
                return;
            }
            // Rays the circle can touch: a conservative interval, padded by one ray.
            let (lo, hi) = if k <= 0.0 || inv_inc == 0.0 {
                (0, last) // origin inside the circle: every ray is blocked at t_min
            } else {
                let bearing = atan2_approx(by, bx);
                let half = circle.r / k.sqrt(); // tan(asin(r/d)) ≥ the angular half-width
                if bearing.abs() + half >= std::f64::consts::PI {
                    (0, last) // the extent wraps around ±π: test every ray
                } else {
                    let centre = (bearing - fan.angle_min) * inv_inc;
                    let w = half * inv_inc;
                    // Truncation instead of floor/ceil (library calls on baseline x86-64); one
                    // extra ray of padding on each side keeps the interval conservative.
                    let lo = (centre - w) as isize - 2;
                    let hi = (centre + w) as isize + 2;
                    if hi < 0 || lo > last {
                        return;
                    }
                    (lo.max(0), hi.min(last))
                }
            };
            let (lo, hi) = (lo as usize, hi as usize);
            for (best, d) in out[lo..=hi].iter_mut().zip(&fan.dirs[lo..=hi]) {
                if *best <= near {
                    continue; // blocked nearer already
                }
                // |t·d − b|² = r²  →  t² − 2·(d·b)·t + k = 0.
                let proj = d[0] * bx + d[1] * by;
                let disc = proj * proj - k;
                if disc < 0.0 {
                    continue;
                }
                let sq = disc.sqrt();
                if proj + sq < t_min {
                    continue; // entirely behind the ray's start
                }
                let t = (proj - sq).max(t_min);
                if t <= t_max && t < *best {
                    *best = t;
                }
            }
        };
        // Blocks in rings around the origin's block, nearest first (Chebyshev order), clipped to
        // the grid. A block whose enclosing disc is hidden behind nearer hits on every ray it
        // spans is skipped whole.
        let (bnx, bny) = (self.block_nx as isize, self.block_ny as isize);
        let side = self.cell * FAN_BLOCK as f64;
        let bi = ((o[0] - self.origin[0]) / side).floor().clamp(-1.0, bnx as f64) as isize;
        let bj = ((o[1] - self.origin[1]) / side).floor().clamp(-1.0, bny as f64) as isize;
        let max_ring = bi.max(bnx - 1 - bi).max(bj).max(bny - 1 - bj).max(0);
        let visit_block = |i: isize, j: isize, out: &mut Vec<f64>| {
            let block = &self.blocks[(j * bnx + i) as usize];
            if block.start == block.end {
                return;
            }
            let (dx, dy) = (block.centre[0] - o[0], block.centre[1] - o[1]);
            let d2 = dx * dx + dy * dy;
            let k = d2 - block.radius * block.radius;
            if k > 0.0 && inv_inc > 0.0 {
                let near = d2.sqrt() - block.radius;
                if near > t_max {
                    return;
                }
                let bearing = atan2_approx(-s * dx + c * dy, c * dx + s * dy);
                let half = block.radius / k.sqrt();
                if bearing.abs() + half < std::f64::consts::PI {
                    let centre = (bearing - fan.angle_min) * inv_inc;
                    let w = half * inv_inc;
                    // Truncation instead of floor/ceil (library calls on baseline x86-64); one
                    // extra ray of padding on each side keeps the interval conservative.
                    let lo = (centre - w) as isize - 2;
                    let hi = (centre + w) as isize + 2;
                    if hi < 0 || lo > last {
                        return; // outside the field of view
                    }
                    let span = &out[lo.max(0) as usize..=hi.min(last) as usize];
                    if span.iter().fold(0.0f64, |m, &t| m.max(t)) <= near {
                        return; // hidden
                    }
                }
            }
            for &id in &self.block_items[block.start as usize..block.end as usize] {
                visit(id, out);
            }
        };
        let inside = |i: isize, j: isize| i >= 0 && j >= 0 && i < bnx && j < bny;
        if inside(bi, bj) {
            visit_block(bi, bj, out);
        }
        for ring in 1..=max_ring {
            let (i0, i1, j0, j1) = (bi - ring, bi + ring, bj - ring, bj + ring);
            let (ia, ib) = (i0.max(0), i1.min(bnx - 1));
            for j in [j0, j1] {
                if (0..bny).contains(&j) {
                    for i in ia..=ib {
                        visit_block(i, j, out);
                    }
                }
            }
            let (ja, jb) = ((j0 + 1).max(0), (j1 - 1).min(bny - 1));
            for i in [i0, i1] {
                if (0..bnx).contains(&i) {
                    for j in ja..=jb {
                        visit_block(i, j, out);
                    }
                }
            }
        }
    }

    /// Brute-force reference for [`CircleIndex::raycast`]: tests every circle.
    pub fn raycast_brute_force(&self, o: [f64; 2], d: [f64; 2], t_min: f64, t_max: f64) -> Option<f64> {
        self.circles.iter().filter_map(|c| ray_circle(o, d, c, t_min)).filter(|&t| t <= t_max).min_by(f64::total_cmp)
    }
}

/// `atan2(y, x)` to within 1e-6 rad (Abramowitz & Stegun 4.4.49 on the octant), used only to
/// find which rays a circle can touch; the hit distances themselves are exact.
#[inline]
fn atan2_approx(y: f64, x: f64) -> f64 {
    use std::f64::consts::{FRAC_PI_2, PI};
    let (ax, ay) = (x.abs(), y.abs());
    if ax == 0.0 && ay == 0.0 {
        return 0.0;
    }
    let swap = ay > ax;
    let z = if swap { ax / ay } else { ay / ax };
    let z2 = z * z;
    let p = z
        * (1.0
            + z2 * (-0.333_331_452_8
                + z2 * (0.199_935_508_5
                    + z2 * (-0.142_088_994_4
                        + z2 * (0.106_562_639_3
                            + z2 * (-0.075_289_640_0
                                + z2 * (0.042_909_613_8 + z2 * (-0.016_165_736_7 + z2 * 0.002_866_225_7))))))));
    let mut a = if swap { FRAC_PI_2 - p } else { p };
    if x < 0.0 {
        a = PI - a;
    }
    if y < 0.0 { -a } else { a }
}

/// Grid-traversal set-up along one axis: step direction, parameter per cell, parameter at the
/// first cell boundary.
#[inline]
fn axis_setup(o: f64, d: f64, cell_index: isize, cell: f64) -> (isize, f64, f64) {
    if d > 0.0 {
        let boundary = (cell_index + 1) as f64 * cell;
        (1, cell / d, (boundary - o) / d)
    } else if d < 0.0 {
        let boundary = cell_index as f64 * cell;
        (-1, -cell / d, (boundary - o) / d)
    } else {
        (0, f64::INFINITY, f64::INFINITY)
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::{Rng, SeedableRng};

    #[test]
    fn grid_raycast_equals_brute_force_on_random_clutter() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(7);
        let circles: Vec<Circle> = (0..300)
            .map(|_| Circle {
                x: rng.random_range(-5.0..5.0),
                y: rng.random_range(-5.0..5.0),
                r: rng.random_range(0.02..0.4),
            })
            .collect();
        let index = CircleIndex::new(&circles, 0.15);
        for _ in 0..20_000 {
            let o = [rng.random_range(-7.0..7.0), rng.random_range(-7.0..7.0)];
            let a: f64 = rng.random_range(-3.2..3.2);
            let d = [a.cos(), a.sin()];
            let fast = index.raycast(o, d, 0.1, 30.0);
            let slow = index.raycast_brute_force(o, d, 0.1, 30.0);
            match (fast, slow) {
                (Some(f), Some(s)) => assert!((f - s).abs() < 1e-9, "{f} vs {s}"),
                (None, None) => {}
                other => panic!("mismatch {other:?} at {o:?} {a}"),
            }
        }
    }

    #[test]
    fn fan_cast_equals_brute_force_ray_by_ray() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(11);
        let circles: Vec<Circle> = (0..400)
            .map(|_| Circle {
                x: rng.random_range(-5.0..5.0),
                y: rng.random_range(-5.0..5.0),
                r: rng.random_range(0.02..0.3),
            })
            .collect();
        let index = CircleIndex::new(&circles, 0.15);
        let fan = Fan::new(-2.35619, 4.71238 / 719.0, 720);
        let mut out = Vec::new();
        for _ in 0..300 {
            let pose = crate::Pose2::new(
                rng.random_range(-6.0..6.0),
                rng.random_range(-6.0..6.0),
                rng.random_range(-3.2..3.2),
            );
            index.cast_fan(&fan, &pose, 0.1, 30.0, &mut out);
            let (s, c) = pose.yaw.sin_cos();
            for (i, d) in fan.dirs.iter().enumerate() {
                let wd = [c * d[0] - s * d[1], s * d[0] + c * d[1]];
                let reference = index.raycast_brute_force([pose.x, pose.y], wd, 0.1, 30.0).unwrap_or(f64::INFINITY);
                let same = (out[i] - reference).abs() < 1e-9 || (out[i].is_infinite() && reference.is_infinite());
                assert!(same, "ray {i} at {pose:?}: {} vs {reference}", out[i]);
            }
        }
    }

    #[test]
    fn fan_cast_and_single_rays_agree_with_brute_force_on_barn_worlds() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(3);
        let fan = Fan::new(-2.35619, 4.71238 / 719.0, 720);
        let mut out = Vec::new();
        for i in [0, 61, 123, 187, 250, 299] {
            let world = crate::World::barn(i).unwrap();
            let index = world.index();
            for _ in 0..40 {
                let pose = crate::Pose2::new(
                    rng.random_range(-4.6..0.1),
                    rng.random_range(0.0..12.0),
                    rng.random_range(-3.2..3.2),
                );
                index.cast_fan(&fan, &pose, 0.1, 30.0, &mut out);
                let (s, c) = pose.yaw.sin_cos();
                for (k, d) in fan.dirs.iter().enumerate() {
                    let wd = [c * d[0] - s * d[1], s * d[0] + c * d[1]];
                    let brute = index.raycast_brute_force([pose.x, pose.y], wd, 0.1, 30.0);
                    let dda = index.raycast([pose.x, pose.y], wd, 0.1, 30.0);
                    match (brute, dda) {
                        (Some(b), Some(g)) => {
                            assert!((b - g).abs() < 1e-9 && (b - out[k]).abs() < 1e-9, "world {i} ray {k}")
                        }
                        (None, None) => assert!(out[k].is_infinite(), "world {i} ray {k}"),
                        other => panic!("world {i} ray {k} at {pose:?}: {other:?}"),
                    }
                }
            }
        }
    }

    #[test]
    fn atan2_approximation_is_within_a_micro_radian() {
        for k in 0..10_000 {
            let a = -std::f64::consts::PI + (k as f64 + 0.5) * std::f64::consts::TAU / 10_000.0;
            let (y, x) = (a.sin() * 3.0, a.cos() * 3.0);
            assert!((atan2_approx(y, x) - y.atan2(x)).abs() < 1e-6, "{a}");
        }
    }

    #[test]
    fn axis_aligned_rays_along_cell_boundaries() {
        // Lattice-aligned circles like BARN's: rays exactly along cell edges must still hit.
        let circles: Vec<Circle> = (0..10).map(|k| Circle { x: 0.075 + 0.15 * k as f64, y: 0.075, r: 0.075 }).collect();
        let index = CircleIndex::new(&circles, 0.15);
        // Along y = 0.15 (tangent to the top of every circle) from the left.
        let t = index.raycast([-1.0, 0.15], [1.0, 0.0], 0.0, 30.0).unwrap();
        assert!((t - 1.075).abs() < 1e-9, "{t}");
        // Straight down onto circle 3.
        let t = index.raycast([0.525, 2.0], [0.0, -1.0], 0.0, 30.0).unwrap();
        assert!((t - 1.85).abs() < 1e-12);
        assert_eq!(index.raycast([0.525, 2.0], [0.0, 1.0], 0.0, 30.0), None);
    }
}
