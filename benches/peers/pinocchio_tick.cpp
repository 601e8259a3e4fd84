// Pinocchio's side of the criterion bench `lwr4 tick: fk + 3 point jacobians + elevation
// jacobian` (crates/kinematics/benches/tick.rs): at the seed q0, forward kinematics of every
// frame, the world-aligned position Jacobians of the flange, the elbow (origin of link_4) and
// the point (0, 0, 0.2) of link_3, and the Jacobian of cos(phi), phi the angle between the axis
// link_5 -> link_6 and world z (eq. (8)): grad^T (J_link6 - J_link5).
//
// Usage: pinocchio_tick URDF [WARMUP_S MEASURE_S]. Prints one JSON line of timing, then one of
// the results at q0 (checked against `tpm kinematics --json` by run.sh).
#include <pinocchio/algorithm/frames.hpp>
#include <pinocchio/algorithm/jacobian.hpp>
#include <pinocchio/algorithm/kinematics.hpp>
#include <pinocchio/multibody.hpp>
#include <pinocchio/parsers/urdf.hpp>

#include <cstdio>
#include <cstdlib>
#include <string>

#include "timing.h"

namespace pin = pinocchio;

namespace {

struct Tick {
  const pin::Model &model;
  pin::Data data;
  pin::FrameIndex flange, elbow, upper_arm, from, to;
  pin::Data::Matrix6x jac[3], jac_from, jac_to;
  Eigen::Matrix<double, 1, Eigen::Dynamic> jac_cos;
  double cos_phi = 0.0;

  explicit Tick(const pin::Model &m)
      : model(m), data(m), flange(frame(m, "flange")), elbow(frame(m, "link_4")),
        upper_arm(frame(m, "upper_arm_point")), from(frame(m, "link_5")),
        to(frame(m, "link_6")), jac_cos(1, m.nv) {
    for (auto &j : jac) j = pin::Data::Matrix6x::Zero(6, m.nv);
    jac_from = pin::Data::Matrix6x::Zero(6, m.nv);
    jac_to = pin::Data::Matrix6x::Zero(6, m.nv);
  }

  static pin::FrameIndex frame(const pin::Model &m, const char *name) {
    if (!m.existFrame(name)) {
      std::fprintf(stderr, "pinocchio_tick: the URDF has no frame `%s`\n", name);
      std::exit(2);
    }
    return m.getFrameId(name);
  }

  void run(const Eigen::VectorXd &q) {
    // Forward kinematics and every joint's Jacobian column, then every frame's placement.
    pin::computeJointJacobians(model, data, q);
    pin::updateFramePlacements(model, data);
    const pin::FrameIndex points[3] = {flange, elbow, upper_arm};
    for (int k = 0; k < 3; k++) {
      pin::getFrameJacobian(model, data, points[k], pin::LOCAL_WORLD_ALIGNED, jac[k]);
    }
    pin::getFrameJacobian(model, data, from, pin::LOCAL_WORLD_ALIGNED, jac_from);
    pin::getFrameJacobian(model, data, to, pin::LOCAL_WORLD_ALIGNED, jac_to);
    const Eigen::Vector3d p = data.oMf[to].translation() - data.oMf[from].translation();
    const double n2 = p.squaredNorm(), n = std::sqrt(n2);
    const Eigen::Vector3d grad = (Eigen::Vector3d::UnitZ() * n2 - p * p.z()) / (n2 * n);
    jac_cos.noalias() = grad.transpose() * (jac_to.topRows<3>() - jac_from.topRows<3>());
    cos_phi = p.z() / n;
  }
};

void print_matrix(const char *name, const Eigen::MatrixXd &m, bool last) {
  std::printf("\"%s\": [", name);
  for (int r = 0; r < m.rows(); r++) {
    std::printf("%s[", r ? ", " : "");
    for (int c = 0; c < m.cols(); c++) std::printf("%s%.17g", c ? ", " : "", m(r, c));
    std::printf("]");
  }
  std::printf("]%s", last ? "" : ", ");
}

}  // namespace

int main(int argc, char **argv) {
  if (argc != 2 && argc != 4) {
    std::fprintf(stderr, "usage: %s URDF [WARMUP_S MEASURE_S]\n", argv[0]);
    return 2;
  }
  const double warmup = argc == 4 ? std::atof(argv[2]) : 1.0;
  const double measure = argc == 4 ? std::atof(argv[3]) : 3.0;
  pin::Model model;
  pin::urdf::buildModel(std::string(argv[1]), model);
  const pin::FrameIndex link3 = Tick::frame(model, "link_3");
  const pin::Frame &f3 = model.frames[link3];
  model.addFrame(pin::Frame("upper_arm_point", f3.parentJoint, link3,
                            f3.placement * pin::SE3(Eigen::Matrix3d::Identity(),
                                                    Eigen::Vector3d(0.0, 0.0, 0.2)),
                            pin::OP_FRAME));
  if (model.nq != 7) {
    std::fprintf(stderr, "pinocchio_tick: expected 7 joints, the URDF has %d\n", model.nq);
    return 2;
  }
  Eigen::VectorXd q(7);
  q << 0.2, -0.7, 0.1, -0.85, 1.5, 1.0, 0.0;  // fixtures::Q0
  Tick tick(model);

  peers_result r;
  PEERS_MEASURE(r, warmup, measure, {
    tick.run(q);
    asm volatile("" : : "g"(tick.jac[0].data()), "g"(tick.jac_cos.data()) : "memory");
  });
  peers_print("lwr4 tick: fk + 3 point jacobians + elevation jacobian", "Pinocchio " PINOCCHIO_VERSION, r);

  tick.run(q);
  std::printf("{");
  print_matrix("flange", tick.jac[0].topRows<3>(), false);
  print_matrix("elbow", tick.jac[1].topRows<3>(), false);
  print_matrix("upper_arm", tick.jac[2].topRows<3>(), false);
  print_matrix("elevation_cos", tick.jac_cos, false);
  std::printf("\"cos_phi\": %.17g}\n", tick.cos_phi);
  return 0;
}
