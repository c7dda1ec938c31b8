//! Did the global planner switch paths? Two plans to the same goal pass an obstacle on
//! different sides exactly when the loop they form (one plan out, the other back) encloses part
//! of it. The paper blames most of APPLE's losses on navfn "switching between two global paths";
//! counting such switches per run lets the study test that (and anyone watch it happen).
//!
//! Only lethal cells count: navfn keeps its plans out of the inscribed band around them, so two
//! plans that merely wiggle apart never enclose one. A plan made before an obstacle was seen may
//! run through it; re-routing around the newly seen obstacle then counts as a switch too.

use crate::costmap::{Costmap2D, LETHAL};
use crate::navfn::PlanPose;

/// Whether the closed loop `a` (start → goal), then `b` backwards (goal → start), encloses the
/// centre of a lethal cell of `costmap` (even–odd rule, cells scanned row by row, so the cost is
/// the plans' length plus the enclosed area).
pub fn plans_enclose_obstacle(costmap: &Costmap2D, a: &[PlanPose], b: &[PlanPose]) -> bool {
    if a.len() < 2 || b.len() < 2 {
        return false;
    }
    let (o, r) = (costmap.origin(), costmap.resolution());
    // Fractional cell coordinates: cell (i, j) has its centre at (i + 0.5, j + 0.5).
    let ring: Vec<[f64; 2]> = a.iter().chain(b.iter().rev()).map(|p| [(p[0] - o[0]) / r, (p[1] - o[1]) / r]).collect();
    if ring.iter().any(|p| !p[0].is_finite() || !p[1].is_finite()) {
        return false;
    }
    // Where each edge crosses the rows' centre lines (half-open in y, so every row is crossed
    // an even number of times).
    let mut crossings: Vec<(i64, f64)> = Vec::new();
    for i in 0..ring.len() {
        let (p, q) = (ring[i], ring[(i + 1) % ring.len()]);
        let (lo, hi) = if p[1] <= q[1] { (p, q) } else { (q, p) };
        let (j0, j1) = ((lo[1] - 0.5).ceil() as i64, (hi[1] - 0.5).ceil() as i64);
        for j in j0..j1 {
            let y = j as f64 + 0.5;
            crossings.push((j, lo[0] + (y - lo[1]) * (hi[0] - lo[0]) / (hi[1] - lo[1])));
        }
    }
    crossings.sort_by(|a, b| a.0.cmp(&b.0).then(a.1.total_cmp(&b.1)));
    let (nx, ny) = (costmap.size_x() as i64, costmap.size_y() as i64);
    for row in crossings.chunk_by(|a, b| a.0 == b.0) {
        let j = row[0].0;
        if j < 0 || j >= ny {
            continue;
        }
        for span in row.chunks_exact(2) {
            // Cells whose centre lies in [x0, x1).
            let i0 = ((span[0].1 - 0.5).ceil() as i64).max(0);
            let i1 = ((span[1].1 - 0.5).ceil() as i64).min(nx);
            if (i0..i1).any(|i| costmap.cost(i as usize, j as usize) == LETHAL) {
                return true;
            }
        }
    }
    false
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::costmap::FREE;

    fn line(points: &[[f64; 2]]) -> Vec<PlanPose> {
        // Densified every 0.025 m, as navfn's plans are.
        let mut out = Vec::new();
        for w in points.windows(2) {
            let n = (((w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])) / 0.025).ceil() as usize;
            for k in 0..n {
                let t = k as f64 / n as f64;
                out.push([w[0][0] + t * (w[1][0] - w[0][0]), w[0][1] + t * (w[1][1] - w[0][1]), 0.0]);
            }
        }
        out.push([points.last().unwrap()[0], points.last().unwrap()[1], 0.0]);
        out
    }

    fn map_with_obstacle() -> Costmap2D {
        // 4 × 4 m; a lethal blob around (2, 2).
        let mut m = Costmap2D::new(80, 80, 0.05, [0.0, 0.0], FREE);
        for x in 38..42 {
            for y in 38..42 {
                m.set_cost(x, y, LETHAL);
            }
        }
        m
    }

    #[test]
    fn passing_an_obstacle_on_the_other_side_is_a_switch() {
        let m = map_with_obstacle();
        let left = line(&[[0.5, 2.0], [2.0, 3.0], [3.5, 2.0]]);
        let right = line(&[[0.52, 2.01], [2.0, 1.0], [3.5, 2.0]]);
        assert!(plans_enclose_obstacle(&m, &left, &right));
        assert!(plans_enclose_obstacle(&m, &right, &left), "symmetric");
    }

    #[test]
    fn plans_on_the_same_side_are_not_a_switch() {
        let m = map_with_obstacle();
        let a = line(&[[0.5, 2.0], [2.0, 3.0], [3.5, 2.0]]);
        let b = line(&[[0.52, 2.01], [2.0, 3.3], [3.5, 2.0]]);
        assert!(!plans_enclose_obstacle(&m, &a, &b));
        assert!(!plans_enclose_obstacle(&m, &a, &a), "a plan against itself");
        // A one-point plan forms no loop.
        assert!(!plans_enclose_obstacle(&m, &a[..1], &b));
        // Beside the map: the two sides of a loop 8 m to the right of the obstacle. Its rows are
        // the map's, its columns (170–230) all past the map's 80.
        let shift = |p: &[PlanPose]| p.iter().map(|q| [q[0] + 8.0, q[1], q[2]]).collect::<Vec<_>>();
        let (left, right) =
            (shift(&line(&[[0.5, 2.0], [2.0, 3.0], [3.5, 2.0]])), shift(&line(&[[0.5, 2.0], [2.0, 1.0], [3.5, 2.0]])));
        assert!(!plans_enclose_obstacle(&m, &left, &right));
    }

    #[test]
    fn a_loop_around_free_space_only_is_not_a_switch() {
        let m = Costmap2D::new(80, 80, 0.05, [0.0, 0.0], FREE);
        let left = line(&[[0.5, 2.0], [2.0, 3.0], [3.5, 2.0]]);
        let right = line(&[[0.5, 2.0], [2.0, 1.0], [3.5, 2.0]]);
        assert!(!plans_enclose_obstacle(&m, &left, &right));
    }
}
