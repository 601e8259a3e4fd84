//! Joint limits as data, the admissible rate box of one tick, and the check of a command stream
//! against the limits (`tpm check-limits`).
//!
//! Position and velocity limits come from the URDF; acceleration and jerk limits from the
//! scene's `[limits]` section (or [`LimitsSpec::lwr4`]). A velocity command `u_t`, held for one
//! control period `h`, has the finite-difference acceleration `a_t = (u_t - u_{t-1}) / h` and
//! jerk `(a_t - a_{t-1}) / h`; before the first tick the arm is at rest (`u_{-1} = a_{-1} = 0`).

use crate::error::ControlError;
use crate::limits::{JointBox, JointLimit, LimitContext};
#[cfg(doc)]
use crate::limits::{PositionLimits, VelocityLimits};
use kinematics::{Chain, JointKind};

/// Acceleration limits of the LWR4 used when a 7-joint scene gives none, rad/s^2. KUKA
/// publishes no joint acceleration or jerk limits for the LWR4; these are of the order of the
/// limits the Franka Panda (a 7-joint arm of the same class) publishes (7.5–20 rad/s^2), lower
/// on the heavier proximal joints.
pub const LWR4_ACCELERATION: [f64; 7] = [10.0, 10.0, 10.0, 10.0, 15.0, 15.0, 15.0];
/// The acceleration limit of every joint of an arm without seven joints whose scene gives none,
/// rad/s^2: the lowest of [`LWR4_ACCELERATION`], of the order of what arms of this class publish
/// (the Panda's 7.5–20); UR's own MoveIt configuration uses 5, which `scenes/ur5.toml` gives.
pub const DEFAULT_ACCELERATION: f64 = 10.0;

/// Jerk limits of the LWR4 used when a 7-joint scene gives none, rad/s^3 (the Panda publishes
/// 3750–10000 rad/s^3).
pub const LWR4_JERK: [f64; 7] = [5000.0, 5000.0, 5000.0, 5000.0, 7500.0, 7500.0, 7500.0];

/// The scene's `[limits]` section: per-joint acceleration (rad/s^2) and jerk (rad/s^3) limits;
/// `None` leaves that derivative unlimited.
#[derive(Clone, Debug, PartialEq, Default)]
pub struct LimitsSpec {
    /// Per joint, rad/s^2.
    pub acceleration: Option<Vec<f64>>,
    /// Per joint, rad/s^3.
    pub jerk: Option<Vec<f64>>,
}

impl LimitsSpec {
    /// No acceleration or jerk limit.
    pub fn none() -> Self {
        Self::default()
    }

    /// [`LWR4_ACCELERATION`], and no jerk limit (`[limits] jerk = LWR4_JERK` adds one).
    pub fn lwr4() -> Self {
        Self {
            acceleration: Some(LWR4_ACCELERATION.to_vec()),
            jerk: None,
        }
    }

    /// The limits of a scene that gives none, for an arm of `dof` joints: [`LimitsSpec::lwr4`]
    /// on seven joints, else [`DEFAULT_ACCELERATION`] on every joint; no jerk limit.
    pub fn default_for(dof: usize) -> Self {
        if dof == LWR4_ACCELERATION.len() {
            Self::lwr4()
        } else {
            Self {
                acceleration: Some(vec![DEFAULT_ACCELERATION; dof]),
                jerk: None,
            }
        }
    }
}

/// One joint's limits; an absent limit is infinite (a continuous joint has infinite position
/// limits).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LimitValues {
    /// Lower position limit, rad.
    pub lower: f64,
    /// Upper position limit, rad.
    pub upper: f64,
    /// rad/s
    pub velocity: f64,
    /// rad/s^2
    pub acceleration: f64,
    /// rad/s^3
    pub jerk: f64,
}

impl LimitValues {
    /// Whether position `q` is beyond `[lower, upper]` by more than the check's rounding
    /// ([`CHECK_RTOL`] of the bound).
    pub fn beyond_position(&self, q: f64) -> bool {
        let tol = |l: f64| l.abs() * CHECK_RTOL;
        q < self.lower - tol(self.lower) || q > self.upper + tol(self.upper)
    }

    /// No limit at all.
    pub const UNLIMITED: LimitValues = LimitValues {
        lower: f64::NEG_INFINITY,
        upper: f64::INFINITY,
        velocity: f64::INFINITY,
        acceleration: f64::INFINITY,
        jerk: f64::INFINITY,
    };
}

