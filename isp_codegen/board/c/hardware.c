/*
 * isp_codegen: the hardware loop's driver. The embedded C controller, sampled, through
 * the sensor models of isp_codegen/board/hardware.py (encoders, rate gyro, computation delay),
 * against the closed loop's RK4 step in its hardware mode (closed_loop.ClosedLoop,
 * hardware=True: the plant and the reference under the held command, through the
 * motor's lag).
 *
 * Compiled after the closed loop's translation unit (compiled.c_source: CasADi's
 * isp_cl_prepare, isp_cl_hoisted and isp_cl_output, interval_stats.c, and driver.c,
 * whose motion_at, loop_work and loop_open/log/advance/close this file uses): see
 * hardware.c_source. #defined before it:
 *   NX, NY, NQ (joints), NPP, MOTION_SIZE      the closed loop's (compiled.c_source);
 *   X_Q, X_DQ, X_TAU_HELD                      offsets of q, dq and the held command
 *                                              in the loop's state;
 *   N_HW, HW_<NAME>                            size and offsets of the sensor settings
 *                                              (hardware.SENSORS);
 *   N_DRAWS                                    normal draws per sample (hardware.N_DRAWS);
 *   CTRL_PREFIX, CTRL_SOURCE                   the controller's prefix (isp_pid) and file.
 */
#include <string.h>

#include CTRL_SOURCE

#define HW_CAT2(a, b) a##b
#define HW_CAT(a, b) HW_CAT2(a, b)
#define CTRL(suffix) HW_CAT(CTRL_PREFIX, suffix)

/* The rate gyro's axes: the base's p, q, r in B, whatever the joints. */
#define N_GYRO 3

typedef struct {
  CTRL(_params) cp;
  CTRL(_state) cs;
  double tau_pending[NQ];     /* computed at the last sample, applied at the next (delay) */
  double q_encoder_prev[NQ];  /* the encoder angles at the last sample [rad] */
  double bias_walk[N_GYRO];   /* the Gauss-Markov part of the gyro bias [rad/s] */
  long long samples;          /* samples taken so far */
} hw_context;

/* sizeof the context, the controller's parameter struct and its state struct: the
 * caller allocates the first and checks its NumPy layouts of the others against them. */
CASADI_SYMBOL_EXPORT void isp_hw_sizes(long long* sizes) {
  sizes[0] = (long long)sizeof(hw_context);
  sizes[1] = (long long)sizeof(CTRL(_params));
  sizes[2] = (long long)sizeof(CTRL(_state));
}

/* The controller's parameters (a filled CTRL(_params)), its init, the sensors' state. */
CASADI_SYMBOL_EXPORT void isp_hw_init(hw_context* c, const void* params,
                                      const double* bias_walk0) {
  int i;
  memcpy(&c->cp, params, sizeof(c->cp));
  CTRL(_init)(&c->cs, &c->cp);
  for (i = 0; i < NQ; ++i) c->tau_pending[i] = c->q_encoder_prev[i] = 0.0;
  for (i = 0; i < N_GYRO; ++i) c->bias_walk[i] = bias_walk0[i];
  c->samples = 0;
}

/* One sample at the loop's state x and the base motion m0 [w, dw, f]: the sensors read,
 * the controller steps, and the held command x[X_TAU_HELD..] becomes its torque (or,
 * with the computation delay, the torque of the sample before). xi: N_DRAWS normals,
 * the gyro's white noise (N_GYRO), then the bias walk's innovations (N_GYRO). */
