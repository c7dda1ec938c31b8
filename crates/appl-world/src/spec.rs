//! World specs: the strings a user types to name worlds.
//!
//! | spec | worlds |
//! |---|---|
//! | `barn:N` | BARN world N (0–299) |
//! | `barn:A..B` / `barn:A..=B` | BARN worlds A to B (end excluded / included) |
//! | `barn:train`, `barn:test`, `barn:all` | the 250 training, the 50 test, or all 300 worlds |
//! | `ca:SEED`, `ca:A..B`, `ca:A..=B` | worlds from BARN's generator with those seeds |
//! | `FILE.npy` | a 30×30 uint8 grid; the path is planned with BARN's A* |
//! | `FILE.json` | `{"grid": ["#..", …], "path": [[r, c], …]}` (path optional) |
//!
//! Several specs may be joined with commas: `barn:0,barn:5,ca:1..4`.

use crate::barn::{self, WORLD_COUNT};
use crate::generator::{self, JACKAL_RADIUS_CELLS};
use crate::grid::{Cell, Grid};
use crate::world::World;
use std::path::Path;

/// One parsed spec item (cheap; worlds are built by [`WorldSpec::load`]).
#[derive(Clone, Debug, PartialEq, Eq)]
pub enum WorldSource {
    Barn(usize),
    Generated(u64),
    File(String),
}

/// A list of worlds named on the command line.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct WorldSpec {
    pub sources: Vec<WorldSource>,
}

/// Why a spec or a world file is unusable.
#[derive(Debug, thiserror::Error)]
pub enum SpecError {
    #[error("empty world spec")]
    Empty,
    #[error(
        "unknown world spec `{0}` (expected barn:N, barn:train, barn:test, barn:all, ca:SEED, ca:A..B or a .npy/.json file)"
    )]
    Unknown(String),
    #[error("world spec `{spec}`: BARN world {index} does not exist (valid: 0..=299)")]
    OutOfRange { spec: String, index: u64 },
    #[error("world spec `{spec}`: `{part}` is not a non-negative integer")]
    BadNumber { spec: String, part: String },
    #[error("world spec `{0}`: empty range")]
    EmptyRange(String),
    #[error("world spec `{spec}`: range of {count} worlds is larger than the limit of 1000000")]
    TooMany { spec: String, count: u64 },
    #[error("world file {file}: {message}")]
    File { file: String, message: String },
}

fn parse_u64(spec: &str, s: &str) -> Result<u64, SpecError> {
    s.trim().parse::<u64>().map_err(|_| SpecError::BadNumber { spec: spec.into(), part: s.into() })
}

/// Parses `N`, `A..B` or `A..=B` into an inclusive range.
fn parse_range(spec: &str, s: &str) -> Result<(u64, u64), SpecError> {
    let (lo, hi) = if let Some((a, b)) = s.split_once("..=") {
        (parse_u64(spec, a)?, parse_u64(spec, b)?)
    } else if let Some((a, b)) = s.split_once("..") {
        let (a, b) = (parse_u64(spec, a)?, parse_u64(spec, b)?);
        if b == 0 {
            return Err(SpecError::EmptyRange(spec.into()));
        }
        (a, b - 1)
    } else {
        let n = parse_u64(spec, s)?;
        (n, n)
    };
    if lo > hi {
        return Err(SpecError::EmptyRange(spec.into()));
    }
    if hi - lo >= 1_000_000 {
        return Err(SpecError::TooMany { spec: spec.into(), count: hi - lo + 1 });
    }
    Ok((lo, hi))
}

impl std::str::FromStr for WorldSpec {
    type Err = SpecError;

