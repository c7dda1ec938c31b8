//! A world as metric geometry: the cylinders of the obstacle field and of the containment corridor,
//! the BARN path, and the run protocol.

use crate::barn::{self, CELL_SIZE, CYLINDER_RADIUS, Protocol};
use crate::geometry::Circle;
use crate::grid::{Cell, Grid};
use crate::index::CircleIndex;
use serde::Serialize;

/// Grid side every BARN-style world has.
pub const GRID_SIDE: usize = 30;

/// One navigation world.
#[derive(Clone, Debug)]
pub struct World {
    /// Spec-style name, e.g. `barn:17` or `ca:42`.
    pub name: String,
    /// The 30 × 30 obstacle grid (`[row, col]`).
    pub grid: Grid,
    /// BARN's A* path over grid cells, start cell repeated as in the dataset files.
    pub path: Vec<Cell>,
    /// Every cylinder of the world: the field's boundary obstacle cells, then the 96 of the corridor.
    pub obstacles: Vec<Circle>,
    /// Start, goal, success radius and time limit.
    pub protocol: Protocol,
}

/// Why a grid cannot be a world.
#[derive(Debug, thiserror::Error, PartialEq, Eq)]
pub enum WorldError {
    #[error("grid is {rows}×{cols}, a world needs {GRID_SIDE}×{GRID_SIDE}")]
    GridShape { rows: usize, cols: usize },
    #[error("path is empty")]
    EmptyPath,
}

impl World {
    /// Builds the geometry exactly as the BARN world files do: one cylinder (radius 0.075 m, at the
    /// cell centre) per obstacle cell that has a free 8-neighbour or touches the grid border, plus
    /// the containment corridor.
    pub fn new(name: impl Into<String>, grid: Grid, path: Vec<Cell>) -> Result<World, WorldError> {
        if grid.rows() != GRID_SIDE || grid.cols() != GRID_SIDE {
            return Err(WorldError::GridShape { rows: grid.rows(), cols: grid.cols() });
        }
        if path.is_empty() {
            return Err(WorldError::EmptyPath);
        }
        let mut obstacles = Vec::new();
        for r in 0..grid.rows() {
            for c in 0..grid.cols() {
                if grid.is_boundary_obstacle(r, c) {
                    let [x, y] = barn::cell_center((r, c));
                    obstacles.push(Circle { x, y, r: CYLINDER_RADIUS });
                }
            }
        }
        obstacles.extend(barn::containment_cylinders());
        Ok(World { name: name.into(), grid, path, obstacles, protocol: Protocol::default() })
    }

    /// The embedded BARN world `i`.
    pub fn barn(i: usize) -> Result<World, barn::BarnError> {
        let (grid, path) = barn::load(i)?;
        Ok(World::new(format!("barn:{i}"), grid, path).expect("embedded worlds are 30×30 with paths"))
    }

    /// A spatial index over all cylinders (cell = one BARN cell).
    pub fn index(&self) -> CircleIndex {
        CircleIndex::new(&self.obstacles, CELL_SIZE)
    }

    /// The path's cell centres in world coordinates (the cylinder convention), duplicates removed.
    pub fn path_points(&self) -> Vec<[f64; 2]> {
        let mut pts: Vec<[f64; 2]> = Vec::with_capacity(self.path.len());
        for &c in &self.path {
            let p = barn::cell_center(c);
            if pts.last() != Some(&p) {
                pts.push(p);
            }
        }
        pts
    }

    /// The reference path length BARN's `run.py` scores with, metres: start → path cells → goal,
    /// with cells converted as `x = 0.15·r − 4.575`, `y = 0.15·c + 5.075` (run.py's own offsets,
    /// 0.15 m and 0.10 m off the cylinder centres; kept so scores match the Challenge's).
    pub fn barn_path_length(&self) -> f64 {
        let mut pts = Vec::with_capacity(self.path.len() + 2);
        pts.push([self.protocol.start.x, self.protocol.start.y]);
        for &(r, c) in &self.path {
            pts.push([CELL_SIZE * r as f64 - 4.575, CELL_SIZE * c as f64 + 5.075]);
        }
        pts.push(self.protocol.goal);
        pts.windows(2).map(|w| (w[1][0] - w[0][0]).hypot(w[1][1] - w[0][1])).sum()
    }

