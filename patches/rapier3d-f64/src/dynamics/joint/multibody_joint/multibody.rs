use super::multibody_link::{MultibodyLink, MultibodyLinkVec};
use super::multibody_workspace::MultibodyWorkspace;
use crate::alloc_prelude::*;
use crate::dynamics::integration_parameters::SpringCoefficients;
use crate::dynamics::solver::{GenericJointConstraint, WritebackId};
use crate::dynamics::{
    IntegrationParameters, RigidBodyHandle, RigidBodySet, RigidBodyType, RigidBodyVelocity,
};
use crate::math::{
    ANG_DIM, AngDim, AngVector, DIM, DVector, Dim, Jacobian, Pose, Real, Rotation, SPATIAL_DIM,
    SimdAngVector, SpatialVector, Vector,
};
use crate::prelude::MultibodyJoint;
#[cfg(feature = "dim3")]
use crate::utils::mat_to_na;
use crate::utils::{AngularInertiaOps, CrossProduct, CrossProductMatrix, IndexMut2, vect_to_na};
use na::{self, DMatrix, DVectorView, DVectorViewMut, Dyn, OMatrix, SMatrix, SVector, StorageMut};

#[cfg(doc)]
use crate::prelude::{GenericJoint, RigidBody};

#[repr(C)]
#[derive(Copy, Clone, Debug, Default)]
struct Force {
    linear: Vector,
    angular: AngVector,
}

impl Force {
    fn new(linear: Vector, angular: AngVector) -> Self {
        Self { linear, angular }
    }

    fn as_vector(&self) -> &SVector<Real, SPATIAL_DIM> {
        unsafe { core::mem::transmute(self) }
    }
}

#[cfg(feature = "dim2")]
fn concat_rb_mass_matrix(mass: Vector, inertia: Real) -> SMatrix<Real, SPATIAL_DIM, SPATIAL_DIM> {
    let mut result = SMatrix::<Real, SPATIAL_DIM, SPATIAL_DIM>::zeros();
    result[(0, 0)] = mass.x;
    result[(1, 1)] = mass.y;
    result[(2, 2)] = inertia;
    result
}

/// Adds one body's share of the joint-space mass matrices: `mass += Jᵀ M J` and
/// `acc_mass += Jᵀ M' J`, with `J` the body's Jacobian (linear rows first), `M` the body's
/// spatial mass matrix `diag(mass) ⊕ inertia` and `M'` the same with `augmented_inertia`
/// (the inertia plus its gyroscopic derivative times dt). Equal to two `quadform`s with the
/// 6 × 6 matrices `M` and `M'`, but uses their block structure, computes the products of the
/// linear rows once for both, and touches only the leading `active` × `active` block (the
/// columns of `J` past `active` must be zero).
#[cfg(feature = "dim3")]
fn add_body_mass_quadforms(
    mass: &mut DMatrix<Real>,
    acc_mass: &mut DMatrix<Real>,
    jacobian: &Jacobian<Real>,
    active: usize,
    body_mass: Vector,
    inertia: na::Matrix3<Real>,
    augmented_inertia: na::Matrix3<Real>,
) {
    let m = na::Vector3::new(body_mass.x, body_mass.y, body_mass.z);
    let ld = mass.nrows();
    assert!(active <= ld && acc_mass.shape() == mass.shape());
    let jacobian_columns = || columns(jacobian.as_slice(), SPATIAL_DIM, active);
    let (mass, acc_mass) = (mass.as_mut_slice(), acc_mass.as_mut_slice());
    for (c, jc) in jacobian_columns().enumerate() {
        let mv = na::Vector3::new(jc[0], jc[1], jc[2]).component_mul(&m);
        let jw = na::Vector3::new(jc[3], jc[4], jc[5]);
        let iw = inertia * jw;
        let aw = augmented_inertia * jw;
        let mass_c = &mut mass[c * ld..c * ld + active];
        let acc_mass_c = &mut acc_mass[c * ld..c * ld + active];
        for ((jr, m_rc), acc_rc) in jacobian_columns().zip(mass_c).zip(acc_mass_c) {
            // nalgebra's `dot` of 3-vectors: (p0 + p1) + p2.
            let linear = jr[0] * mv.x + jr[1] * mv.y + jr[2] * mv.z;
            *m_rc += linear + (jr[3] * iw.x + jr[4] * iw.y + jr[5] * iw.z);
            *acc_rc += linear + (jr[3] * aw.x + jr[4] * aw.y + jr[5] * aw.z);
        }
    }
}

#[cfg(feature = "dim2")]
fn add_body_mass_quadforms(
    mass: &mut DMatrix<Real>,
    acc_mass: &mut DMatrix<Real>,
    jacobian: &Jacobian<Real>,
    active: usize,
    body_mass: Vector,
    inertia: Real,
    augmented_inertia: Real,
) {
    let j = jacobian.columns(0, active);
    mass.view_mut((0, 0), (active, active)).quadform(
        1.0,
        &concat_rb_mass_matrix(body_mass, inertia),
        &j,
        1.0,
    );
    acc_mass.view_mut((0, 0), (active, active)).quadform(
        1.0,
        &concat_rb_mass_matrix(body_mass, augmented_inertia),
        &j,
        1.0,
    );
}

/// The first `n` columns of a column-major buffer of `rows` rows, one slice each (an exact-size
/// iterator, which the compiler turns into a counted loop when zipped with others).
#[inline(always)]
fn columns(data: &[Real], rows: usize, n: usize) -> core::slice::ChunksExact<'_, Real> {
    data[..n * rows].chunks_exact(rows)
}

/// [`columns`], mutable.
#[inline(always)]
fn columns_mut(data: &mut [Real], rows: usize, n: usize) -> core::slice::ChunksExactMut<'_, Real> {
    data[..n * rows].chunks_exact_mut(rows)
}

/// `y ← alpha · a · x + beta · y` for one column `y` (its first `R` entries) and one column
/// `x` (its first `C`), with the arithmetic of nalgebra's `gemm` on a column: `y` accumulates
/// the columns of `a` in order, each as `(alpha · a[i, k]) · x[k]`, and `beta = 0` ignores the
/// previous `y`. The results are the same bit for bit; the multibody calls it on columns of
/// dynamically sized matrices, where nalgebra's `gemm` builds a view, checks the shapes and
/// takes the strides for each column and each column of `a`.
#[inline(always)]
fn gemv_column<const R: usize, const C: usize>(
    y: &mut [Real],
    alpha: Real,
    a: &SMatrix<Real, R, C>,
    x: &[Real],
    beta: Real,
) {
    let y = &mut y[..R];
    let x = &x[..C];
    for i in 0..R {
        let first = alpha * a[(i, 0)] * x[0];
        let mut yi = if beta == 0.0 {
            first
        } else {
            first + beta * y[i]
        };
        for k in 1..C {
            yi += alpha * a[(i, k)] * x[k];
        }
        y[i] = yi;
    }
}

/// [`gemv_column`] on the first `ncols` columns of two column-major buffers of `y_rows` and
/// `x_rows` rows, on their rows from `y_row` and `x_row`: nalgebra's `y.gemm(alpha, a, x,
/// beta)` on those rows and columns, bit for bit.
#[inline(always)]
fn gemm_columns<const R: usize, const C: usize>(
    (y, y_rows, y_row): (&mut [Real], usize, usize),
    alpha: Real,
    a: &SMatrix<Real, R, C>,
    (x, x_rows, x_row): (&[Real], usize, usize),
    ncols: usize,
    beta: Real,
) {
    let pairs = columns_mut(y, y_rows, ncols).zip(columns(x, x_rows, ncols));
    for (yc, xc) in pairs {
        gemv_column(&mut yc[y_row..], alpha, a, &xc[x_row..], beta);
    }
}

/// `y[r, c] += Σ_k a[k, r] · b[k, c]` for `r, c < n`, where the columns of `a` and `b` are
/// `K`-vectors stored one after the other: nalgebra's `y.gemm_tr(1.0, a, b, 1.0)` on the
/// leading `n × n` block, bit for bit (each entry a dot product summed from zero in order of
/// `k`, as nalgebra's `dot` does for vectors of more than four entries).
#[inline(always)]
fn add_tr_products<const K: usize>(y: &mut DMatrix<Real>, n: usize, a: &[Real], b: &[Real]) {
    let ld = y.nrows();
    let y = y.as_mut_slice();
    for (c, bc) in columns(b, K, n).enumerate() {
        let yc = &mut y[c * ld..c * ld + n];
        for (yrc, ar) in yc.iter_mut().zip(columns(a, K, n)) {
            let mut dot = 0.0;
            for k in 0..K {
                dot += ar[k] * bc[k];
            }
            *yrc = dot + *yrc;
        }
    }
}

/// `y += Jᵀ f` for a body's Jacobian `J` and a spatial force `f`, where the columns of `J`
/// past `active` are zero (assembly ids are parent-first): nalgebra's
/// `y.gemv_tr(1.0, J, f, 1.0)` bit for bit, without the zero columns. The multibody adds the
/// bodies parent first, so the entries past a body's `active` columns belong to the DoFs of
/// later bodies and are still zero: there the skipped products (zeros, for a finite `f`)
/// would add zeros to zeros. Each entry is a dot product summed from zero in order of the
/// rows, as nalgebra's `dot` does for vectors of more than four entries.
#[inline(always)]
fn add_tr_product_column(
    y: &mut DVector,
    active: usize,
    jacobian: &Jacobian<Real>,
    f: &SVector<Real, SPATIAL_DIM>,
) {
    let jacobian_columns = columns(jacobian.as_slice(), SPATIAL_DIM, active);
    for (yc, jc) in y.as_mut_slice()[..active].iter_mut().zip(jacobian_columns) {
        let mut dot = 0.0;
        for k in 0..SPATIAL_DIM {
            dot += jc[k] * f[k];
        }
        *yc = dot + *yc;
    }
}

/// An LU factorization with partial pivoting of a multibody's mass matrix, kept from step to
/// step: nalgebra's [`LU`](na::LU) bit for bit, in buffers that each factorization refills
/// instead of allocating a copy of the matrix and a permutation. For the sizes of the common
/// arms (6 and 7 DoFs) the factorization and the solves of contiguous columns are loops of
/// constant length over the columns with nalgebra's arithmetic in its order: the pivot of
/// `icamax` (the first entry of largest absolute value), the row swap, the column scaled by the
/// inverse pivot (`coeffs *= 1 / diag`), then `gauss_step`'s `axpy` (`y = -a · x + y`) on each
/// column to the right; the triangular solves' `axpy`s likewise
/// (`solve_lower_triangular_with_diag_mut` with the unit diagonal, whose division by one is
/// exact, and `solve_upper_triangular_mut`). nalgebra's `axpy` computes `a · x · 1 + 1 · y`,
/// whose products by one are exact. Other sizes call nalgebra's own steps.
#[cfg_attr(feature = "serde-serialize", derive(Serialize, Deserialize))]
#[derive(Clone, Debug)]
pub struct MassMatrixLu {
    /// `L` below the diagonal (its unit diagonal implied) and `U` on and above, column-major,
    /// as `LU` keeps them.
    lu: DMatrix<Real>,
    /// The row transpositions `(i, pivot)` in the order they were applied (`LU`'s
    /// `PermutationSequence`).
    swaps: Vec<(usize, usize)>,
    /// Whether every entry of the factorization is finite: see
    /// [`MassMatrixLu::solve_unit_mut`].
    is_finite: bool,
}

impl Default for MassMatrixLu {
    fn default() -> Self {
        Self {
            lu: DMatrix::zeros(0, 0),
            swaps: Vec::new(),
            is_finite: true,
        }
    }
}

/// Column `c` of a column-major `N × N` matrix.
#[inline(always)]
fn lu_column<const N: usize>(lu: &[Real], c: usize) -> &[Real; N] {
    lu[c * N..(c + 1) * N].try_into().unwrap()
}

/// [`lu_column`], mutable.
#[inline(always)]
fn lu_column_mut<const N: usize>(lu: &mut [Real], c: usize) -> &mut [Real; N] {
    (&mut lu[c * N..(c + 1) * N]).try_into().unwrap()
}

/// `LU::new`'s loop on a column-major `N × N` matrix (see [`MassMatrixLu`]).
fn lu_factorize_fixed<const N: usize>(lu: &mut [Real], swaps: &mut Vec<(usize, usize)>) {
    for i in 0..N {
        // `icamax` on the column from the diagonal down.
        let column = lu_column::<N>(lu, i);
        let (mut piv, mut max) = (i, column[i].abs());
        for r in i + 1..N {
            if column[r].abs() > max {
                (piv, max) = (r, column[r].abs());
            }
        }
        let diag = column[piv];

        if diag == 0.0 {
            // No non-zero entries on this column.
            continue;
        }

        if piv != i {
            // `LU::new` swaps the rows in the columns to the left, `gauss_step_swap` in the
            // pivot's column and, one before its `axpy`, in each column to the right.
            swaps.push((i, piv));
            for c in 0..N {
                lu_column_mut::<N>(lu, c).swap(i, piv);
            }
        }

        let inv_diag = 1.0 / diag;
        let (left, right) = lu.split_at_mut((i + 1) * N);
        let coeffs = lu_column_mut::<N>(left, i);
        for r in i + 1..N {
            coeffs[r] *= inv_diag;
        }
        let coeffs = &*coeffs;
        for c in 0..N - 1 - i {
            let column = lu_column_mut::<N>(right, c);
            let a = -column[i];
            for r in i + 1..N {
                column[r] = a * coeffs[r] + column[r];
            }
        }
    }
}

/// `solve_lower_triangular_with_diag_mut(b, 1.0)`'s steps from `from` on, on a column-major
/// `N × N` factorization: `b[i + 1..] += -b[i] · L[i + 1.., i]` (nalgebra's `coeff = b[i] / 1`,
/// exact).
fn lu_solve_lower_fixed<const N: usize>(lu: &[Real], b: &mut [Real; N], from: usize) {
    for i in from..N.saturating_sub(1) {
        let column = lu_column::<N>(lu, i);
        let a = -b[i];
        for r in i + 1..N {
            b[r] = a * column[r] + b[r];
        }
    }
}

/// `solve_upper_triangular_mut(b)` on one column of a column-major `N × N` factorization: from
/// the last row up, `b[i] /= U[i, i]` then `b[..i] += -b[i] · U[..i, i]`; `false` (with `b` as
/// far as it got) at a zero pivot.
fn lu_solve_upper_fixed<const N: usize>(lu: &[Real], b: &mut [Real; N]) -> bool {
    for i in (0..N).rev() {
        let column = lu_column::<N>(lu, i);
        let diag = column[i];
        if diag == 0.0 {
            return false;
        }
        let coeff = b[i] / diag;
        b[i] = coeff;
        let a = -coeff;
        for r in 0..i {
            b[r] = a * column[r] + b[r];
        }
    }
    true
}

