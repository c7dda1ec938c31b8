//! Deterministic random streams.
//!
//! Every random draw in appl comes from a stream derived from a run's seed and a fixed path of
//! labels (world, run, component…), so adding a component or a thread never shifts another
//! component's numbers.

use rand::SeedableRng;
/// The generator behind every stream: xoshiro256++ (fast, well tested, and its output is fixed by
/// its published algorithm, so streams stay the same across crate versions).
pub type StreamRng = rand_xoshiro::Xoshiro256PlusPlus;

/// SplitMix64 finaliser: a bijective 64-bit mix.
pub const fn mix64(mut z: u64) -> u64 {
    z = z.wrapping_add(0x9E37_79B9_7F4A_7C15);
    z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
    z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
    z ^ (z >> 31)
}

/// Derives a child seed from `seed` and a path of labels.
pub fn derive(seed: u64, path: &[u64]) -> u64 {
    path.iter().fold(mix64(seed), |acc, &p| mix64(acc ^ mix64(p)))
}

/// Turns a short ASCII label into a stream id (`label("laser")`), stable across builds.
pub const fn label(s: &str) -> u64 {
    // FNV-1a.
    let bytes = s.as_bytes();
    let mut h: u64 = 0xcbf2_9ce4_8422_2325;
    let mut i = 0;
    while i < bytes.len() {
        h ^= bytes[i] as u64;
        h = h.wrapping_mul(0x0000_0100_0000_01B3);
        i += 1;
    }
    h
}

/// The stream for `(seed, path…)`.
pub fn stream(seed: u64, path: &[u64]) -> StreamRng {
    StreamRng::seed_from_u64(derive(seed, path))
}

#[cfg(test)]
mod tests {
    use super::*;
    use rand::Rng;

    #[test]
    fn streams_are_reproducible_and_independent() {
        let a: Vec<u32> = stream(1, &[label("laser")]).random_iter().take(4).collect();
        let b: Vec<u32> = stream(1, &[label("laser")]).random_iter().take(4).collect();
        let c: Vec<u32> = stream(1, &[label("drive")]).random_iter().take(4).collect();
        let d: Vec<u32> = stream(2, &[label("laser")]).random_iter().take(4).collect();
        assert_eq!(a, b);
        assert_ne!(a, c);
        assert_ne!(a, d);
        assert_ne!(derive(0, &[1, 2]), derive(0, &[2, 1]));
    }
}
