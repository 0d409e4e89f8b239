/*
 * isp_codegen: the closed loop's driver loop, compiled after CasADi's code for the
 * step, output and sample functions and after interval_stats.c (the torque statistics,
 * N_STATS), in one translation unit: see compiled.c_source.
 * NX, NY, NQ (joints), NPP, MOTION_SIZE, KNOT_SIZE, KNOT_FORCE_AT, KNOT_LEVER_AT (where
 * v and r start in a knot's row) and SAMPLED are #defined before it; a loop with a
 * stick-slip joint also #defines FRICTION_EVENTS, MODE_AT and DQ_AT (where the modes and
 * the rates start in x) and STICK_SLIP (an initializer: 1 for each stick-slip joint).
 */
/* Driver loop: n_steps RK4 steps from x (updated in place).
 * The base motion comes as knots (see isp_codegen/motion/knots.py): knot_t
 * (n_knots, increasing) and knot_v (n_knots rows of KNOT_SIZE: w, dw, ddw, the
 * specific force v at the base's centre of motion, dv, ddv, and the lever arm r of O),
 * and is interpolated here at t_k, t_k + h/2 and t_k + h of each step t_k = k h.
 * step_offset is the global index of the first step. Before global step k: a
 * sampled controller samples when k % sample_every == 0, then x, the outputs and
 * the motion [w, dw, f] are logged when k % log_every == 0.
 * Returns -1 when all steps were finite, else the index (in this call) of the
 * step whose result was not finite; x then holds that non-finite result. */
#include <math.h>
#include <stdlib.h>

/* motion_at's interpolant, written once for the scalar driver and the batched driver's
 * lanes (loop/c/batch_driver.c), which must do its operations in its order to give its
 * bits: ISP_MOTION_BASIS declares the basis at s in [0, 1] of an interval of length h
 * (b0..b5 of the value, d0..d5 of its derivative, inv_h = 1 / h), ISP_MOTION_AT fills
 * m[0..8] (values of type T: double, or a vector of lanes) from the knots' rows v0, v1
 * and the lever arm r. On [t_i, t_i+1], each rate and each component of the specific
 * force v at the centre of motion is the quintic that matches its value and two
 * derivatives at both ends (value, then first and second derivatives, three columns
 * each), dw is the derivative of w's, and f = v + dw x r + w x (w x r). Written so that
 * at a knot (s = 0 or 1) every other term is an exact zero and w, dw and v are the
 * knot's own values to the last bit; the swing of O about the centre of motion as
 * NumPy's cross products order it: with r = 0 both terms are exact zeros and f is v to
 * the bit. Mirrors motion/knots.interpolate. */
#define ISP_MOTION_BASIS(s, h) \
  const double s2 = (s) * (s), s3 = s2 * (s), inv_h = 1.0 / (h); \
  const double d0 = s2 * (-30 + (s) * (60 - 30 * (s))); \
  const double d1 = 1 + s2 * (-18 + (s) * (32 - 15 * (s))); \
  const double d2 = 0.5 * (s) * (2 + (s) * (-9 + (s) * (12 - 5 * (s)))); \
  const double d4 = s2 * (-12 + (s) * (28 - 15 * (s))); \
  const double d5 = 0.5 * s2 * (3 + (s) * (-8 + 5 * (s))); \
  const double b0 = 1 + s3 * (-10 + (s) * (15 - 6 * (s))); \
  const double b1 = (s) + s3 * (-6 + (s) * (8 - 3 * (s))); \
  const double b2 = 0.5 * s2 * (1 + (s) * (-3 + (s) * (3 - (s)))); \
  const double b3 = s3 * (10 + (s) * (-15 + 6 * (s))); \
  const double b4 = s3 * (-4 + (s) * (7 - 3 * (s))); \
  const double b5 = 0.5 * s3 * (1 + (s) * (-2 + (s)))
