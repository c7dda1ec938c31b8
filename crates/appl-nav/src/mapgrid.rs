//! base_local_planner's MapGrid (spec §3.1.2): 4-connected hop distances to the plan (path grid)
//! and to the local goal (goal grid), through passable cells.
//!
//! The fields are evaluated lazily: a cell's distance is produced by running a search just far
//! enough to settle it, so a cycle only pays for the cells its rollouts actually look at. Hop
//! distances are shortest-path lengths, which any exact shortest-path search finds. The default
//! search is A* aimed at the box the rollouts can reach around the robot: its heuristic, the hop
//! count to that box, is consistent, so a cell's distance is final once it is settled, wherever
//! the cell is, and the search explores a corridor toward the robot instead of every cell as close
//! to the sources as the robot is. ROS's FIFO search is kept (lazily, or in full as ROS runs it)
//! as the reference; every mode gives every cell the same value (tested). Resets are O(1)
//! through generation stamps.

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
    evaluation: Evaluation,
    /// Focused search: the box it aims at (`[x0, y0, x1, y1]`, inclusive), the cells settled, the
    /// sources as `(h, cell, x, y)` ordered by their heuristic `h` (taken from `queue` at the
    /// first query), the priority `f = g + h` being settled, and the open cells of the three
    /// priorities a step can reach, `f`, `f + 1` and `f + 2` (ring-indexed by `f % 3`).
    focus: [i32; 4],
    closed: Vec<u32>,
    seeds: Vec<(u32, u32, u32, u32)>,
    seeds_ready: bool,
    seed_at: usize,
    f: u32,
    open: [Vec<(u32, u32, u32)>; 3],
    /// World position of the local goal cell (goal grid only).
    pub goal: Option<[f64; 2]>,
}

/// How the distance fields are evaluated (every mode gives every cell the same value).
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq)]
pub enum Evaluation {
    /// A* toward the box the rollouts can reach, only as far as queries need.
    #[default]
    Focused,
    /// ROS's FIFO search, only as far as queries need.
    Lazy,
    /// ROS's FIFO search in full, up front, as ROS runs it (reference for equivalence tests).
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

