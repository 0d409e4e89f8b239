/*
 * isp_codegen: the closed loop's driver loop, compiled after CasADi's code for the
 * step, output and sample functions (one translation unit, see compiled.c_source).
 * NX, NY, NQ (joints), MOTION_SIZE and SAMPLED are #defined before it.
 */
/* Driver loop: n_steps RK4 steps from x (updated in place).
 * motion: (2 n_steps + 1) rows of MOTION_SIZE, the base motion at t0 + j h/2.
 * step_offset is the global index of the first step. Before global step k: a
 * sampled controller samples when k % sample_every == 0, then x and the outputs
 * are logged when k % log_every == 0.
 * Returns -1 when all steps were finite, else the index (in this call) of the
 * step whose result was not finite; x then holds that non-finite result. */
#include <math.h>
#include <stdlib.h>

static void grow(casadi_int* a, casadi_int* r, casadi_int* i, casadi_int* w,
                 int (*work)(casadi_int*, casadi_int*, casadi_int*, casadi_int*)) {
  casadi_int a2, r2, i2, w2;
  work(&a2, &r2, &i2, &w2);
  if (a2 > *a) *a = a2;
  if (r2 > *r) *r = r2;
  if (i2 > *i) *i = i2;
  if (w2 > *w) *w = w2;
}

/* Torque statistics of one log interval (the steps from one logged state to the
 * next), from the torque each step integrates: mean, mean square, peak |tau|,
 * and total variation (including the jump from the previous interval's last step). */
#define N_STATS (4 * NQ)
typedef struct { double sum[NQ], sq[NQ], peak[NQ], tv[NQ]; long long n; } interval_stats;

static void stats_reset(interval_stats* s) {
  int i;
  for (i = 0; i < NQ; ++i) s->sum[i] = s->sq[i] = s->peak[i] = s->tv[i] = 0.0;
  s->n = 0;
}

static void stats_add(interval_stats* s, const double* tau, double* tau_prev) {
  int i;
  for (i = 0; i < NQ; ++i) {
    s->sum[i] += tau[i];
    s->sq[i] += tau[i] * tau[i];
    if (fabs(tau[i]) > s->peak[i]) s->peak[i] = fabs(tau[i]);
    if (isfinite(tau_prev[i])) s->tv[i] += fabs(tau[i] - tau_prev[i]);
    tau_prev[i] = tau[i];
  }
  s->n += 1;
}

static void stats_write(const interval_stats* s, double* row) {
  int i;
  for (i = 0; i < NQ; ++i) {
    row[i] = s->sum[i] / (double)s->n;
    row[NQ + i] = s->sq[i] / (double)s->n;
    row[2 * NQ + i] = s->peak[i];
    row[3 * NQ + i] = s->tv[i];
  }
}

CASADI_SYMBOL_EXPORT long long isp_cl_run(double* x, const double* motion, double h,
    const double* p, long long n_steps, long long log_every, long long step_offset,
    long long sample_every, double* x_log, double* y_log, double* stats_log,
    double* tau_prev, long long* n_logged) {
  casadi_int sz_arg = 0, sz_res = 0, sz_iw = 1, sz_w = 1;
  grow(&sz_arg, &sz_res, &sz_iw, &sz_w, isp_cl_step_work);
  grow(&sz_arg, &sz_res, &sz_iw, &sz_w, isp_cl_output_work);
#if SAMPLED
  grow(&sz_arg, &sz_res, &sz_iw, &sz_w, isp_cl_sample_work);
#endif
  const casadi_real** arg = malloc(sizeof(casadi_real*) * (size_t)sz_arg);
  casadi_real** res = malloc(sizeof(casadi_real*) * (size_t)sz_res);
  casadi_int* iw = malloc(sizeof(casadi_int) * (size_t)sz_iw);
  casadi_real* w = malloc(sizeof(casadi_real) * (size_t)sz_w);
  double x_next[NX], tau_step[NQ];
  interval_stats stats;
  long long bad = -1, logged = 0, k;
  int i;
  (void)sample_every;
  stats_reset(&stats);
  for (k = 0; k < n_steps; ++k) {
    const double* m0 = motion + (2 * k) * MOTION_SIZE;
#if SAMPLED
    if ((k + step_offset) % sample_every == 0) {
      arg[0] = x; arg[1] = m0; arg[2] = p;
      res[0] = x_next;
      isp_cl_sample(arg, res, iw, w, 0);
      for (i = 0; i < NX; ++i) x[i] = x_next[i];
    }
#endif
    if ((k + step_offset) % log_every == 0) {
      if (logged > 0 && stats.n > 0) stats_write(&stats, stats_log + (logged - 1) * N_STATS);
      stats_reset(&stats);
      for (i = 0; i < NX; ++i) x_log[logged * NX + i] = x[i];
      for (i = 0; i < N_STATS; ++i) stats_log[logged * N_STATS + i] = NAN;
      arg[0] = x; arg[1] = m0; arg[2] = p;
      res[0] = y_log + logged * NY;
      isp_cl_output(arg, res, iw, w, 0);
      ++logged;
    }
    arg[0] = x; arg[1] = m0; arg[2] = m0 + MOTION_SIZE; arg[3] = m0 + 2 * MOTION_SIZE;
    arg[4] = &h; arg[5] = p;
    res[0] = x_next; res[1] = tau_step;
    isp_cl_step(arg, res, iw, w, 0);
    for (i = 0; i < NX; ++i) x[i] = x_next[i];
    stats_add(&stats, tau_step, tau_prev);
    for (i = 0; i < NX; ++i) {
      if (!isfinite(x[i])) { bad = k; break; }
    }
    if (bad >= 0) break;
  }
  if (logged > 0 && stats.n > 0) stats_write(&stats, stats_log + (logged - 1) * N_STATS);
  free((void*)arg); free(res); free(iw); free(w);
  *n_logged = logged;
  return bad;
}