#define ISP_QUINTIC(v0, v1, at, h) \
  (b0 * (v0)[at] + b3 * (v1)[at] \
   + (h) * (b1 * (v0)[(at) + 3] + b4 * (v1)[(at) + 3] \
            + (h) * (b2 * (v0)[(at) + 6] + b5 * (v1)[(at) + 6])))
#define ISP_MOTION_AT(T, v0, v1, r, h, m) do { \
  T v_[3], wxr_[3]; \
  int c_; \
  for (c_ = 0; c_ < 3; ++c_) { \
    (m)[c_] = ISP_QUINTIC(v0, v1, c_, h); \
    (m)[3 + c_] = d0 * ((v0)[c_] - (v1)[c_]) * inv_h + d1 * (v0)[3 + c_] \
                  + d4 * (v1)[3 + c_] + (h) * (d2 * (v0)[6 + c_] + d5 * (v1)[6 + c_]); \
    v_[c_] = ISP_QUINTIC(v0, v1, KNOT_FORCE_AT + c_, h); \
  } \
  wxr_[0] = (m)[1] * (r)[2] - (m)[2] * (r)[1]; \
  wxr_[1] = (m)[2] * (r)[0] - (m)[0] * (r)[2]; \
  wxr_[2] = (m)[0] * (r)[1] - (m)[1] * (r)[0]; \
  (m)[6] = v_[0] + (((m)[4] * (r)[2] - (m)[5] * (r)[1]) + ((m)[1] * wxr_[2] - (m)[2] * wxr_[1])); \
  (m)[7] = v_[1] + (((m)[5] * (r)[0] - (m)[3] * (r)[2]) + ((m)[2] * wxr_[0] - (m)[0] * wxr_[2])); \
  (m)[8] = v_[2] + (((m)[3] * (r)[1] - (m)[4] * (r)[0]) + ((m)[0] * wxr_[1] - (m)[1] * wxr_[0])); \
  } while (0)

/* The knots' interval that holds t: *cursor is the interval of the last call; time moves
 * forward, so the search is a step or two. */
static long long knot_interval(const double* knot_t, long long n_knots, long long* cursor,
                               double t) {
  long long i = *cursor;
  while (i + 2 < n_knots && t >= knot_t[i + 1]) ++i;
  while (i > 0 && t < knot_t[i]) --i;
  *cursor = i;
  return i;
}

/* [w, dw, f] at time t from the quintic Hermite interpolant of the knots (the lever arm
 * r of knot i, the same at every knot of a run). */
static void motion_at(const double* knot_t, const double* knot_v, long long n_knots,
                      long long* cursor, double t, double* m) {
  const long long i = knot_interval(knot_t, n_knots, cursor, t);
  const double* v0 = knot_v + i * KNOT_SIZE;
  const double* v1 = v0 + KNOT_SIZE;
  const double* r = v0 + KNOT_LEVER_AT;
  const double h = knot_t[i + 1] - knot_t[i];
  const double s = (t - knot_t[i]) / h;
  ISP_MOTION_BASIS(s, h);
  ISP_MOTION_AT(double, v0, v1, r, h, m);
}

static void grow(casadi_int* a, casadi_int* r, casadi_int* i, casadi_int* w,
                 int (*work)(casadi_int*, casadi_int*, casadi_int*, casadi_int*)) {
  casadi_int a2, r2, i2, w2;
  work(&a2, &r2, &i2, &w2);
  if (a2 > *a) *a = a2;
  if (r2 > *r) *r = r2;
  if (i2 > *i) *i = i2;
  if (w2 > *w) *w = w2;
}

/* What one call of a driver loop works with: CasADi's work vectors, the parameters
 * hoisted out of the step (pp, once per call: see rewrite.py), the base motion at the
 * step's start, middle and end (the end is the next start), the torque statistics.
 * Shared by isp_cl_run below and the hardware loop's driver (board/c/hardware.c). */
