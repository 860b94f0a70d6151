//! Leaves the CPU's vector registers clean after a model has run, so that the solves after it
//! run at full speed.
//!
//! Why: tract's matrix-product and softmax kernels use AVX-512 (or AVX2) and return with the
//! upper halves of the vector registers dirty. The rest of the binary (Clarabel, the structured
//! interior-point method, the checker) is compiled for baseline x86-64, whose floating-point
//! code is legacy SSE; on Intel cores every SSE instruction then pays for the dirty upper state
//! until a `vzeroupper` clears it, and nothing in the solvers does. Measured on the reduced
//! problems of 168 paper draws (BENCHMARKS.md, "Clean vector registers after the models"): a
//! structured reduced solve takes about 1.16 ms before any model has run on the thread, 1.8 ms
//! after one has, whether or not another ran just before, and 1.16 ms again once the prediction
//! is followed by `vzeroupper`. The state is per thread, so the clearing happens on the thread
//! that ran the model, right after each run.

/// Zeroes the upper halves of the vector registers (`vzeroupper`) on an x86-64 CPU with AVX;
/// does nothing on other CPUs, which have no such state to clear.
#[inline]
pub(crate) fn clear_upper_state() {
    #[cfg(target_arch = "x86_64")]
    if std::arch::is_x86_feature_detected!("avx") {
        // SAFETY: `zero_upper` only needs AVX, which the CPU was just found to have.
        unsafe { zero_upper() }
    }
}

/// `vzeroupper`, through its intrinsic (so the compiler knows which register bits it changes).
#[cfg(target_arch = "x86_64")]
#[target_feature(enable = "avx")]
fn zero_upper() {
    std::arch::x86_64::_mm256_zeroupper();
}
