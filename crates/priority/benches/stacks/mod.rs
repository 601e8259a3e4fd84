//! The solve bench's pseudo-random stacks, shared with `examples/profile_solve.rs` and the
//! library's unit tests (`#[path]`): the parent module brings `Stack` into scope.

use super::Stack;

/// SplitMix64, as uniform doubles in [-1, 1).
pub struct SplitMix(pub u64);

impl SplitMix {
    pub fn next_f64(&mut self) -> f64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    }
}

/// A stack of tasks of `dims` rows on `n` variables, entries and targets from `rng`.
#[allow(dead_code)]
pub fn stack_from(rng: &mut SplitMix, n: usize, dims: &[usize]) -> Stack {
    let m: usize = dims.iter().sum();
    let mut s = Stack::new(n, m, dims.len());
    for &d in dims {
        let (mut a, mut b) = s.push_rows(d).expect("room for the task");
        a.iter_mut().for_each(|v| *v = rng.next_f64());
        b.iter_mut().for_each(|v| *v = rng.next_f64());
    }
    s
}

/// A deterministic pseudo-random stack (SplitMix64 from `seed`, entries uniform in [-1, 1)).
#[allow(dead_code)]
pub fn stack(n: usize, dims: &[usize], seed: u64) -> Stack {
    stack_from(&mut SplitMix(seed), n, dims)
}
