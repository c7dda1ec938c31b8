//! Elementwise loops compiled for the widest vector unit the processor has.
//!
//! The crate is built for baseline x86-64 (SSE2, 4 lanes), so the optimiser's and the
//! backward pass's loops ran a quarter or an eighth as wide as the AVX2 / AVX-512 the `gemm`
//! kernels use (chosen at run time). [`multiversion!`] compiles a loop body three times and
//! picks one at run time. The loops it is used for are elementwise IEEE operations (+, −, ×,
//! ÷, √, min/max, selects; Rust never fuses a multiply and an add by itself) and sums that keep
//! their order, so every version gives the same bits.

/// `multiversion! { fn name(arg: Type, …) { body } }` defines `name`, which runs `body`
/// compiled for AVX-512F, AVX2 or the baseline, whichever the processor supports.
macro_rules! multiversion {
    ($(#[$meta:meta])* $vis:vis fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $body:block) => {
        $(#[$meta])*
        $vis fn $name($($arg: $ty),*) {
            #[inline(always)]
            fn body($($arg: $ty),*) $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx512f")]
                fn avx512($($arg: $ty),*) {
                    body($($arg),*)
                }
                #[target_feature(enable = "avx2")]
                fn avx2($($arg: $ty),*) {
                    body($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx512f") {
                    // SAFETY: the processor has AVX-512F (just detected).
                    return unsafe { avx512($($arg),*) };
                }
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the processor has AVX2 (just detected).
                    return unsafe { avx2($($arg),*) };
                }
            }
            body($($arg),*)
        }
    };
}

pub(crate) use multiversion;
