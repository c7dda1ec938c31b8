//! BARN's five difficulty metrics (Perille et al. 2020), computed as the dataset's
//! `difficulty_quant.py` does: on the C-space grid (obstacles dilated by 2 cells), per path cell,
//! averaged over the path *including* its repeated first cell. Units are cells.

use crate::generator::{JACKAL_RADIUS_CELLS, distance_to_nearest_obstacle};
use crate::grid::{Cell, Grid};
use serde::Serialize;

/// The five metrics of one world, unnormalised (the dataset's raw metric files).
#[derive(Clone, Copy, Debug, PartialEq, Serialize)]
pub struct DifficultyMetrics {
    /// Mean Euclidean distance from a path cell to the nearest C-space obstacle, cells.
    pub distance_to_closest_obstacle: f64,
    /// Mean over path cells of the free run length along the 8 grid directions, cells.
    pub average_visibility: f64,
    /// Mean number of open/wall alternations around 16 rays of radius 3.
    pub dispersion: f64,
    /// Mean over path cells of the narrowest two-way free width over 4 axes, cells.
    pub characteristic_dimension: f64,
    /// Path length divided by the start–goal distance.
    pub tortuosity: f64,
}

impl DifficultyMetrics {
    /// Metrics of the obstacle grid `grid` along `path` (BARN path-file convention).
    pub fn of_world(grid: &Grid, path: &[Cell]) -> DifficultyMetrics {
        Self::of_cspace(&grid.dilate_square(JACKAL_RADIUS_CELLS), path)
    }

    /// Metrics on an already dilated C-space grid.
    pub fn of_cspace(cspace: &Grid, path: &[Cell]) -> DifficultyMetrics {
        assert!(!path.is_empty(), "metrics need a path");
        let dist = distance_to_nearest_obstacle(cspace);
        let n = path.len() as f64;
        let mean = |f: &dyn Fn(Cell) -> f64| path.iter().map(|&c| f(c)).sum::<f64>() / n;
        DifficultyMetrics {
            distance_to_closest_obstacle: mean(&|(r, c)| dist[r * cspace.cols() + c]),
            average_visibility: mean(&|c| visibility(cspace, c)),
            dispersion: mean(&|c| dispersion(cspace, c, DISPERSION_RADIUS)),
            characteristic_dimension: mean(&|c| characteristic_dimension(cspace, c)),
            tortuosity: tortuosity(path),
        }
    }
}

/// Ray radius for dispersion used by the dataset.
pub const DISPERSION_RADIUS: usize = 3;

fn step_len(dr: isize, dc: isize) -> f64 {
    if dr != 0 && dc != 0 { std::f64::consts::SQRT_2 } else { 1.0 }
}

/// Mean free run length along the 8 directions, starting *at* the cell (which counts), stopping at
/// a wall or the map edge; every direction counts, so the sum is divided by 8.
pub fn visibility(g: &Grid, (r, c): Cell) -> f64 {
    let mut total = 0.0;
    for (dr, dc) in crate::grid::NEIGHBOURS_8 {
        let (mut rr, mut cc) = (r as isize, c as isize);
        while !g.get_or(rr, cc, true) {
            total += step_len(dr, dc);
            rr += dr;
            cc += dc;
        }
    }
    total / 8.0
}

/// Number of circular open/wall changes over 16 rays; −1 on a wall. **[quirk]** The dataset's code
/// counts a ray step as 2 only when a component equals +2, so rays (1,2), (2,1), (2,−1), (−1,2)
/// take 2 steps and all others 3; this is kept.
pub fn dispersion(g: &Grid, (r, c): Cell, radius: usize) -> f64 {
    const RAYS: [(isize, isize); 16] = [
        (0, 1),
        (1, 2),
        (1, 1),
        (2, 1),
        (1, 0),
        (2, -1),
        (1, -1),
        (1, -2),
        (0, -1),
        (-2, -1),
        (-1, -1),
        (-1, -2),
        (-1, 0),
        (-2, 1),
        (-1, 1),
        (-1, 2),
    ];
    if g.get(r, c) {
        return -1.0;
    }
    let mut hits = [false; 16];
    for (k, &(dr, dc)) in RAYS.iter().enumerate() {
        let (mut rr, mut cc) = (r as isize, c as isize);
        let mut count = 0;
        while count < radius && !hits[k] {
            rr += dr;
            cc += dc;
            if rr < 0 || cc < 0 || rr >= g.rows() as isize || cc >= g.cols() as isize {
                break;
            }
            if g.get(rr as usize, cc as usize) {
                hits[k] = true;
            }
            count += if dr == 2 || dc == 2 { 2 } else { 1 };
        }
    }
    let changes = (0..15).filter(|&i| hits[i] != hits[i + 1]).count() + usize::from(hits[0] != hits[15]);
    changes as f64
}