impl MassMatrixLu {
    /// Factorizes the leading `dim × dim` block of `m`: what
    /// `LU::new(m.view((0, 0), (dim, dim)).into_owned())` computes, into the kept buffers.
    pub fn factorize(&mut self, m: &DMatrix<Real>, dim: usize) {
        if self.lu.shape() != (dim, dim) {
            self.lu = DMatrix::zeros(dim, dim);
        }
        if dim == m.nrows() {
            self.lu.as_mut_slice().copy_from_slice(m.as_slice());
        } else {
            self.lu.copy_from(&m.view((0, 0), (dim, dim)));
        }
        self.swaps.clear();

        match dim {
            6 => lu_factorize_fixed::<6>(self.lu.as_mut_slice(), &mut self.swaps),
            7 => lu_factorize_fixed::<7>(self.lu.as_mut_slice(), &mut self.swaps),
            _ => {
                // `LU::new`'s loop, with nalgebra's steps.
                let matrix = &mut self.lu;
                for i in 0..dim {
                    let piv = matrix.view_range(i.., i).icamax() + i;
                    let diag = matrix[(piv, i)];

                    if diag == 0.0 {
                        // No non-zero entries on this column.
                        continue;
                    }

                    if piv != i {
                        self.swaps.push((i, piv));
                        matrix.columns_range_mut(..i).swap_rows(i, piv);
                        na::linalg::gauss_step_swap(matrix, diag, i, piv);
                    } else {
                        na::linalg::gauss_step(matrix, diag, i);
                    }
                }
            }
        }

        // Over the whole factorization (`U` too): one pass without branches.
        self.is_finite = self
            .lu
            .as_slice()
            .iter()
            .fold(true, |finite, x| finite & x.is_finite());
    }

    /// The factorized matrix's dimension.
    pub fn dim(&self) -> usize {
        self.lu.nrows()
    }

    /// `L` and `U` in one matrix, as [`LU`](na::LU) keeps them internally.
    pub fn lu_internal(&self) -> &DMatrix<Real> {
        &self.lu
    }

    /// Solves `A x = b` in place (`b` becomes `x`), as `LU::solve_mut`: the row swaps, then the
    /// unit lower and the upper triangular solves (nalgebra's). Returns `false` if `U` is
    /// singular.
    pub fn solve_mut<R2: na::Dim, C2: na::Dim, S2>(
        &self,
        b: &mut na::Matrix<Real, R2, C2, S2>,
    ) -> bool
    where
        S2: StorageMut<Real, R2, C2>,
        na::constraint::ShapeConstraint: na::constraint::SameNumberOfRows<R2, Dyn>,
    {
        assert_eq!(
            self.lu.nrows(),
            b.nrows(),
            "LU solve matrix dimension mismatch."
        );
        for &(i, piv) in &self.swaps {
            b.swap_rows(i, piv);
        }
        let _ = self.lu.solve_lower_triangular_with_diag_mut(b, 1.0);
        self.lu.solve_upper_triangular_mut(b)
    }

    /// [`MassMatrixLu::solve_mut`] for one contiguous column, bit for bit.
    pub fn solve_column_mut(&self, b: &mut [Real]) -> bool {
        assert_eq!(
            self.lu.nrows(),
            b.len(),
            "LU solve matrix dimension mismatch."
        );
        for &(i, piv) in &self.swaps {
            b.swap(i, piv);
        }
        self.solve_lower_and_upper(b, 0)
    }

    /// Writes `A⁻¹ e_k` into `b` (the `k`-th unit vector solved, as `solve_mut` on `b = e_k`
    /// solves it, bit for bit). The row swaps move the one of `e_k` to a row `p`, and the unit
    /// lower triangular solve's steps before `p` scale the columns of `L` by the zeros above
    /// it: they add `-0 · L[j, i] = ±0` to entries that are `+0` or the one, which changes
    /// none of them (for a finite `L`; a factorization with a non-finite entry takes the
    /// full solve). So that solve starts at row `p`.
    pub fn solve_unit_mut(&self, k: usize, b: &mut [Real]) -> bool {
        assert_eq!(
            self.lu.nrows(),
            b.len(),
            "LU solve matrix dimension mismatch."
        );
        b.fill(0.0);
        // Where the swaps take row `k`.
        let mut p = k;
        for &(i, piv) in &self.swaps {
            if p == i {
                p = piv;
            } else if p == piv {
                p = i;
            }
        }
        b[p] = 1.0;
        self.solve_lower_and_upper(b, if self.is_finite { p } else { 0 })
    }

    /// The lower triangular solve's steps from `from` on, then the upper triangular solve.
    fn solve_lower_and_upper(&self, b: &mut [Real], from: usize) -> bool {
        let lu = self.lu.as_slice();
        match b.len() {
            6 => {
                let b: &mut [Real; 6] = b.try_into().unwrap();
                lu_solve_lower_fixed::<6>(lu, b, from);
                lu_solve_upper_fixed::<6>(lu, b)
            }
            7 => {
                let b: &mut [Real; 7] = b.try_into().unwrap();
                lu_solve_lower_fixed::<7>(lu, b, from);
                lu_solve_upper_fixed::<7>(lu, b)
            }
            dim => {
                let mut b = na::DVectorViewMut::from_slice(b, dim);
                let _ = self
                    .lu
                    .view_range(from.., from..)
                    .solve_lower_triangular_with_diag_mut(&mut b.rows_range_mut(from..), 1.0);
                self.lu.solve_upper_triangular_mut(&mut b)
            }
        }
    }
}

/// The vectors of [`Multibody`]'s energy guard on the implicit Coriolis term (the
/// generalized forces, their position part, the velocities, forces and accelerations in the
/// factorization's order, and two products with the mass matrix), kept from step to step so
/// that a guarded step allocates nothing.
#[derive(Clone, Debug)]
struct EnergyGuardWorkspace {
    gen_forces: DVector,
    pos_forces: DVector,
    v: DVector,
    f: DVector,
    f_pos: DVector,
    a: DVector,
    m_a: DVector,
    m_v: DVector,
}

impl Default for EnergyGuardWorkspace {
    fn default() -> Self {
        let empty = || DVector::zeros(0);
        Self {
            gen_forces: empty(),
            pos_forces: empty(),
            v: empty(),
            f: empty(),
            f_pos: empty(),
            a: empty(),
            m_a: empty(),
            m_v: empty(),
        }
    }
}

/// `dst ← src`, reallocating `dst` only if its length differs.
fn copy_into(dst: &mut DVector, src: &DVector) {
    if dst.nrows() == src.nrows() {
        dst.copy_from(src);
    } else {
        *dst = src.clone();
    }
}

/// `v ← 0` of length `n`, reallocating `v` only if its length differs.
fn zero_into(v: &mut DVector, n: usize) {
    if v.nrows() == n {
        v.as_mut_slice().fill(0.0);
    } else {
        *v = DVector::zeros(n);
    }
}

/// A holonomic coupling between two generalized coordinates of a single
/// [`Multibody`], `q2 = coeff · q1 + offset`, enforced as a velocity-level
/// equality constraint. This is how MuJoCo's `<equality><joint>` (a polynomial
/// joint-to-joint coupling) is represented for the linear (first-order) case —
/// e.g. the robotiq gripper's two driver joints moving together.
#[cfg_attr(feature = "serde-serialize", derive(Serialize, Deserialize))]
#[derive(Copy, Clone, Debug)]
pub struct MultibodyDofCoupling {
    /// Internal id of the link owning the first joint.
    pub link1: usize,
    /// Local free-DoF index of the coupled DoF within `link1` (its position in
    /// that link's slice of the generalized vectors).
    pub dof1: usize,
    /// Spatial-coordinate axis (`0..6`) of `link1`'s coupled DoF, used to read
    /// its generalized position from the joint coords.
    pub axis1: usize,
    /// Internal id of the link owning the second joint.
    pub link2: usize,
    /// Local free-DoF index of the coupled DoF within `link2`.
    pub dof2: usize,
    /// Spatial-coordinate axis (`0..6`) of `link2`'s coupled DoF.
    pub axis2: usize,
    /// Linear coupling coefficient: the constraint is `q2 − coeff·q1 − offset = 0`.
    pub coeff: Real,
    /// Constant offset of the coupling.
    pub offset: Real,
}

/// What [`Multibody::forward_kinematics`] reads of one link: its structure, its joint frames and
/// coordinates, and its rigid-body's type and local centre of mass. Two calls with equal
/// snapshots of every link (and the same number of DoFs) compute the same link poses, shifts
/// and body Jacobians.
#[derive(Copy, Clone, Debug, PartialEq)]
struct ForwardKinematicsInput {
    rigid_body: RigidBodyHandle,
    parent_internal_id: usize,
    assembly_id: usize,
    locked_axes: u8,
    local_frame1: Pose,
    local_frame2: Pose,
    coords: SpatialVector,
    joint_rot: Rotation,
    body_type: Option<RigidBodyType>,
    local_com: Vector,
}

impl ForwardKinematicsInput {
    fn new(link: &MultibodyLink, bodies: &RigidBodySet) -> Self {
        let rb = bodies.get(link.rigid_body);
        Self {
            rigid_body: link.rigid_body,
            parent_internal_id: link.parent_internal_id,
            assembly_id: link.assembly_id,
            locked_axes: link.joint.data.locked_axes.bits(),
            local_frame1: link.joint.data.local_frame1,
            local_frame2: link.joint.data.local_frame2,
            coords: link.joint.coords,
            joint_rot: link.joint.joint_rot,
            body_type: rb.map(|rb| rb.body_type),
            local_com: rb.map_or(Vector::ZERO, |rb| rb.mprops.local_mprops.local_com),
        }
    }
}

/// An articulated body simulated using the reduced-coordinates approach.
#[cfg_attr(feature = "serde-serialize", derive(Serialize, Deserialize))]
#[derive(Clone, Debug)]
pub struct Multibody {
    // TODO: serialization: skip the workspace fields.
    pub(crate) links: MultibodyLinkVec,
    pub(crate) velocities: DVector,
    pub(crate) damping: DVector,
    /// Per-DoF reflected rotor inertia (matches MuJoCo’s concept of `armature`).
    pub(crate) armature: DVector,
    /// Per-DoF dry joint friction (matches MuJoCo’s `frictionloss`).
    pub(crate) frictions: DVector,
    pub(crate) accelerations: DVector,

    body_jacobians: Vec<Jacobian<Real>>,
    // NOTE: the mass matrices are dimensioned based on the non-kinematic degrees of
    //       freedoms only. The `Self::augmented_mass_permutation` sequence can be used to
    //       move dofs from/to a format that matches the augmented mass.
    // TODO: use sparse matrices?
    augmented_mass: DMatrix<Real>,
    inv_augmented_mass: MassMatrixLu,
    // The indexing sequence for moving all kinematics degrees of
    // freedoms to the end of the generalized coordinates vector.
    augmented_mass_indices: IndexSequence,

    acc_augmented_mass: DMatrix<Real>,
    acc_inv_augmented_mass: MassMatrixLu,

    ndofs: usize,
    pub(crate) root_is_dynamic: bool,
    pub(crate) solver_id: u32,
    self_contacts_enabled: bool,
    /// Holonomic couplings between two of this multibody's generalized
    /// coordinates (`q2 = coeff·q1 + offset`), e.g. MuJoCo's
    /// `<equality><joint>`. Resolved as velocity constraints each step.
    couplings: Vec<MultibodyDofCoupling>,

    /*
     * Workspaces.
     */
    workspace: MultibodyWorkspace,
    coriolis_v: Vec<OMatrix<Real, Dim, Dyn>>,
    coriolis_w: Vec<OMatrix<Real, AngDim, Dyn>>,
    i_coriolis_dt: Jacobian<Real>,
    /// The inputs of the last forward kinematics, one per link (empty when unknown): see
    /// [`Multibody::forward_kinematics_if_changed`].
    #[cfg_attr(feature = "serde-serialize", serde(skip))]
    fk_inputs: Vec<ForwardKinematicsInput>,
    /// The energy guard's vectors: see [`EnergyGuardWorkspace`].
    #[cfg_attr(feature = "serde-serialize", serde(skip))]
    energy_guard: EnergyGuardWorkspace,
}
impl Default for Multibody {
    fn default() -> Self {
        Multibody::new()
    }
}

impl Multibody {
    /// Creates a new multibody with no link.
    pub fn new() -> Self {
        Self::with_self_contacts(true)
    }

    pub(crate) fn with_self_contacts(self_contacts_enabled: bool) -> Self {
        Multibody {
            links: MultibodyLinkVec(Vec::new()),
            velocities: DVector::zeros(0),
            damping: DVector::zeros(0),
            armature: DVector::zeros(0),
            frictions: DVector::zeros(0),
            accelerations: DVector::zeros(0),
            body_jacobians: Vec::new(),
            augmented_mass: DMatrix::zeros(0, 0),
            inv_augmented_mass: MassMatrixLu::default(),
            acc_augmented_mass: DMatrix::zeros(0, 0),
            acc_inv_augmented_mass: MassMatrixLu::default(),
            augmented_mass_indices: IndexSequence::new(),
            ndofs: 0,
            solver_id: 0,
            workspace: MultibodyWorkspace::new(),
            coriolis_v: Vec::new(),
            coriolis_w: Vec::new(),
            i_coriolis_dt: Jacobian::zeros(0),
            root_is_dynamic: false,
            self_contacts_enabled,
            couplings: Vec::new(),
            fk_inputs: Vec::new(),
            energy_guard: EnergyGuardWorkspace::default(),
            // solver_workspace: Some(SolverWorkspace::new()),
        }
    }

    pub(crate) fn with_root(handle: RigidBodyHandle, self_contacts_enabled: bool) -> Self {
        let mut mb = Multibody::with_self_contacts(self_contacts_enabled);
        // NOTE: we have no way of knowing if the root in fixed at this point, so
        //       we mark it as dynamic and will fix later with `Self::update_root_type`.
        mb.root_is_dynamic = true;
        let joint = MultibodyJoint::free(Pose::IDENTITY);
        mb.add_link(None, joint, handle);
        mb
    }

    pub(crate) fn remove_link(self, to_remove: usize, joint_only: bool) -> Vec<Multibody> {
        let mut result = vec![];
        let mut link2mb = vec![usize::MAX; self.links.len()];
        let mut link_id2new_id = vec![usize::MAX; self.links.len()];
        // Links whose joint is replaced by a fixed one: their DoFs no longer exist.
        let mut joint_replaced = vec![false; self.links.len()];

        // Split multibody and update the set of links and ndofs.
        for (i, mut link) in self.links.0.into_iter().enumerate() {
            let is_new_root = i == 0
                || !joint_only && link.parent_internal_id == to_remove
                || joint_only && i == to_remove;

            if !joint_only && i == to_remove {
                continue;
            } else if is_new_root {
                link2mb[i] = result.len();
                result.push(Multibody::with_self_contacts(self.self_contacts_enabled));
            } else {
                link2mb[i] = link2mb[link.parent_internal_id]
            }

            let curr_mb = &mut result[link2mb[i]];
            link_id2new_id[i] = curr_mb.links.len();

            if is_new_root {
                let joint = MultibodyJoint::fixed(*link.local_to_world());
                link.joint = joint;
                joint_replaced[i] = true;
            }

            curr_mb.ndofs += link.joint().ndofs();
            curr_mb.links.push(link);
        }

        // Adjust all the internal ids, and copy the data from the
        // previous multibody to the new one.
        for mb in &mut result {
            mb.grow_buffers(mb.ndofs, mb.links.len());
            mb.workspace.resize(mb.links.len(), mb.ndofs);

            let mut assembly_id = 0;
            for (i, link) in mb.links.iter_mut().enumerate() {
                let link_ndofs = link.joint().ndofs();
                mb.velocities
                    .rows_mut(assembly_id, link_ndofs)
                    .copy_from(&self.velocities.rows(link.assembly_id, link_ndofs));
                mb.damping
                    .rows_mut(assembly_id, link_ndofs)
                    .copy_from(&self.damping.rows(link.assembly_id, link_ndofs));
                mb.armature
                    .rows_mut(assembly_id, link_ndofs)
                    .copy_from(&self.armature.rows(link.assembly_id, link_ndofs));
                mb.frictions
                    .rows_mut(assembly_id, link_ndofs)
                    .copy_from(&self.frictions.rows(link.assembly_id, link_ndofs));
                mb.accelerations
                    .rows_mut(assembly_id, link_ndofs)
                    .copy_from(&self.accelerations.rows(link.assembly_id, link_ndofs));

                link.internal_id = i;
                link.assembly_id = assembly_id;

                // NOTE: for the root, the current`link.parent_internal_id` is invalid since that
                //       parent lies in a different multibody now.
                link.parent_internal_id = if i != 0 {
                    link_id2new_id[link.parent_internal_id]
                } else {
                    0
                };
                assembly_id += link_ndofs;
            }
        }

        // Keep the couplings whose DoFs still exist and ended up in the same multibody.
        for coupling in &self.couplings {
            let (l1, l2) = (coupling.link1, coupling.link2);
            let kept = |l: usize| link_id2new_id[l] != usize::MAX && !joint_replaced[l];
            if kept(l1) && kept(l2) && link2mb[l1] == link2mb[l2] {
                result[link2mb[l1]].couplings.push(MultibodyDofCoupling {
                    link1: link_id2new_id[l1],
                    link2: link_id2new_id[l2],
                    ..*coupling
                });
            }
        }

        result
    }

