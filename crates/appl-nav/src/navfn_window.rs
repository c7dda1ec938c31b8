//! The fast tier's global planner: navfn on the window of the global costmap that holds
//! everything seen so far, the robot and the goal, plus a margin.
//!
//! The Jackal's 40 × 40 m global costmap counts unseen cells as free, so navfn's wavefront grows
//! over a disc as wide as the distance to the goal, mostly through empty space no plan would
//! use. Here the window's edge is navfn's obstacle border instead. Inside it the potentials come
//! from the same updates in the same order, except where a cell's potential would have come in
//! from outside the window — more than `margin` beyond every obstacle seen, where a plan could
//! only go to get around the whole of what the robot knows. So plans take the same corridors;
//! `appl fidelity` checks that the robot drives the same, statistically.

use crate::costmap::{Costmap2D, FREE};
use crate::navfn::{NavFn, NavFnStats, PlanError, PlanPose};

/// navfn on a window of the global costmap.
#[derive(Clone, Debug)]
pub struct WindowedNavFn {
    navfn: NavFn,
    /// Cells kept around the known cells, the robot and the goal.
    margin: usize,
    /// The bounding box `[x0, y0, xn, yn)` of every non-free cell written so far.
    known: Option<[usize; 4]>,
    /// The window `[x0, y0, xn, yn)` of the master costmap that `crop` copies.
    window: [usize; 4],
    crop: Option<Costmap2D>,
}

impl WindowedNavFn {
    /// A planner keeping `margin_cells` around what it must cover, with navfn's wavefront
    /// focused toward the goal by `focus` ([`NavFn::focus`]; 0 keeps navfn's order).
    pub fn new(margin_cells: usize, focus: f32) -> Self {
        let mut navfn = NavFn::new();
        navfn.focus = focus;
        WindowedNavFn { navfn, margin: margin_cells, known: None, window: [0; 4], crop: None }
    }

    pub fn stats(&self) -> NavFnStats {
        self.navfn.stats
    }

    /// [`NavFn::make_plan`] on the window; writes FREE into the robot cell of `master` too.
    pub fn make_plan(
        &mut self,
        master: &mut Costmap2D,
        changed: Option<[usize; 4]>,
        robot: [f64; 2],
        goal: PlanPose,
    ) -> Result<Vec<PlanPose>, PlanError> {
        let (nx, ny) = (master.size_x(), master.size_y());
        let (rx, ry) = master.world_to_map(robot[0], robot[1]).ok_or(PlanError::RobotOffMap)?;
        let (gx, gy) = master.world_to_map(goal[0], goal[1]).ok_or(PlanError::GoalOffMap)?;
        // NavfnROS's side effect on the live costmap, kept.
        master.set_cost(rx, ry, FREE);
        let first = self.crop.is_none();
        let scan = if first { Some([0, 0, nx, ny]) } else { changed };
        if let Some(w) = scan {
            self.note_known(master, w);
        }
        let mut need = [rx.min(gx), ry.min(gy), rx.max(gx) + 1, ry.max(gy) + 1];
        if let Some(k) = self.known {
            need = [need[0].min(k[0]), need[1].min(k[1]), need[2].max(k[2]), need[3].max(k[3])];
        }
        let m = self.margin;
        let want = [need[0].saturating_sub(m), need[1].saturating_sub(m), (need[2] + m).min(nx), (need[3] + m).min(ny)];
        let contained = self.crop.is_some()
            && want[0] >= self.window[0]
            && want[1] >= self.window[1]
            && want[2] <= self.window[2]
            && want[3] <= self.window[3];
        let crop_changed = if contained {
            // Copy what changed inside the window; the crop's translation follows it.
            let w = self.window;
            let mut dirty = changed.and_then(|c| intersect(c, w));
            let robot_cell = [rx, ry, rx + 1, ry + 1];
            dirty = Some(dirty.map_or(robot_cell, |d| union(d, robot_cell)));
            let d = dirty.expect("set above");
            let crop = self.crop.as_mut().expect("contained implies a crop");
            copy_window(master, crop, w, d);
            Some([d[0] - w[0], d[1] - w[1], d[2] - w[0], d[3] - w[1]])
        } else {
            // Grow by a further slack so that the window does not change every tick.
            let s = m.div_ceil(4);
            let w =
                [want[0].saturating_sub(s), want[1].saturating_sub(s), (want[2] + s).min(nx), (want[3] + s).min(ny)];
            let (o, r) = (master.origin(), master.resolution());
            let mut crop =
                Costmap2D::new(w[2] - w[0], w[3] - w[1], r, [o[0] + w[0] as f64 * r, o[1] + w[1] as f64 * r], FREE);
            copy_window(master, &mut crop, w, w);
            let same_size =
                self.crop.as_ref().is_some_and(|c| c.size_x() == crop.size_x() && c.size_y() == crop.size_y());
            self.window = w;
            self.crop = Some(crop);
            // A window of the same size elsewhere must be translated afresh.
            if same_size { Some([0, 0, w[2] - w[0], w[3] - w[1]]) } else { None }
        };
        let crop = self.crop.as_mut().expect("built above");
        self.navfn.make_plan(crop, crop_changed, robot, goal)
    }