    /// `resetPathDist` (and `sizeCheck`). `focus` (`[x0, y0, x1, y1]`, inclusive, in cells) is
    /// where the focused search expects its queries; it only decides speed.
    pub fn reset(&mut self, nx: usize, ny: usize, evaluation: Evaluation, focus: [i32; 4]) {
        if self.nx != nx || self.ny != ny {
            *self = MapGrid {
                nx,
                ny,
                dist: vec![0; nx * ny],
                mark: vec![0; nx * ny],
                within_robot: vec![0; nx * ny],
                closed: vec![0; nx * ny],
                ..Default::default()
            };
        }
        self.generation = self.generation.wrapping_add(1);
        if self.generation == 0 {
            self.mark.fill(0);
            self.within_robot.fill(0);
            self.closed.fill(0);
            self.generation = 1;
        }
        self.evaluation = evaluation;
        self.focus = focus;
        self.seeds.clear();
        self.seeds_ready = false;
        self.seed_at = 0;
        for o in &mut self.open {
            o.clear();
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
        if self.evaluation == Evaluation::Focused {
            return if self.settle(costmap, Some(k)) { self.dist[k] } else { self.unreachable() };
        }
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
        let done = if self.evaluation == Evaluation::Focused { &self.closed } else { &self.mark };
        (done[k] == self.generation).then_some(self.dist[k])
    }

    /// Runs the focused search until `target` is settled (true) or nothing is left (false).
    fn settle(&mut self, costmap: &Costmap2D, target: Option<usize>) -> bool {
        if !self.seeds_ready {
            self.seeds_ready = true;
            let focus = self.focus;
            self.seeds.extend(self.queue.iter().map(|&(k, x, y)| (to_box(focus, x, y), k, x, y)));
            self.seeds.sort_by_key(|s| s.0);
            self.queue.clear();
            self.f = self.seeds.first().map_or(0, |s| s.0);
        }
        let (nx, ny) = (self.nx, self.ny);
        let n_cells = nx * ny;
        let obstacle = self.obstacle_costs();
        let mut search = Focus {
            dist: &mut self.dist[..n_cells],
            mark: &mut self.mark[..n_cells],
            closed: &mut self.closed[..n_cells],
            within: &self.within_robot[..n_cells],
            data: &costmap.data()[..n_cells],
            open: &mut self.open,
            seeds: &self.seeds,
            seed_at: &mut self.seed_at,
            f: &mut self.f,
            focus: self.focus,
            generation: self.generation,
            obstacle,
            nx,
            ny,
            d: 0,
        };
        search.run(target)
    }

    /// Pops one cell and discovers its neighbours in the order x−1, x+1, y−1, y+1.
    fn expand_one(&mut self, costmap: &Costmap2D) -> bool {
        let Some(&(c, cx, cy)) = self.queue.get(self.head) else { return false };
        self.head += 1;
        let (c, cx, cy) = (c as usize, cx as usize, cy as usize);
        let (nx, ny) = (self.nx, self.ny);
        let n_cells = nx * ny;
        let obstacle = self.obstacle_costs();
        let mut search = Search {
            dist: &mut self.dist[..n_cells],
            mark: &mut self.mark[..n_cells],
            within: &self.within_robot[..n_cells],
            data: &costmap.data()[..n_cells],
            queue: &mut self.queue,
            generation: self.generation,
            obstacle,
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
        if self.evaluation == Evaluation::Focused {
            self.settle(costmap, None);
        } else {
            while self.expand_one(costmap) {}
        }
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
        if blocked(self.data[n], self.within[n], self.generation) {
            self.dist[n] = self.obstacle;
            return;
        }
        self.dist[n] = self.d; // the unreachable initial value is always larger
        self.queue.push((n as u32, x as u32, y as u32));
    }
}

/// Whether a cell of cost `cost` stops both searches: inscribed, lethal or unknown (the three
/// highest costs), unless it lies under the robot (`within` stamped with this `generation`).
#[inline(always)]
fn blocked(cost: u8, within: u32, generation: u32) -> bool {
    cost >= INSCRIBED && within != generation
}

/// The focused search's heuristic: hops from `(x, y)` to the box `[x0, y0, x1, y1]`.
#[inline(always)]
fn to_box([x0, y0, x1, y1]: [i32; 4], x: u32, y: u32) -> u32 {
    let (x, y) = (x as i32, y as i32);
    ((x0 - x).max(0) + (x - x1).max(0) + (y0 - y).max(0) + (y - y1).max(0)) as u32
}

/// A focused [`MapGrid`]'s search state, borrowed for one query.
struct Focus<'a> {
    dist: &'a mut [u32],
    mark: &'a mut [u32],
    closed: &'a mut [u32],
    within: &'a [u32],
    data: &'a [u8],
    open: &'a mut [Vec<(u32, u32, u32)>; 3],
    seeds: &'a [(u32, u32, u32, u32)],
    seed_at: &'a mut usize,
    f: &'a mut u32,
    focus: [i32; 4],
    generation: u32,
    obstacle: u32,
    nx: usize,
    ny: usize,
    /// The distance a cell discovered from the one being settled gets.
    d: u32,
}

impl Focus<'_> {
    /// Settles cells in order of `g + h` until `target` is settled (true) or none is left. With
    /// unit steps and a consistent `h`, a step raises `g + h` by 0, 1 or 2, so three buckets
    /// beside the ordered sources hold every open cell.
    fn run(&mut self, target: Option<usize>) -> bool {
        let generation = self.generation;
        loop {
            if target.is_some_and(|t| self.closed[t] == generation) {
                return true;
            }
            let Some((c, cx, cy)) = self.pop() else { return false };
            self.closed[c] = generation;
            self.d = self.dist[c] + 1;
            if cx > 0 {
                self.visit(c - 1, cx - 1, cy);
            }
            if cx + 1 < self.nx {
                self.visit(c + 1, cx + 1, cy);
            }
            if cy > 0 {
                self.visit(c - self.nx, cx, cy - 1);
            }
            if cy + 1 < self.ny {
                self.visit(c + self.nx, cx, cy + 1);
            }
        }
    }

    /// The unsettled open cell or source of lowest `g + h` (stale entries skipped).
    #[inline(always)]
    fn pop(&mut self) -> Option<(usize, usize, usize)> {
        let generation = self.generation;
        loop {
            let f = *self.f;
            if let Some((k, x, y)) = self.open[(f % 3) as usize].pop() {
                if self.closed[k as usize] != generation {
                    return Some((k as usize, x as usize, y as usize));
                }
            } else if let Some(&(_, k, x, y)) = self.seeds.get(*self.seed_at).filter(|s| s.0 == f) {
                *self.seed_at += 1;
                if self.closed[k as usize] != generation {
                    return Some((k as usize, x as usize, y as usize));
                }
            } else {
                // This priority is done: on to the lowest of the other buckets and the sources.
                let open = (1..3).map(|d| f + d).find(|g| !self.open[(g % 3) as usize].is_empty());
                let seed = self.seeds.get(*self.seed_at).map(|s| s.0);
                *self.f = open.into_iter().chain(seed).min()?;
            }
        }
    }