    pub(crate) fn append(&mut self, mut rhs: Multibody, parent: usize, joint: MultibodyJoint) {
        let joint_ndofs = joint.ndofs();
        let rhs_root_ndofs = rhs.links[0].joint.ndofs();
        let ndofs_before_append = self.velocities.len();
        let base_internal_id = self.links.len();
        // Values for rhs will be copied into the buffers of `self` starting at this index.
        let rhs_copy_shift = ndofs_before_append + joint_ndofs;
        // Number of dofs to copy from rhs. The root’s dofs isn’t included because it will be
        // replaced by `joint`.
        let rhs_copy_ndofs = rhs.ndofs - rhs_root_ndofs;

        // Adjust the ids of all the rhs links except the first one.
        for link in &mut rhs.links.0[1..] {
            link.assembly_id =
                (link.assembly_id + ndofs_before_append + joint_ndofs) - rhs_root_ndofs;
            link.internal_id += base_internal_id;
            link.parent_internal_id += base_internal_id;
        }

        // Adjust the first link.
        {
            rhs.links[0].joint = joint;
            rhs.links[0].assembly_id = ndofs_before_append;
            rhs.links[0].internal_id = base_internal_id;
            rhs.links[0].parent_internal_id = parent;
        }

        // Grow buffers then append data from rhs.
        self.grow_buffers(rhs_copy_ndofs + joint_ndofs, rhs.links.len());

        if rhs_copy_ndofs > 0 {
            self.velocities
                .rows_mut(rhs_copy_shift, rhs_copy_ndofs)
                .copy_from(&rhs.velocities.rows(rhs_root_ndofs, rhs_copy_ndofs));
            self.damping
                .rows_mut(rhs_copy_shift, rhs_copy_ndofs)
                .copy_from(&rhs.damping.rows(rhs_root_ndofs, rhs_copy_ndofs));
            self.armature
                .rows_mut(rhs_copy_shift, rhs_copy_ndofs)
                .copy_from(&rhs.armature.rows(rhs_root_ndofs, rhs_copy_ndofs));
            self.frictions
                .rows_mut(rhs_copy_shift, rhs_copy_ndofs)
                .copy_from(&rhs.frictions.rows(rhs_root_ndofs, rhs_copy_ndofs));
            self.accelerations
                .rows_mut(rhs_copy_shift, rhs_copy_ndofs)
                .copy_from(&rhs.accelerations.rows(rhs_root_ndofs, rhs_copy_ndofs));
        }

        // Set the default damping for the new joint.
        rhs.links[0]
            .joint
            .default_damping(&mut self.damping.rows_mut(ndofs_before_append, joint_ndofs));

        self.links.append(&mut rhs.links);
        self.ndofs = self.velocities.len();
        self.workspace.resize(self.links.len(), self.ndofs);

        // The rhs couplings follow its links, except the ones on its root whose joint was replaced.
        self.couplings.extend(
            rhs.couplings
                .iter()
                .filter(|c| c.link1 != 0 && c.link2 != 0)
                .map(|c| MultibodyDofCoupling {
                    link1: c.link1 + base_internal_id,
                    link2: c.link2 + base_internal_id,
                    ..*c
                }),
        );
        // Self-contacts stay disabled for the links of a multibody that had them disabled.
        self.self_contacts_enabled &= rhs.self_contacts_enabled;
    }

    /// Whether self-contacts are enabled on this multibody.
    ///
    /// If set to `false` no two link from this multibody can generate contacts, even
    /// if the contact is enabled on the individual joint with [`GenericJoint::contacts_enabled`].
    pub fn self_contacts_enabled(&self) -> bool {
        self.self_contacts_enabled
    }

    /// Sets whether self-contacts are enabled on this multibody.
    ///
    /// If set to `false` no two link from this multibody can generate contacts, even
    /// if the contact is enabled on the individual joint with [`GenericJoint::contacts_enabled`].
    pub fn set_self_contacts_enabled(&mut self, enabled: bool) {
        self.self_contacts_enabled = enabled;
    }

    /// The inverse augmented mass matrix of this multibody.
    pub fn inv_augmented_mass(&self) -> &MassMatrixLu {
        &self.inv_augmented_mass
    }

    /// The first link of this multibody.
    #[inline]
    pub fn root(&self) -> &MultibodyLink {
        &self.links[0]
    }

    /// Mutable reference to the first link of this multibody.
    #[inline]
    pub fn root_mut(&mut self) -> &mut MultibodyLink {
        &mut self.links[0]
    }

    /// Reference `i`-th multibody link of this multibody.
    ///
    /// Return `None` if there is less than `i + 1` multibody links.
    #[inline]
    pub fn link(&self, id: usize) -> Option<&MultibodyLink> {
        self.links.get(id)
    }

    /// Mutable reference to the multibody link with the given id.
    ///
    /// Return `None` if the given id does not identifies a multibody link part of `self`.
    #[inline]
    pub fn link_mut(&mut self, id: usize) -> Option<&mut MultibodyLink> {
        self.links.get_mut(id)
    }

    /// The number of links on this multibody.
    pub fn num_links(&self) -> usize {
        self.links.len()
    }

    /// Iterator through all the links of this multibody.
    ///
    /// All link are guaranteed to be yielded before its descendant.
    pub fn links(&self) -> impl Iterator<Item = &MultibodyLink> {
        self.links.iter()
    }

    /// Mutable iterator through all the links of this multibody.
    ///
    /// All link are guaranteed to be yielded before its descendant.
    pub fn links_mut(&mut self) -> impl Iterator<Item = &mut MultibodyLink> {
        self.links.iter_mut()
    }

    /// The vector of damping applied to this multibody.
    #[inline]
    pub fn damping(&self) -> &DVector {
        &self.damping
    }

    /// Mutable vector of damping applied to this multibody.
    #[inline]
    pub fn damping_mut(&mut self) -> &mut DVector {
        &mut self.damping
    }

    /// The vector of per-DoF armature (reflected rotor inertia) of this multibody: additional
    /// inertia added directly to the mass matrix, simulating the joint's own weight distribution.
    #[inline]
    pub fn armature(&self) -> &DVector {
        &self.armature
    }

    /// Mutable vector of per-DoF armature (reflected rotor inertia) of this
    /// multibody.
    #[inline]
    pub fn armature_mut(&mut self) -> &mut DVector {
        &mut self.armature
    }

    /// The vector of per-DoF dry joint friction (MuJoCo's `frictionloss`, in N
    /// or N·m): the largest force friction may generate on that DoF.
    #[inline]
    pub fn frictions(&self) -> &DVector {
        &self.frictions
    }

    /// Mutable vector of per-DoF dry joint friction of this multibody.
    #[inline]
    pub fn frictions_mut(&mut self) -> &mut DVector {
        &mut self.frictions
    }

    pub(crate) fn add_link(
        &mut self,
        parent: Option<usize>, // TODO: should be a RigidBodyHandle?
        dof: MultibodyJoint,
        body: RigidBodyHandle,
    ) -> &mut MultibodyLink {
        assert!(
            parent.is_none() || !self.links.is_empty(),
            "Multibody::build_body: invalid parent id."
        );

        /*
         * Compute the indices.
         */
        let assembly_id = self.velocities.len();
        let internal_id = self.links.len();

        /*
         * Grow the buffers.
         */
        let ndofs = dof.ndofs();
        self.grow_buffers(ndofs, 1);
        self.ndofs += ndofs;

        /*
         * Setup default damping.
         */
        dof.default_damping(&mut self.damping.rows_mut(assembly_id, ndofs));

        /*
         * Create the multibody.
         */
        let local_to_parent = dof.body_to_parent();
        let local_to_world;

        let parent_internal_id;
        if let Some(parent) = parent {
            parent_internal_id = parent;
            let parent_link = &mut self.links[parent_internal_id];
            local_to_world = parent_link.local_to_world * local_to_parent;
        } else {
            parent_internal_id = 0;
            local_to_world = local_to_parent;
        }

        let rb = MultibodyLink::new(
            body,
            internal_id,
            assembly_id,
            parent_internal_id,
            dof,
            local_to_world,
            local_to_parent,
        );

        self.links.push(rb);
        self.workspace.resize(self.links.len(), self.ndofs);

        &mut self.links[internal_id]
    }

    fn grow_buffers(&mut self, ndofs: usize, num_jacobians: usize) {
        let len = self.velocities.len();
        self.velocities.resize_vertically_mut(len + ndofs, 0.0);
        self.damping.resize_vertically_mut(len + ndofs, 0.0);
        self.armature.resize_vertically_mut(len + ndofs, 0.0);
        self.frictions.resize_vertically_mut(len + ndofs, 0.0);
        self.accelerations.resize_vertically_mut(len + ndofs, 0.0);
        self.body_jacobians
            .extend((0..num_jacobians).map(|_| Jacobian::zeros(0)));
    }

    pub(crate) fn update_acceleration(&mut self, dt: Real, bodies: &RigidBodySet) {
        if self.ndofs == 0 {
            return; // Nothing to do.
        }

        self.accelerations.as_mut_slice().fill(0.0);

        // If there is significant movement, the semi-implicit coriolis term
        // occasionally cause instabilities due to the matrix being near singular.
        // To prevent that, we enable a check that verifies the result and fallbacks
        // to the explicit term if needed
        let check_implicit_coriolis_divergence = dt * self.velocities.amax() >= 1.0e-3;
        // Generalized forces that derive from positions or external inputs
        // (gravity, user forces, spring position terms).
        // (Kept from step to step; zeroed here, and only read, when the check runs.)
        if check_implicit_coriolis_divergence {
            zero_into(&mut self.energy_guard.pos_forces, self.ndofs);
        }

        // Eqn 42 to 45
        for i in 0..self.links.len() {
            let link = &self.links[i];
            let rb = &bodies[link.rigid_body];

            let mut acc = RigidBodyVelocity::zero();

            if i != 0 {
                let parent_id = link.parent_internal_id;
                let parent_link = &self.links[parent_id];
                let parent_rb = &bodies[parent_link.rigid_body];

                acc += self.workspace.accs[parent_id];
                // The 2.0 originates from the two identical terms of Jdot (the terms become
                // identical once they are multiplied by the generalized velocities).
                acc.linvel += 2.0 * parent_rb.vels.angvel.gcross(link.joint_velocity.linvel);
                #[cfg(feature = "dim3")]
                {
                    acc.angvel += parent_rb.vels.angvel.cross(link.joint_velocity.angvel);
                }

                acc.linvel += parent_rb
                    .vels
                    .angvel
                    .gcross(parent_rb.vels.angvel.gcross(link.shift02));
                acc.linvel += self.workspace.accs[parent_id].angvel.gcross(link.shift02);
            }

            acc.linvel += rb.vels.angvel.gcross(rb.vels.angvel.gcross(link.shift23));
            acc.linvel += acc.angvel.gcross(link.shift23);

            self.workspace.accs[i] = acc;

            // TODO: should gyroscopic forces already be computed by the rigid-body itself
            //       (at the same time that we add the gravity force)?
            let gyroscopic;
            let rb_inertia = rb.mprops.effective_angular_inertia();
            let rb_mass = rb.mprops.effective_mass();

            #[cfg(feature = "dim3")]
            {
                let angvel = rb.vels.angvel;
                let inertia_times_angvel = rb_inertia * angvel;
                gyroscopic = angvel.cross(inertia_times_angvel);
            }
            #[cfg(feature = "dim2")]
            {
                gyroscopic = 0.0;
            }

            let external_forces = Force::new(
                rb.forces.force - rb_mass * acc.linvel,
                rb.forces.torque - gyroscopic - rb_inertia * acc.angvel,
            );
            let active = link.assembly_id + link.joint.ndofs();
            add_tr_product_column(
                &mut self.accelerations,
                active,
                &self.body_jacobians[i],
                external_forces.as_vector(),
            );

            if check_implicit_coriolis_divergence {
                let applied_forces = Force::new(rb.forces.force, rb.forces.torque);
                add_tr_product_column(
                    &mut self.energy_guard.pos_forces,
                    active,
                    &self.body_jacobians[i],
                    applied_forces.as_vector(),
                );
            }
        }

        self.accelerations
            .cmpy(-1.0, &self.damping, &self.velocities, 1.0);

        // Implicit joint springs: backward-Euler at `q⁺ = q + dt·v⁺` gives `-k·(q − rest) − k·dt·v⁺`,
        // with the `v⁺` part implicit via the `dt²·k` mass-matrix diagonal (see `update_mass_matrix`).
        // Consistency requires BOTH `-k·(q − rest)` and `-k·dt·v` here, else the spring is only semi-implicit.
        for li in 0..self.links.len() {
            let mut idx = self.links[li].assembly_id;
            let locked = self.links[li].joint.data.locked_axes.bits();
            for a in 0..SPATIAL_DIM {
                if (locked >> a) & 1 == 0 {
                    let k = self.links[li].joint.spring_stiffness[a];
                    if k != 0.0 {
                        let q = self.links[li].joint.coords[a];
                        let rest = self.links[li].joint.spring_ref[a];
                        let spring_pos_force = -k * (q - rest);
                        self.accelerations[idx] += spring_pos_force - k * dt * self.velocities[idx];
                        if check_implicit_coriolis_divergence {
                            self.energy_guard.pos_forces[idx] += spring_pos_force;
                        }
                    }
                    idx += 1;
                }
            }
        }

        // Snapshot the full generalized forces: the energy guard may need them
        // for a re-solve with the plain mass matrix.
        if check_implicit_coriolis_divergence {
            copy_into(&mut self.energy_guard.gen_forces, &self.accelerations);
        }

        self.augmented_mass_indices
            .with_rearranged_rows_mut(&mut self.accelerations, |accs| {
                self.acc_inv_augmented_mass
                    .solve_column_mut(accs.as_mut_slice());
            });

        if check_implicit_coriolis_divergence {
            let mut guard = core::mem::take(&mut self.energy_guard);
            self.free_velocity_energy_guard(dt, &mut guard);
            self.energy_guard = guard;
        }
    }