    /// BARN's optimal time OT = reference path length / 2 m/s.
    pub fn optimal_time(&self) -> f64 {
        self.barn_path_length() / 2.0
    }

    /// A serialisable summary (for `--json` outputs).
    pub fn summary(&self) -> WorldSummary {
        WorldSummary {
            world: self.name.clone(),
            cylinders: self.obstacles.len(),
            occupied_fraction: self.grid.occupied_fraction(),
            path_cells: self.path.len(),
            barn_path_length_m: self.barn_path_length(),
        }
    }
}

/// A short description of a world.
#[derive(Clone, Debug, Serialize)]
pub struct WorldSummary {
    pub world: String,
    pub cylinders: usize,
    pub occupied_fraction: f64,
    pub path_cells: usize,
    pub barn_path_length_m: f64,
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn barn_world_cylinder_counts_match_the_world_files() {
        // data/barn/README.md: the world files hold 181–365 cylinders (mean 263), the 96 of the
        // containment corridor included.
        let counts: Vec<usize> = (0..barn::WORLD_COUNT).map(|i| World::barn(i).unwrap().obstacles.len()).collect();
        let min = *counts.iter().min().unwrap();
        let max = *counts.iter().max().unwrap();
        let mean = counts.iter().sum::<usize>() as f64 / counts.len() as f64;
        assert_eq!((min, max), (181, 365));
        assert!((mean - 263.0).abs() < 1.0, "mean {mean}");
    }

    #[test]
    fn field_cylinders_sit_on_cell_centres_inside_the_field() {
        let w = World::barn(0).unwrap();
        let field = &w.obstacles[..w.obstacles.len() - 96];
        for c in field {
            assert!(c.x > -4.5 && c.x < 0.0 && c.y > 5.1 && c.y < 9.6, "{c:?}");
            // Row r at x = −4.425 + 0.15·r, column c at y = 5.175 + 0.15·c (data/barn/README.md).
            let (r, col) = ((c.x + 4.425) / 0.15, (c.y - 5.175) / 0.15);
            assert!((r - r.round()).abs() < 1e-9 && (col - col.round()).abs() < 1e-9, "{c:?}");
            assert!(w.grid.get(r.round() as usize, col.round() as usize), "{c:?} on a free cell");
            assert_eq!(c.r, 0.075);
        }
    }

    #[test]
    fn reference_path_length_is_start_cells_goal() {
        // A straight path along row 15 (its first cell repeated, as in the dataset). run.py puts
        // row 15 at x = 0.15·15 − 4.575 = −2.325 and columns 0 and 29 at y = 5.075 and 9.425, so
        // the length is start (−2.25, 3) → (−2.325, 5.075), 29 cells of 0.15 m, then
        // (−2.325, 9.425) → goal (−2.25, 13).
        let path = std::iter::once((15, 0)).chain((0..30).map(|c| (15, c))).collect();
        let w = World::new("straight", Grid::new(30, 30), path).unwrap();
        let expected = 0.075f64.hypot(2.075) + 29.0 * 0.15 + 0.075f64.hypot(3.575);
        assert!((w.barn_path_length() - expected).abs() < 1e-9, "{} vs {expected}", w.barn_path_length());
        assert!((w.optimal_time() - expected / 2.0).abs() < 1e-9);
        // A real one: longer than the 10 m start–goal line, and BARN paths are < 14 m.
        let l = World::barn(0).unwrap().barn_path_length();
        assert!(l > 10.0 && l < 14.0, "{l}");
    }

    #[test]
    fn wrong_grid_shape_is_an_error() {
        assert_eq!(
            World::new("x", Grid::new(10, 30), vec![(1, 0)]).unwrap_err(),
            WorldError::GridShape { rows: 10, cols: 30 }
        );
    }
}