typedef struct {
  const casadi_real** arg;
  casadi_real** res;
  casadi_int* iw;
  casadi_real* w;
  double x_next[NX], tau_step[NQ], pp[NPP + 1];
  double m0[MOTION_SIZE], m_half[MOTION_SIZE], m1[MOTION_SIZE];
  interval_stats stats;
  long long cursor;
#ifdef FRICTION_EVENTS
  double g_next[NQ];  /* the event functions at the state the last step ended on */
  int g_valid;        /* 0: not known (the run's start, a sample since) */
#endif
} loop_work;

/* Allocate the work vectors, hoist h and p, and take the motion at the first step. */
static void loop_open(loop_work* lw, double h, const double* p, const double* knot_t,
                      const double* knot_v, long long n_knots, long long step_offset) {
  casadi_int sz_arg = 0, sz_res = 0, sz_iw = 1, sz_w = 1;
  grow(&sz_arg, &sz_res, &sz_iw, &sz_w, isp_cl_prepare_work);
  grow(&sz_arg, &sz_res, &sz_iw, &sz_w, isp_cl_hoisted_work);
  grow(&sz_arg, &sz_res, &sz_iw, &sz_w, isp_cl_output_work);
#if SAMPLED
  grow(&sz_arg, &sz_res, &sz_iw, &sz_w, isp_cl_sample_work);
#endif
#ifdef FRICTION_EVENTS
  grow(&sz_arg, &sz_res, &sz_iw, &sz_w, isp_cl_step_work);
  grow(&sz_arg, &sz_res, &sz_iw, &sz_w, isp_cl_friction_work);
#endif
  lw->arg = malloc(sizeof(casadi_real*) * (size_t)sz_arg);
  lw->res = malloc(sizeof(casadi_real*) * (size_t)sz_res);
  lw->iw = malloc(sizeof(casadi_int) * (size_t)sz_iw);
  lw->w = malloc(sizeof(casadi_real) * (size_t)sz_w);
  lw->cursor = 0;
#ifdef FRICTION_EVENTS
  lw->g_valid = 0;
#endif
  stats_reset(&lw->stats);
  lw->arg[0] = &h; lw->arg[1] = p;
  lw->res[0] = lw->pp;
  isp_cl_prepare(lw->arg, lw->res, lw->iw, lw->w, 0);
  motion_at(knot_t, knot_v, n_knots, &lw->cursor, (double)step_offset * h, lw->m0);
}

/* Log row `logged`: x, the motion at its instant and the loop's outputs there; the
 * torque statistics of the steps that follow go to the same row. */
static void loop_log(loop_work* lw, const double* x, const double* p, double* x_log,
                     double* y_log, double* m_log, double* stats_log, long long logged) {
  int i;
  stats_open_row(&lw->stats, stats_log, logged);
  for (i = 0; i < NX; ++i) x_log[logged * NX + i] = x[i];
  for (i = 0; i < MOTION_SIZE; ++i) m_log[logged * MOTION_SIZE + i] = lw->m0[i];
  lw->arg[0] = x; lw->arg[1] = lw->m0; lw->arg[2] = p;
  lw->res[0] = y_log + logged * NY;
  isp_cl_output(lw->arg, lw->res, lw->iw, lw->w, 0);
}

/* One RK4 step of global index step_index from x (in place), over the motion's knots;
 * its torque into the statistics. Returns 1 when the new state is not finite. */