    // If the semi-implicit coriolis solve introduces more energy than the external
    // forces’ work, we recalculate without the coriolis term in the mass matrix.
    //
    // This operates by calculating the effective kinematic energy added by the
    // external forces after the solve with the semi-implicit mass matrix, and
    // compare it with the force’s work. If the energy delta exceeds a threshold
    // (indicating undesired/unrealistic energy injection), we fall back to re-solving
    // the forces effect but using only the mass matrix without the implicit coriolis
    // terms.
    fn free_velocity_energy_guard(&mut self, dt: Real, w: &mut EnergyGuardWorkspace) {
        let eff_dim = self.augmented_mass_indices.dim_after_removal(self.ndofs);
        if eff_dim == 0 {
            return;
        }

        // Move all quantities to the kinematic-reduced ordering of the
        // factorized matrices (no-op when there is no kinematic dof). Into the kept vectors,
        // with the same products as on new ones (`mul_to` is the `gemm` of `*`).
        copy_into(&mut w.v, &self.velocities);
        copy_into(&mut w.f, &w.gen_forces);
        copy_into(&mut w.f_pos, &w.pos_forces);
        self.augmented_mass_indices.rearrange_rows(&mut w.v, true);
        self.augmented_mass_indices.rearrange_rows(&mut w.f, true);
        self.augmented_mass_indices
            .rearrange_rows(&mut w.f_pos, true);

        let m = self.augmented_mass.view((0, 0), (eff_dim, eff_dim));
        let v = w.v.rows(0, eff_dim);
        let f = w.f.rows(0, eff_dim);
        let f_pos = w.f_pos.rows(0, eff_dim);

        let energy_delta_minus_work = {
            copy_into(&mut w.a, &self.accelerations);
            self.augmented_mass_indices.rearrange_rows(&mut w.a, true);
            let a = w.a.rows(0, eff_dim);
            if !a.iter().all(|x| x.is_finite()) {
                None
            } else {
                zero_into(&mut w.m_a, eff_dim);
                m.mul_to(&a, &mut w.m_a);
                let m_a = &w.m_a;
                let energy_delta = dt * v.dot(m_a) + 0.5 * dt * dt * a.dot(m_a);
                let work = dt * v.dot(&f) + 0.5 * dt * dt * a.dot(&f_pos);
                // Margin: a small fraction of the current kinetic energy to absorb
                // discretization error on healthy steps.
                zero_into(&mut w.m_v, eff_dim);
                m.mul_to(&v, &mut w.m_v);
                let kinetic_energy = 0.5 * v.dot(&w.m_v);
                let energy_margin = 1.0e-2 * kinetic_energy + 1.0e-8;
                Some(energy_delta - work - energy_margin)
            }
        };

        match energy_delta_minus_work {
            Some(excess) if excess <= 0.0 => (), // Implicit update didn’t introduce too much extra energy.
            _ => {
                // The implicit solve injected energy (or produced non-finite
                // values): fall back to the plain mass matrix.
                self.accelerations.copy_from(&w.gen_forces);
                self.augmented_mass_indices.with_rearranged_rows_mut(
                    &mut self.accelerations,
                    |accs| {
                        self.inv_augmented_mass.solve_mut(accs);
                    },
                );

                // Last-chance check: if all else fails, just clear the accelerations vector
                // instead of breaking the simulation. Hopefully it will get back to a
                // sane result in a close timestep.
                if !self.accelerations.as_slice().iter().all(|x| x.is_finite()) {
                    self.accelerations.as_mut_slice().fill(0.0);
                }
            }
        }
    }

    /// Computes the constant terms of the dynamics.
    #[profiling::function]
    pub(crate) fn update_velocities(&mut self, bodies: &mut RigidBodySet) {
        /*
         * Compute velocities.
         * NOTE: this is needed for kinematic bodies too.
         */
        let link = &mut self.links[0];
        let joint_velocity = link
            .joint
            .jacobian_mul_coordinates(&self.velocities.as_slice()[link.assembly_id..]);

        link.joint_velocity = joint_velocity;
        bodies.index_mut_internal(link.rigid_body).vels = link.joint_velocity;

        for i in 1..self.links.len() {
            let (link, parent_link) = self.links.get_mut_with_parent(i);
            let rb = &bodies[link.rigid_body];
            let parent_rb = &bodies[parent_link.rigid_body];

            let joint_velocity = link
                .joint
                .jacobian_mul_coordinates(&self.velocities.as_slice()[link.assembly_id..]);
            link.joint_velocity = joint_velocity.transformed(
                &(parent_link.local_to_world.rotation * link.joint.data.local_frame1.rotation),
            );
            let mut new_rb_vels = parent_rb.vels + link.joint_velocity;
            let shift = rb.mprops.world_com - parent_rb.mprops.world_com;
            new_rb_vels.linvel += parent_rb.vels.angvel.gcross(shift);
            new_rb_vels.linvel += link.joint_velocity.angvel.gcross(link.shift23);

            bodies.index_mut_internal(link.rigid_body).vels = new_rb_vels;
        }
    }

    fn update_body_jacobians(&mut self) {
        for i in 0..self.links.len() {
            let link = &self.links[i];

            if self.body_jacobians[i].ncols() != self.ndofs {
                // TODO: use a resize instead.
                self.body_jacobians[i] = Jacobian::zeros(self.ndofs);
            }

            let parent_to_world;

            if i != 0 {
                let parent_id = link.parent_internal_id;
                let parent_link = &self.links[parent_id];
                parent_to_world = parent_link.local_to_world;

                let (link_j, parent_j) = self.body_jacobians.index_mut_const(i, parent_id);
                link_j.as_mut_slice().copy_from_slice(parent_j.as_slice());

                {
                    // The parent's columns past its own DoFs are zero (assembly ids are
                    // parent-first): the product needs only the columns up to the parent's.
                    // `link_j_v += shift_tr · parent_j_w` on those columns.
                    let parent_active = parent_link.assembly_id + parent_link.joint.ndofs();
                    let shift_tr = vect_to_na(link.shift02).gcross_matrix_tr();
                    gemm_columns(
                        (link_j.as_mut_slice(), SPATIAL_DIM, 0),
                        1.0,
                        &shift_tr,
                        (parent_j.as_slice(), SPATIAL_DIM, DIM),
                        parent_active,
                        1.0,
                    );
                }
            } else {
                self.body_jacobians[i].as_mut_slice().fill(0.0);
                parent_to_world = Pose::IDENTITY;
            }

            let ndofs = link.joint.ndofs();
            let mut tmp = SMatrix::<Real, SPATIAL_DIM, SPATIAL_DIM>::zeros();
            let mut link_joint_j = tmp.columns_mut(0, ndofs);
            let mut link_j_part = self.body_jacobians[i].columns_mut(link.assembly_id, ndofs);
            link.joint.jacobian(
                &(parent_to_world.rotation * link.joint.data.local_frame1.rotation),
                &mut link_joint_j,
            );
            link_j_part += link_joint_j;

            {
                // `link_j_v += shift_tr · link_j_w` on the columns up to the link's own.
                let active = link.assembly_id + ndofs;
                let link_j = &mut self.body_jacobians[i];
                let shift_tr = vect_to_na(link.shift23).gcross_matrix_tr();
                for column in columns_mut(link_j.as_mut_slice(), SPATIAL_DIM, active) {
                    let (v, w) = column.split_at_mut(DIM);
                    gemv_column(v, 1.0, &shift_tr, w, 1.0);
                }
            }
        }
    }

    pub(crate) fn update_mass_matrix(&mut self, dt: Real, bodies: &RigidBodySet) {
        if self.ndofs == 0 {
            return; // Nothing to do.
        }

        if self.augmented_mass.ncols() != self.ndofs {
            // TODO: do a resize instead of a full reallocation.
            self.augmented_mass = DMatrix::zeros(self.ndofs, self.ndofs);
            self.acc_augmented_mass = DMatrix::zeros(self.ndofs, self.ndofs);
        } else {
            self.augmented_mass.as_mut_slice().fill(0.0);
            self.acc_augmented_mass.as_mut_slice().fill(0.0);
        }

        self.augmented_mass_indices.clear();

        // Resize coriolis workspaces if the link count or number of DOFs change.
        let coriolis_ndofs = self.coriolis_v.first().map(|m| m.ncols());
        if self.coriolis_v.len() != self.links.len() || coriolis_ndofs != Some(self.ndofs) {
            self.coriolis_v = vec![OMatrix::<Real, Dim, Dyn>::zeros(self.ndofs); self.links.len()];
            self.coriolis_w =
                vec![OMatrix::<Real, AngDim, Dyn>::zeros(self.ndofs); self.links.len()];
            self.i_coriolis_dt = Jacobian::zeros(self.ndofs);
        }

        let mut curr_assembly_id = 0;

        for i in 0..self.links.len() {
            let link = &self.links[i];
            let rb = &bodies[link.rigid_body];
            let rb_mass = rb.mprops.effective_mass();
            let rb_inertia = rb.mprops.effective_angular_inertia().into_matrix();
            let body_jacobian = &self.body_jacobians[i];

            // NOTE: the mass matrix index reordering operates on the assumption that the assembly
            //       ids are traversed in order. This assert is here to ensure the assumption always
            //       hold.
            assert_eq!(
                curr_assembly_id, link.assembly_id,
                "Internal error: contiguity assumption on assembly_id does not hold."
            );
            curr_assembly_id += link.joint.ndofs();

            if link.joint.kinematic {
                for k in link.assembly_id..link.assembly_id + link.joint.ndofs() {
                    self.augmented_mass_indices.remove(k);
                }
            } else {
                for k in link.assembly_id..link.assembly_id + link.joint.ndofs() {
                    self.augmented_mass_indices.keep(k);
                }
            }

            #[allow(unused_mut)] // mut is needed for 3D but not for 2D.
            let mut augmented_inertia = rb_inertia;

            #[cfg(feature = "dim3")]
            {
                // Derivative of gyroscopic forces.
                let gyroscopic_matrix = rb.vels.angvel.gcross_matrix() * rb_inertia
                    - (rb_inertia * rb.vels.angvel).gcross_matrix();

                augmented_inertia += gyroscopic_matrix * dt;
            }

            // The body's Jacobian columns past its own DoFs are zero (assembly ids are
            // parent-first), so only the leading `active` x `active` block of both matrices
            // receives anything from it.
            let active = link.assembly_id + link.joint.ndofs();
            #[allow(clippy::useless_conversion)] // Needed in 3D, no-op in 2D
            add_body_mass_quadforms(
                &mut self.augmented_mass,
                &mut self.acc_augmented_mass,
                body_jacobian,
                active,
                rb_mass,
                rb_inertia.into(),
                augmented_inertia.into(),
            );

            /*
             *
             * Coriolis matrix.
             *
             */
            let rb_j = &self.body_jacobians[i];

            let ndofs = link.joint.ndofs();

            if i != 0 {
                let parent_id = link.parent_internal_id;
                let parent_link = &self.links[parent_id];
                let parent_rb = &bodies[parent_link.rigid_body];
                let parent_j = &self.body_jacobians[parent_id];
                let parent_w = SimdAngVector::<Real>::from(parent_rb.vels.angvel).gcross_matrix();

                let (coriolis_v, parent_coriolis_v) = self.coriolis_v.index_mut2(i, parent_id);
                let (coriolis_w, parent_coriolis_w) = self.coriolis_w.index_mut2(i, parent_id);

                coriolis_v
                    .as_mut_slice()
                    .copy_from_slice(parent_coriolis_v.as_slice());
                coriolis_w
                    .as_mut_slice()
                    .copy_from_slice(parent_coriolis_w.as_slice());

                // [c1 - c0].gcross() * (JDot + JDot/u * qdot)"
                let shift_cross_tr = vect_to_na(link.shift02).gcross_matrix_tr();

                // JDot (but the 2.0 originates from the sum of two identical terms in JDot and JDot/u * gdot)
                let dvel_cross = vect_to_na(
                    rb.vels.angvel.gcross(link.shift02) + 2.0 * link.joint_velocity.linvel,
                )
                .gcross_matrix_tr();

                // JDot/u * qdot; the three terms multiply `parent_j_w`: one product of their sum.
                let parent_j_w_factor = dvel_cross
                    + vect_to_na(link.joint_velocity.linvel).gcross_matrix_tr()
                    + parent_w * shift_cross_tr;

                #[cfg(feature = "dim3")]
                let vel_wrt_joint_w = vect_to_na(link.joint_velocity.angvel).gcross_matrix();

                // JDot (but the 2.0 originates from the sum of two identical terms in JDot and JDot/u * gdot)
                let mut tmp1 = SMatrix::<Real, SPATIAL_DIM, SPATIAL_DIM>::zeros();
                let joint_columns = if link.joint.kinematic {
                    0..0
                } else {
                    let mut rb_joint_j = tmp1.columns_mut(0, ndofs);
                    link.joint.jacobian(
                        &(parent_link.local_to_world.rotation
                            * link.joint.data.local_frame1.rotation),
                        &mut rb_joint_j,
                    );
                    link.assembly_id..link.assembly_id + ndofs
                };

                // Column by column, each product as nalgebra's `gemm` of the whole leading
                // `active` columns would compute it (`gemv_column`); a column's products
                // read other matrices only, so their order across columns is free.
                let link_columns = columns_mut(coriolis_v.as_mut_slice(), DIM, active)
                    .zip(columns_mut(coriolis_w.as_mut_slice(), ANG_DIM, active))
                    .zip(columns(parent_coriolis_w.as_slice(), ANG_DIM, active))
                    .zip(columns(parent_j.as_slice(), SPATIAL_DIM, active))
                    .enumerate();
                for (j, (((cv, _cw), parent_cw), parent_jc)) in link_columns {
                    let parent_jw = &parent_jc[DIM..];
                    gemv_column(cv, 1.0, &shift_cross_tr, parent_cw, 1.0);
                    gemv_column(cv, 1.0, &parent_j_w_factor, parent_jw, 1.0);
                    #[cfg(feature = "dim3")]
                    gemv_column(_cw, -1.0, &vel_wrt_joint_w, parent_jw, 1.0);

                    // The link's own columns: `2 parent_w J_v` and `parent_w J_w` of its joint.
                    if joint_columns.contains(&j) {
                        let k = (j - link.assembly_id) * SPATIAL_DIM;
                        let rb_joint_jc = &tmp1.as_slice()[k..k + SPATIAL_DIM];
                        gemv_column(cv, 2.0, &parent_w, rb_joint_jc, 1.0);
                        #[cfg(feature = "dim3")]
                        gemv_column(_cw, 1.0, &parent_w, &rb_joint_jc[DIM..], 1.0);
                    }
                }
            } else {
                self.coriolis_v[i].as_mut_slice().fill(0.0);
                self.coriolis_w[i].as_mut_slice().fill(0.0);
            }

            let coriolis_v = &mut self.coriolis_v[i];
            let coriolis_w = &mut self.coriolis_w[i];

            // [c3 - c2].gcross() * (JDot + JDot/u * qdot)
            let shift_cross_tr = vect_to_na(link.shift23).gcross_matrix_tr();
            // JDot, and JDot/u * qdot: both multiply `rb_j_w`, one product of their sum.
            let dvel_cross = vect_to_na(rb.vels.angvel.gcross(link.shift23)).gcross_matrix_tr();
            let rb_j_w_factor = dvel_cross
                + SimdAngVector::<Real>::from(rb.vels.angvel).gcross_matrix() * shift_cross_tr;
            let rb_mass_dt = vect_to_na(rb_mass * dt);
            #[cfg(feature = "dim3")]
            let rb_inertia_na = mat_to_na(rb_inertia);

            // Column by column as above, then melded with the mass: the linear rows of
            // `i_coriolis_dt` are `coriolis_v` scaled row by row by the mass times dt, the
            // angular ones `dt · inertia · coriolis_w`.
            let link_columns = columns_mut(coriolis_v.as_mut_slice(), DIM, active)
                .zip(columns(coriolis_w.as_slice(), ANG_DIM, active))
                .zip(columns(rb_j.as_slice(), SPATIAL_DIM, active))
                .zip(columns_mut(
                    self.i_coriolis_dt.as_mut_slice(),
                    SPATIAL_DIM,
                    active,
                ));
            for (((cv, cw), rb_jc), out) in link_columns {
                gemv_column(cv, 1.0, &shift_cross_tr, cw, 1.0);
                gemv_column(cv, 1.0, &rb_j_w_factor, &rb_jc[DIM..], 1.0);
                for k in 0..DIM {
                    out[k] = cv[k] * rb_mass_dt[k];
                }
                #[cfg(feature = "dim3")]
                gemv_column(&mut out[DIM..], dt, &rb_inertia_na, cw, 0.0);
            }

            #[cfg(feature = "dim2")]
            {
                let mut i_coriolis_dt_w = self.i_coriolis_dt.fixed_rows_mut::<ANG_DIM>(DIM);
                // NOTE: this is just an axpy, but on row columns.
                i_coriolis_dt_w.zip_apply(coriolis_w, |o, x| *o = x * dt * rb_inertia);
            }

            // Columns past `active` of `rb_j` and of the Coriolis terms are zero, as above:
            // `acc_augmented_mass += rb_jᵀ · i_coriolis_dt` on the leading `active` block.
            add_tr_products::<SPATIAL_DIM>(
                &mut self.acc_augmented_mass,
                active,
                rb_j.as_slice(),
                self.i_coriolis_dt.as_slice(),
            );
        }

        /*
         * Damping and armature.
         *
         * Damping is a velocity-proportional force made implicit, so it adds
         * `dt · d` to the mass-matrix diagonal. Armature is a "reflected
         * rotor inertia" (additional inertia to account for the joint’s
         * mass and geometry itself): it adds to the diagonal directly.
         */
        for i in 0..self.ndofs {
            let diag = self.damping[i] * dt + self.armature[i];
            self.acc_augmented_mass[(i, i)] += diag;
            self.augmented_mass[(i, i)] += diag;
        }

        // Implicit joint springs: `dt²·k` on the mass-matrix diagonal (force term in `update_acceleration`)
        // keeps a stiff spring on a low-inertia link stable where an explicit position motor injects energy.
        // The spring lives on the link's `MultibodyJoint` so it travels with the link through topology changes.
        let dt2 = dt * dt;
        for li in 0..self.links.len() {
            let mut idx = self.links[li].assembly_id;
            let locked = self.links[li].joint.data.locked_axes.bits();
            for a in 0..SPATIAL_DIM {
                if (locked >> a) & 1 == 0 {
                    let k = self.links[li].joint.spring_stiffness[a];
                    if k != 0.0 {
                        let d = k * dt2;
                        self.acc_augmented_mass[(idx, idx)] += d;
                        self.augmented_mass[(idx, idx)] += d;
                    }
                    idx += 1;
                }
            }
        }

        let effective_dim = self
            .augmented_mass_indices
            .dim_after_removal(self.acc_augmented_mass.nrows());

        // PERF: since we clone the matrix anyway for LU, should be directly output
        //       a new matrix instead of applying permutations?
        self.augmented_mass_indices
            .rearrange_columns(&mut self.acc_augmented_mass, true);
        self.augmented_mass_indices
            .rearrange_columns(&mut self.augmented_mass, true);

        self.augmented_mass_indices
            .rearrange_rows(&mut self.acc_augmented_mass, true);
        self.augmented_mass_indices
            .rearrange_rows(&mut self.augmented_mass, true);

        // Into the factorizations' kept buffers (no allocation once the sizes are known).
        self.acc_inv_augmented_mass
            .factorize(&self.acc_augmented_mass, effective_dim);
        self.inv_augmented_mass
            .factorize(&self.augmented_mass, effective_dim);
    }

