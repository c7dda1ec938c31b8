//! base_local_planner's MapGrid (spec §3.1.2): 4-connected hop distances to the plan (path grid)
//! and to the local goal (goal grid), through passable cells.
//!
//! The breadth-first search is evaluated lazily: a cell's distance is produced by running the
//! same FIFO search just far enough to reach it. BFS settles cells in the order ROS does, so every
//! queried value equals the full search's (tested), but a cycle only pays for the cells its
//! rollouts actually look at. Resets are O(1) through generation stamps.

use crate::costmap::{Costmap2D, INSCRIBED, NO_INFORMATION};
use crate::navfn::PlanPose;

/// One distance field.
#[derive(Clone, Debug, Default)]
pub struct MapGrid {
    nx: usize,
    ny: usize,
    dist: Vec<u32>,
    mark: Vec<u32>,
    within_robot: Vec<u32>,
    generation: u32,
    /// The FIFO: cells with their coordinates (no division per step); `head` is the next to pop.
    queue: Vec<(u32, u32, u32)>,
    head: usize,
    /// World position of the local goal cell (goal grid only).
    pub goal: Option<[f64; 2]>,
}

/// How the distance fields are evaluated.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Evaluation {
    /// Run the search only as far as queries need (same values).
    #[default]
    Lazy,
    /// Run the whole search up front, as ROS does (reference for equivalence tests).
    Eager,
}

impl MapGrid {
    /// `obstacleCosts`: the value of a cell that is an obstacle (the cell count N).
    pub fn obstacle_costs(&self) -> u32 {
        (self.nx * self.ny) as u32
    }
    /// `unreachableCellCosts`: N + 1.
    pub fn unreachable(&self) -> u32 {
        (self.nx * self.ny) as u32 + 1
    }

    /// `resetPathDist` (and `sizeCheck`).
    pub fn reset(&mut self, nx: usize, ny: usize) {
        if self.nx != nx || self.ny != ny {
            *self = MapGrid {
                nx,
                ny,
                dist: vec![0; nx * ny],
                mark: vec![0; nx * ny],
                within_robot: vec![0; nx * ny],
                ..Default::default()
            };
        }
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.mark.fill(0);
            self.within_robot.fill(0);
            self.generation = 1;
        }
        self.queue.clear();
        self.head = 0;
        self.goal = None;
    }

    pub fn set_within_robot(&mut self, mx: usize, my: usize) {
        self.within_robot[my * self.nx + mx] = self.generation;
    }

    fn source(&mut self, k: usize) {
        self.dist[k] = 0;
        self.mark[k] = self.generation;
        self.queue.push((k as u32, (k % self.nx) as u32, (k / self.nx) as u32));
    }

    /// `setTargetCells`: every densified plan point in the map (and not unknown) is a source, up to
    /// the first point that leaves the map after having been inside. False when none was inside.
    pub fn set_target_cells(&mut self, costmap: &Costmap2D, plan: &[PlanPose]) -> bool {
        let mut started = false;
        for p in adjust_plan_resolution(plan, costmap.resolution()) {
            match costmap.world_to_map(p[0], p[1]).filter(|&(x, y)| costmap.cost(x, y) != NO_INFORMATION) {
                Some((x, y)) => {
                    self.source(y * self.nx + x);
                    started = true;
                }
                None if started => break,
                None => {}
            }
        }
        started
    }

    /// `setLocalGoal`: the last cell of the first run of plan points inside the map is the source.
    pub fn set_local_goal(&mut self, costmap: &Costmap2D, plan: &[PlanPose]) -> bool {
        let mut goal = None;
        for p in adjust_plan_resolution(plan, costmap.resolution()) {
            match costmap.world_to_map(p[0], p[1]).filter(|&(x, y)| costmap.cost(x, y) != NO_INFORMATION) {
                Some(c) => goal = Some(c),
                None if goal.is_some() => break,
                None => {}
            }
        }
        let Some((x, y)) = goal else { return false };
        let (wx, wy) = costmap.map_to_world(x, y);
        self.goal = Some([wx, wy]);
        self.source(y * self.nx + x);
        true
    }

    /// The hop distance of cell `(mx, my)`: 0 at sources, N for obstacle cells reached by the
    /// search, N + 1 where the search never arrives.
    pub fn distance(&mut self, costmap: &Costmap2D, mx: usize, my: usize) -> u32 {
        let k = my * self.nx + mx;
        while self.mark[k] != self.generation {
            if !self.expand_one(costmap) {
                return self.unreachable();
            }
        }
        self.dist[k]
    }

    /// The distance of cell `(mx, my)` if the search has already reached it (running no
    /// further): a lower bound for free where it has, and no work where it has not.
    pub fn settled(&self, mx: usize, my: usize) -> Option<u32> {
        let k = my * self.nx + mx;
        (self.mark[k] == self.generation).then_some(self.dist[k])
    }

    /// Pops one cell and discovers its neighbours in the order x−1, x+1, y−1, y+1.
    fn expand_one(&mut self, costmap: &Costmap2D) -> bool {
        let Some(&(c, cx, cy)) = self.queue.get(self.head) else { return false };
        self.head += 1;
        let (c, cx, cy) = (c as usize, cx as usize, cy as usize);
        let (nx, ny) = (self.nx, self.ny);
        let n_cells = nx * ny;
        let mut search = Search {
            dist: &mut self.dist[..n_cells],
            mark: &mut self.mark[..n_cells],
            within: &self.within_robot[..n_cells],
            data: &costmap.data()[..n_cells],
            queue: &mut self.queue,
            generation: self.generation,
            obstacle: (n_cells) as u32,
            d: 0,
        };
        search.d = search.dist[c] + 1;
        if cx > 0 {
            search.visit(c - 1, cx - 1, cy);
        }
        if cx + 1 < nx {
            search.visit(c + 1, cx + 1, cy);
        }
        if cy > 0 {
            search.visit(c - nx, cx, cy - 1);
        }
        if cy + 1 < ny {
            search.visit(c + nx, cx, cy + 1);
        }
        true
    }

    /// Runs the search to completion (reference behaviour; used in tests).
    pub fn compute_all(&mut self, costmap: &Costmap2D) {
        while self.expand_one(costmap) {}
    }
}