static int loop_advance(loop_work* lw, double* x, const double* knot_t, const double* knot_v,
                        long long n_knots, double h, double step_index, double* tau_prev) {
  int i;
  motion_at(knot_t, knot_v, n_knots, &lw->cursor, (step_index + 0.5) * h, lw->m_half);
  motion_at(knot_t, knot_v, n_knots, &lw->cursor, (step_index + 1.0) * h, lw->m1);
  lw->arg[0] = x; lw->arg[1] = lw->m0; lw->arg[2] = lw->m_half; lw->arg[3] = lw->m1;
  lw->arg[4] = lw->pp;
  lw->res[0] = lw->x_next; lw->res[1] = lw->tau_step;
  isp_cl_hoisted(lw->arg, lw->res, lw->iw, lw->w, 0);
  for (i = 0; i < NX; ++i) x[i] = lw->x_next[i];
  for (i = 0; i < MOTION_SIZE; ++i) lw->m0[i] = lw->m1[i];
  stats_add(&lw->stats, lw->tau_step, tau_prev);
  for (i = 0; i < NX; ++i) {
    if (!isfinite(x[i])) return 1;
  }
  return 0;
}

#ifdef FRICTION_EVENTS
/* Stick-slip events located inside a step: the twin of loop/friction_events.py (its
 * docstring gives the algorithm; the two agree to rounding). */
#define MAX_EVENTS 16
#define THETA_TOLERANCE 1e-13
#define MAX_ITERATIONS 80
static const int stick_slip[NQ] = STICK_SLIP;

/* The event functions g and holding torques at state x and motion m. */
static void friction_at(loop_work* lw, const double* x, const double* m, const double* p,
                        double* g, double* hold) {
  lw->arg[0] = x; lw->arg[1] = m; lw->arg[2] = p;
  lw->res[0] = g; lw->res[1] = hold;
  isp_cl_friction(lw->arg, lw->res, lw->iw, lw->w, 0);
}

/* RK4 from t over dt (the step as composed, h a parameter); the motion at t + dt to m_b. */
static void step_piece(loop_work* lw, const double* x, const double* knot_t,
                       const double* knot_v, long long n_knots, double t, double dt,
                       const double* p, double* x_out, double* tau_out, double* m_b) {
  double m_a[MOTION_SIZE], m_h[MOTION_SIZE];
  motion_at(knot_t, knot_v, n_knots, &lw->cursor, t, m_a);
  motion_at(knot_t, knot_v, n_knots, &lw->cursor, t + 0.5 * dt, m_h);
  motion_at(knot_t, knot_v, n_knots, &lw->cursor, t + dt, m_b);
  lw->arg[0] = x; lw->arg[1] = m_a; lw->arg[2] = m_h; lw->arg[3] = m_b;
  lw->arg[4] = &dt; lw->arg[5] = p;
  lw->res[0] = x_out; lw->res[1] = tau_out;
  isp_cl_step(lw->arg, lw->res, lw->iw, lw->w, 0);
}

/* The modes switched at an event at t: a slipping joint that crossed is stuck (its rate
 * exactly 0); then the stuck joint whose holding torque exceeds its breakaway torque
 * most slips the way the torque pushes it, each joint at most once. A joint whose mode
 * changed (or that stopped and broke away the same way) gets t as its last switch
 * (the block after the modes). */
static void switch_modes(loop_work* lw, double* x, const int* crossed, const double* m,
                         const double* p, double t) {
  double g[NQ], hold[NQ], before[NQ];
  int released[NQ], k, round;
  for (k = 0; k < NQ; ++k) {
    released[k] = 0;
    before[k] = x[MODE_AT + k];
    if (stick_slip[k] && crossed[k] && x[MODE_AT + k] != 0.0) {
      x[MODE_AT + k] = 0.0;
      x[DQ_AT + k] = 0.0;
    }
  }
  for (round = 0; round < NQ; ++round) {
    double worst = 0.0;
    int at = -1;
    friction_at(lw, x, m, p, g, hold);
    for (k = 0; k < NQ; ++k) {
      if (stick_slip[k] && x[MODE_AT + k] == 0.0 && !released[k] && g[k] < worst) {
        worst = g[k];
        at = k;
      }
    }
    if (at < 0) break;
    x[MODE_AT + at] = hold[at] > 0.0 ? -1.0 : 1.0;
    released[at] = 1;
  }
  for (k = 0; k < NQ; ++k) {
    if (x[MODE_AT + k] != before[k] || (released[k] && crossed[k])) x[MODE_AT + NQ + k] = t;
  }
}