    /// Per-DoF inverse joint-space inertia `diag(M⁻¹)` at the current configuration, where `M`
    /// includes armature but excludes joint damping and springs — MuJoCo's `dof_invweight0`: the
    /// apparent inverse inertia at each DoF with all other DoFs free, including the articulated
    /// coupling. Re-runs forward kinematics and reassembles the mass matrix, so intended for
    /// occasional use (e.g. sizing `<joint springdamper>` springs at load time), not every step.
    pub fn dof_inverse_inertia(&mut self, bodies: &RigidBodySet) -> DVector {
        // Resolve the root joint type (a fixed base may still be a 6-DoF free root pre-collapse)
        // so `ndofs` is final, then assemble `M`. `dt = 0` drops the `dt·damping` and
        // `dt²·stiffness` diagonal terms, leaving exactly `M + armature`.
        self.forward_kinematics(bodies, false);
        self.update_mass_matrix(0.0, bodies);

        let n = self.ndofs;
        let mut out = DVector::zeros(n);
        if n == 0 {
            return out;
        }
        // `(M⁻¹)[i, i]` for each DoF: solve `M x = e_i` and read `x[i]`. The `inv_augmented_mass`
        // factorization lives in the kinematic-reduced ordering, so route the unit vector through
        // the same rearrangement the solver uses.
        let mut e = DVector::zeros(n);
        for i in 0..n {
            e.fill(0.0);
            e[i] = 1.0;
            self.augmented_mass_indices
                .with_rearranged_rows_mut(&mut e, |b| {
                    self.inv_augmented_mass.solve_mut(b);
                });
            out[i] = e[i];
        }
        out
    }

    /// Adds a holonomic coupling between two of this multibody's generalized
    /// coordinates (`q2 = coeff·q1 + offset`), enforced as a velocity-level
    /// equality constraint each step. See [`MultibodyDofCoupling`].
    pub fn add_dof_coupling(&mut self, coupling: MultibodyDofCoupling) {
        self.couplings.push(coupling);
    }

    /// The DoF couplings declared on this multibody.
    ///
    /// Couplings follow the multibody's topology changes (link insertions, merges and splits);
    /// a coupling is dropped once one of its DoFs no longer exists, or when its two DoFs end up
    /// in different multibodies.
    pub fn couplings(&self) -> &[MultibodyDofCoupling] {
        &self.couplings
    }

    /// Removes the `i`-th DoF coupling (in the order of [`Self::couplings`]) and returns it.
    ///
    /// Returns `None` if there is no such coupling. The couplings after it shift down by one.
    pub fn remove_dof_coupling(&mut self, i: usize) -> Option<MultibodyDofCoupling> {
        (i < self.couplings.len()).then(|| self.couplings.remove(i))
    }

    /// Keeps only the DoF couplings for which `f` returns `true`.
    pub fn retain_dof_couplings(&mut self, f: impl FnMut(&MultibodyDofCoupling) -> bool) {
        self.couplings.retain(f);
    }

    /// Removes all the DoF couplings of this multibody.
    pub fn clear_dof_couplings(&mut self) {
        self.couplings.clear();
    }

    /// The number of dry-friction rows `link_id`'s joint will emit: one per
    /// free DoF whose `frictionloss` entry is non-zero.
    pub(crate) fn num_friction_constraints(&self, link_id: usize) -> usize {
        let Some(link) = self.link(link_id) else {
            return 0;
        };
        let ndofs = link.joint().ndofs();
        (0..ndofs)
            .filter(|i| self.frictions[link.assembly_id + i] > 0.0)
            .count()
    }

    /// Number of coupling constraints "owned" by `owner_link` — couplings whose first joint
    /// (`link1`) is that link. Each coupling is generated once, by `link1` (which always has a
    /// free DoF and so is an active link in the solver island, unlike a possibly-fixed root).
    pub(crate) fn num_couplings_owned_by(&self, owner_link: usize) -> usize {
        self.couplings
            .iter()
            .filter(|c| c.link1 == owner_link)
            .count()
    }

    /// Generates the velocity constraints for the DoF couplings owned by `owner_link` into
    /// `out[..]`: each coupling `q2 = coeff·q1 + offset` is one bilateral constraint with jacobian
    /// `J = e_{q2} − coeff·e_{q1}` and a rhs pulling the position drift back to zero.
    pub(crate) fn coupling_velocity_constraints(
        &self,
        owner_link: usize,
        params: &IntegrationParameters,
        mut j_id: usize,
        jacobians: &mut DVector,
        out: &mut [GenericJointConstraint],
    ) -> usize {
        let ndofs = self.ndofs;
        let erp_inv_dt = SpringCoefficients::<Real>::joint_defaults().erp_inv_dt(params.dt);

        let mut i = 0;
        for c in self.couplings.iter().filter(|c| c.link1 == owner_link) {
            let g1 = self.links[c.link1].assembly_id + c.dof1;
            let g2 = self.links[c.link2].assembly_id + c.dof2;
            let q1 = self.links[c.link1].joint().coords()[c.axis1];
            let q2 = self.links[c.link2].joint().coords()[c.axis2];

            // Jacobian J = e_{g2} − coeff·e_{g1}, then WJ = M⁻¹ J.
            jacobians.rows_mut(j_id, ndofs * 2).fill(0.0);
            jacobians[j_id + g2] += 1.0;
            jacobians[j_id + g1] -= c.coeff;
            for k in 0..ndofs {
                jacobians[j_id + ndofs + k] = jacobians[j_id + k];
            }
            self.inv_augmented_mass
                .solve_mut(&mut jacobians.rows_mut(j_id + ndofs, ndofs));

            // lhs = Jᵀ M⁻¹ J = Σ J[k]·WJ[k]; only g1/g2 entries of J are nonzero.
            let lhs = jacobians[j_id + ndofs + g2] - c.coeff * jacobians[j_id + ndofs + g1];

            let drift = q2 - c.coeff * q1 - c.offset;

            out[i] = GenericJointConstraint {
                is_rigid_body1: false,
                solver_vel1: u32::MAX,
                ndofs1: 0,
                j_id1: 0,
                is_rigid_body2: false,
                solver_vel2: self.solver_id,
                ndofs2: ndofs,
                j_id2: j_id,
                joint_id: usize::MAX, // internal: no impulse writeback.
                impulse: 0.0,
                impulse_bounds: [-Real::MAX, Real::MAX],
                inv_lhs: crate::utils::inv(lhs),
                rhs: drift * erp_inv_dt,
                rhs_wo_bias: 0.0,
                cfm_coeff: 0.0,
                cfm_gain: 0.0,
                writeback_id: WritebackId::Dof(0),
            };

            j_id += 2 * ndofs;
            i += 1;
        }

        i
    }