/// One expansion's view of a [`MapGrid`] (a struct, so that `visit` inlines).
struct Search<'a> {
    dist: &'a mut [u32],
    mark: &'a mut [u32],
    within: &'a [u32],
    data: &'a [u8],
    queue: &'a mut Vec<(u32, u32, u32)>,
    generation: u32,
    obstacle: u32,
    /// The distance a newly discovered passable cell gets.
    d: u32,
}

impl Search<'_> {
    #[inline(always)]
    fn visit(&mut self, n: usize, x: usize, y: usize) {
        if self.mark[n] == self.generation {
            return;
        }
        self.mark[n] = self.generation;
        // INSCRIBED, LETHAL and NO_INFORMATION are the three highest costs.
        if self.data[n] >= INSCRIBED && self.within[n] != self.generation {
            self.dist[n] = self.obstacle;
            return;
        }
        self.dist[n] = self.d; // the unreachable initial value is always larger
        self.queue.push((n as u32, x as u32, y as u32));
    }
}

/// `adjustPlanResolution` (1.16.3+): between points farther apart than one cell, insert
/// `ceil(d / r) − 1` evenly spaced points.
pub fn adjust_plan_resolution(plan: &[PlanPose], resolution: f64) -> Vec<[f64; 2]> {
    let mut out = Vec::with_capacity(plan.len() * 2);
    let Some(first) = plan.first() else { return out };
    out.push([first[0], first[1]]);
    let (mut lx, mut ly) = (first[0], first[1]);
    let min_sq = resolution * resolution;
    for p in &plan[1..] {
        let sq = (p[0] - lx).powi(2) + (p[1] - ly).powi(2);
        if sq > min_sq {
            let steps = (sq.sqrt() / resolution).ceil() as i64;
            let (dx, dy) = ((p[0] - lx) / steps as f64, (p[1] - ly) / steps as f64);
            for j in 1..steps {
                out.push([lx + j as f64 * dx, ly + j as f64 * dy]);
            }
        }
        out.push([p[0], p[1]]);
        lx = p[0];
        ly = p[1];
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::costmap::{FREE, LETHAL};
    use rand::{Rng, SeedableRng};

    #[test]
    fn hop_distances_on_a_small_grid() {
        let mut map = Costmap2D::new(10, 10, 0.05, [0.0, 0.0], FREE);
        for y in 0..8 {
            map.set_cost(5, y, LETHAL);
        }
        let mut g = MapGrid::default();
        g.reset(10, 10);
        // A plan point in cell (2, 2).
        assert!(g.set_target_cells(&map, &[[0.125, 0.125, 0.0]]));
        assert_eq!(g.distance(&map, 2, 2), 0);
        assert_eq!(g.distance(&map, 4, 2), 2);
        assert_eq!(g.distance(&map, 5, 2), 100); // the obstacle value N
        // Around the wall's end at y = 8: (6, 2) is reached via (4..6, 8).
        assert_eq!(g.distance(&map, 6, 2), 2 + 6 + 2 + 6);
    }

    #[test]
    fn lazy_search_equals_the_full_search() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        let mut map = Costmap2D::new(60, 50, 0.05, [0.0, 0.0], FREE);
        for _ in 0..600 {
            let (x, y) = (rng.random_range(0..60), rng.random_range(0..50));
            map.set_cost(x, y, [LETHAL, INSCRIBED, 200][rng.random_range(0..3)]);
        }
        let plan: Vec<PlanPose> = (0..40).map(|i| [0.1 + i as f64 * 0.07, 0.3 + i as f64 * 0.05, 0.0]).collect();
        let mut full = MapGrid::default();
        full.reset(60, 50);
        full.set_within_robot(3, 7);
        full.set_target_cells(&map, &plan);
        full.compute_all(&map);
        let mut lazy = MapGrid::default();
        for round in 0..2 {
            lazy.reset(60, 50);
            lazy.set_within_robot(3, 7);
            lazy.set_target_cells(&map, &plan);
            // Query in a scattered order.
            for _ in 0..3000 {
                let (x, y) = (rng.random_range(0..60), rng.random_range(0..50));
                let expected =
                    if full.mark[y * 60 + x] == full.generation { full.dist[y * 60 + x] } else { full.unreachable() };
                assert_eq!(lazy.distance(&map, x, y), expected, "round {round} cell ({x}, {y})");
            }
        }
    }

    #[test]
    fn densified_plan_has_a_point_per_cell() {
        let pts = adjust_plan_resolution(&[[0.0, 0.0, 0.0], [0.5, 0.0, 0.0]], 0.05);
        assert_eq!(pts.len(), 11);
        assert!((pts[3][0] - 0.15).abs() < 1e-12);
    }
}
