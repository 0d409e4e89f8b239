/*
 * isp_codegen: the closed loop's driver loop, compiled after CasADi's code for the
 * step, output and sample functions and after interval_stats.c (the torque statistics,
 * N_STATS), in one translation unit: see compiled.c_source.
 * NX, NY, NQ (joints), NPP, MOTION_SIZE, KNOT_SIZE, KNOT_FORCE_AT, KNOT_LEVER_AT (where
 * v and r start in a knot's row) and SAMPLED are #defined before it.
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

/* The quintic Hermite interpolant of the three columns from `at` of the knots' rows v0
 * and v1 (value, then first and second derivatives, three columns each) at s, with the
 * basis b (see motion_at). Mirrors the quintic of motion/knots.interpolate. */
static void quintic3(const double* v0, const double* v1, int at, double h, const double* b,
                     double* out) {
  int c;
  for (c = 0; c < 3; ++c) {
    out[c] = b[0] * v0[at + c] + b[3] * v1[at + c]
             + h * (b[1] * v0[at + 3 + c] + b[4] * v1[at + 3 + c]
                    + h * (b[2] * v0[at + 6 + c] + b[5] * v1[at + 6 + c]));
  }
}

/* [w, dw, f] at time t from the quintic Hermite interpolant of the knots: on
 * [t_i, t_i+1], each rate and each component of the specific force v at the centre of
 * motion is the quintic that matches its value and two derivatives at both ends, and
 * dw is the derivative of w's; f = v + dw x r + w x (w x r), r the lever arm of knot i
 * (the same at every knot of a run). *cursor is the interval of the last call: time
 * moves forward, so the search is a step or two. Mirrors motion/knots.interpolate. */
static void motion_at(const double* knot_t, const double* knot_v, long long n_knots,
                      long long* cursor, double t, double* m) {
  long long i = *cursor;
  int c;
  while (i + 2 < n_knots && t >= knot_t[i + 1]) ++i;
  while (i > 0 && t < knot_t[i]) --i;
  *cursor = i;
  {
    const double* v0 = knot_v + i * KNOT_SIZE;
    const double* v1 = v0 + KNOT_SIZE;
    const double* r = v0 + KNOT_LEVER_AT;
    const double h = knot_t[i + 1] - knot_t[i];
    const double s = (t - knot_t[i]) / h, inv_h = 1.0 / h;
    const double s2 = s * s, s3 = s2 * s;
    double b[6], v[3], wxr[3];
    const double d0 = s2 * (-30 + s * (60 - 30 * s));
    const double d1 = 1 + s2 * (-18 + s * (32 - 15 * s));
    const double d2 = 0.5 * s * (2 + s * (-9 + s * (12 - 5 * s)));
    const double d4 = s2 * (-12 + s * (28 - 15 * s));
    const double d5 = 0.5 * s2 * (3 + s * (-8 + 5 * s));
    b[0] = 1 + s3 * (-10 + s * (15 - 6 * s));
    b[1] = s + s3 * (-6 + s * (8 - 3 * s));
    b[2] = 0.5 * s2 * (1 + s * (-3 + s * (3 - s)));
    b[3] = s3 * (10 + s * (-15 + 6 * s));
    b[4] = s3 * (-4 + s * (7 - 3 * s));
    b[5] = 0.5 * s3 * (1 + s * (-2 + s));
    /* Written so that at a knot (s = 0 or 1) every other term is an exact zero and
     * w, dw and v are the knot's own values to the last bit. */
    quintic3(v0, v1, 0, h, b, m);
    for (c = 0; c < 3; ++c) {
      const double y0 = v0[c], y1 = v1[c];
      const double e0 = v0[3 + c], e1 = v1[3 + c];
      const double a0 = v0[6 + c], a1 = v1[6 + c];
      m[3 + c] = d0 * (y0 - y1) * inv_h + d1 * e0 + d4 * e1 + h * (d2 * a0 + d5 * a1);
    }
    quintic3(v0, v1, KNOT_FORCE_AT, h, b, v);
    /* The swing of O about the centre of motion, as NumPy's cross products order it:
     * with r = 0 both terms are exact zeros and f is v to the bit. */
    wxr[0] = m[1] * r[2] - m[2] * r[1];
    wxr[1] = m[2] * r[0] - m[0] * r[2];
    wxr[2] = m[0] * r[1] - m[1] * r[0];
    m[6] = v[0] + ((m[4] * r[2] - m[5] * r[1]) + (m[1] * wxr[2] - m[2] * wxr[1]));
    m[7] = v[1] + ((m[5] * r[0] - m[3] * r[2]) + (m[2] * wxr[0] - m[0] * wxr[2]));
    m[8] = v[2] + ((m[3] * r[1] - m[4] * r[0]) + (m[0] * wxr[1] - m[1] * wxr[0]));
  }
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
  lw->arg = malloc(sizeof(casadi_real*) * (size_t)sz_arg);
  lw->res = malloc(sizeof(casadi_real*) * (size_t)sz_res);
  lw->iw = malloc(sizeof(casadi_int) * (size_t)sz_iw);
  lw->w = malloc(sizeof(casadi_real) * (size_t)sz_w);
  lw->cursor = 0;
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
    }
#endif
    if ((k + step_offset) % log_every == 0) {
      loop_log(&lw, x, p, x_log, y_log, m_log, stats_log, logged);
      ++logged;
    }
    if (loop_advance(&lw, x, knot_t, knot_v, n_knots, h, (double)(step_offset + k), tau_prev)) {
      bad = k;
      break;
    }
  }
  loop_close(&lw, stats_log, logged);
  *n_logged = logged;
  return bad;
}
