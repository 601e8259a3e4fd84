//! The kinematics bench's tick (`benches/tick.rs`: forward kinematics, the three point
//! Jacobians and the elevation Jacobian on the LWR4), 10,000 times, for instruction counts
//! that do not depend on the machine's load:
//!
//! ```text
//! cargo build --release -p tpm-kinematics --example profile_kinematics
//! valgrind --tool=callgrind --toggle-collect='*profile_kinematics*tick*' \
//!     target/release/examples/profile_kinematics
//! ```
//!
//! (instructions / 10,000 = a tick's). Prints a sum of the Jacobians' entries, which changes
//! when the arithmetic does.

use kinematics::{Chain, KinematicsData, forward_kinematics, link_axis_elevation, point_jacobian};
use nalgebra::{Matrix3xX, RowDVector, Vector3};
use std::hint::black_box;

struct Tick {
    chain: Chain,
    data: KinematicsData,
    frames: [kinematics::FrameId; 5],
    jac: [Matrix3xX<f64>; 3],
    jac_elevation: RowDVector<f64>,
}

#[inline(never)]
fn tick(t: &mut Tick, q: &[f64]) -> f64 {
    let [flange, elbow, upper_arm, from, to] = t.frames;
    forward_kinematics(&t.chain, &mut t.data, q);
    point_jacobian(&t.chain, &t.data, flange, &Vector3::zeros(), &mut t.jac[0]);
    point_jacobian(&t.chain, &t.data, elbow, &Vector3::zeros(), &mut t.jac[1]);
    let upper_arm_point = Vector3::new(0.0, 0.0, 0.2);
    point_jacobian(
        &t.chain,
        &t.data,
        upper_arm,
        &upper_arm_point,
        &mut t.jac[2],
    );
    link_axis_elevation(&t.chain, &t.data, from, to, &mut t.jac_elevation).phi
}

fn main() {
    let chain =
        Chain::from_urdf_file(&fixtures::lwr4_path(), "link_0", "flange").expect("the LWR4");
    let frame = |name| chain.frame(name).expect("an LWR4 frame");
    let frames = [
        frame("flange"),
        frame("link_4"),
        frame("link_3"),
        frame("link_5"),
        frame("link_6"),
    ];
    let n = chain.dof();
    let mut t = Tick {
        data: KinematicsData::new(&chain),
        chain,
        frames,
        jac: [
            Matrix3xX::zeros(n),
            Matrix3xX::zeros(n),
            Matrix3xX::zeros(n),
        ],
        jac_elevation: RowDVector::zeros(n),
    };
    let mut sum = 0.0;
    for _ in 0..10_000 {
        sum += tick(&mut t, black_box(&fixtures::Q0));
        sum += t.jac.iter().map(|j| j.sum()).sum::<f64>() + t.jac_elevation.sum();
    }
    println!("{sum}");
}