    fn note_known(&mut self, master: &Costmap2D, w: [usize; 4]) {
        let nx = master.size_x();
        let data = master.data();
        for y in w[1]..w[3] {
            let row = &data[y * nx + w[0]..y * nx + w[2]];
            let (Some(first), Some(last)) = (row.iter().position(|&v| v != FREE), row.iter().rposition(|&v| v != FREE))
            else {
                continue;
            };
            let cells = [w[0] + first, y, w[0] + last + 1, y + 1];
            self.known = Some(self.known.map_or(cells, |k| union(k, cells)));
        }
    }
}

fn union(a: [usize; 4], b: [usize; 4]) -> [usize; 4] {
    [a[0].min(b[0]), a[1].min(b[1]), a[2].max(b[2]), a[3].max(b[3])]
}

fn intersect(a: [usize; 4], b: [usize; 4]) -> Option<[usize; 4]> {
    let w = [a[0].max(b[0]), a[1].max(b[1]), a[2].min(b[2]), a[3].min(b[3])];
    (w[0] < w[2] && w[1] < w[3]).then_some(w)
}

/// Copies the master cells of `part` (inside `window`) into the crop of `window`.
fn copy_window(master: &Costmap2D, crop: &mut Costmap2D, window: [usize; 4], part: [usize; 4]) {
    let (nx, cx) = (master.size_x(), crop.size_x());
    let src = master.data();
    let dst = crop.data_mut();
    let width = part[2] - part[0];
    for y in part[1]..part[3] {
        let (s, d) = (y * nx + part[0], (y - window[1]) * cx + part[0] - window[0]);
        dst[d..d + width].copy_from_slice(&src[s..s + width]);
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::costmap::LETHAL;
    use crate::move_base::FAST_TIER_NAVFN_FOCUS;

    /// The Jackal's global map size with a few obstacle discs near the way from (0, 0) to (10, 0).
    fn cluttered() -> Costmap2D {
        let mut map = Costmap2D::new(800, 800, 0.05, [-20.0, -20.0], FREE);
        for (cx, cy) in [(3.0, 0.1), (5.0, -0.4), (6.5, 0.5), (8.0, -0.1)] {
            for y in 0..800 {
                for x in 0..800 {
                    let (wx, wy) = map.map_to_world(x, y);
                    let d = (wx - cx).hypot(wy - cy);
                    if d < 0.2 {
                        map.set_cost(x, y, LETHAL);
                    } else if d < 0.5 {
                        map.set_cost(x, y, (200.0 * (0.5 - d) / 0.3) as u8);
                    }
                }
            }
        }
        map
    }

    /// The largest distance from a point of `a` to the nearest point of `b`, m.
    fn farthest(a: &[PlanPose], b: &[PlanPose]) -> f64 {
        a.iter()
            .map(|p| b.iter().map(|q| (p[0] - q[0]).hypot(p[1] - q[1])).fold(f64::INFINITY, f64::min))
            .fold(0.0, f64::max)
    }

    /// The same corridor: no obstacle between the two plans, which stay within 0.3 m.
    fn assert_same_corridor(map: &Costmap2D, a: &[PlanPose], b: &[PlanPose], robot: [f64; 2]) {
        assert!(!crate::plan_switch::plans_enclose_obstacle(map, a, b), "robot {robot:?}");
        let (ab, ba) = (farthest(a, b), farthest(b, a));
        assert!(ab < 0.3 && ba < 0.3, "robot {robot:?}: {ab} m, {ba} m apart");
    }

    #[test]
    fn windowed_plans_follow_the_full_plans_with_a_fraction_of_the_work() {
        let goal = [10.0, 0.0, 0.0];
        let mut full = NavFn::new();
        let mut windowed = WindowedNavFn::new(20, 0.0);
        let (mut map_a, mut map_b) = (cluttered(), cluttered());
        for robot in [[0.0, 0.0], [1.0, 0.05], [2.5, -0.2], [5.8, 0.1]] {
            let a = full.make_plan(&mut map_a, None, robot, goal).unwrap();
            let b = windowed.make_plan(&mut map_b, None, robot, goal).unwrap();
            assert_same_corridor(&map_a, &a, &b, robot);
            let (rx, ry) = map_b.world_to_map(robot[0], robot[1]).unwrap();
            assert_eq!(map_b.cost(rx, ry), FREE, "the live costmap's robot cell is cleared");
        }
        let (a, b) = (full.stats.cell_updates, windowed.stats().cell_updates);
        assert!(b * 3 < a, "windowed {b} vs full {a} cell updates");
    }

    #[test]
    fn focused_plans_take_the_same_corridors_with_fewer_updates() {
        let goal = [10.0, 0.0, 0.0];
        let mut plain = WindowedNavFn::new(20, 0.0);
        let mut focused = WindowedNavFn::new(20, FAST_TIER_NAVFN_FOCUS);
        let (mut map_a, mut map_b) = (cluttered(), cluttered());
        for robot in [[0.0, 0.0], [1.0, 0.05], [2.5, -0.2], [5.8, 0.1]] {
            let a = plain.make_plan(&mut map_a, None, robot, goal).unwrap();
            let b = focused.make_plan(&mut map_b, None, robot, goal).unwrap();
            assert_same_corridor(&map_a, &a, &b, robot);
        }
        let (a, b) = (plain.stats().cell_updates, focused.stats().cell_updates);
        assert!(b * 10 < a * 9, "focused {b} vs plain {a} cell updates"); // 79 616 vs 97 319
    }

    #[test]
    fn an_obstacle_seen_outside_the_window_grows_it_and_is_avoided() {
        let mut map = Costmap2D::new(800, 800, 0.05, [-20.0, -20.0], FREE);
        let mut nf = WindowedNavFn::new(20, 0.0);
        let goal = [10.0, 0.0, 0.0];
        let first = nf.make_plan(&mut map, None, [0.0, 0.0], goal).unwrap();
        assert!(first.iter().all(|p| p[1].abs() < 0.1), "straight on an empty map");
        // A wall across the way, wider than the window: the plan must go around its end.
        let mut changed = [800, 800, 0, 0];
        for y in 0..800 {
            let (_, wy) = map.map_to_world(0, y);
            if (-4.0..3.0).contains(&wy) {
                let x = map.world_to_map(5.0, wy).unwrap().0;
                map.set_cost(x, y, LETHAL);
                changed = [changed[0].min(x), changed[1].min(y), changed[2].max(x + 1), changed[3].max(y + 1)];
            }
        }
        let around = nf.make_plan(&mut map, Some(changed), [0.0, 0.0], goal).unwrap();
        assert!(around.iter().any(|p| p[1] > 3.0 || p[1] < -4.0), "the plan passes the wall's end");
        for p in &around {
            let (x, y) = map.world_to_map(p[0] + 0.025, p[1] + 0.025).unwrap();
            assert_ne!(map.cost(x, y), LETHAL, "through the wall at {p:?}");
        }
    }
}
