//! New worlds from BARN's own recipe (Perille et al. 2020, `jackal-map-creation`):
//! cellular automaton → C-space → connectivity check → start/goal rows → A* path.
//!
//! The steps follow the generator's behaviour exactly, including its quirks (documented where
//! they occur), so that generated worlds are statistically the same kind of world as the 300 of
//! the dataset. The published seeds were never saved, so the dataset itself cannot be regenerated;
//! instead the A* is checked against all 300 published paths.

use crate::grid::{Cell, Grid};
use crate::seed::{label, stream};
use rand::Rng;

/// The 12 generator settings of the dataset, in its loop order (fill outer, smoothing inner).
pub const SETTINGS: [CaSettings; 12] = {
    let mut out = [CaSettings { fill: 0.0, smooth_iterations: 0 }; 12];
    let fills = [0.15, 0.20, 0.25, 0.30];
    let mut i = 0;
    while i < 12 {
        out[i] = CaSettings { fill: fills[i / 3], smooth_iterations: 2 + i % 3 };
        i += 1;
    }
    out
};

/// Side of BARN grids.
pub const SIDE: usize = 30;
/// The robot covers a 5 × 5 cell square: C-space dilates obstacles by 2 cells.
pub const JACKAL_RADIUS_CELLS: usize = 2;

/// One cellular-automaton setting.
#[derive(Clone, Copy, Debug, PartialEq, serde::Serialize)]
pub struct CaSettings {
    /// Probability that an inner cell starts filled.
    pub fill: f64,
    /// Number of synchronous smoothing passes.
    pub smooth_iterations: usize,
}

/// A generated world before it becomes geometry.
#[derive(Clone, Debug)]
pub struct Generated {
    pub grid: Grid,
    /// The A* path with the start cell repeated, as in BARN's path files.
    pub path: Vec<Cell>,
    pub settings: CaSettings,
    /// How many candidate maps were rejected (not connected) before this one.
    pub rejected: usize,
}

/// Generates world `seed`: setting `SETTINGS[seed % 12]`, then candidate maps from the streams
/// `(seed, "ca", attempt)` until one is connected in C-space. Deterministic in `seed`.
pub fn generate(seed: u64) -> Generated {
    let settings = SETTINGS[(seed % 12) as usize];
    for attempt in 0u64.. {
        let mut rng = stream(seed, &[label("ca"), attempt]);
        if let Some((grid, path)) = attempt_world(settings, &mut rng) {
            return Generated { grid, path, settings, rejected: attempt as usize };
        }
    }
    unreachable!("the attempt loop only ends by returning")
}

/// One attempt of the generator's `main`: `None` when the map is rejected.
pub fn attempt_world(settings: CaSettings, rng: &mut impl Rng) -> Option<(Grid, Vec<Cell>)> {
    let grid = cellular_automaton(settings, rng);
    let cspace = grid.dilate_square(JACKAL_RADIUS_CELLS);
    let left = biggest_region_touching_column(&cspace, 0)?;
    let right = biggest_region_touching_column(&cspace, SIDE - 1)?;
    if left != right {
        return None;
    }
    // Start and goal: a random open row of the region in the first and in the last column.
    let left_rows: Vec<usize> = (0..SIDE).filter(|&r| left.contains(r, 0)).collect();
    let right_rows: Vec<usize> = (0..SIDE).filter(|&r| right.contains(r, SIDE - 1)).collect();
    let start = (left_rows[rng.random_range(0..left_rows.len())], 0);
    let goal = (right_rows[rng.random_range(0..right_rows.len())], SIDE - 1);
    let mut path = astar(&cspace, start, goal)?;
    path.insert(0, start);
    Some((grid, path))
}

/// Random fill (rows 0 and 29 walls, other cells filled with probability `fill`, row-major), then
/// `smooth_iterations` synchronous passes: ≥ 5 filled neighbours → filled, ≤ 1 → free.
pub fn cellular_automaton(settings: CaSettings, rng: &mut impl Rng) -> Grid {
    let mut g = Grid::new(SIDE, SIDE);
    for r in 0..SIDE {
        for c in 0..SIDE {
            let filled = r == 0 || r == SIDE - 1 || rng.random::<f64>() < settings.fill;
            g.set(r, c, filled);
        }
    }
    for _ in 0..settings.smooth_iterations {
        let old = g.clone();
        for r in 0..SIDE {
            for c in 0..SIDE {
                let n = filled_neighbours(&old, r, c);
                if n >= 5 {
                    g.set(r, c, true);
                } else if n <= 1 {
                    g.set(r, c, false);
                }
            }
        }
    }
    g
}