/// Narrowest two-way free length over the axes (0,1), (1,1), (1,0), (1,−1), the cell itself not
/// counted; −1 on a wall.
pub fn characteristic_dimension(g: &Grid, (r, c): Cell) -> f64 {
    if g.get(r, c) {
        return -1.0;
    }
    let mut best = (g.rows() + g.cols()) as f64;
    for (dr, dc) in [(0isize, 1isize), (1, 1), (1, 0), (1, -1)] {
        let mut width = 0.0;
        for sign in [1, -1] {
            let (mut rr, mut cc) = (r as isize, c as isize);
            loop {
                rr += sign * dr;
                cc += sign * dc;
                if g.get_or(rr, cc, true) {
                    break;
                }
                width += step_len(dr, dc);
            }
        }
        best = best.min(width);
    }
    best
}

/// Path length over chord, in cells.
pub fn tortuosity(path: &[Cell]) -> f64 {
    let d = |a: Cell, b: Cell| ((a.0 as f64 - b.0 as f64).powi(2) + (a.1 as f64 - b.1 as f64).powi(2)).sqrt();
    let arc: f64 = path.windows(2).map(|w| d(w[0], w[1])).sum();
    let chord = d(path[0], *path.last().unwrap());
    if chord > 0.0 { arc / chord } else { 1.0 }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::f64::consts::SQRT_2;

    fn corridor() -> Grid {
        // A 3-wide horizontal corridor between full walls, 7 columns.
        Grid::from_text(
            "#######\n\
             .......\n\
             .......\n\
             .......\n\
             #######",
        )
        .unwrap()
    }

    #[test]
    fn visibility_counts_the_cell_and_runs_to_walls_or_edges() {
        let g = corridor();
        // Centre (2,3): up 2, down 2, left 4, right 4, diagonals 2·√2 each ×4 → (12 + 8√2)/8.
        let v = visibility(&g, (2, 3));
        assert!((v - (12.0 + 8.0 * SQRT_2) / 8.0).abs() < 1e-12, "{v}");
    }

    #[test]
    fn characteristic_dimension_is_the_narrowest_axis() {
        let g = corridor();
        // Vertical axis at (2,3): one free cell above and one below → 2.
        assert_eq!(characteristic_dimension(&g, (2, 3)), 2.0);
        assert_eq!(characteristic_dimension(&g, (0, 0)), -1.0);
    }

    #[test]
    fn dispersion_counts_transitions_with_the_dataset_step_rule() {
        let g = corridor();
        // At (2,3), radius 3, in ray order: (0,1) free; (1,2) leaves the grid at column 7 → free;
        // (1,1) (2,1) (1,0) (2,-1) (1,-1) reach row 4 → wall; (1,-2) leaves at column −1 → free;
        // (0,-1) free; (-2,-1) (-1,-1) wall; (-1,-2) leaves → free; (-1,0) (-2,1) (-1,1) wall;
        // (-1,2) leaves → free. F F T T T T T F F T T F T T T F has 6 circular changes.
        assert_eq!(dispersion(&g, (2, 3), 3), 6.0);
        // Open field: nothing within radius → 0 changes.
        let open = Grid::new(9, 9);
        assert_eq!(dispersion(&open, (4, 4), 3), 0.0);
    }

    #[test]
    fn tortuosity_of_straight_and_bent_paths() {
        assert_eq!(tortuosity(&[(0, 0), (0, 0), (0, 1), (0, 2)]), 1.0);
        let t = tortuosity(&[(0, 0), (1, 1), (2, 0)]);
        assert!((t - SQRT_2).abs() < 1e-12);
    }

    #[test]
    fn metrics_of_barn_worlds_keep_their_invariants() {
        for i in [0, 150, 299] {
            let (grid, path) = crate::barn::load(i).unwrap();
            let cspace = grid.dilate_square(JACKAL_RADIUS_CELLS);
            let m = DifficultyMetrics::of_world(&grid, &path);
            // Every path cell is free C-space with a wall somewhere: at least a cell away.
            assert!(m.distance_to_closest_obstacle >= 1.0, "world {i}: {m:?}");
            assert!(m.characteristic_dimension >= 0.0, "world {i}: {m:?}");
            assert!(m.tortuosity >= 1.0 && m.tortuosity < 2.0, "world {i}: {m:?}");
            // Going round a closed circle of 16 rays, open ↔ wall changes come in pairs, so each
            // path cell's count is even; and every world has walls near some of its path.
            let per_cell: Vec<f64> = path.iter().map(|&c| dispersion(&cspace, c, DISPERSION_RADIUS)).collect();
            for (c, d) in path.iter().zip(&per_cell) {
                assert!(*d >= 0.0 && d % 2.0 == 0.0 && *d <= 16.0, "world {i} cell {c:?}: dispersion {d}");
            }
            assert!(per_cell.iter().any(|&d| d > 0.0), "world {i}: no wall near any path cell");
            let mean = per_cell.iter().sum::<f64>() / per_cell.len() as f64;
            assert!((m.dispersion - mean).abs() < 1e-12, "world {i}: the mean over the path, repeated cell included");
        }
    }
}