static void hw_sample(hw_context* c, double* x, const double* m0, const double* hw,
                      const double* xi) {
  isp_real q[NQ], dq[NQ], w[N_GYRO], tau[NQ];
  const double counts = hw[HW_ENCODER_COUNTS], sample_time = hw[HW_SAMPLE_TIME];
  int i;
  for (i = 0; i < NQ; ++i) {
    double angle = x[X_Q + i], rate = x[X_DQ + i];
    if (counts > 0) {
      const double d = 6.283185307179586 / counts;
      angle = d * floor(angle / d + 0.5);
    }
    if (hw[HW_ENCODER_RATES] != 0) {
      rate = c->samples > 0 ? (angle - c->q_encoder_prev[i]) / sample_time : 0.0;
      c->q_encoder_prev[i] = angle;
    }
    q[i] = (isp_real)angle;
    dq[i] = (isp_real)rate;
  }
  for (i = 0; i < N_GYRO; ++i) {
    w[i] = (isp_real)(m0[i] + hw[HW_GYRO_BIAS + i] + c->bias_walk[i]
                      + hw[HW_GYRO_WHITE_STD] * xi[i]);
    c->bias_walk[i] = hw[HW_BIAS_PHI] * c->bias_walk[i]
                      + hw[HW_BIAS_INNOVATION_STD] * xi[N_GYRO + i];
  }
#ifdef CTRL_TAKES_BASE_MOTION
  {
    /* A law written in Python reads the base's dw and specific force too: the true ones
     * at the sample (no accelerometer model). */
    isp_real dw[3], force[3];
    for (i = 0; i < 3; ++i) {
      dw[i] = (isp_real)m0[3 + i];
      force[i] = (isp_real)m0[6 + i];
    }
    CTRL(_step)(&c->cs, &c->cp, q, dq, w, dw, force, tau);
  }
#else
  CTRL(_step)(&c->cs, &c->cp, q, dq, w, tau);
#endif
  for (i = 0; i < NQ; ++i) {
    if (hw[HW_DELAY] != 0) {
      x[X_TAU_HELD + i] = c->tau_pending[i];
      c->tau_pending[i] = (double)tau[i];
    } else {
      x[X_TAU_HELD + i] = (double)tau[i];
    }
  }
  c->samples += 1;
}

/* n_steps RK4 steps from x (updated in place), as driver.c's isp_cl_run, with the
 * embedded controller sampled before global step k when k % sample_every == 0 (draws:
 * N_DRAWS normals for each sample this call takes, in order), then x, the outputs, the
 * motion and the controller's state struct (state_log: rows of sizeof(CTRL(_state)))
 * logged when k % log_every == 0. Returns -1, or the index of the step whose state
 * went non-finite. */
CASADI_SYMBOL_EXPORT long long isp_hw_run(hw_context* c, double* x, const double* knot_t,
    const double* knot_v, long long n_knots, double h, const double* p, const double* hw,
    long long n_steps, long long log_every, long long step_offset, long long sample_every,
    const double* draws, double* x_log, double* y_log, double* m_log,
    unsigned char* state_log, double* stats_log, double* tau_prev, long long* n_logged) {
  loop_work lw;
  long long bad = -1, logged = 0, taken = 0, k;
  loop_open(&lw, h, p, knot_t, knot_v, n_knots, step_offset);
  for (k = 0; k < n_steps; ++k) {
    if ((k + step_offset) % sample_every == 0) {
      hw_sample(c, x, lw.m0, hw, draws + taken * N_DRAWS);
      ++taken;
#ifdef FRICTION_EVENTS
      lw.g_valid = 0;  /* a new command: the stuck joints' holding torques change */
#endif
    }
    if ((k + step_offset) % log_every == 0) {
      loop_log(&lw, x, p, x_log, y_log, m_log, stats_log, logged);
      memcpy(state_log + logged * (long long)sizeof(c->cs), &c->cs, sizeof(c->cs));
      ++logged;
    }
#ifdef FRICTION_EVENTS
    if (loop_advance_events(&lw, x, knot_t, knot_v, n_knots, h, (double)(step_offset + k), p,
                            tau_prev)) {
#else
    if (loop_advance(&lw, x, knot_t, knot_v, n_knots, h, (double)(step_offset + k), tau_prev)) {
#endif
      bad = k;
      break;
    }
  }
  loop_close(&lw, stats_log, logged);
  *n_logged = logged;
  return bad;
}