    fn from_str(text: &str) -> Result<Self, SpecError> {
        let mut sources = Vec::new();
        for item in text.split(',').map(str::trim) {
            if item.is_empty() {
                return Err(SpecError::Empty);
            }
            if let Some(rest) = item.strip_prefix("barn:") {
                match rest {
                    "train" => sources.extend(barn::train_worlds().into_iter().map(WorldSource::Barn)),
                    "test" => sources.extend(barn::TEST_WORLDS.iter().map(|&i| WorldSource::Barn(i))),
                    "all" => sources.extend((0..WORLD_COUNT).map(WorldSource::Barn)),
                    _ => {
                        let (lo, hi) = parse_range(item, rest)?;
                        if hi >= WORLD_COUNT as u64 {
                            return Err(SpecError::OutOfRange { spec: item.into(), index: hi });
                        }
                        sources.extend((lo..=hi).map(|i| WorldSource::Barn(i as usize)));
                    }
                }
            } else if let Some(rest) = item.strip_prefix("ca:") {
                let (lo, hi) = parse_range(item, rest)?;
                sources.extend((lo..=hi).map(WorldSource::Generated));
            } else if item.ends_with(".npy") || item.ends_with(".json") {
                sources.push(WorldSource::File(item.to_string()));
            } else {
                return Err(SpecError::Unknown(item.to_string()));
            }
        }
        if sources.is_empty() {
            return Err(SpecError::Empty);
        }
        Ok(WorldSpec { sources })
    }
}

impl WorldSource {
    /// Builds the world (reads the file for file sources).
    pub fn load(&self) -> Result<World, SpecError> {
        match self {
            WorldSource::Barn(i) => {
                World::barn(*i).map_err(|e| SpecError::File { file: format!("barn:{i}"), message: e.to_string() })
            }
            WorldSource::Generated(seed) => {
                let g = generator::generate(*seed);
                Ok(World::new(format!("ca:{seed}"), g.grid, g.path).expect("generator makes 30×30 worlds"))
            }
            WorldSource::File(path) => load_file(Path::new(path)),
        }
    }
}

impl WorldSpec {
    /// Builds every world of the spec, in order.
    pub fn load(&self) -> Result<Vec<World>, SpecError> {
        self.sources.iter().map(WorldSource::load).collect()
    }
}

fn file_error(path: &Path, message: impl Into<String>) -> SpecError {
    SpecError::File { file: path.display().to_string(), message: message.into() }
}

/// The JSON world file format.
#[derive(serde::Deserialize, serde::Serialize)]
#[serde(deny_unknown_fields)]
pub struct WorldFile {
    /// Rows of `#` (obstacle) and `.` (free), row 0 first.
    pub grid: Vec<String>,
    /// Optional BARN-style path `[[row, col], …]`; planned with BARN's A* when absent.
    #[serde(default)]
    pub path: Option<Vec<[usize; 2]>>,
}

/// Loads a `.npy` grid or a `.json` world file.
pub fn load_file(path: &Path) -> Result<World, SpecError> {
    let bytes = std::fs::read(path).map_err(|e| file_error(path, e.to_string()))?;
    let (grid, cells) = if path.extension().is_some_and(|e| e == "json") {
        let file: WorldFile =
            serde_json::from_slice(&bytes).map_err(|e| file_error(path, format!("invalid JSON: {e}")))?;
        let grid = Grid::from_text(&file.grid.join("\n"))
            .ok_or_else(|| file_error(path, "field `grid`: rows must be equally long strings of '#' and '.'"))?;
        (grid, file.path.map(|p| p.into_iter().map(|[r, c]| (r, c)).collect::<Vec<Cell>>()))
    } else {
        (crate::npy::read_grid(&bytes).map_err(|e| file_error(path, e.to_string()))?, None)
    };
    if grid.rows() != 30 || grid.cols() != 30 {
        return Err(file_error(path, format!("grid is {}×{}, expected 30×30", grid.rows(), grid.cols())));
    }
    let cells = match cells {
        Some(cells) => {
            if let Some(&(r, c)) = cells.iter().find(|&&(r, c)| r >= 30 || c >= 30) {
                return Err(file_error(path, format!("field `path`: cell [{r}, {c}] is outside the 30×30 grid")));
            }
            if cells.is_empty() {
                return Err(file_error(path, "field `path` is empty"));
            }
            cells
        }
        None => plan_barn_path(&grid)
            .ok_or_else(|| file_error(path, "no C-space path from column 0 to column 29 (BARN's A* found none)"))?,
    };
    let name = path.display().to_string();
    World::new(name, grid, cells).map_err(|e| file_error(path, e.to_string()))
}