static double min_crossed(const double* g, const int* crossed) {
  double out = INFINITY;
  int k;
  for (k = 0; k < NQ; ++k) {
    if (crossed[k] && g[k] < out) out = g[k];
  }
  return out;
}

/* loop_advance with the step's stick-slip events located and switched. */
static int loop_advance_events(loop_work* lw, double* x, const double* knot_t,
                               const double* knot_v, long long n_knots, double h,
                               double step_index, const double* p, double* tau_prev) {
  const double t0 = step_index * h, t_end = t0 + h;
  double t_a = t0, g0[NQ], g_end[NQ], hold[NQ], x_end[NX], tau_end[NQ], tau_sum[NQ];
  double m_a[MOTION_SIZE], m_b[MOTION_SIZE];
  int crossed[NQ], any, event, i, k, whole = 1;
  for (k = 0; k < NQ; ++k) tau_sum[k] = 0.0;
  for (i = 0; i < MOTION_SIZE; ++i) m_a[i] = lw->m0[i];
  if (lw->g_valid) {
    for (k = 0; k < NQ; ++k) g0[k] = lw->g_next[k];
  } else {
    friction_at(lw, x, m_a, p, g0, hold);
  }
  any = 0;
  for (k = 0; k < NQ; ++k) { crossed[k] = g0[k] < 0.0; any |= crossed[k]; }
  if (any) {
    switch_modes(lw, x, crossed, m_a, p, t_a);
    friction_at(lw, x, m_a, p, g0, hold);
  }
  for (event = 0; event <= MAX_EVENTS; ++event) {
    const double span = whole ? h : t_end - t_a;
    double lo = 0.0, hi = 1.0, g_lo, g_hi, x_hi[NX], tau_hi[NQ], gs_hi[NQ];
    int side = 0, iteration;
    if (whole) {
      motion_at(knot_t, knot_v, n_knots, &lw->cursor, (step_index + 0.5) * h, lw->m_half);
      motion_at(knot_t, knot_v, n_knots, &lw->cursor, (step_index + 1.0) * h, lw->m1);
      lw->arg[0] = x; lw->arg[1] = lw->m0; lw->arg[2] = lw->m_half; lw->arg[3] = lw->m1;
      lw->arg[4] = lw->pp;
      lw->res[0] = x_end; lw->res[1] = tau_end;
      isp_cl_hoisted(lw->arg, lw->res, lw->iw, lw->w, 0);
      for (i = 0; i < MOTION_SIZE; ++i) m_b[i] = lw->m1[i];
    } else {
      step_piece(lw, x, knot_t, knot_v, n_knots, t_a, span, p, x_end, tau_end, m_b);
    }
    friction_at(lw, x_end, m_b, p, g_end, hold);
    any = 0;
    for (k = 0; k < NQ; ++k) { crossed[k] = g_end[k] < 0.0; any |= crossed[k]; }
    if (!any || event == MAX_EVENTS) {
      for (k = 0; k < NQ; ++k) {
        tau_sum[k] += tau_end[k] * (span / h);
        lw->g_next[k] = g_end[k];
      }
      for (i = 0; i < NX; ++i) x[i] = x_end[i];
      lw->g_valid = !any;
      break;
    }
    g_lo = min_crossed(g0, crossed);
    if (g_lo < 0.0) g_lo = 0.0;
    g_hi = min_crossed(g_end, crossed);
    for (i = 0; i < NX; ++i) x_hi[i] = x_end[i];
    for (k = 0; k < NQ; ++k) { tau_hi[k] = tau_end[k]; gs_hi[k] = g_end[k]; }
    for (iteration = 0; iteration < MAX_ITERATIONS; ++iteration) {
      double theta, value, x_th[NX], tau_th[NQ], g_th[NQ], m_th[MOTION_SIZE];
      if (hi - lo <= THETA_TOLERANCE) break;
      theta = g_hi != g_lo ? hi - g_hi * (hi - lo) / (g_hi - g_lo) : 0.5 * (lo + hi);
      if (!(lo < theta && theta < hi)) theta = 0.5 * (lo + hi);
      step_piece(lw, x, knot_t, knot_v, n_knots, t_a, theta * span, p, x_th, tau_th, m_th);
      friction_at(lw, x_th, m_th, p, g_th, hold);
      value = min_crossed(g_th, crossed);
      if (value < 0.0) {
        hi = theta; g_hi = value;
        for (i = 0; i < NX; ++i) x_hi[i] = x_th[i];
        for (k = 0; k < NQ; ++k) { tau_hi[k] = tau_th[k]; gs_hi[k] = g_th[k]; }
        if (side == -1) g_lo *= 0.5;
        side = -1;
      } else {
        lo = theta; g_lo = value;
        if (side == 1) g_hi *= 0.5;
        side = 1;
        if (value == 0.0) {
          hi = theta;
          for (i = 0; i < NX; ++i) x_hi[i] = x_th[i];
          for (k = 0; k < NQ; ++k) { tau_hi[k] = tau_th[k]; gs_hi[k] = g_th[k]; }
          break;
        }
      }
    }
    for (k = 0; k < NQ; ++k) tau_sum[k] += tau_hi[k] * (hi * span / h);
    t_a += hi * span;
    for (i = 0; i < NX; ++i) x[i] = x_hi[i];
    for (k = 0; k < NQ; ++k) crossed[k] = crossed[k] && gs_hi[k] <= 0.0;
    motion_at(knot_t, knot_v, n_knots, &lw->cursor, t_a, m_a);
    switch_modes(lw, x, crossed, m_a, p, t_a);
    friction_at(lw, x, m_a, p, g0, hold);
    whole = 0;
  }
  motion_at(knot_t, knot_v, n_knots, &lw->cursor, (step_index + 1.0) * h, lw->m0);
  stats_add(&lw->stats, tau_sum, tau_prev);
  for (i = 0; i < NX; ++i) {
    if (!isfinite(x[i])) return 1;
  }
  return 0;
}
#endif

