//! Test helpers: a seeded generator of random stacks of the kinds the issue lists, and
//! reference computations through nalgebra's (allocating) SVD.
#![allow(dead_code)]

use nalgebra::{DMatrix, DVector};
use priority::Stack;

/// SplitMix64 with Box–Muller normals.
pub struct Rng(u64);

impl Rng {
    pub fn new(seed: u64) -> Self {
        Rng(seed)
    }
    pub fn next_u64(&mut self) -> u64 {
        self.0 = self.0.wrapping_add(0x9E37_79B9_7F4A_7C15);
        let mut z = self.0;
        z = (z ^ (z >> 30)).wrapping_mul(0xBF58_476D_1CE4_E5B9);
        z = (z ^ (z >> 27)).wrapping_mul(0x94D0_49BB_1331_11EB);
        z ^ (z >> 31)
    }
    pub fn uniform(&mut self) -> f64 {
        (self.next_u64() >> 11) as f64 / (1u64 << 53) as f64
    }
    pub fn normal(&mut self) -> f64 {
        let u = self.uniform().max(1e-300);
        let v = self.uniform();
        (-2.0 * u.ln()).sqrt() * (2.0 * std::f64::consts::PI * v).cos()
    }
    pub fn below(&mut self, k: usize) -> usize {
        (self.next_u64() % k as u64) as usize
    }
}

#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Kind {
    /// Random rows, m <= n.
    Independent,
    /// Random rows, m > n.
    Conflicting,
    /// The last task's rows are exact combinations of the rows above.
    CombinationOfHigher,
    /// One task has a row that is a combination of its own other rows.
    RankDeficientTask,
    /// Every task after the first two is an exact combination of the rows above.
    SeveralDependent,
    /// m > n and one task (not the last) a combination of the rows above.
    OverfullWithDependent,
    /// One joint that no task moves.
    ZeroColumn,
}

pub const KINDS: [Kind; 7] = [
    Kind::Independent,
    Kind::Conflicting,
    Kind::CombinationOfHigher,
    Kind::RankDeficientTask,
    Kind::SeveralDependent,
    Kind::OverfullWithDependent,
    Kind::ZeroColumn,
];

/// Task dimensions and n for a kind, drawn at random (n in 2..12, task dims 1..6).
pub fn shape(rng: &mut Rng, kind: Kind) -> (usize, Vec<usize>) {
    loop {
        let n = 2 + rng.below(10);
        let l = 2 + rng.below(4);
        let dims: Vec<usize> = (0..l).map(|_| 1 + rng.below(5)).collect();
        let m: usize = dims.iter().sum();
        let ok = match kind {
            Kind::Independent | Kind::ZeroColumn => m <= n,
            Kind::Conflicting | Kind::OverfullWithDependent => m > n,
            Kind::RankDeficientTask => dims.iter().any(|&d| d >= 2),
            Kind::CombinationOfHigher | Kind::SeveralDependent => l >= 2,
        };
        if ok {
            return (n, dims);
        }
    }
}

/// Rows for `dims` on n joints of the given kind, as dense (A, b).
pub fn matrices(
    rng: &mut Rng,
    kind: Kind,
    n: usize,
    dims: &[usize],
) -> (DMatrix<f64>, DVector<f64>) {
    let m: usize = dims.iter().sum();
    let mut a = DMatrix::from_fn(m, n, |_, _| rng.normal());
    let b = DVector::from_fn(m, |_, _| rng.normal());
    let starts: Vec<usize> = dims
        .iter()
        .scan(0, |s, &d| {
            let r = *s;
            *s += d;
            Some(r)
        })
        .collect();
    let combine =
        |a: &mut DMatrix<f64>, rng: &mut Rng, row: usize, from: std::ops::Range<usize>| {
            let mut r = DVector::zeros(n);
            for i in from {
                r += a.row(i).transpose() * rng.normal();
            }
            a.set_row(row, &r.transpose());
        };
    match kind {
        Kind::Independent | Kind::Conflicting => {}
        Kind::CombinationOfHigher => {
            let k = dims.len() - 1;
            for row in starts[k]..m {
                combine(&mut a, rng, row, 0..starts[k]);
            }
        }
        Kind::RankDeficientTask => {
            let candidates: Vec<usize> = (0..dims.len()).filter(|&k| dims[k] >= 2).collect();
            let k = candidates[rng.below(candidates.len())];
            let last = starts[k] + dims[k] - 1;
            combine(&mut a, rng, last, starts[k]..last);
        }
        Kind::SeveralDependent => {
            for k in 2.min(dims.len() - 1)..dims.len() {
                for row in starts[k]..starts[k] + dims[k] {
                    combine(&mut a, rng, row, 0..starts[k]);
                }
            }
        }
        Kind::OverfullWithDependent => {
            let k = 1 + rng.below(dims.len() - 1).min(dims.len() - 2);
            let k = k.min(dims.len() - 1);
            for row in starts[k]..starts[k] + dims[k] {
                combine(&mut a, rng, row, 0..starts[k]);
            }
        }
        Kind::ZeroColumn => {
            let c = rng.below(n);
            a.column_mut(c).fill(0.0);
        }
    }
    (a, b)
}

pub fn to_stack(a: &DMatrix<f64>, b: &DVector<f64>, dims: &[usize]) -> Stack {
    let mut s = Stack::new(a.ncols(), a.nrows(), dims.len());
    let mut r = 0;
    for &d in dims {
        s.push(
            a.rows(r, d).clone_owned().as_view(),
            &b.as_slice()[r..r + d],
        )
        .unwrap();
        r += d;
    }
    s
}

