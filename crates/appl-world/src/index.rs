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
    bounds: Aabb,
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
                Aabb {
                    min_x: f64::INFINITY,
                    min_y: f64::INFINITY,
                    max_x: f64::NEG_INFINITY,
                    max_y: f64::NEG_INFINITY,
                },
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
                // SAFETY of indexing: ids were produced from `circles` in `new`.
                if let Some(t) = ray_circle(o, d, &self.circles[id as usize], t_min) {
                    if t < best {
                        best = t;
                    }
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

    /// Calls `f` for every circle whose cell overlaps `query` (a circle may be seen more than once).
    /// Returns early with `true` as soon as `f` does.
    #[inline]
    pub fn any_near(&self, query: Aabb, mut f: impl FnMut(&Circle) -> bool) -> bool {
        if query.max_x < self.bounds.min_x
            || query.min_x > self.bounds.max_x
            || query.max_y < self.bounds.min_y
            || query.min_y > self.bounds.max_y
        {
            return false;
        }
        let (i0, i1) = self.cell_range(query.min_x, query.max_x, self.origin[0], self.nx);
        let (j0, j1) = self.cell_range(query.min_y, query.max_y, self.origin[1], self.ny);
        for j in j0..=j1 {
            for i in i0..=i1 {
                for &id in self.cell_items(j * self.nx + i) {
                    if f(&self.circles[id as usize]) {
                        return true;
                    }
                }
            }
        }
        false
    }

    /// Brute-force reference for [`CircleIndex::raycast`]: tests every circle.
    pub fn raycast_brute_force(&self, o: [f64; 2], d: [f64; 2], t_min: f64, t_max: f64) -> Option<f64> {
        self.circles
            .iter()
            .filter_map(|c| ray_circle(o, d, c, t_min))
            .filter(|&t| t <= t_max)
            .min_by(f64::total_cmp)
    }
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
    fn axis_aligned_rays_along_cell_boundaries() {
        // Lattice-aligned circles like BARN's: rays exactly along cell edges must still hit.
        let circles: Vec<Circle> = (0..10)
            .map(|k| Circle { x: 0.075 + 0.15 * k as f64, y: 0.075, r: 0.075 })
            .collect();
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