/// Every joint's limits: position and velocity from the chain's URDF joints, acceleration and
/// jerk from `spec`. Errors name the key and joint of a wrong length or a value that is not a
/// positive number.
pub fn joint_limits(chain: &Chain, spec: &LimitsSpec) -> Result<Vec<LimitValues>, ControlError> {
    let n = chain.dof();
    let mut out: Vec<LimitValues> = chain
        .joints()
        .iter()
        .map(|j| {
            let mut l = LimitValues::UNLIMITED;
            if let Some(u) = j.limit {
                if j.kind != JointKind::Continuous {
                    l.lower = u.lower;
                    l.upper = u.upper;
                }
                if u.velocity > 0.0 {
                    l.velocity = u.velocity;
                }
            }
            l
        })
        .collect();
    for (key, values) in [
        ("limits.acceleration", &spec.acceleration),
        ("limits.jerk", &spec.jerk),
    ] {
        let Some(values) = values else { continue };
        if values.len() != n {
            return Err(ControlError::BadLimits {
                key: key.into(),
                message: format!("{} values, the robot has {n} joints", values.len()),
            });
        }
        for (j, (&v, l)) in values.iter().zip(out.iter_mut()).enumerate() {
            if v.is_nan() || v <= 0.0 {
                return Err(ControlError::BadLimits {
                    key: key.into(),
                    message: format!("joint {j}: {v} is not a positive number"),
                });
            }
            if key == "limits.acceleration" {
                l.acceleration = v;
            } else {
                l.jerk = v;
            }
        }
    }
    Ok(out)
}

/// The limits a controller can keep (else `BadLimits` at `limits.jerk`): a joint with a jerk
/// limit has an acceleration limit. The position bound brakes at the acceleration limit
/// ([`MotionLimits`]); with a jerk limit alone the band lets the acceleration grow without
/// bound, and a joint heading for its position limit cannot ramp it down in time, so the band
/// wins over the position bound and the command overruns the limit.
pub fn brakeable(chain: &Chain, limits: &[LimitValues]) -> Result<(), ControlError> {
    match limits
        .iter()
        .position(|l| l.jerk.is_finite() && !l.acceleration.is_finite())
    {
        None => Ok(()),
        Some(j) => Err(ControlError::BadLimits {
            key: "limits.jerk".into(),
            message: format!(
                "joint `{}` has a jerk limit but no acceleration limit: the position limits \
                 brake at the acceleration limit, so without one the joint can overrun them; \
                 give `limits.acceleration` as well",
                chain.joints()[j].name
            ),
        }),
    }
}

/// The acceleration and jerk limits as a box around the previous command, and what they
/// require of the position and velocity boxes; applied after [`PositionLimits`] and
/// [`VelocityLimits`] (crate::limits). With `h` the control period, `u_{t-1}` and `a_{t-1}` the
/// last command and its finite-difference acceleration (0 and 0 at the first tick: from rest),
/// `A` and `J` the limits:
/// - acceleration and jerk: `u in u_{t-1} + h [max(-A, a_{t-1} - J h), min(A, a_{t-1} + J h)]`;
/// - velocity with a finite `J`: room to bring the acceleration back to zero before `V`,
///   `u_{t-1} + a h + a^2 / (2 J) <= V`, i.e. `a <= -J h + sqrt((J h)^2 + 2 J (V - u_{t-1}))`
///   (the ramp `a - J h` keeps it at every later tick, so this never empties the box);
/// - position with a finite `A`: the rate from which the joint still stops at half the
///   acceleration limit before `upper - margin`, `u <= sqrt(A (upper - margin - q))`
///   (mirrored at the lower limit).
///
/// Acceleration and jerk are what a joint controller checks: where the box left by the
/// position bound misses their band (a joint too fast to stop in time), the band wins and the
/// box is its point nearest the position bound.
#[derive(Clone, Debug, PartialEq)]
pub struct MotionLimits {
    /// Every joint's limits (acceleration and jerk act here; position and velocity for the
    /// braking and jerk-aware refinements).
    pub joints: Vec<LimitValues>,
    /// rad, as [`PositionLimits::margin`].
    pub margin: f64,
}

impl MotionLimits {
    /// The limits of every joint, with the position limits' margin.
    pub fn new(joints: Vec<LimitValues>, margin: f64) -> Self {
        Self { joints, margin }
    }

    /// Whether any joint has an acceleration or jerk limit (else the bands are unbounded).
    pub fn is_active(&self) -> bool {
        self.joints
            .iter()
            .any(|l| l.acceleration.is_finite() || l.jerk.is_finite())
    }