/* Close the last log row's statistics and free the work vectors. */
static void loop_close(loop_work* lw, double* stats_log, long long logged) {
  stats_close_row(&lw->stats, stats_log, logged);
  free((void*)lw->arg); free(lw->res); free(lw->iw); free(lw->w);
}

CASADI_SYMBOL_EXPORT long long isp_cl_run(double* x, const double* knot_t,
    const double* knot_v, long long n_knots, double h, const double* p, long long n_steps,
    long long log_every, long long step_offset, long long sample_every, double* x_log,
    double* y_log, double* m_log, double* stats_log, double* tau_prev, long long* n_logged) {
  loop_work lw;
  long long bad = -1, logged = 0, k;
  (void)sample_every;
  loop_open(&lw, h, p, knot_t, knot_v, n_knots, step_offset);
  for (k = 0; k < n_steps; ++k) {
#if SAMPLED
    if ((k + step_offset) % sample_every == 0) {
      int i;
      lw.arg[0] = x; lw.arg[1] = lw.m0; lw.arg[2] = p;
      lw.res[0] = lw.x_next;
      isp_cl_sample(lw.arg, lw.res, lw.iw, lw.w, 0);
      for (i = 0; i < NX; ++i) x[i] = lw.x_next[i];
#ifdef FRICTION_EVENTS
      lw.g_valid = 0;  /* a new held torque: the stuck joints' holding torques change */
#endif
    }
#endif
    if ((k + step_offset) % log_every == 0) {
      loop_log(&lw, x, p, x_log, y_log, m_log, stats_log, logged);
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