/// Filled 8-neighbours; the generator counts neighbours above or below the grid as filled and
/// neighbours off the grid only to the side as empty.
fn filled_neighbours(g: &Grid, r: usize, c: usize) -> usize {
    crate::grid::NEIGHBOURS_8
        .iter()
        .filter(|&&(dr, dc)| {
            let (rr, cc) = (r as isize + dr, c as isize + dc);
            if rr < 0 || rr >= g.rows() as isize { true } else { g.get_or(rr, cc, false) }
        })
        .count()
}

/// A 4-connected free region of a grid.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct Region {
    cols: usize,
    mask: Vec<bool>,
    size: usize,
}

impl Region {
    pub fn contains(&self, r: usize, c: usize) -> bool {
        self.mask[r * self.cols + c]
    }
    pub fn size(&self) -> usize {
        self.size
    }
}

/// Flood fill (4-neighbourhood) of the free cells reachable from `(r, c)`.
pub fn region_from(g: &Grid, r: usize, c: usize) -> Region {
    let mut mask = vec![false; g.rows() * g.cols()];
    let mut size = 0;
    if !g.get(r, c) {
        let mut queue = std::collections::VecDeque::from([(r, c)]);
        mask[r * g.cols() + c] = true;
        size = 1;
        while let Some((r, c)) = queue.pop_front() {
            for (dr, dc) in [(-1isize, 0isize), (0, -1), (0, 1), (1, 0)] {
                let (rr, cc) = (r as isize + dr, c as isize + dc);
                if g.get_or(rr, cc, true) {
                    continue;
                }
                let k = rr as usize * g.cols() + cc as usize;
                if !mask[k] {
                    mask[k] = true;
                    size += 1;
                    queue.push_back((rr as usize, cc as usize));
                }
            }
        }
    }
    Region { cols: g.cols(), mask, size }
}

/// The largest region with a cell in column `col` (the first one wins ties); `None` when the whole
/// column is blocked.
pub fn biggest_region_touching_column(g: &Grid, col: usize) -> Option<Region> {
    let mut best: Option<Region> = None;
    for r in 0..g.rows() {
        let region = region_from(g, r, col);
        if region.size > best.as_ref().map_or(0, |b| b.size) {
            best = Some(region);
        }
    }
    best
}

/// Exact Euclidean distance (in cells) from every cell to the nearest blocked cell; 0 on blocked
/// cells and `(rows − 1) / 2` (integer division, the generator's fallback) when nothing is blocked.
pub fn distance_to_nearest_obstacle(g: &Grid) -> Vec<f64> {
    let blocked: Vec<(isize, isize)> = (0..g.rows())
        .flat_map(|r| (0..g.cols()).map(move |c| (r, c)))
        .filter(|&(r, c)| g.get(r, c))
        .map(|(r, c)| (r as isize, c as isize))
        .collect();
    let fallback = ((g.rows() - 1) / 2) as f64;
    let mut out = vec![fallback; g.rows() * g.cols()];
    for r in 0..g.rows() {
        for c in 0..g.cols() {
            let best = blocked
                .iter()
                .map(|&(br, bc)| (((br - r as isize).pow(2) + (bc - c as isize).pow(2)) as f64).sqrt())
                .fold(f64::INFINITY, f64::min);
            if best.is_finite() {
                out[r * g.cols() + c] = best;
            }
        }
    }
    out
}