    /// The position refinement alone (braking at `A / 2`), for telling which bound holds a
    /// joint.
    pub fn braking(&self, j: usize, q: f64) -> (f64, f64) {
        let l = &self.joints[j];
        let (mut lo, mut hi) = (f64::NEG_INFINITY, f64::INFINITY);
        if l.acceleration.is_finite() {
            let up = l.upper - self.margin - q;
            let down = q - (l.lower + self.margin);
            if up > 0.0 {
                hi = (l.acceleration * up).sqrt();
            }
            if down > 0.0 {
                lo = -(l.acceleration * down).sqrt();
            }
        }
        (lo, hi)
    }
}

impl JointLimit for MotionLimits {
    fn name(&self) -> &str {
        "acceleration"
    }

    fn constrain(&self, ctx: &LimitContext<'_>, bounds: &mut JointBox) {
        // Without acceleration and jerk limits the braking bounds and the bands are all
        // infinite: intersecting with them changes no finite bound.
        if !self.is_active() {
            return;
        }
        self.refine(ctx, bounds);
        for j in 0..self.joints.len() {
            let (band_lo, band_hi) = self.band(ctx, j);
            if !(band_lo.is_finite() || band_hi.is_finite()) {
                continue;
            }
            let (lo, hi) = (bounds.lower[j], bounds.upper[j]);
            let (lo, hi) = if lo > band_hi {
                (band_hi, band_hi)
            } else if hi < band_lo {
                (band_lo, band_lo)
            } else {
                (lo.max(band_lo), hi.min(band_hi))
            };
            bounds.lower[j] = lo;
            bounds.upper[j] = hi;
        }
    }
}

impl MotionLimits {
    /// What the acceleration and jerk limits ask of the position and velocity boxes (the
    /// braking and jerk-aware bounds above), without their band.
    pub fn refine(&self, ctx: &LimitContext<'_>, bounds: &mut JointBox) {
        let h = ctx.dt;
        for (j, l) in self.joints.iter().enumerate() {
            let prev = ctx.qdot_previous[j];
            let (j_max, v_max) = (l.jerk, l.velocity);
            if j_max.is_finite() && v_max.is_finite() {
                let jh = j_max * h;
                let up = -jh + (jh * jh + 2.0 * j_max * (v_max - prev).max(0.0)).sqrt();
                let down = -jh + (jh * jh + 2.0 * j_max * (v_max + prev).max(0.0)).sqrt();
                bounds.intersect(j, prev - down * h, prev + up * h);
            }
            let (b_lo, b_hi) = self.braking(j, ctx.q[j]);
            bounds.intersect(j, b_lo, b_hi);
        }
    }

    /// Joint j's band of rates the acceleration and jerk limits allow around the previous
    /// command: `u_{t-1} + h [max(-A, a_{t-1} - J h), min(A, a_{t-1} + J h)]`.
    pub fn band(&self, ctx: &LimitContext<'_>, j: usize) -> (f64, f64) {
        let l = &self.joints[j];
        let (prev, a_prev, h) = (ctx.qdot_previous[j], ctx.qddot_previous[j], ctx.dt);
        let jh = l.jerk * h;
        (
            prev + (-l.acceleration).max(a_prev - jh) * h,
            prev + l.acceleration.min(a_prev + jh) * h,
        )
    }
}

/// Relative tolerance of [`StreamCheck`]: a value within `limit (1 + 1e-9)` is accepted
/// (finite differences of logged doubles round).
pub const CHECK_RTOL: f64 = 1e-9;

/// Peaks of one joint's command stream against its limits.
#[derive(Clone, Debug, PartialEq)]
pub struct JointCheck {
    /// The joint's limits.
    pub limit: LimitValues,
    /// Lowest commanded position (the first position plus the integral of the command), rad.
    pub q_min: f64,
    /// Highest commanded position, rad.
    pub q_max: f64,
    /// Peak |q_dot| of the command, rad/s.
    pub qdot: f64,
    /// Peak |q_ddot| (finite difference, from rest before the first tick), rad/s^2.
    pub qddot: f64,
    /// When the peak |q_ddot| occurred, s.
    pub qddot_time: f64,
    /// The peak |q_ddot| after the first tick (without the step from rest), rad/s^2.
    pub qddot_after_first: f64,
    /// Peak |q_dddot|, rad/s^3.
    pub qdddot: f64,
    /// Ticks beyond the position limits.
    pub position_violations: u64,
    /// Ticks beyond the velocity limit.
    pub velocity_violations: u64,
    /// Ticks beyond the acceleration limit.
    pub acceleration_violations: u64,
    /// Ticks beyond the jerk limit.
    pub jerk_violations: u64,
    /// Time of the first tick beyond any limit.
    pub first_violation: Option<f64>,
}