    /// The generalized velocity at the multibody_joint of the given link.
    #[inline]
    pub fn joint_velocity(&self, link: &MultibodyLink) -> DVectorView<'_, Real> {
        let ndofs = link.joint().ndofs();
        DVectorView::from_slice(
            &self.velocities.as_slice()[link.assembly_id..link.assembly_id + ndofs],
            ndofs,
        )
    }

    /// The generalized accelerations of this multibodies.
    #[inline]
    pub fn generalized_acceleration(&self) -> DVectorView<'_, Real> {
        self.accelerations.rows(0, self.ndofs)
    }

    /// The generalized velocities of this multibodies.
    #[inline]
    pub fn generalized_velocity(&self) -> DVectorView<'_, Real> {
        self.velocities.rows(0, self.ndofs)
    }

    /// The body jacobian for link `link_id` calculated by the last call to [`Multibody::forward_kinematics`].
    #[inline]
    pub fn body_jacobian(&self, link_id: usize) -> &Jacobian<Real> {
        &self.body_jacobians[link_id]
    }

    /// The mutable generalized velocities of this multibodies.
    #[inline]
    pub fn generalized_velocity_mut(&mut self) -> DVectorViewMut<'_, Real> {
        self.velocities.rows_mut(0, self.ndofs)
    }

    #[inline]
    pub(crate) fn integrate(&mut self, dt: Real) {
        for rb in self.links.iter_mut() {
            rb.joint
                .integrate(dt, &self.velocities.as_slice()[rb.assembly_id..])
        }
    }

    /// Apply displacements, in generalized coordinates, to this multibody.
    ///
    /// Note this does **not** updates the link poses, only their generalized coordinates.
    /// To update the link poses and associated rigid-bodies, call [`Self::forward_kinematics`].
    pub fn apply_displacements(&mut self, disp: &[Real]) {
        for link in self.links.iter_mut() {
            link.joint.apply_displacement(&disp[link.assembly_id..])
        }
    }

    pub(crate) fn update_root_type(&mut self, bodies: &RigidBodySet, take_body_pose: bool) {
        if let Some(rb) = bodies.get(self.links[0].rigid_body) {
            if rb.is_dynamic() != self.root_is_dynamic {
                let root_pose = if take_body_pose {
                    *rb.position()
                } else {
                    self.links[0].local_to_world
                };

                if rb.is_dynamic() {
                    let free_joint = MultibodyJoint::free(root_pose);
                    let prev_root_ndofs = self.links[0].joint().ndofs();
                    self.links[0].joint = free_joint;
                    self.links[0].assembly_id = 0;
                    self.ndofs += SPATIAL_DIM;

                    self.velocities = self.velocities.clone().insert_rows(0, SPATIAL_DIM, 0.0);
                    self.damping = self.damping.clone().insert_rows(0, SPATIAL_DIM, 0.0);
                    self.armature = self.armature.clone().insert_rows(0, SPATIAL_DIM, 0.0);
                    self.frictions = self.frictions.clone().insert_rows(0, SPATIAL_DIM, 0.0);
                    self.accelerations =
                        self.accelerations.clone().insert_rows(0, SPATIAL_DIM, 0.0);

                    for link in &mut self.links[1..] {
                        link.assembly_id += SPATIAL_DIM - prev_root_ndofs;
                    }
                } else {
                    assert!(self.velocities.len() >= SPATIAL_DIM);
                    assert!(self.damping.len() >= SPATIAL_DIM);
                    assert!(self.armature.len() >= SPATIAL_DIM);
                    assert!(self.frictions.len() >= SPATIAL_DIM);
                    assert!(self.accelerations.len() >= SPATIAL_DIM);

                    let fixed_joint = MultibodyJoint::fixed(root_pose);
                    let prev_root_ndofs = self.links[0].joint().ndofs();
                    self.links[0].joint = fixed_joint;
                    self.links[0].assembly_id = 0;
                    self.ndofs -= prev_root_ndofs;

                    if self.ndofs == 0 {
                        self.velocities = DVector::zeros(0);
                        self.damping = DVector::zeros(0);
                        self.armature = DVector::zeros(0);
                        self.frictions = DVector::zeros(0);
                        self.accelerations = DVector::zeros(0);
                    } else {
                        self.velocities =
                            self.velocities.index((prev_root_ndofs.., 0)).into_owned();
                        self.damping = self.damping.index((prev_root_ndofs.., 0)).into_owned();
                        self.armature = self.armature.index((prev_root_ndofs.., 0)).into_owned();
                        self.frictions = self.frictions.index((prev_root_ndofs.., 0)).into_owned();
                        self.accelerations = self
                            .accelerations
                            .index((prev_root_ndofs.., 0))
                            .into_owned();
                    }

                    for link in &mut self.links[1..] {
                        link.assembly_id -= prev_root_ndofs;
                    }
                }

                self.root_is_dynamic = rb.is_dynamic();
            }

            // Make sure the positions are properly set to match the rigid-body’s.
            if take_body_pose {
                if self.links[0].joint.data.locked_axes.is_empty() {
                    self.links[0].joint.set_free_pos(*rb.position());
                } else {
                    self.links[0].joint.data.local_frame1 = *rb.position();
                }
            }
        }
    }

    /// Update the rigid-body poses based on this multibody joint poses.
    ///
    /// This is typically called after [`Self::forward_kinematics`] to apply the new joint poses
    /// to the rigid-bodies.
    pub fn update_rigid_bodies(&self, bodies: &mut RigidBodySet, update_mass_properties: bool) {
        self.update_rigid_bodies_internal(bodies, update_mass_properties, false, true)
    }

    pub(crate) fn update_rigid_bodies_internal(
        &self,
        bodies: &mut RigidBodySet,
        update_mass_properties: bool,
        update_next_positions_only: bool,
        change_tracking: bool,
    ) {
        // Handle the children. They all have a parent within this multibody.
        for link in self.links.iter() {
            let rb = if change_tracking {
                bodies.get_mut_internal_with_modification_tracking(link.rigid_body)
            } else {
                bodies.get_mut_internal(link.rigid_body)
            };

            if let Some(rb) = rb {
                rb.pos.next_position = link.local_to_world;

                if !update_next_positions_only {
                    rb.pos.position = link.local_to_world;
                }

                if update_mass_properties {
                    rb.mprops
                        .update_world_mass_properties(rb.body_type, &link.local_to_world);
                }
            }
        }
    }

    // TODO: make a version that doesn’t write back to bodies and doesn’t update the jacobians
    //       (i.e. just something used by the velocity solver’s small steps).
    /// Apply forward-kinematics to this multibody.
    ///
    /// This will update the [`MultibodyLink`] pose information as wall as the body jacobians.
    /// This will also ensure that the multibody has the proper number of degrees of freedom if
    /// its root node changed between dynamic and non-dynamic.
    ///
    /// Note that this does **not** update the poses of the [`RigidBody`] attached to the joints.
    /// Run [`Self::update_rigid_bodies`] to trigger that update.
    ///
    /// This method updates `self` with the result of the forward-kinematics operation.
    /// For a non-mutable version running forward kinematics on a single link, see
    /// [`Self::forward_kinematics_single_link`].
    ///
    /// ## Parameters
    /// - `bodies`: the set of rigid-bodies.
    /// - `read_root_pose_from_rigid_body`: if set to `true`, the root joint (either a fixed joint,
    ///   or a free joint) will have its pose set to its associated-rigid-body pose. Set this to `true`
    ///   when the root rigid-body pose has been modified and needs to affect the multibody.
    pub fn forward_kinematics(
        &mut self,
        bodies: &RigidBodySet,
        read_root_pose_from_rigid_body: bool,
    ) {
        // Be sure the degrees of freedom match and take the root position if needed.
        self.update_root_type(bodies, read_root_pose_from_rigid_body);

        // Special case for the root, which has no parent.
        {
            let link = &mut self.links[0];
            link.local_to_parent = link.joint.body_to_parent();
            link.local_to_world = link.local_to_parent;
        }

        // Handle the children. They all have a parent within this multibody.
        for i in 1..self.links.len() {
            let (link, parent_link) = self.links.get_mut_with_parent(i);

            link.local_to_parent = link.joint.body_to_parent();
            link.local_to_world = parent_link.local_to_world * link.local_to_parent;

            {
                let parent_rb = &bodies[parent_link.rigid_body];
                let link_rb = &bodies[link.rigid_body];
                let c0 = parent_link.local_to_world * parent_rb.mprops.local_mprops.local_com;
                let c2 = link.local_to_world * link.joint.data.local_frame2.translation;
                let c3 = link.local_to_world * link_rb.mprops.local_mprops.local_com;

                link.shift02 = c2 - c0;
                link.shift23 = c3 - c2;
            }

            assert_eq!(
                bodies[link.rigid_body].body_type,
                RigidBodyType::Dynamic,
                "A rigid-body that is not at the root of a multibody must be dynamic."
            );
        }

        /*
         * Compute body jacobians.
         */
        self.update_body_jacobians();

        self.fk_inputs.clear();
        self.fk_inputs.extend(
            self.links
                .iter()
                .map(|link| ForwardKinematicsInput::new(link, bodies)),
        );
    }

    /// [`Self::forward_kinematics`], unless nothing it reads changed since its last call: the
    /// links, their joints' frames and coordinates, their rigid-bodies' types and local centres
    /// of mass, and (with `read_root_pose_from_rigid_body`) the root rigid-body's pose. A
    /// skipped call would have computed the same values. Returns whether it ran.
    ///
    /// The physics pipeline calls this at the start of a step: the forward kinematics at the
    /// end of the previous step already matches the multibody unless the user changed it
    /// in between (moved a joint or the root, changed a frame or a mass).
    pub fn forward_kinematics_if_changed(
        &mut self,
        bodies: &RigidBodySet,
        read_root_pose_from_rigid_body: bool,
    ) -> bool {
        // The root's type and pose first: both are inputs of the comparison below.
        self.update_root_type(bodies, read_root_pose_from_rigid_body);
        let unchanged = self.fk_inputs.len() == self.links.len()
            && self
                .links
                .iter()
                .zip(&self.fk_inputs)
                .all(|(link, input)| ForwardKinematicsInput::new(link, bodies) == *input);
        if unchanged {
            return false;
        }
        self.forward_kinematics(bodies, read_root_pose_from_rigid_body);
        true
    }

    /// Computes the ids of all the links between the root and the link identified by `link_id`.
    pub fn kinematic_branch(&self, link_id: usize) -> Vec<usize> {
        let mut branch = vec![]; // Perf: avoid allocation.
        let mut curr_id = Some(link_id);

        while let Some(id) = curr_id {
            branch.push(id);
            curr_id = self.links[id].parent_id();
        }

        branch.reverse();
        branch
    }

    /// Apply forward-kinematics to compute the position of a single link of this multibody.
    ///
    /// If `out_jacobian` is `Some`, this will simultaneously compute the new jacobian of this link.
    /// If `displacement` is `Some`, the generalized position considered during transform propagation
    /// is the sum of the current position of `self` and this `displacement`.
    // TODO: this shares a lot of code with `forward_kinematics` and `update_body_jacobians`, except
    //       that we are only traversing a single kinematic chain. Could this be refactored?
    pub fn forward_kinematics_single_link(
        &self,
        bodies: &RigidBodySet,
        link_id: usize,
        displacement: Option<&[Real]>,
        out_jacobian: Option<&mut Jacobian<Real>>,
    ) -> Pose {
        let branch = self.kinematic_branch(link_id);
        self.forward_kinematics_single_branch(bodies, &branch, displacement, out_jacobian)
    }

    /// Apply forward-kinematics to compute the position of a single sorted branch of this multibody.
    ///
    /// The given `branch` must have the following properties:
    /// - It must be sorted, i.e., `branch[i] < branch[i + 1]`.
    /// - All the indices must be part of the same kinematic branch.
    /// - If a link is `branch[i]`, then `branch[i - 1]` must be its parent.
    ///
    /// In general, this method shouldn’t be used directly and [`Self::forward_kinematics_single_link`]
    /// should be preferred since it computes the branch indices automatically.
    ///
    /// If you want to calculate the branch indices manually, see [`Self::kinematic_branch`].
    ///
    /// If `out_jacobian` is `Some`, this will simultaneously compute the new jacobian of this branch.
    /// This represents the body jacobian for the last link in the branch.
    ///
    /// If `displacement` is `Some`, the generalized position considered during transform propagation
    /// is the sum of the current position of `self` and this `displacement`.
    // TODO: this shares a lot of code with `forward_kinematics` and `update_body_jacobians`, except
    //       that we are only traversing a single kinematic chain. Could this be refactored?
    #[profiling::function]
    pub fn forward_kinematics_single_branch(
        &self,
        bodies: &RigidBodySet,
        branch: &[usize],
        displacement: Option<&[Real]>,
        mut out_jacobian: Option<&mut Jacobian<Real>>,
    ) -> Pose {
        if let Some(out_jacobian) = out_jacobian.as_deref_mut() {
            if out_jacobian.ncols() != self.ndofs {
                *out_jacobian = Jacobian::zeros(self.ndofs);
            } else {
                out_jacobian.fill(0.0);
            }
        }

        let mut parent_link: Option<MultibodyLink> = None;

        for i in branch {
            let mut link = self.links[*i];

            if let Some(displacement) = displacement {
                link.joint
                    .apply_displacement(&displacement[link.assembly_id..]);
            }

            let parent_to_world;

            if let Some(parent_link) = parent_link {
                link.local_to_parent = link.joint.body_to_parent();
                link.local_to_world = parent_link.local_to_world * link.local_to_parent;

                {
                    let parent_rb = &bodies[parent_link.rigid_body];
                    let link_rb = &bodies[link.rigid_body];
                    let c0 = parent_link.local_to_world * parent_rb.mprops.local_mprops.local_com;
                    let c2 = link.local_to_world
                        * Vector::from(link.joint.data.local_frame2.translation);
                    let c3 = link.local_to_world * link_rb.mprops.local_mprops.local_com;

                    link.shift02 = c2 - c0;
                    link.shift23 = c3 - c2;
                }

                parent_to_world = parent_link.local_to_world;

                if let Some(out_jacobian) = out_jacobian.as_deref_mut() {
                    let (mut link_j_v, parent_j_w) =
                        out_jacobian.rows_range_pair_mut(0..DIM, DIM..DIM + ANG_DIM);
                    let shift_tr = vect_to_na(link.shift02).gcross_matrix_tr();
                    link_j_v.gemm(1.0, &shift_tr, &parent_j_w, 1.0);
                }
            } else {
                link.local_to_parent = link.joint.body_to_parent();
                link.local_to_world = link.local_to_parent;
                parent_to_world = Pose::IDENTITY;
            }

            if let Some(out_jacobian) = out_jacobian.as_deref_mut() {
                let ndofs = link.joint.ndofs();
                let mut tmp = SMatrix::<Real, SPATIAL_DIM, SPATIAL_DIM>::zeros();
                let mut link_joint_j = tmp.columns_mut(0, ndofs);
                let mut link_j_part = out_jacobian.columns_mut(link.assembly_id, ndofs);
                link.joint.jacobian(
                    &(parent_to_world.rotation * link.joint.data.local_frame1.rotation),
                    &mut link_joint_j,
                );
                link_j_part += link_joint_j;

                {
                    let (mut link_j_v, link_j_w) =
                        out_jacobian.rows_range_pair_mut(0..DIM, DIM..DIM + ANG_DIM);
                    let shift_tr = vect_to_na(link.shift23).gcross_matrix_tr();
                    link_j_v.gemm(1.0, &shift_tr, &link_j_w, 1.0);
                }
            }

            parent_link = Some(link);
        }

        parent_link
            .map(|link| link.local_to_world)
            .unwrap_or(Pose::IDENTITY)
    }

    /// The total number of freedoms of this multibody.
    #[inline]
    pub fn ndofs(&self) -> usize {
        self.ndofs
    }

    pub(crate) fn fill_jacobians(
        &self,
        link_id: usize,
        unit_force: Vector,
        unit_torque: AngVector,
        j_id: &mut usize,
        jacobians: &mut DVector,
    ) -> (Real, Real) {
        if self.ndofs == 0 {
            return (0.0, 0.0);
        }

        let wj_id = *j_id + self.ndofs;
        let force = Force {
            linear: unit_force,
            #[cfg(feature = "dim2")]
            angular: unit_torque,
            #[cfg(feature = "dim3")]
            angular: unit_torque,
        };

        let link = &self.links[link_id];
        let mut out_j = jacobians.rows_mut(*j_id, self.ndofs);
        self.body_jacobians[link.internal_id].tr_mul_to(force.as_vector(), &mut out_j);

        // TODO: Optimize with a copy_nonoverlapping?
        for i in 0..self.ndofs {
            jacobians[wj_id + i] = jacobians[*j_id + i];
        }

        {
            let mut out_invm_j = jacobians.rows_mut(wj_id, self.ndofs);
            self.augmented_mass_indices
                .with_rearranged_rows_mut(&mut out_invm_j, |out_invm_j| {
                    self.inv_augmented_mass.solve_mut(out_invm_j);
                });
        }

        let j = jacobians.rows(*j_id, self.ndofs);
        let invm_j = jacobians.rows(wj_id, self.ndofs);
        *j_id += self.ndofs * 2;

        (j.dot(&invm_j), j.dot(&self.generalized_velocity()))
    }

    /// Fills `jacobians` with the relative jacobian `J = J2ᵀ·f2 − J1ᵀ·f1` of two links of `self`, then `M⁻¹·J`
    /// (e.g. a loop closure). The difference must be explicit: per-link blocks lose the `J1ᵀ·W·J2` effective-mass
    /// coupling since both act on the same generalized velocities. Cancellation-vanished rows are zeroed so the solver skips them.
    pub(crate) fn fill_relative_jacobians(
        &self,
        link_id1: usize,
        unit_force1: Vector,
        unit_torque1: AngVector,
        link_id2: usize,
        unit_force2: Vector,
        unit_torque2: AngVector,
        j_id: &mut usize,
        jacobians: &mut DVector,
    ) {
        if self.ndofs == 0 {
            return;
        }

        let wj_id = *j_id + self.ndofs;
        let force1 = Force {
            linear: unit_force1,
            angular: unit_torque1,
        };
        let force2 = Force {
            linear: unit_force2,
            angular: unit_torque2,
        };

        let link1 = &self.links[link_id1];
        let link2 = &self.links[link_id2];

        {
            let jb1 = &self.body_jacobians[link1.internal_id];
            let jb2 = &self.body_jacobians[link2.internal_id];

            // Use the (overwritten below) W·J slot as workspace for J1ᵀ·f1.
            let (mut out_j, mut workspace) =
                jacobians.rows_range_pair_mut(*j_id..*j_id + self.ndofs, wj_id..wj_id + self.ndofs);
            jb2.tr_mul_to(force2.as_vector(), &mut out_j);
            jb1.tr_mul_to(force1.as_vector(), &mut workspace);
            out_j.axpy(-1.0, &workspace, 1.0);

            // Cancellation guard: the reference scale is the magnitude of the dot-product operands,
            // not their results (which may be pure cancellation noise when the direction isn’t
            // expressible by the dofs). Rows below ~1000·ε times that scale are noise, not a constraint.
            let scale_sq = jb1.norm_squared() * force1.as_vector().norm_squared()
                + jb2.norm_squared() * force2.as_vector().norm_squared();
            let eps = Real::EPSILON * 1.0e3;
            if out_j.norm_squared() <= eps * eps * scale_sq {
                out_j.fill(0.0);
            }
        }

        // TODO: Optimize with a copy_nonoverlapping?
        for i in 0..self.ndofs {
            jacobians[wj_id + i] = jacobians[*j_id + i];
        }

        {
            let mut out_invm_j = jacobians.rows_mut(wj_id, self.ndofs);
            self.augmented_mass_indices
                .with_rearranged_rows_mut(&mut out_invm_j, |out_invm_j| {
                    self.inv_augmented_mass.solve_mut(out_invm_j);
                });
        }

        *j_id += self.ndofs * 2;
    }
}

#[cfg_attr(feature = "serde-serialize", derive(Serialize, Deserialize))]
#[derive(Clone, Debug)]
struct IndexSequence {
    first_to_remove: u32,
    index_map: Vec<usize>,
}

impl IndexSequence {
    const NONE: u32 = u32::MAX;

    fn new() -> Self {
        Self {
            first_to_remove: Self::NONE,
            index_map: vec![],
        }
    }

    /// Index of the first removed dof, assuming there is one.
    fn start(&self) -> usize {
        self.first_to_remove as usize
    }

    fn clear(&mut self) {
        self.first_to_remove = Self::NONE;
        self.index_map.clear();
    }