/// Plans a BARN-style path for a grid without one: the middle open row of the biggest left region
/// to the middle open row of the biggest right region, through C-space, start cell repeated.
pub fn plan_barn_path(grid: &Grid) -> Option<Vec<Cell>> {
    let cspace = grid.dilate_square(JACKAL_RADIUS_CELLS);
    let last = grid.cols() - 1;
    let left = generator::biggest_region_touching_column(&cspace, 0)?;
    let right = generator::biggest_region_touching_column(&cspace, last)?;
    let lrows: Vec<usize> = (0..grid.rows()).filter(|&r| left.contains(r, 0)).collect();
    let rrows: Vec<usize> = (0..grid.rows()).filter(|&r| right.contains(r, last)).collect();
    let start = (lrows[lrows.len() / 2], 0);
    let goal = (rrows[rrows.len() / 2], last);
    let mut path = generator::astar(&cspace, start, goal)?;
    path.insert(0, start);
    Some(path)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn parse(s: &str) -> Result<WorldSpec, SpecError> {
        s.parse()
    }

    #[test]
    fn specs_expand_to_the_right_worlds() {
        assert_eq!(parse("barn:17").unwrap().sources, vec![WorldSource::Barn(17)]);
        assert_eq!(parse("barn:test").unwrap().sources.len(), 50);
        assert_eq!(parse("barn:train").unwrap().sources.len(), 250);
        assert_eq!(parse("barn:3..6").unwrap().sources.len(), 3);
        assert_eq!(parse("barn:3..=6").unwrap().sources.len(), 4);
        assert_eq!(
            parse("ca:5..7, barn:0").unwrap().sources,
            vec![WorldSource::Generated(5), WorldSource::Generated(6), WorldSource::Barn(0)]
        );
    }

    #[test]
    fn bad_specs_are_clear_errors() {
        assert!(matches!(parse("barn:300"), Err(SpecError::OutOfRange { index: 300, .. })));
        assert!(matches!(parse("barn:-1"), Err(SpecError::BadNumber { .. })));
        assert!(matches!(parse("barn:x"), Err(SpecError::BadNumber { .. })));
        assert!(matches!(parse("mars:1"), Err(SpecError::Unknown(_))));
        assert!(matches!(parse("ca:5..5"), Err(SpecError::EmptyRange(_))));
        assert!(matches!(parse(""), Err(SpecError::Empty)));
        assert!(parse("barn:299").is_ok());
    }

    #[test]
    fn file_worlds_load_and_bad_files_name_the_problem() {
        let dir = std::env::temp_dir().join(format!("appl-spec-test-{}", std::process::id()));
        std::fs::create_dir_all(&dir).unwrap();
        // A BARN grid written as .npy loads and gets a path from BARN's A*.
        let (grid, _) = crate::barn::load(3).unwrap();
        let npy = dir.join("w.npy");
        std::fs::write(&npy, crate::npy::write_grid(&grid)).unwrap();
        let w = load_file(&npy).unwrap();
        assert_eq!(w.grid, grid);
        assert_eq!(w.path[0].1, 0);
        // A truncated file is an error naming the file.
        let bad = dir.join("bad.npy");
        std::fs::write(&bad, &crate::npy::write_grid(&grid)[..50]).unwrap();
        let e = load_file(&bad).unwrap_err().to_string();
        assert!(e.contains("bad.npy"), "{e}");
        // JSON with a wrong row.
        let json = dir.join("w.json");
        std::fs::write(&json, r#"{"grid": ["..", "."]}"#).unwrap();
        let e = load_file(&json).unwrap_err().to_string();
        assert!(e.contains("w.json") && e.contains("grid"), "{e}");
        let missing = load_file(&dir.join("nope.npy")).unwrap_err().to_string();
        assert!(missing.contains("nope.npy"));
        std::fs::remove_dir_all(&dir).ok();
    }
}
