//! The inner loops of the matching, each a plain loop the compiler turns into vector
//! instructions (single precision: twice the numbers per instruction), compiled twice: for any x86-64 (SSE2) and for AVX2, chosen when called by
//! what the processor has. Both are the same Rust code, so both give the same numbers (no
//! fused multiply-add is enabled, and the loops are not reassociated).

#![allow(unsafe_code)]

/// Defines `pub fn NAME(args) -> ret { body }` that runs `body` compiled for AVX2 when the
/// processor has it, else compiled for the baseline.
macro_rules! kernel {
    ($(#[$meta:meta])* pub fn $name:ident($($arg:ident: $ty:ty),* $(,)?) $(-> $ret:ty)? $body:block) => {
        $(#[$meta])*
        pub fn $name($($arg: $ty),*) $(-> $ret)? {
            #[inline(always)]
            fn portable($($arg: $ty),*) $(-> $ret)? $body
            #[cfg(target_arch = "x86_64")]
            {
                #[target_feature(enable = "avx2")]
                fn avx2($($arg: $ty),*) $(-> $ret)? {
                    portable($($arg),*)
                }
                if std::arch::is_x86_feature_detected!("avx2") {
                    // SAFETY: the processor has AVX2, just checked, which is all `avx2`
                    // is compiled to need.
                    return unsafe { avx2($($arg),*) };
                }
            }
            portable($($arg),*)
        }
    };
}

kernel! {
    /// The first row of the diagonal sums: |x − y[j]| and x·y[j].
    pub fn first_row(xv: f32, y: &[f32], l1: &mut [f32], dot: &mut [f32]) {
        for ((a, d), &yv) in l1.iter_mut().zip(dot.iter_mut()).zip(y) {
            *a = (xv - yv).abs();
            *d = xv * yv;
        }
    }
}

kernel! {
    /// A row of the diagonal sums from the row before: each column adds its term to the
    /// previous row's column one to the left.
    pub fn next_row(
        xv: f32,
        y: &[f32],
        prev_l1: &[f32],
        prev_dot: &[f32],
        l1: &mut [f32],
        dot: &mut [f32],
    ) {
        let cols = y.len().min(prev_l1.len()).min(l1.len());
        if cols == 0 {
            return;
        }
        l1[0] = (xv - y[0]).abs();
        for ((c, &p), &yv) in l1[1..cols].iter_mut().zip(&prev_l1[..cols - 1]).zip(&y[1..cols]) {
            *c = p + (xv - yv).abs();
        }
        dot[0] = xv * y[0];
        for ((c, &p), &yv) in dot[1..cols].iter_mut().zip(&prev_dot[..cols - 1]).zip(&y[1..cols]) {
            *c = p + xv * yv;
        }
    }
}

kernel! {
    /// `out[j] = end[j] − start[j]`.
    pub fn difference(end: &[f32], start: &[f32], out: &mut [f32]) {
        for ((o, &e), &s) in out.iter_mut().zip(end).zip(start) {
            *o = e - s;
        }
    }
}

kernel! {
    /// One step of a query's suffix sums: the point `xv` against `y`.
    pub fn suffix_step(xv: f64, y: &[f64], l1: &mut [f64], dot: &mut [f64]) {
        for ((a, d), &yv) in l1.iter_mut().zip(dot.iter_mut()).zip(y) {
            *a += (xv - yv).abs();
            *d += xv * yv;
        }
    }
}

/// One sensor's scores at one position and length, and where they go.
pub struct FoldInput<'a> {
    /// L1 scores.
    pub l1: &'a [f32],
    /// Raw correlations.
    pub dot: &'a [f32],
    /// Reference windows' mean and 1/(n·σ).
    pub stats: &'a [(f32, f32)],
    /// n × the query's mean.
    pub offset: f32,
    /// 1 / the query's σ (0 for a flat query).
    pub q_inv: f32,
}

kernel! {
    /// Adds one sensor's L1, correlation and ZNCC to the family's sums, and writes its ZNCC
    /// into `z`.
    pub fn add_scores(
        input: &FoldInput<'_>,
        l1_sum: &mut [f32],
        xc_sum: &mut [f32],
        zn_sum: &mut [f32],
        z: &mut [f32],
    ) {
        let rows = input
            .l1
            .iter()
            .zip(input.dot)
            .zip(input.stats)
            .zip(l1_sum.iter_mut())
            .zip(xc_sum.iter_mut())
            .zip(zn_sum.iter_mut())
            .zip(z.iter_mut());
        for ((((((&l1, &dot), &(y_mean, y_inv)), l1_sum), xc_sum), zn_sum), z) in rows {
            *z = (dot - input.offset * y_mean) * y_inv * input.q_inv;
            *l1_sum += l1;
            *xc_sum += dot;
            *zn_sum += *z;
        }
    }
}

/// Lanes of the best-score searches: independent running bests, which the compiler keeps
/// in vector registers (a single running best would be one long chain of comparisons).
const LANES: usize = 16;

/// The first index of the best value: the best value in one pass of per-lane bests (`pick`
/// returns the better of two, NaN never), then the first block holding it, then its place
/// in the block. `worst` is a value every real score beats; all worst or NaN: `None`.
#[inline(always)]
fn first_best(v: &[f32], worst: f32, pick: impl Fn(f32, f32) -> f32) -> Option<usize> {
    let mut lanes = [worst; LANES];
    let chunks = v.chunks_exact(LANES);
    let tail = chunks.remainder();
    for chunk in chunks {
        for l in 0..LANES {
            lanes[l] = pick(chunk[l], lanes[l]);
        }
    }
    let best = tail.iter().chain(&lanes).fold(worst, |b, &x| pick(x, b));
    if best == worst || best.is_nan() {
        return None;
    }
    const BLOCK: usize = 32;
    for (k, block) in v.chunks(BLOCK).enumerate() {
        if block.iter().fold(false, |any, &x| any | (x == best)) {
            return block.iter().position(|&x| x == best).map(|i| k * BLOCK + i);
        }
    }
    None
}

kernel! {
    /// Index of the smallest score (the first on ties; NaN and +∞ skipped).
    pub fn argmin(scores: &[f32]) -> Option<usize> {
        first_best(scores, f32::INFINITY, |x, b| if x < b { x } else { b })
    }
}

kernel! {
    /// Index of the largest score (the first on ties; NaN and −∞ skipped).
    pub fn argmax(scores: &[f32]) -> Option<usize> {
        first_best(scores, f32::NEG_INFINITY, |x, b| if x > b { x } else { b })
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn the_best_is_the_first_of_equals_and_never_nan() {
        let mut v = vec![5.0; 37];
        v[3] = f32::NAN;
        v[20] = 1.0;
        v[33] = 1.0;
        assert_eq!(argmin(&v), Some(20));
        v[30] = 9.0;
        v[35] = 9.0;
        assert_eq!(argmax(&v), Some(30));
        assert_eq!(argmin(&[f32::NAN, f32::NAN]), None);
        assert_eq!(argmax(&[]), None);
        // Ties across lanes: the earliest index wins.
        let w: Vec<f32> = (0..40)
            .map(|i| if i % 9 == 4 { -1.0 } else { 0.0 })
            .collect();
        assert_eq!(argmin(&w), Some(4));
    }
}