    fn keep(&mut self, i: usize) {
        if self.first_to_remove == Self::NONE {
            // Nothing got removed yet. No need to register any
            // special indexing.
            return;
        }

        self.index_map.push(i);
    }

    fn remove(&mut self, i: usize) {
        if self.first_to_remove == Self::NONE {
            self.first_to_remove = i as u32;
        }
    }

    fn dim_after_removal(&self, original_dim: usize) -> usize {
        if self.first_to_remove == Self::NONE {
            original_dim
        } else {
            self.start() + self.index_map.len()
        }
    }

    fn rearrange_columns<R: na::Dim, C: na::Dim, S: StorageMut<Real, R, C>>(
        &self,
        mat: &mut na::Matrix<Real, R, C, S>,
        clear_removed: bool,
    ) {
        if self.first_to_remove == Self::NONE {
            // Nothing to rearrange.
            return;
        }

        for (target_shift, source) in self.index_map.iter().enumerate() {
            let target = self.start() + target_shift;
            let (mut target_col, source_col) = mat.columns_range_pair_mut(target, *source);
            target_col.copy_from(&source_col);
        }

        if clear_removed {
            mat.columns_range_mut(self.start() + self.index_map.len()..)
                .fill(0.0);
        }
    }

    fn rearrange_rows<R: na::Dim, C: na::Dim, S: StorageMut<Real, R, C>>(
        &self,
        mat: &mut na::Matrix<Real, R, C, S>,
        clear_removed: bool,
    ) {
        if self.first_to_remove == Self::NONE {
            // Nothing to rearrange.
            return;
        }

        for mut col in mat.column_iter_mut() {
            for (target_shift, source) in self.index_map.iter().enumerate() {
                let target = self.start() + target_shift;
                col[target] = col[*source];
            }

            if clear_removed {
                col.rows_range_mut(self.start() + self.index_map.len()..)
                    .fill(0.0);
            }
        }
    }

    fn inv_rearrange_rows<R: na::Dim, C: na::Dim, S: StorageMut<Real, R, C>>(
        &self,
        mat: &mut na::Matrix<Real, R, C, S>,
    ) {
        if self.first_to_remove == Self::NONE {
            // Nothing to rearrange.
            return;
        }

        for mut col in mat.column_iter_mut() {
            for (target_shift, source) in self.index_map.iter().enumerate().rev() {
                let target = self.start() + target_shift;
                col[*source] = col[target];
                col[target] = 0.0;
            }
        }
    }

    fn with_rearranged_rows_mut<C: na::Dim, S: StorageMut<Real, Dyn, C>>(
        &self,
        mat: &mut na::Matrix<Real, Dyn, C, S>,
        mut f: impl FnMut(&mut na::MatrixViewMut<Real, Dyn, C, S::RStride, S::CStride>),
    ) {
        self.rearrange_rows(mat, true);
        let effective_dim = self.dim_after_removal(mat.nrows());
        if effective_dim > 0 {
            f(&mut mat.rows_mut(0, effective_dim));
        }
        self.inv_rearrange_rows(mat);
    }
}

#[cfg(test)]
mod test {
    use super::IndexSequence;
    use crate::alloc_prelude::*;
    use crate::dynamics::{ImpulseJointSet, IslandManager};
    #[cfg(feature = "dim3")]
    use crate::math::Vector;
    use crate::math::{Real, SPATIAL_DIM};
    use crate::prelude::{
        ColliderSet, MultibodyJointHandle, MultibodyJointSet, RevoluteJoint, RigidBodyBuilder,
        RigidBodySet, SoftBodySet,
    };
    use na::{DVector, RowDVector};

    /// Deterministic, irregular values (no exact zeros, mixed signs and magnitudes).
    #[cfg(feature = "dim3")]
    fn irregular(k: usize) -> Real {
        let x = ((k * 37 + 11) as Real * 0.618_033_988_7).sin();
        x * (1.0 + (k % 5) as Real * 3.3) + 1.0e-3 * (k as Real).cos()
    }

    /// The column kernels give nalgebra's `gemm`, `gemm_tr` and `gemv_tr` bit for bit, on the
    /// shapes the multibody uses: 3 × 3 factors on the rows of 3 × n and 6 × n matrices (with
    /// the scalings and `beta = 0` it uses), and the transposed products of body Jacobians.
    #[cfg(feature = "dim3")]
    #[test]
    fn column_kernels_match_nalgebra_bit_for_bit() {
        use super::{Jacobian, add_tr_product_column, add_tr_products, gemm_columns, gemv_column};
        use na::{DMatrix, Matrix3, Matrix3xX, SVector};
        let bits = |m: &[Real]| m.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (n, active) = (7, 5);
        let a = Matrix3::from_fn(|r, c| irregular(100 + 3 * r + c));
        for (alpha, beta) in [
            (1.0, 1.0),
            (-1.0, 1.0),
            (2.0, 1.0),
            (1.0e-3, 0.0),
            (0.7, 1.3),
        ] {
            // 3 × n += a · (rows 3..6 of a 6 × n), as `coriolis_v += factor · J_w`.
            let x = Jacobian::<Real>::from_fn(n, |r, c| irregular(7 * r + c));
            let y0 = Matrix3xX::<Real>::from_fn(n, |r, c| irregular(50 + 5 * r + c));
            let mut expected = y0.clone();
            expected.columns_mut(0, active).gemm(
                alpha,
                &a,
                &x.fixed_rows::<3>(3).columns(0, active),
                beta,
            );
            let mut got = y0.clone();
            gemm_columns(
                (got.as_mut_slice(), 3, 0),
                alpha,
                &a,
                (x.as_slice(), 6, 3),
                active,
                beta,
            );
            assert_eq!(bits(got.as_slice()), bits(expected.as_slice()));

            // In place on one 6 × n matrix: rows 0..3 += a · rows 3..6.
            let mut expected = x.clone();
            let (mut v, w) = expected.rows_range_pair_mut(0..3, 3..6);
            v.columns_mut(0, active)
                .gemm(alpha, &a, &w.columns(0, active), beta);
            let mut got = x.clone();
            for column in got.as_mut_slice().chunks_exact_mut(6).take(active) {
                let (v, w) = column.split_at_mut(3);
                gemv_column(v, alpha, &a, w, beta);
            }
            assert_eq!(bits(got.as_slice()), bits(expected.as_slice()));
        }

        // acc += Jᵀ · B on the leading active × active block.
        let j = Jacobian::<Real>::from_fn(n, |r, c| irregular(200 + 7 * r + c));
        let b = Jacobian::<Real>::from_fn(n, |r, c| irregular(300 + 5 * r + c));
        let start = DMatrix::<Real>::from_fn(n, n, |r, c| irregular(400 + 11 * r + c));
        let mut expected = start.clone();
        expected.view_mut((0, 0), (active, active)).gemm_tr(
            1.0,
            &j.columns(0, active),
            &b.columns(0, active),
            1.0,
        );
        let mut got = start;
        add_tr_products::<6>(&mut got, active, j.as_slice(), b.as_slice());
        assert_eq!(bits(got.as_slice()), bits(expected.as_slice()));

        // y += Jᵀ f for a Jacobian whose columns past `active` are zero, with y zero there.
        let mut j = j;
        j.columns_mut(active, n - active).fill(0.0);
        let f = SVector::<Real, 6>::from_fn(|r, _| irregular(500 + r));
        let y0 = na::DVector::<Real>::from_fn(
            n,
            |r, _| if r < active { irregular(600 + r) } else { 0.0 },
        );
        let mut expected = y0.clone();
        expected.gemv_tr(1.0, &j, &f, 1.0);
        let mut got = y0;
        add_tr_product_column(&mut got, active, &j, &f);
        assert_eq!(bits(got.as_slice()), bits(expected.as_slice()));
    }

    /// The kept factorization gives nalgebra's `LU` bit for bit: its `L` and `U`, and its solves
    /// of vectors, matrices and unit vectors (the unit-vector solve skipping the zeros above
    /// the one), compared as bits so that a zero of the other sign fails. One factorization
    /// object is refilled for every case: sizes up and down, leading blocks of a larger matrix,
    /// pivoting, a zero column, blocks whose solutions have zeros of both signs, non-finite
    /// entries.
    #[test]
    fn mass_matrix_lu_matches_nalgebra_lu_bit_for_bit() {
        use super::MassMatrixLu;
        use na::{DMatrix, LU};
        let bits = |m: &[Real]| m.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let wave = |k: usize| ((k * 37 + 11) as Real * 0.618_033_988_7).sin();
        let mut cases: Vec<(DMatrix<Real>, usize)> = Vec::new();
        for n in [1, 2, 3, 5, 6, 7, 8] {
            // Symmetric positive definite, as a mass matrix.
            let b = DMatrix::<Real>::from_fn(n, n, |r, c| wave(100 + 9 * r + c));
            let spd = b.transpose() * &b + DMatrix::<Real>::identity(n, n) * 0.1;
            cases.push((spd.clone(), n));
            // The leading block of a larger matrix (DoFs removed at the end).
            if n > 2 {
                cases.push((spd, n - 2));
            }
            // Irregular, which pivots.
            cases.push((
                DMatrix::from_fn(n, n, |r, c| wave(7 * r + 3 * c) * (1.0 + r as Real)),
                n,
            ));
            // Block diagonal with a negative definite block: exact zeros in the solutions.
            cases.push((
                DMatrix::from_fn(n, n, |r, c| match (r < n / 2, c < n / 2) {
                    (true, true) => {
                        if r == c {
                            3.0
                        } else {
                            -0.5 * wave(r + c)
                        }
                    }
                    (false, false) => {
                        if r == c {
                            -2.0 - r as Real
                        } else {
                            0.25 * wave(r * c)
                        }
                    }
                    _ => 0.0,
                }),
                n,
            ));
        }
        // A zero column (skipped pivot) and non-finite entries.
        let mut zero_column = DMatrix::<Real>::from_fn(4, 4, |r, c| wave(50 + 4 * r + c));
        zero_column.column_mut(1).fill(0.0);
        cases.push((zero_column, 4));
        for bad in [Real::INFINITY, Real::NAN, Real::MIN_POSITIVE / 8.0] {
            let mut m = DMatrix::<Real>::from_fn(4, 4, |r, c| {
                wave(60 + 4 * r + c) + (r == c) as u8 as Real * 4.0
            });
            m[(2, 1)] = bad;
            cases.push((m.clone(), 4));
            m[(2, 1)] = 1.0;
            m.column_mut(0).scale_mut(bad);
            cases.push((m, 4));
        }

        let mut lu = MassMatrixLu::default();
        let (mut pivoted, mut signed_zeros, mut non_finite) = (false, false, false);
        for (m, dim) in &cases {
            let dim = *dim;
            lu.factorize(m, dim);
            let expected = LU::new(m.view((0, 0), (dim, dim)).into_owned());
            assert_eq!(lu.dim(), dim);
            pivoted |= !lu.swaps.is_empty();
            non_finite |= !lu.is_finite;

            // The factors.
            let factors = lu.lu_internal();
            let l = DMatrix::from_fn(dim, dim, |r, c| match r.cmp(&c) {
                core::cmp::Ordering::Greater => factors[(r, c)],
                core::cmp::Ordering::Equal => 1.0,
                core::cmp::Ordering::Less => 0.0,
            });
            let u = DMatrix::from_fn(dim, dim, |r, c| if r <= c { factors[(r, c)] } else { 0.0 });
            assert_eq!(bits(l.as_slice()), bits(expected.l().as_slice()));
            assert_eq!(bits(u.as_slice()), bits(expected.u().as_slice()));

            // A vector and a matrix.
            let x = DMatrix::<Real>::from_fn(dim, 3, |r, c| wave(200 + 3 * r + c));
            let (mut got, mut want) = (x.clone(), x.clone());
            assert_eq!(lu.solve_mut(&mut got), expected.solve_mut(&mut want));
            assert_eq!(bits(got.as_slice()), bits(want.as_slice()));

            // One column over slices, as the accelerations are solved.
            let mut got = x.column(0).into_owned();
            let mut want = got.clone();
            assert_eq!(
                lu.solve_column_mut(got.as_mut_slice()),
                expected.solve_mut(&mut want)
            );
            assert_eq!(bits(got.as_slice()), bits(want.as_slice()));

            // Each unit vector, as the joint constraints solve it: rows of a longer vector.
            for k in 0..dim {
                let mut want = na::DVector::<Real>::zeros(dim);
                want[k] = 1.0;
                let want_ok = expected.solve_mut(&mut want);
                let mut buffer = na::DVector::<Real>::from_element(dim + 3, -7.0);
                let got_ok = lu.solve_unit_mut(k, &mut buffer.as_mut_slice()[2..2 + dim]);
                assert_eq!(got_ok, want_ok);
                assert_eq!(bits(&buffer.as_slice()[2..2 + dim]), bits(want.as_slice()));
                assert_eq!(buffer[0], -7.0);
                assert_eq!(buffer[dim + 2], -7.0);
                signed_zeros |= want.iter().any(|x| *x == 0.0 && x.is_sign_negative())
                    && want.iter().any(|x| *x == 0.0 && x.is_sign_positive());
            }
        }
        assert!(pivoted && signed_zeros && non_finite);
    }

    /// The structured body quadforms equal the two dense `quadform`s with the 6 × 6 spatial
    /// mass matrices they replace.
    #[cfg(feature = "dim3")]
    #[test]
    fn body_mass_quadforms_match_dense_quadforms() {
        use super::{Jacobian, add_body_mass_quadforms};
        use na::{DMatrix, Matrix3, SMatrix};
        let n = 7;
        let active = 5;
        // Deterministic values; columns past `active` zero, as for a body's Jacobian.
        let mut j = Jacobian::<Real>::zeros(n);
        for c in 0..active {
            for r in 0..SPATIAL_DIM {
                j[(r, c)] = ((r * 7 + c * 3) as Real * 0.37).sin();
            }
        }
        let mass = Vector::new(2.5, 2.5, 2.5);
        let inertia = Matrix3::new(0.3, 0.01, 0.02, 0.01, 0.2, 0.03, 0.02, 0.03, 0.1);
        let gyro = Matrix3::new(0.0, 0.004, -0.002, -0.003, 0.0, 0.001, 0.002, -0.001, 0.0);
        let augmented = inertia + gyro;
        let spatial = |i: &Matrix3<Real>| {
            let mut m = SMatrix::<Real, SPATIAL_DIM, SPATIAL_DIM>::zeros();
            m[(0, 0)] = mass.x;
            m[(1, 1)] = mass.y;
            m[(2, 2)] = mass.z;
            m.fixed_view_mut::<3, 3>(3, 3).copy_from(i);
            m
        };
        let start = DMatrix::<Real>::from_fn(n, n, |r, c| (r + 2 * c) as Real * 0.01);
        let (mut expected, mut expected_acc) = (start.clone(), start.clone());
        expected.quadform(1.0, &spatial(&inertia), &j, 1.0);
        expected_acc.quadform(1.0, &spatial(&augmented), &j, 1.0);
        let (mut got, mut got_acc) = (start.clone(), start);
        add_body_mass_quadforms(&mut got, &mut got_acc, &j, active, mass, inertia, augmented);
        assert!((got - expected).amax() < 1.0e-12);
        assert!((got_acc - expected_acc).amax() < 1.0e-12);
    }