impl JointCheck {
    fn new(limit: LimitValues, q0: f64) -> Self {
        Self {
            limit,
            q_min: q0,
            q_max: q0,
            qdot: 0.0,
            qddot: 0.0,
            qddot_time: 0.0,
            qddot_after_first: 0.0,
            qdddot: 0.0,
            position_violations: 0,
            velocity_violations: 0,
            acceleration_violations: 0,
            jerk_violations: 0,
            first_violation: None,
        }
    }

    /// Whether a robot with these limits accepts this joint's stream.
    pub fn accepted(&self) -> bool {
        self.position_violations
            + self.velocity_violations
            + self.acceleration_violations
            + self.jerk_violations
            == 0
    }
}

fn over(value: f64, limit: f64) -> bool {
    value.abs() > limit * (1.0 + CHECK_RTOL)
}

/// Checks a stream of velocity commands, one per control tick, against joint limits: the
/// command starts from rest, `q` is the first position plus the integral of the command.
#[derive(Clone, Debug)]
pub struct StreamCheck {
    joints: Vec<JointCheck>,
    q: Vec<f64>,
    prev: Vec<f64>,
    prev_accel: Vec<f64>,
    prev_t: Option<f64>,
    period: f64,
    ticks: u64,
    first_jump: f64,
}

impl StreamCheck {
    /// `period` is the control period, used for the first tick (from rest); later ticks use
    /// the difference of their times. `q0` is the position at the first tick.
    pub fn new(limits: &[LimitValues], q0: &[f64], period: f64) -> Self {
        let n = limits.len();
        Self {
            joints: limits
                .iter()
                .zip(q0)
                .map(|(l, &q)| JointCheck::new(*l, q))
                .collect(),
            q: q0.to_vec(),
            prev: vec![0.0; n],
            prev_accel: vec![0.0; n],
            prev_t: None,
            period,
            ticks: 0,
            first_jump: 0.0,
        }
    }

    /// The command `u` of the tick at time `t` (s).
    pub fn push(&mut self, t: f64, u: &[f64]) {
        let h = match self.prev_t {
            Some(p) if t > p => t - p,
            _ => self.period,
        };
        if self.prev_t.is_some() {
            // The previous command was held from its tick to this one.
            for (q, &v) in self.q.iter_mut().zip(&self.prev) {
                *q += v * h;
            }
        }
        for (j, c) in self.joints.iter_mut().enumerate() {
            let v = u[j];
            let a = (v - self.prev[j]) / h;
            let jerk = (a - self.prev_accel[j]) / h;
            let q = self.q[j];
            c.q_min = c.q_min.min(q);
            c.q_max = c.q_max.max(q);
            c.qdot = c.qdot.max(v.abs());
            if a.abs() > c.qddot {
                c.qddot = a.abs();
                c.qddot_time = t;
            }
            if self.ticks > 0 {
                c.qddot_after_first = c.qddot_after_first.max(a.abs());
            }
            c.qdddot = c.qdddot.max(jerk.abs());
            let mut bad = false;
            if c.limit.beyond_position(q) {
                c.position_violations += 1;
                bad = true;
            }
            for (value, limit, count) in [
                (v, c.limit.velocity, &mut c.velocity_violations),
                (a, c.limit.acceleration, &mut c.acceleration_violations),
                (jerk, c.limit.jerk, &mut c.jerk_violations),
            ] {
                if over(value, limit) {
                    *count += 1;
                    bad = true;
                }
            }
            if bad && c.first_violation.is_none() {
                c.first_violation = Some(t);
            }
            if self.ticks == 0 {
                self.first_jump = self.first_jump.max(v.abs());
            }
            self.prev_accel[j] = a;
            self.prev[j] = v;
        }
        self.prev_t = Some(t);
        self.ticks += 1;
    }

    /// Per joint, in chain order.
    pub fn joints(&self) -> &[JointCheck] {
        &self.joints
    }

    /// Ticks pushed.
    pub fn ticks(&self) -> u64 {
        self.ticks
    }

    /// The largest |u| of the first tick (the step from rest), rad/s.
    pub fn first_jump(&self) -> f64 {
        self.first_jump
    }

