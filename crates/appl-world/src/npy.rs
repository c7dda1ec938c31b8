//! Reading BARN's `.npy` files with validation of dtype and shape.

use crate::grid::{Cell, Grid};
use npyz::{DType, NpyFile, Order, WriterBuilder};

/// What is wrong with an `.npy` file. The caller adds the file name.
#[derive(Debug, thiserror::Error, PartialEq)]
pub enum NpyError {
    #[error("not a readable .npy file: {0}")]
    Format(String),
    #[error("dtype is {found}, expected {expected}")]
    DType { found: String, expected: &'static str },
    #[error("shape is {found:?}, expected {expected}")]
    Shape { found: Vec<u64>, expected: &'static str },
    #[error("Fortran-ordered arrays are not supported")]
    FortranOrder,
    #[error("value {value} at index {index} is not {expected}")]
    Value { index: usize, value: i64, expected: &'static str },
}

/// The deepest bracket nesting a `.npy` header may have. numpy writes a flat dict
/// (`{'descr': '|u1', 'fortran_order': False, 'shape': (10, 10), }`: two deep; a nested
/// structured dtype, five). npyz's header parser takes time exponential in the nesting, about
/// doubling with each level: a 171-byte file 49 brackets deep ran for over 100 s (found by
/// fuzzing, fuzz/regressions/world_npy), so a deeper header is refused before npyz reads it.
const MAX_HEADER_DEPTH: usize = 8;

/// Checks the header's nesting (only the nesting: everything else is npyz's to judge).
fn check_header(bytes: &[u8]) -> Result<(), NpyError> {
    let Some(rest) = bytes.strip_prefix(b"\x93NUMPY") else { return Ok(()) };
    let (len, header) = match rest {
        [1, _, a, b, header @ ..] => (u16::from_le_bytes([*a, *b]) as usize, header),
        [_, _, a, b, c, d, header @ ..] => (u32::from_le_bytes([*a, *b, *c, *d]) as usize, header),
        _ => return Ok(()),
    };
    let (mut depth, mut deepest) = (0usize, 0usize);
    for &c in &header[..len.min(header.len())] {
        match c {
            b'{' | b'[' | b'(' => {
                depth += 1;
                deepest = deepest.max(depth);
            }
            b'}' | b']' | b')' => depth = depth.saturating_sub(1),
            _ => {}
        }
    }
    if deepest > MAX_HEADER_DEPTH {
        return Err(NpyError::Format(format!(
            "its header nests brackets {deepest} deep, at most {MAX_HEADER_DEPTH} are read"
        )));
    }
    Ok(())
}

fn open(bytes: &[u8]) -> Result<NpyFile<&[u8]>, NpyError> {
    check_header(bytes)?;
    let file = NpyFile::new(bytes).map_err(|e| NpyError::Format(e.to_string()))?;
    if file.order() == Order::Fortran && file.shape().len() > 1 {
        return Err(NpyError::FortranOrder);
    }
    Ok(file)
}

fn type_str(dtype: &DType) -> String {
    match dtype {
        DType::Plain(t) => t.to_string(),
        other => format!("{other:?}"),
    }
}

/// Reads a 2-D `uint8` (or `bool`) occupancy grid, `1` = obstacle. Any non-empty shape is accepted.
pub fn read_grid(bytes: &[u8]) -> Result<Grid, NpyError> {
    let file = open(bytes)?;
    let dtype = type_str(&file.dtype());
    if dtype != "|u1" && dtype != "|b1" {
        return Err(NpyError::DType { found: dtype, expected: "|u1 (uint8) or |b1 (bool)" });
    }
    let shape = file.shape().to_vec();
    if shape.len() != 2 || shape[0] == 0 || shape[1] == 0 || shape[0] > 4096 || shape[1] > 4096 {
        return Err(NpyError::Shape { found: shape, expected: "(rows, cols), each 1..=4096" });
    }
    let data: Vec<u8> = file.into_vec().map_err(|e| NpyError::Format(e.to_string()))?;
    let mut cells = Vec::with_capacity(data.len());
    for (index, &v) in data.iter().enumerate() {
        match v {
            0 => cells.push(false),
            1 => cells.push(true),
            _ => return Err(NpyError::Value { index, value: v as i64, expected: "0 or 1" }),
        }
    }
    Grid::from_cells(shape[0] as usize, shape[1] as usize, cells)
        .ok_or_else(|| NpyError::Format("data shorter than its shape".into()))
}

/// Reads a path file: `int64` `(n, 2)` rows of `(row, col)` cells, each inside `rows × cols`.
pub fn read_path(bytes: &[u8], rows: usize, cols: usize) -> Result<Vec<Cell>, NpyError> {
    let file = open(bytes)?;
    let dtype = type_str(&file.dtype());
    if dtype != "<i8" {
        return Err(NpyError::DType { found: dtype, expected: "<i8 (int64)" });
    }
    let shape = file.shape().to_vec();
    if shape.len() != 2 || shape[1] != 2 || shape[0] == 0 {
        return Err(NpyError::Shape { found: shape, expected: "(n, 2) with n ≥ 1" });
    }
    let data: Vec<i64> = file.into_vec().map_err(|e| NpyError::Format(e.to_string()))?;
    let mut cells = Vec::with_capacity(data.len() / 2);
    for (k, pair) in data.chunks_exact(2).enumerate() {
        let (r, c) = (pair[0], pair[1]);
        if r < 0 || r as usize >= rows {
            return Err(NpyError::Value { index: 2 * k, value: r, expected: "a row inside the grid" });
        }
        if c < 0 || c as usize >= cols {
            return Err(NpyError::Value { index: 2 * k + 1, value: c, expected: "a column inside the grid" });
        }
        cells.push((r as usize, c as usize));
    }
    Ok(cells)
}

/// Writes a grid as a `uint8` `.npy` (used to save generated worlds).
pub fn write_grid(grid: &Grid) -> Vec<u8> {
    let mut out = Vec::new();
    let data: Vec<u8> = grid.cells().iter().map(|&v| v as u8).collect();
    let mut writer = npyz::WriteOptions::<u8>::new()
        .default_dtype()
        .shape(&[grid.rows() as u64, grid.cols() as u64])
        .writer(&mut out)
        .begin_nd()
        .expect("writing to memory cannot fail");
    writer.extend(data).expect("writing to memory cannot fail");
    writer.finish().expect("writing to memory cannot fail");
    out
}

/// Writes a path as an `int64` `(n, 2)` `.npy`, BARN's path-file format.
pub fn write_path(path: &[Cell]) -> Vec<u8> {
    let mut out = Vec::new();
    let mut writer = npyz::WriteOptions::<i64>::new()
        .default_dtype()
        .shape(&[path.len() as u64, 2])
        .writer(&mut out)
        .begin_nd()
        .expect("writing to memory cannot fail");
    writer.extend(path.iter().flat_map(|&(r, c)| [r as i64, c as i64])).expect("writing to memory cannot fail");
    writer.finish().expect("writing to memory cannot fail");
    out
}

#[cfg(test)]
mod tests {
    use super::*;

    /// fuzz/regressions/world_npy/timeout-db35c77e…: a header opening 50 brackets kept npyz's
    /// parser busy for over 100 s; it is now refused at once, naming the nesting.
    #[test]
    fn fuzz_timeout_db35c77e_deeply_nested_header_is_refused() {
        let input =
            include_bytes!("../../../fuzz/regressions/world_npy/timeout-db35c77e0bd96f4fcd105644ff1557fe85f4be4b");
        for err in [read_grid(input).unwrap_err(), read_path(input, 30, 30).unwrap_err()] {
            assert!(matches!(&err, NpyError::Format(m) if m.contains("nests brackets 49 deep")), "{err}");
        }
        // What numpy writes, a structured dtype's header included, still opens.
        let mut g = Grid::new(2, 3);
        g.set(1, 2, true);
        assert_eq!(read_grid(&write_grid(&g)).unwrap(), g);
        let structured = b"{'descr': [('a', '<i4'), ('b', [('c', '<f8')])], 'fortran_order': False, 'shape': (1,), }";
        let mut file = b"\x93NUMPY\x01\x00".to_vec();
        file.extend((structured.len() as u16).to_le_bytes());
        file.extend(structured);
        assert!(check_header(&file).is_ok());
    }

    #[test]
    fn grid_round_trips_and_rejects_wrong_dtype() {
        let mut g = Grid::new(3, 4);
        g.set(1, 2, true);
        let bytes = write_grid(&g);
        assert_eq!(read_grid(&bytes).unwrap(), g);
        // A path file is int64: reading it as a grid names the dtype.
        let path = crate::barn::path_bytes(0);
        assert!(matches!(read_grid(path), Err(NpyError::DType { .. })));
        assert!(matches!(read_grid(b"garbage"), Err(NpyError::Format(_))));
        let truncated = &bytes[..bytes.len() - 3];
        assert!(read_grid(truncated).is_err());
    }

    #[test]
    fn written_paths_read_back_identically() {
        let path = read_path(crate::barn::path_bytes(7), 30, 30).unwrap();
        assert_eq!(read_path(&write_path(&path), 30, 30).unwrap(), path);
    }

    #[test]
    fn path_cells_outside_grid_are_rejected() {
        let path = crate::barn::path_bytes(0);
        assert!(read_path(path, 30, 30).is_ok());
        assert!(matches!(read_path(path, 30, 10), Err(NpyError::Value { .. })));
    }
}
