/* MuJoCo's side of the criterion bench `physics_step_lwr4_one_ball`
 * (crates/sim/benches/physics.rs): one mj_step of the LWR4 compiled from robots/lwr4.urdf, with
 * gravity, dt 1 ms, the implicitfast integrator, one position actuator per joint (kp 1e6 N m/rad,
 * kv 1e3 N m s/rad, force limited at the URDF effort, the gains of sim::PhysicsConfig::default)
 * on the integrated command q_ref, and the bench's ball (radius 0.04 m at (0.48, 0.06, 0.63)).
 * As in the Rapier world, the arm collides with the ball only (no self-contacts). The command
 * is the bench's: joint i at (-1)^i 0.2 sin(2 pi t / 4) rad/s.
 *
 * Usage: mujoco_step URDF [WARMUP_S MEASURE_S]. Prints one JSON line of timing, then one with
 * the model's figures (moving mass, joints, largest |q - q_ref| and contacts over the run). */
#include <math.h>
#include <stdio.h>
#include <stdlib.h>
#include <string.h>

#include <mujoco/mujoco.h>

#include "timing.h"

static const double Q0[7] = {0.2, -0.7, 0.1, -0.85, 1.5, 1.0, 0.0}; /* fixtures::Q0 */
static const double KP = 1e6, KV = 1e3, DT = 1e-3;

struct arm {
  const mjModel *m;
  mjData *d;
  double q_ref[7];
  long steps;
  double max_error;
  long contact_steps;
};

static void step(struct arm *a) {
  const double t = (double)a->steps * DT;
  const double s = sin(t * 2.0 * M_PI / 4.0);
  for (int i = 0; i < 7; i++) {
    const double v = (i % 2 == 0) ? 0.2 * s : -0.2 * s;
    a->d->ctrl[i] = a->q_ref[i];
    a->q_ref[i] += v * DT;
  }
  mj_step(a->m, a->d);
  a->steps++;
  for (int i = 0; i < 7; i++) {
    const double e = fabs(a->d->qpos[a->m->jnt_qposadr[i]] - a->q_ref[i]);
    if (e > a->max_error) a->max_error = e;
  }
  a->contact_steps += a->d->ncon > 0;
}

static mjModel *compile(const char *urdf) {
  char error[1024] = "";
  mjSpec *spec = mj_parseXML(urdf, NULL, error, sizeof error);
  if (!spec) {
    fprintf(stderr, "mujoco_step: %s: %s\n", urdf, error);
    exit(2);
  }
  spec->option.timestep = DT;
  spec->option.integrator = mjINT_IMPLICITFAST;
  /* The arm touches the ball only: arm geoms contype 1, affinity 0; the ball 0 and 1. */
  for (mjsElement *e = mjs_firstElement(spec, mjOBJ_GEOM); e; e = mjs_nextElement(spec, e)) {
    mjsGeom *g = mjs_asGeom(e);
    g->contype = 1;
    g->conaffinity = 0;
  }
  mjsBody *world = mjs_findBody(spec, "world");
  mjsGeom *ball = mjs_addGeom(world, NULL);
  ball->type = mjGEOM_SPHERE;
  ball->size[0] = 0.04;
  ball->pos[0] = 0.48;
  ball->pos[1] = 0.06;
  ball->pos[2] = 0.63;
  ball->contype = 0;
  ball->conaffinity = 1;
  int joints = 0;
  for (mjsElement *e = mjs_firstElement(spec, mjOBJ_JOINT); e; e = mjs_nextElement(spec, e)) {
    mjsJoint *j = mjs_asJoint(e);
    mjsActuator *act = mjs_addActuator(spec, NULL);
    double kv[1] = {KV};
    const char *err = mjs_setToPosition(act, KP, kv, NULL, NULL, 0.0);
    if (err && *err) {
      fprintf(stderr, "mujoco_step: position actuator: %s\n", err);
      exit(2);
    }
    act->trntype = mjTRN_JOINT;
    mjs_setString(act->target, mjs_getString(mjs_getName(e)));
    if (j->actfrcrange[1] > j->actfrcrange[0]) {
      act->forcelimited = mjLIMITED_TRUE;
      act->forcerange[0] = j->actfrcrange[0];
      act->forcerange[1] = j->actfrcrange[1];
    }
    joints++;
  }
  if (joints != 7) {
    fprintf(stderr, "mujoco_step: expected 7 joints, the URDF has %d\n", joints);
    exit(2);
  }
  mjModel *m = mj_compile(spec, NULL);
  if (!m) {
    fprintf(stderr, "mujoco_step: compile: %s\n", mjs_getError(spec));
    exit(2);
  }
  mj_deleteSpec(spec);
  return m;
}

int main(int argc, char **argv) {
  if (argc != 2 && argc != 4) {
    fprintf(stderr, "usage: %s URDF [WARMUP_S MEASURE_S]\n", argv[0]);
    return 2;
  }
  const double warmup = argc == 4 ? atof(argv[2]) : 1.0;
  const double measure = argc == 4 ? atof(argv[3]) : 3.0;
  const mjModel *m = compile(argv[1]);
  struct arm a = {m, mj_makeData(m), {0}, 0, 0.0, 0};
  for (int i = 0; i < 7; i++) {
    a.d->qpos[m->jnt_qposadr[i]] = Q0[i];
    a.q_ref[i] = Q0[i];
  }
  mj_forward(m, a.d);

  struct peers_result r;
  PEERS_MEASURE(r, warmup, measure, step(&a));
  char peer[64];
  snprintf(peer, sizeof peer, "MuJoCo %s", mj_versionString());
  peers_print("physics_step_lwr4_one_ball", peer, r);

  double mass = 0.0;
  for (int b = 0; b < m->nbody; b++) {
    if (m->body_dofnum[b] > 0) mass += m->body_mass[b];
  }
  double effort = m->actuator_forcerange[1];
  printf("{\"nv\": %ld, \"nu\": %ld, \"moving_mass\": %.6f, \"effort_joint_1\": %.3f, "
         "\"steps\": %ld, \"max_abs_q_minus_q_ref\": %.3e, \"steps_in_contact\": %ld}\n",
         (long)m->nv, (long)m->nu, mass, effort, a.steps, a.max_error, a.contact_steps);
  mj_deleteData(a.d);
  mj_deleteModel((mjModel *)m);
  return 0;
}