    /// A fixed root with three revolute links along z, each swinging about x, with its
    /// centre of mass off the axis; limits on every joint when `limits` is given. The
    /// multibody's links and bodies, root first.
    #[cfg(feature = "dim3")]
    fn hanging_chain(
        limits: Option<[Real; 2]>,
    ) -> (
        crate::pipeline::PhysicsWorld,
        Vec<crate::prelude::RigidBodyHandle>,
    ) {
        use crate::prelude::{MassProperties, RevoluteJointBuilder};
        let mut world = crate::pipeline::PhysicsWorld::new();
        world.gravity = Vector::new(0.0, -9.81, 0.0);
        let mut handles = vec![world.insert_body(RigidBodyBuilder::fixed())];
        for i in 0..3 {
            let body = RigidBodyBuilder::dynamic()
                .translation(Vector::new(0.0, 0.0, 0.5 * (i + 1) as Real))
                .additional_mass_properties(MassProperties::new(
                    Vector::new(0.0, 0.1, 0.2),
                    1.0,
                    Vector::new(0.01, 0.02, 0.03),
                ));
            handles.push(world.insert_body(body));
            let mut joint = RevoluteJointBuilder::new(Vector::X)
                .local_anchor1(Vector::new(0.0, 0.0, 0.5))
                .build();
            if let Some(l) = limits {
                joint.set_limits(l);
            }
            world
                .multibody_joints
                .insert(handles[i], handles[i + 1], joint, true)
                .unwrap();
        }
        (world, handles)
    }

    /// The energy guard on its kept vectors gives upstream's guard bit for bit (upstream's code,
    /// on new vectors, is the reference below), on both of its branches and on non-finite
    /// accelerations, and a second guard reuses the vectors.
    #[cfg(feature = "dim3")]
    #[test]
    fn energy_guard_on_kept_vectors_matches_upstream() {
        use super::{EnergyGuardWorkspace, Multibody};
        fn upstream_guard(
            mb: &mut Multibody,
            dt: Real,
            gen_forces: &DVector<Real>,
            pos_forces: &DVector<Real>,
        ) {
            let eff_dim = mb.augmented_mass_indices.dim_after_removal(mb.ndofs);
            let mut v = mb.velocities.clone();
            let mut f = gen_forces.clone();
            let mut f_pos = pos_forces.clone();
            mb.augmented_mass_indices.rearrange_rows(&mut v, true);
            mb.augmented_mass_indices.rearrange_rows(&mut f, true);
            mb.augmented_mass_indices.rearrange_rows(&mut f_pos, true);
            let m = mb.augmented_mass.view((0, 0), (eff_dim, eff_dim));
            let v = v.rows(0, eff_dim);
            let f = f.rows(0, eff_dim);
            let f_pos = f_pos.rows(0, eff_dim);
            let energy_delta_minus_work = |accelerations: &DVector<Real>| -> Option<Real> {
                let mut a = accelerations.clone();
                mb.augmented_mass_indices.rearrange_rows(&mut a, true);
                let a = a.rows(0, eff_dim).into_owned();
                if !a.iter().all(|x| x.is_finite()) {
                    return None;
                }
                let m_a = m * &a;
                let energy_delta = dt * v.dot(&m_a) + 0.5 * dt * dt * a.dot(&m_a);
                let work = dt * v.dot(&f) + 0.5 * dt * dt * a.dot(&f_pos);
                let kinetic_energy = 0.5 * v.dot(&(m * v));
                let energy_margin = 1.0e-2 * kinetic_energy + 1.0e-8;
                Some(energy_delta - work - energy_margin)
            };
            match energy_delta_minus_work(&mb.accelerations) {
                Some(excess) if excess <= 0.0 => (),
                _ => {
                    mb.accelerations.copy_from(gen_forces);
                    mb.augmented_mass_indices.with_rearranged_rows_mut(
                        &mut mb.accelerations,
                        |accs| {
                            mb.inv_augmented_mass.solve_mut(accs);
                        },
                    );
                    if !mb.accelerations.as_slice().iter().all(|x| x.is_finite()) {
                        mb.accelerations.as_mut_slice().fill(0.0);
                    }
                }
            }
        }

        let bits = |m: &[Real]| m.iter().map(|x| x.to_bits()).collect::<Vec<_>>();
        let (mut world, handles) = hanging_chain(None);
        for _ in 0..30 {
            world.step();
        }
        let dt = world.integration_parameters.dt;
        let id = *world.multibody_joints.rigid_body_link(handles[3]).unwrap();
        let bodies = &world.bodies;
        let mb = world
            .multibody_joints
            .get_multibody_mut(id.multibody)
            .unwrap();
        mb.update_mass_matrix(dt, bodies);
        mb.update_acceleration(dt, bodies);
        assert!(dt * mb.velocities.amax() >= 1.0e-3, "the guard runs");
        // Forces along the velocities: work done, so that accelerations of no energy pass.
        let gen_forces = mb.velocities.clone();
        let pos_forces = DVector::from_fn(mb.ndofs, |r, _| (r as Real * 0.3).cos());
        let mut w = EnergyGuardWorkspace::default();
        let mut kept = None;
        // Accelerations of no energy (within the margin), far past it, and non-finite.
        let mut fell_back = [false; 3];
        for (case, scale) in [0.0, 1.0e6, Real::NAN].into_iter().enumerate() {
            let mut ours = mb.clone();
            ours.accelerations *= scale;
            let mut reference = ours.clone();
            let before = ours.accelerations.clone();
            w.gen_forces = gen_forces.clone();
            w.pos_forces = pos_forces.clone();
            ours.free_velocity_energy_guard(dt, &mut w);
            upstream_guard(&mut reference, dt, &gen_forces, &pos_forces);
            assert_eq!(
                bits(ours.accelerations.as_slice()),
                bits(reference.accelerations.as_slice())
            );
            fell_back[case] = bits(ours.accelerations.as_slice()) != bits(before.as_slice());
            let pointers = (w.v.as_ptr(), w.a.as_ptr(), w.m_a.as_ptr(), w.m_v.as_ptr());
            if let Some(kept) = kept {
                assert_eq!(pointers, kept, "the guard's vectors were reallocated");
            }
            kept = Some(pointers);
        }
        assert_eq!(fell_back, [false, true, true]);
    }

    /// After a step, the start-of-step forward kinematics is skipped; any change of what it
    /// reads (a joint's coordinate, a joint frame, the root's pose, a body's centre of mass)
    /// runs it again, with the same result as a full forward kinematics.
    #[cfg(feature = "dim3")]
    #[test]
    fn forward_kinematics_runs_again_only_when_its_inputs_change() {
        use crate::prelude::MassProperties;
        let (mut world, handles) = hanging_chain(None);
        world.step();
        let id = *world.multibody_joints.rigid_body_link(handles[3]).unwrap();
        let poses = |mb: &super::Multibody| -> Vec<super::Pose> {
            mb.links().map(|l| *l.local_to_world()).collect()
        };
        let check = |world: &mut crate::pipeline::PhysicsWorld, expect_run: bool| {
            let bodies = &world.bodies;
            let mb = world
                .multibody_joints
                .get_multibody_mut(id.multibody)
                .unwrap();
            let mut full = mb.clone();
            full.forward_kinematics(bodies, true);
            assert_eq!(mb.forward_kinematics_if_changed(bodies, true), expect_run);
            assert_eq!(poses(mb), poses(&full));
            assert_eq!(mb.body_jacobians, full.body_jacobians);
            // Once run, nothing changed any more.
            assert!(!mb.forward_kinematics_if_changed(bodies, true));
        };
        check(&mut world, false);

        let mb = world
            .multibody_joints
            .get_multibody_mut(id.multibody)
            .unwrap();
        mb.link_mut(2).unwrap().joint.apply_displacement(&[0.1]);
        check(&mut world, true);

        let mb = world
            .multibody_joints
            .get_multibody_mut(id.multibody)
            .unwrap();
        mb.link_mut(1)
            .unwrap()
            .joint
            .data
            .set_local_anchor2(Vector::new(0.0, 0.01, 0.0));
        check(&mut world, true);

        world.bodies[handles[0]].set_translation(Vector::new(0.0, 0.2, 0.0), true);
        check(&mut world, true);

        world.bodies[handles[2]].set_additional_mass_properties(
            MassProperties::new(
                Vector::new(0.0, 0.3, 0.0),
                1.0,
                Vector::new(0.01, 0.02, 0.03),
            ),
            true,
        );
        let colliders = &world.colliders;
        world.bodies[handles[2]].recompute_mass_properties_from_colliders(colliders);
        check(&mut world, true);
    }

    /// Limits the joints never reach change nothing: the same steps with and without them
    /// give the same bits. A limit the motion reaches still holds.
    #[cfg(feature = "dim3")]
    #[test]
    fn unreached_limits_change_nothing_and_reached_ones_hold() {
        let coords = |world: &crate::pipeline::PhysicsWorld, h| {
            let id = *world.multibody_joints.rigid_body_link(h).unwrap();
            let mb = world.multibody_joints.get_multibody(id.multibody).unwrap();
            mb.links().map(|l| l.joint.coords()[3]).collect::<Vec<_>>()
        };
        let (mut free, h_free) = hanging_chain(None);
        let (mut wide, h_wide) = hanging_chain(Some([-10.0, 10.0]));
        let (mut tight, h_tight) = hanging_chain(Some([-0.05, 0.05]));
        let mut swing: Real = 0.0;
        for _ in 0..200 {
            free.step();
            wide.step();
            tight.step();
            let q = coords(&tight, h_tight[3]);
            swing = swing.max(coords(&free, h_free[3])[1].abs());
            // Rapier's limits are soft: a small overshoot, corrected over the next steps.
            assert!(q.iter().all(|q| q.abs() < 0.1), "{q:?}");
        }
        assert!(
            swing > 0.5,
            "the free chain swings through the tight limits: {swing}"
        );
        assert_eq!(coords(&free, h_free[3]), coords(&wide, h_wide[3]));
    }

    #[test]
    fn test_multibody_append() {
        let mut bodies = RigidBodySet::new();
        let mut joints = MultibodyJointSet::new();

        let a = bodies.insert(RigidBodyBuilder::dynamic());
        let b = bodies.insert(RigidBodyBuilder::dynamic());
        let c = bodies.insert(RigidBodyBuilder::dynamic());
        let d = bodies.insert(RigidBodyBuilder::dynamic());

        #[cfg(feature = "dim2")]
        let joint = RevoluteJoint::new();
        #[cfg(feature = "dim3")]
        let joint = RevoluteJoint::new(Vector::X);

        let mb_handle = joints.insert(a, b, joint, true).unwrap();
        joints.insert(c, d, joint, true).unwrap();
        joints.insert(b, c, joint, true).unwrap();

        assert_eq!(joints.get(mb_handle).unwrap().0.ndofs, SPATIAL_DIM + 3);
    }

    #[test]
    fn test_multibody_insert() {
        let mut rnd = oorandom::Rand32::new(1234);

        for k in 0..10 {
            let mut bodies = RigidBodySet::new();
            let mut multibody_joints = MultibodyJointSet::new();

            let num_links = 100;
            let mut handles = vec![];

            for _ in 0..num_links {
                handles.push(bodies.insert(RigidBodyBuilder::dynamic()));
            }

            let mut insertion_id: Vec<_> = (0..num_links - 1).collect();

            #[cfg(feature = "dim2")]
            let joint = RevoluteJoint::new();
            #[cfg(feature = "dim3")]
            let joint = RevoluteJoint::new(Vector::X);

            match k {
                0 => {} // Remove in insertion order.
                1 => {
                    // Remove from leaf to root.
                    insertion_id.reverse();
                }
                _ => {
                    // Shuffle the vector a bit.
                    // (This test checks multiple shuffle arrangements due to k > 2).
                    for l in 0..num_links - 1 {
                        insertion_id.swap(l, rnd.rand_range(0..num_links as u32 - 1) as usize);
                    }
                }
            }

            let mut mb_handle = MultibodyJointHandle::invalid();
            for i in insertion_id {
                mb_handle = multibody_joints
                    .insert(handles[i], handles[i + 1], joint, true)
                    .unwrap();
            }

            assert_eq!(
                multibody_joints.get(mb_handle).unwrap().0.ndofs,
                SPATIAL_DIM + num_links - 1
            );
        }
    }

    #[test]
    fn test_multibody_remove() {
        let mut rnd = oorandom::Rand32::new(1234);

        for k in 0..10 {
            let mut bodies = RigidBodySet::new();
            let mut multibody_joints = MultibodyJointSet::new();
            let mut colliders = ColliderSet::new();
            let mut impulse_joints = ImpulseJointSet::new();
            let mut islands = IslandManager::new();
            let mut soft_bodies = SoftBodySet::new();

            let num_links = 100;
            let mut handles = vec![];

            for _ in 0..num_links {
                handles.push(bodies.insert(RigidBodyBuilder::dynamic()));
            }

            #[cfg(feature = "dim2")]
            let joint = RevoluteJoint::new();
            #[cfg(feature = "dim3")]
            let joint = RevoluteJoint::new(Vector::X);

            for i in 0..num_links - 1 {
                multibody_joints
                    .insert(handles[i], handles[i + 1], joint, true)
                    .unwrap();
            }

            match k {
                0 => {} // Remove in insertion order.
                1 => {
                    // Remove from leaf to root.
                    handles.reverse();
                }
                _ => {
                    // Shuffle the vector a bit.
                    // (This test checks multiple shuffle arrangements due to k > 2).
                    for l in 0..num_links {
                        handles.swap(l, rnd.rand_range(0..num_links as u32) as usize);
                    }
                }
            }

            for handle in handles {
                bodies.remove(
                    handle,
                    &mut islands,
                    &mut colliders,
                    &mut impulse_joints,
                    &mut multibody_joints,
                    &mut soft_bodies,
                    true,
                );
            }
        }
    }

    fn test_sequence() -> IndexSequence {
        let mut seq = IndexSequence::new();
        seq.remove(2);
        seq.remove(3);
        seq.remove(4);
        seq.keep(5);
        seq.keep(6);
        seq.remove(7);
        seq.keep(8);
        seq
    }

    #[test]
    fn index_sequence_rearrange_columns() {
        let seq = test_sequence();
        let mut vec = RowDVector::from_fn(10, |_, c| c as Real);
        seq.rearrange_columns(&mut vec, true);
        assert_eq!(
            vec,
            RowDVector::from(vec![0.0, 1.0, 5.0, 6.0, 8.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        );
    }

    #[test]
    fn index_sequence_rearrange_rows() {
        let seq = test_sequence();
        let mut vec = DVector::from_fn(10, |r, _| r as Real);
        seq.rearrange_rows(&mut vec, true);
        assert_eq!(
            vec,
            DVector::from(vec![0.0, 1.0, 5.0, 6.0, 8.0, 0.0, 0.0, 0.0, 0.0, 0.0])
        );
        seq.inv_rearrange_rows(&mut vec);
        assert_eq!(
            vec,
            DVector::from(vec![0.0, 1.0, 0.0, 0.0, 0.0, 5.0, 6.0, 0.0, 8.0, 0.0])
        );
    }

    #[test]
    fn index_sequence_with_rearranged_rows_mut() {
        let seq = test_sequence();
        let mut vec = DVector::from_fn(10, |r, _| r as Real);
        seq.with_rearranged_rows_mut(&mut vec, |v| {
            assert_eq!(v.len(), 5);
            assert_eq!(*v, DVector::from(vec![0.0, 1.0, 5.0, 6.0, 8.0]));
            *v *= 10.0;
        });
        assert_eq!(
            vec,
            DVector::from(vec![0.0, 10.0, 0.0, 0.0, 0.0, 50.0, 60.0, 0.0, 80.0, 0.0])
        );
    }
}