/// Moore–Penrose pseudo-inverse `A^T (A A^T)^#` through nalgebra's symmetric eigensolver,
/// singular values <= tol zeroed. (nalgebra 0.35's SVD is not used: on a 3 x 5 rank-1 matrix
/// with an exact zero singular value it returned factors whose product was 0.12 off.) Squaring
/// costs accuracy: compare with it at about 1e-6, not 1e-9.
pub fn pinv(a: &DMatrix<f64>, tol: f64) -> DMatrix<f64> {
    let gram = a * a.transpose();
    let eig = gram.symmetric_eigen();
    // Eigenvalues of the Gram matrix carry an absolute error of about eps * e_max.
    let e_max = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
    let cut = (tol * tol).max(1e-12 * e_max);
    let inv = eig.eigenvalues.map(|e| if e > cut { 1.0 / e } else { 0.0 });
    a.transpose() * &eig.eigenvectors * DMatrix::from_diagonal(&inv) * eig.eigenvectors.transpose()
}

/// The damped pseudo-inverse of `Damping` by the same Gram route:
/// `M^T V diag(1 / (s^2 + lambda^2)) V^T`, lambda from the smallest s (zero below tol).
pub fn pinv_damped(a: &DMatrix<f64>, d: &priority::Damping, tol: f64) -> DMatrix<f64> {
    let eig = (a * a.transpose()).symmetric_eigen();
    let e_max = eig.eigenvalues.iter().copied().fold(0.0, f64::max);
    let cut = (tol * tol).max(1e-12 * e_max);
    let s_min = eig
        .eigenvalues
        .iter()
        .map(|&e| if e > cut { e.sqrt() } else { 0.0 })
        .fold(f64::INFINITY, f64::min);
    let l2 = d.lambda_squared(s_min);
    let inv = eig
        .eigenvalues
        .map(|e| if e > cut { 1.0 / (e + l2) } else { 0.0 });
    a.transpose() * &eig.eigenvectors * DMatrix::from_diagonal(&inv) * eig.eigenvectors.transpose()
}

/// Damped Siciliano–Slotine, directly from §1.2.
pub fn reference_ss_damped(
    a: &DMatrix<f64>,
    b: &DVector<f64>,
    dims: &[usize],
    d: &priority::Damping,
    tol: f64,
) -> DVector<f64> {
    let n = a.ncols();
    let mut x = DVector::zeros(n);
    let mut p = DMatrix::identity(n, n);
    let mut r = 0;
    for &k in dims {
        let ak = a.rows(r, k).clone_owned();
        let bk = b.rows(r, k).clone_owned();
        let m = &ak * &p;
        let mp = pinv_damped(&m, d, tol);
        x += &mp * (bk - &ak * &x);
        p -= &mp * &m;
        r += k;
    }
    x
}

/// Siciliano–Slotine written directly from §1.2 with nalgebra's pseudo-inverse (undamped).
pub fn reference_ss(a: &DMatrix<f64>, b: &DVector<f64>, dims: &[usize], tol: f64) -> DVector<f64> {
    let n = a.ncols();
    let mut x = DVector::zeros(n);
    let mut p = DMatrix::identity(n, n);
    let mut r = 0;
    for &d in dims {
        let ak = a.rows(r, d).clone_owned();
        let bk = b.rows(r, d).clone_owned();
        let m = &ak * &p;
        let mp = pinv(&m, tol);
        x += &mp * (bk - &ak * &x);
        p -= &mp * &m;
        r += d;
    }
    x
}

/// `||x - y|| / max(||y||, 1e-300)`.
pub fn rel(x: impl AsRef<[f64]>, y: impl AsRef<[f64]>) -> f64 {
    let (x, y) = (x.as_ref(), y.as_ref());
    let d: f64 = x
        .iter()
        .zip(y)
        .map(|(a, b)| (a - b) * (a - b))
        .sum::<f64>()
        .sqrt();
    let ny: f64 = y.iter().map(|a| a * a).sum::<f64>().sqrt();
    d / ny.max(1e-300)
}

/// Largest row norm, the scale of the solver's rank tolerance.
pub fn scale(a: &DMatrix<f64>) -> f64 {
    a.row_iter().map(|r| r.norm()).fold(0.0, f64::max)
}

/// Fills a stack in place the way the controller does: clear, then push_rows per task. Its
/// rows have full rank (the `(7 k + i) j` term: rows of `sin(a r + b j)` alone span two
/// directions), task 1's first row dependent on task 0's where `dependent`.
pub fn fill(stack: &mut Stack, dims: &[usize], phase: f64, dependent: bool) {
    stack.clear();
    for (k, &d) in dims.iter().enumerate() {
        let (mut a, mut b) = stack.push_rows(d).unwrap();
        for i in 0..d {
            for j in 0..a.ncols() {
                a[(i, j)] =
                    ((k * 31 + i * 7 + j + (k * 7 + i) * j * 3) as f64 * 0.37 + phase).sin();
            }
            b[i] = (k as f64 + i as f64 * 0.5 + phase).cos();
        }
        if dependent && k == 1 {
            // Task 1 row 0 := task 0 row 0: exactly dependent.
            for j in 0..a.ncols() {
                a[(0, j)] = ((j) as f64 * 0.37 + phase).sin();
            }
        }
    }
}
