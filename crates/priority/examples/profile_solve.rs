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

#[path = "../benches/stacks/mod.rs"]
mod stacks;
use stacks::stack;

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
