//! The solve bench's stacks (`benches/solve.rs`), each solved 10,000 times, for instruction
//! counts that do not depend on the machine's load:
//!
//! ```text
//! cargo build --release -p tpm-priority --example profile_solve
//! valgrind --tool=callgrind --toggle-collect='*Solver*solve*' \
//!     target/release/examples/profile_solve seed tpm
//! ```
//!
//! (instructions in `Solver::solve` / 10,000 = a solve's). Cases: `seed` (3,1,1,1 on 7),
//! `full` (3,1,1,1,1 on 7), `over-full` (6,1,1,1 on 7), `large` (5 x 3 on 30); solvers `tpm`
//! or `ss`. Prints the sum of x_0, which changes when the arithmetic does.

use priority::{Damping, Solver, SolverKind, Stack};
use std::hint::black_box;

/// The bench's pseudo-random stack (SplitMix64, entries uniform in [-1, 1)).
fn stack(n: usize, dims: &[usize], seed: u64) -> Stack {
    let mut state = seed;
    let mut next = move || {
        state = state.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = state;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^= z >> 31;
        (z >> 11) as f64 / (1u64 << 53) as f64 * 2.0 - 1.0
    };
    let m: usize = dims.iter().sum();
    let mut s = Stack::new(n, m, dims.len());
    for &d in dims {
        let (mut a, mut b) = s.push_rows(d).expect("room for the task");
        a.iter_mut().for_each(|v| *v = next());
        b.iter_mut().for_each(|v| *v = next());
    }
    s
}

fn main() {
    let mut args = std::env::args().skip(1);
    let case = args.next().unwrap_or_else(|| "seed".into());
    let kind = match args.next().as_deref() {
        None | Some("tpm") => SolverKind::Tpm,
        Some("ss") => SolverKind::SicilianoSlotine,
        Some(other) => {
            eprintln!("error: unknown solver `{other}`: expected tpm or ss");
            std::process::exit(2);
        }
    };
    let (n, dims): (usize, &[usize]) = match case.as_str() {
        "seed" => (7, &[3, 1, 1, 1]),
        "full" => (7, &[3, 1, 1, 1, 1]),
        "over-full" => (7, &[6, 1, 1, 1]),
        "large" => (30, &[3, 3, 3, 3, 3]),
        other => {
            eprintln!("error: unknown case `{other}`: expected seed, full, over-full or large");
            std::process::exit(2);
        }
    };
    let s = stack(n, dims, 7);
    let damping = Damping::default();
    let mut solver = Solver::new(n, s.rows(), s.len());
    let mut sum = 0.0;
    for _ in 0..10_000 {
        let sol = solver
            .solve(kind, black_box(&s), black_box(&damping))
            .expect("a valid stack");
        sum += sol.x()[0];
    }
    println!("{sum}");
}