    #[inline(always)]
    fn visit(&mut self, n: usize, x: usize, y: usize) {
        // Settled (sources included), or already open at least as near.
        if self.closed[n] == self.generation || (self.mark[n] == self.generation && self.dist[n] <= self.d) {
            return;
        }
        self.mark[n] = self.generation;
        if blocked(self.data[n], self.within[n], self.generation) {
            // Reached but never expanded: final at once.
            self.closed[n] = self.generation;
            self.dist[n] = self.obstacle;
            return;
        }
        self.dist[n] = self.d;
        let f = self.d + to_box(self.focus, x as u32, y as u32);
        self.open[(f % 3) as usize].push((n as u32, x as u32, y as u32));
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
        g.reset(10, 10, Evaluation::Lazy, [0; 4]);
        // A plan point in cell (2, 2).
        assert!(g.set_target_cells(&map, &[[0.125, 0.125, 0.0]]));
        assert_eq!(g.distance(&map, 2, 2), 0);
        assert_eq!(g.distance(&map, 4, 2), 2);
        assert_eq!(g.distance(&map, 5, 2), 100); // the obstacle value N
        // Around the wall's end at y = 8: (6, 2) is reached via (4..6, 8).
        assert_eq!(g.distance(&map, 6, 2), 2 + 6 + 2 + 6);
    }

    #[test]
    fn lazy_and_focused_searches_equal_the_full_search() {
        let mut rng = rand_chacha::ChaCha8Rng::seed_from_u64(5);
        for case in 0..40 {
            let (nx, ny) = (rng.random_range(20..70), rng.random_range(20..70));
            let mut map = Costmap2D::new(nx, ny, 0.05, [0.0, 0.0], FREE);
            let walls = rng.random_range(0..nx * ny / 3);
            for _ in 0..walls {
                let (x, y) = (rng.random_range(0..nx), rng.random_range(0..ny));
                map.set_cost(x, y, [LETHAL, INSCRIBED, NO_INFORMATION, 200][rng.random_range(0..4)]);
            }
            // A wandering plan (through obstacles too) and the robot somewhere, as in ROS.
            let mut p = [rng.random_range(0.0..nx as f64 * 0.05), rng.random_range(0.0..ny as f64 * 0.05)];
            let plan: Vec<PlanPose> = (0..rng.random_range(1..60))
                .map(|_| {
                    p = [p[0] + rng.random_range(-0.08..0.1), p[1] + rng.random_range(-0.08..0.1)];
                    [p[0], p[1], 0.0]
                })
                .collect();
            let robot = (rng.random_range(0..nx), rng.random_range(0..ny));
            let r: i32 = rng.random_range(0..12);
            let focus = [robot.0 as i32 - r, robot.1 as i32 - r, robot.0 as i32 + r, robot.1 as i32 + r];
            let fields = |g: &mut MapGrid, eval: Evaluation| {
                g.reset(nx, ny, eval, focus);
                for dx in 0..3 {
                    for dy in 0..3 {
                        if robot.0 + dx < nx && robot.1 + dy < ny {
                            g.set_within_robot(robot.0 + dx, robot.1 + dy);
                        }
                    }
                }
            };
            let (mut full, mut full_goal) = (MapGrid::default(), MapGrid::default());
            fields(&mut full, Evaluation::Eager);
            fields(&mut full_goal, Evaluation::Eager);
            full.set_target_cells(&map, &plan);
            full_goal.set_local_goal(&map, &plan);
            full.compute_all(&map);
            full_goal.compute_all(&map);
            let value = |g: &MapGrid, k: usize| if g.mark[k] == g.generation { g.dist[k] } else { g.unreachable() };
            for eval in [Evaluation::Lazy, Evaluation::Focused] {
                let (mut path, mut goal) = (MapGrid::default(), MapGrid::default());
                for round in 0..2 {
                    fields(&mut path, eval);
                    fields(&mut goal, eval);
                    path.set_target_cells(&map, &plan);
                    goal.set_local_goal(&map, &plan);
                    // Mostly near the robot, as rollouts ask, then anywhere.
                    for q in 0..3 * nx * ny {
                        let (x, y) = if q % 2 == 0 {
                            let (x, y) = (
                                robot.0 as i32 + rng.random_range(-r - 2..=r + 2),
                                robot.1 as i32 + rng.random_range(-r - 2..=r + 2),
                            );
                            (x.clamp(0, nx as i32 - 1) as usize, y.clamp(0, ny as i32 - 1) as usize)
                        } else {
                            (rng.random_range(0..nx), rng.random_range(0..ny))
                        };
                        let k = y * nx + x;
                        let at = format!("case {case}, {eval:?}, round {round}, cell ({x}, {y})");
                        if let Some(v) = path.settled(x, y) {
                            assert_eq!(v, value(&full, k), "settled path value, {at}");
                        }
                        assert_eq!(path.distance(&map, x, y), value(&full, k), "path grid, {at}");
                        assert_eq!(goal.distance(&map, x, y), value(&full_goal, k), "goal grid, {at}");
                    }
                }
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