/// Moves allowed after arriving with heading `d`: straight on or a 45° turn, in the generator's order.
fn moves_after(d: (isize, isize)) -> [(isize, isize); 3] {
    match d {
        (0, 1) => [(-1, 1), (0, 1), (1, 1)],
        (1, 1) => [(0, 1), (1, 1), (1, 0)],
        (1, 0) => [(1, 1), (1, 0), (1, -1)],
        (1, -1) => [(1, 0), (1, -1), (0, -1)],
        (0, -1) => [(1, -1), (0, -1), (-1, -1)],
        (-1, -1) => [(0, -1), (-1, -1), (-1, 0)],
        (-1, 0) => [(-1, -1), (-1, 0), (-1, 1)],
        (-1, 1) => [(-1, 0), (-1, 1), (0, 1)],
        _ => unreachable!("headings are unit moves"),
    }
}

const ALL_MOVES: [(isize, isize); 8] = [(0, 1), (1, 1), (1, 0), (1, -1), (0, -1), (-1, -1), (-1, 0), (-1, 1)];

/// BARN's A* on a C-space grid, from `start` to `goal` (both free), returning `[start, …, goal]`.
///
/// As in the generator: the first move may go in any of 8 directions, later ones only straight or
/// 45° off the current heading; a diagonal is refused only when both side cells are blocked; a step
/// costs 1 or √2, plus `5 / d` when the child's distance `d` to the nearest blocked cell is ≤ 2;
/// the open list is scanned in insertion order and ties go to the oldest node; nodes are matched by
/// cell only (not heading). **[quirk]** A node inserted for the first time gets `f = g + penalty`
/// without the heuristic; only a node re-parented to a cheaper route gets `f = g + h + penalty`.
/// This reproduces all 300 published BARN paths (tested).
pub fn astar(cspace: &Grid, start: Cell, goal: Cell) -> Option<Vec<Cell>> {
    const INFLATION_CELLS: f64 = 2.0; // round(0.3 m / 0.15 m)
    const PENALTY: f64 = 5.0;
    if cspace.get(start.0, start.1) || cspace.get(goal.0, goal.1) {
        return None;
    }
    let dist = distance_to_nearest_obstacle(cspace);
    let cols = cspace.cols();
    struct Node {
        cell: Cell,
        parent: Option<usize>,
        g: f64,
        f: f64,
    }
    let mut nodes: Vec<Node> = vec![Node { cell: start, parent: None, g: 0.0, f: 0.0 }];
    let mut open: Vec<usize> = vec![0];
    let mut closed = vec![false; cspace.rows() * cols];
    let h = |c: Cell| ((c.0 as f64 - goal.0 as f64).powi(2) + (c.1 as f64 - goal.1 as f64).powi(2)).sqrt();
    while !open.is_empty() {
        let mut pick = 0;
        for (k, &id) in open.iter().enumerate() {
            if nodes[id].f < nodes[open[pick]].f {
                pick = k;
            }
        }
        let cur = open.remove(pick);
        let cell = nodes[cur].cell;
        closed[cell.0 * cols + cell.1] = true;
        if cell == goal {
            let mut path = vec![];
            let mut at = Some(cur);
            while let Some(id) = at {
                path.push(nodes[id].cell);
                at = nodes[id].parent;
            }
            path.reverse();
            return Some(path);
        }
        let moves: Vec<(isize, isize)> = match nodes[cur].parent {
            Some(p) if cell != start => {
                let pc = nodes[p].cell;
                moves_after((cell.0 as isize - pc.0 as isize, cell.1 as isize - pc.1 as isize)).to_vec()
            }
            _ => ALL_MOVES.to_vec(),
        };
        for (dr, dc) in moves {
            let (r, c) = (cell.0 as isize + dr, cell.1 as isize + dc);
            if cspace.get_or(r, c, true) {
                continue;
            }
            if dr != 0
                && dc != 0
                && cspace.get((cell.0 as isize + dr) as usize, cell.1)
                && cspace.get(cell.0, (cell.1 as isize + dc) as usize)
            {
                continue;
            }
            let child = (r as usize, c as usize);
            if closed[child.0 * cols + child.1] {
                continue;
            }
            let step = if dr != 0 && dc != 0 { std::f64::consts::SQRT_2 } else { 1.0 };
            let g = nodes[cur].g + step;
            let d = dist[child.0 * cols + child.1];
            let penalty = if d <= INFLATION_CELLS { PENALTY / d } else { 0.0 };
            match open.iter().find(|&&id| nodes[id].cell == child) {
                Some(&id) => {
                    if g < nodes[id].g {
                        nodes[id].parent = Some(cur);
                        nodes[id].g = g;
                        nodes[id].f = g + h(child) + penalty;
                    }
                }
                None => {
                    nodes.push(Node { cell: child, parent: Some(cur), g, f: g + penalty });
                    open.push(nodes.len() - 1);
                }
            }
        }
    }
    None
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::barn;

    #[test]
    fn settings_are_the_datasets_twelve() {
        // Fill 0.15, 0.20, 0.25, 0.30 in the outer loop, 2, 3, 4 smoothing passes in the inner.
        let expected: Vec<(f64, usize)> = vec![
            (0.15, 2),
            (0.15, 3),
            (0.15, 4),
            (0.20, 2),
            (0.20, 3),
            (0.20, 4),
            (0.25, 2),
            (0.25, 3),
            (0.25, 4),
            (0.30, 2),
            (0.30, 3),
            (0.30, 4),
        ];
        let ours: Vec<(f64, usize)> = SETTINGS.iter().map(|s| (s.fill, s.smooth_iterations)).collect();
        assert_eq!(ours, expected);
    }

    #[test]
    fn astar_reproduces_every_published_barn_path() {
        let mut mismatches = vec![];
        for i in 0..barn::WORLD_COUNT {
            let (grid, path) = barn::load(i).unwrap();
            let cspace = grid.dilate_square(JACKAL_RADIUS_CELLS);
            let ours = astar(&cspace, path[1], *path.last().unwrap()).expect("path exists");
            if ours[..] != path[1..] {
                mismatches.push(i);
            }
        }
        assert!(mismatches.is_empty(), "A* differs from the dataset on worlds {mismatches:?}");
    }

    #[test]
    fn generated_worlds_are_connected_deterministic_and_barn_like() {
        for seed in 0..36 {
            let a = generate(seed);
            let b = generate(seed);
            assert_eq!(a.grid, b.grid, "seed {seed} not deterministic");
            assert_eq!(a.path, b.path);
            let cspace = a.grid.dilate_square(JACKAL_RADIUS_CELLS);
            // The path is a chain of 8-neighbour moves through free C-space from column 0 to 29.
            assert_eq!(a.path[0], a.path[1]);
            assert_eq!(a.path[0].1, 0);
            assert_eq!(a.path.last().unwrap().1, SIDE - 1);
            for w in a.path[1..].windows(2) {
                let (dr, dc) = (w[1].0 as isize - w[0].0 as isize, w[1].1 as isize - w[0].1 as isize);
                assert!(dr.abs() <= 1 && dc.abs() <= 1 && (dr, dc) != (0, 0));
                assert!(!cspace.get(w[1].0, w[1].1));
            }
            // Left and right columns are in one 4-connected C-space region.
            let region = region_from(&cspace, a.path[0].0, 0);
            assert!(region.contains(a.path.last().unwrap().0, SIDE - 1));
            assert!((0..SIDE).all(|c| a.grid.get(0, c) && a.grid.get(SIDE - 1, c)));
        }
        assert_ne!(generate(1).grid, generate(13).grid);
    }

    #[test]
    fn generated_fill_fractions_span_the_datasets_range() {
        let fills: Vec<f64> = (0..48).map(|s| generate(s).grid.occupied_fraction()).collect();
        let min = fills.iter().cloned().fold(1.0, f64::min);
        let max = fills.iter().cloned().fold(0.0, f64::max);
        // BARN: 0.094–0.301 over 300 worlds.
        assert!(min > 0.066 && min < 0.16, "min {min}");
        assert!(max > 0.22 && max < 0.40, "max {max}");
    }

    #[test]
    fn region_and_distance_on_a_hand_made_grid() {
        let g = Grid::from_text(
            "#####\n\
             ..#..\n\
             ..#..\n\
             #####",
        )
        .unwrap();
        let left = biggest_region_touching_column(&g, 0).unwrap();
        let right = biggest_region_touching_column(&g, 4).unwrap();
        assert_eq!((left.size(), right.size()), (4, 4));
        assert_ne!(left, right);
        let d = distance_to_nearest_obstacle(&g);
        assert_eq!(d[5], 1.0); // (1,0): wall above
        assert_eq!(d[2], 0.0);
    }
}