    /// Whether a robot with these limits accepts the whole stream.
    pub fn accepted(&self) -> bool {
        self.joints.iter().all(JointCheck::accepted)
    }

    /// The command integrated up to the last tick pushed (`q0` before the second).
    pub fn q(&self) -> &[f64] {
        &self.q
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::limits::{PositionLimits, VelocityLimits};

    /// A jerk limit on a joint without an acceleration limit is refused at `limits.jerk`,
    /// naming the joint; with both, or with an acceleration limit alone, the limits stand.
    #[test]
    fn a_jerk_limit_without_an_acceleration_limit_is_refused() {
        let chain = fixtures::lwr4();
        let both = joint_limits(
            &chain,
            &LimitsSpec {
                acceleration: Some(LWR4_ACCELERATION.to_vec()),
                jerk: Some(LWR4_JERK.to_vec()),
            },
        )
        .unwrap();
        assert!(brakeable(&chain, &both).is_ok());
        assert!(brakeable(&chain, &joint_limits(&chain, &LimitsSpec::lwr4()).unwrap()).is_ok());
        let mut one = both.clone();
        one[4].acceleration = f64::INFINITY;
        match brakeable(&chain, &one) {
            Err(ControlError::BadLimits { key, message }) => {
                assert_eq!(key, "limits.jerk");
                assert!(message.contains("joint `joint_5`"), "{message}");
            }
            other => panic!("expected BadLimits, got {other:?}"),
        }
        let jerk_only = LimitsSpec {
            acceleration: None,
            jerk: Some(LWR4_JERK.to_vec()),
        };
        assert!(brakeable(&chain, &joint_limits(&chain, &jerk_only).unwrap()).is_err());
    }

    const H: f64 = 0.001;

    fn limit() -> LimitValues {
        LimitValues {
            lower: -2.0,
            upper: 2.0,
            velocity: 1.5,
            acceleration: 10.0,
            jerk: 5000.0,
        }
    }

    fn only(f: impl Fn(&mut LimitValues)) -> LimitValues {
        let mut l = LimitValues::UNLIMITED;
        f(&mut l);
        l
    }

    /// The controller's pipeline for one joint: position, velocity, then motion limits.
    fn rate_box(l: &LimitValues, q: f64, prev: f64, prev_accel: f64) -> (f64, f64) {
        let ctx = LimitContext {
            q: &[q],
            qdot_previous: &[prev],
            qddot_previous: &[prev_accel],
            dt: H,
        };
        let mut b = JointBox::new(1);
        PositionLimits {
            lower: vec![l.lower],
            upper: vec![l.upper],
            gain: 10.0,
            margin: 0.02,
        }
        .constrain(&ctx, &mut b);
        VelocityLimits {
            max: vec![l.velocity],
        }
        .constrain(&ctx, &mut b);
        MotionLimits::new(vec![*l], 0.02).constrain(&ctx, &mut b);
        (b.lower[0], b.upper[0])
    }

    #[test]
    fn position_bound_alone_is_the_exponential_approach() {
        let l = only(|l| {
            l.lower = -2.0;
            l.upper = 2.0
        });
        let (lo, hi) = rate_box(&l, 1.5, 0.0, 0.0);
        assert!((hi - 10.0 * (2.0 - 0.02 - 1.5)).abs() < 1e-12);
        assert!((lo - -10.0 * (1.5 + 2.0 - 0.02)).abs() < 1e-12);
        // Past the margin the box pushes back.
        assert!(rate_box(&l, 1.99, 0.0, 0.0).1 < 0.0);
        // With an acceleration limit the joint must be able to stop: sqrt(A d) < gain d here.
        let la = LimitValues {
            acceleration: 10.0,
            ..l
        };
        let (_, hi) = rate_box(&la, 0.0, 3.0, 0.0);
        assert!(hi <= (10.0_f64 * 1.98).sqrt() + 1e-12, "{hi}");
    }

    #[test]
    fn without_acceleration_or_jerk_limits_the_motion_limits_change_no_bound() {
        // `constrain` returns at once when inactive; the work it skips (the braking and
        // jerk-aware refinements, the bands) must leave every box as it is.
        let mut unit = fixtures::uniform(0x9e37_79b9_7f4a_7c15_u64);
        let mut uniform = |lo: f64, hi: f64| lo + (hi - lo) * unit();
        for _ in 0..2000 {
            let l = only(|l| {
                l.lower = -2.0;
                l.upper = 2.0;
                l.velocity = 1.5;
            });
            let motion = MotionLimits::new(vec![l], 0.02);
            assert!(!motion.is_active());
            let (q, prev, accel) = (uniform(-2.5, 2.5), uniform(-3.0, 3.0), uniform(-50.0, 50.0));
            let ctx = LimitContext {
                q: &[q],
                qdot_previous: &[prev],
                qddot_previous: &[accel],
                dt: H,
            };
            let mut before = JointBox::new(1);
            before.lower[0] = uniform(-5.0, 0.0);
            before.upper[0] = uniform(0.0, 5.0);
            let mut refined = before.clone();
            motion.refine(&ctx, &mut refined);
            assert_eq!(refined, before);
            let (band_lo, band_hi) = motion.band(&ctx, 0);
            assert!(band_lo == f64::NEG_INFINITY && band_hi == f64::INFINITY);
            let mut constrained = before.clone();
            motion.constrain(&ctx, &mut constrained);
            assert_eq!(constrained, before);
        }
    }

    #[test]
    fn velocity_bound_alone_is_symmetric() {
        let l = only(|l| l.velocity = 1.5);
        assert_eq!(rate_box(&l, 0.0, 1.4, 0.0), (-1.5, 1.5));
    }

    #[test]
    fn acceleration_bound_alone_is_a_band_around_the_previous_command() {
        let l = only(|l| l.acceleration = 10.0);
        let (lo, hi) = rate_box(&l, 0.0, 0.3, 123.0);
        assert!((lo - 0.29).abs() < 1e-12 && (hi - 0.31).abs() < 1e-12);
        // From rest at the first tick.
        assert!((rate_box(&l, 0.0, 0.0, 0.0).1 - 0.01).abs() < 1e-15);
    }

    #[test]
    fn jerk_bound_alone_limits_the_change_of_acceleration() {
        let l = only(|l| l.jerk = 5000.0);
        // From rest: |u| <= J h^2.
        let (lo, hi) = rate_box(&l, 0.0, 0.0, 0.0);
        assert!((hi - 5000.0 * H * H).abs() < 1e-15 && (lo + 5000.0 * H * H).abs() < 1e-15);
        // Accelerating at 20 rad/s^2: the next acceleration lies in 20 +- 5.
        let (lo, hi) = rate_box(&l, 0.0, 0.5, 20.0);
        assert!((lo - (0.5 + 15.0 * H)).abs() < 1e-12);
        assert!((hi - (0.5 + 25.0 * H)).abs() < 1e-12);
    }

    /// Every bound together: driving a joint at its box's upper edge from rest breaks no limit
    /// (checked by the stream check, an independent finite-difference route), gets it up to
    /// speed, and stops it before the position limit; then the same back down.
    #[test]
    fn the_intersection_keeps_every_limit_along_a_greedy_run() {
        let l = limit();
        let mut check = StreamCheck::new(&[l], &[0.0], H);
        let (mut q, mut u, mut a) = (0.0, 0.0, 0.0);
        let mut reached_velocity = false;
        for k in 0..8000 {
            let (lo, hi) = rate_box(&l, q, u, a);
            assert!(lo <= hi, "tick {k}: empty box [{lo}, {hi}]");
            let next = if k < 4000 { hi } else { lo };
            a = (next - u) / H;
            u = next;
            check.push(k as f64 * H, &[u]);
            q += u * H;
            reached_velocity |= u > 0.99 * l.velocity;
        }
        let c = &check.joints()[0];
        assert!(check.accepted(), "{c:?}");
        assert!(reached_velocity, "the run never got up to speed");
        assert!(c.q_max <= l.upper - 0.02 + 1e-6, "q_max {}", c.q_max);
        assert!(
            c.q_max > l.upper - 0.1,
            "stopped far from the limit: {}",
            c.q_max
        );
        assert!(c.q_min >= l.lower + 0.02 - 1e-6, "q_min {}", c.q_min);
    }

    #[test]
    fn the_check_counts_a_step_from_rest_as_an_acceleration() {
        let l = limit();
        let mut check = StreamCheck::new(&[l], &[0.0], H);
        check.push(0.0, &[0.66]);
        check.push(H, &[0.66]);
        let c = &check.joints()[0];
        assert!((c.qddot - 660.0).abs() < 1e-9);
        assert_eq!(c.acceleration_violations, 1);
        assert_eq!(c.jerk_violations, 2);
        assert_eq!(c.first_violation, Some(0.0));
        assert!(!check.accepted());
        assert_eq!(check.first_jump(), 0.66);
    }
}
