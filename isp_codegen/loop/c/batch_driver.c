/*
 * isp_codegen: the batched driver loop, N runs of one closed loop stepped together.
 *
 * Compiled after the closed loop's whole translation unit (compiled.c_source: CasADi's
 * prepare, step, output and sample functions, interval_stats.c and driver.c, whose
 * motion_at and grow it uses, so that a lane interpolates its knots exactly as a single
 * run does) and after the lane-major step isp_cl_lanes (batch.lane_step_source). BL
 * (lanes) is #defined before it, as are NX, NY, NQ, NPP, MOTION_SIZE and SAMPLED.
 *
 * Lane l's state, motion and hoisted parameters are element l of every BL-wide column:
 * value i of lane l is at [i * BL + l]. The step of all lanes is one call of
 * isp_cl_lanes, whose loops run across the lanes; the rest (the knots' interpolation,
 * the log, the outputs, the sample, the torque statistics) is each lane's own, in C
 * calls that single runs make too.
 */
#include <math.h>
#include <stdlib.h>

/* A lane's scalar work: CasADi's work vectors for prepare, output and sample, its knots'
 * cursor, its torque statistics and its motion at the step's start, middle and end. */
typedef struct {
  const casadi_real** arg;
  casadi_real** res;
  casadi_int* iw;
  casadi_real* w;
  double pp[NPP + 1], x[NX], x_next[NX], tau[NQ];
  double m0[MOTION_SIZE], m_half[MOTION_SIZE], m1[MOTION_SIZE];
  interval_stats stats;
  long long cursor;
} lane_work;

static void lane_open(lane_work* lw, double h, const double* p, const double* knot_t,
                      const double* knot_v, long long n_knots, long long step_offset) {
  casadi_int sz_arg = 0, sz_res = 0, sz_iw = 1, sz_w = 1;
  grow(&sz_arg, &sz_res, &sz_iw, &sz_w, isp_cl_prepare_work);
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

static void lane_free(lane_work* lw) {
  free((void*)lw->arg); free(lw->res); free(lw->iw); free(lw->w);
}

/* Lane l's values into (or out of) column l of the lane-major block. */
static void to_lanes(const double* v, int n, int l, double* block) {
  int i;
  for (i = 0; i < n; ++i) block[i * BL + l] = v[i];
}
static void from_lanes(const double* block, int n, int l, double* v) {
  int i;
  for (i = 0; i < n; ++i) v[i] = block[i * BL + l];
}

/* n_steps RK4 steps of n_lanes runs (n_lanes <= BL), each as isp_cl_run would step it.
 * Per lane l: x + l NX (updated in place), its knots knot_t[l], knot_v[l] (n_knots[l]
 * rows), its parameters p + l n_p, its logs at x_log + l n_log_max NX (and the same for
 * y_log, m_log, stats_log), tau_prev + l NQ. alive[l] is 1 for a lane to step; a lane
 * whose state goes non-finite gets bad[l] = the index (in this call) of that step, its
 * x the non-finite result (as a single run's), alive[l] = 0, and is not stepped again,
 * while the others go on. n_logged[l]: the rows lane l logged. Lanes past n_lanes, and
 * dead lanes, compute on a copy of a live lane's inputs and are discarded.
 * Returns the number of lanes still alive. */
CASADI_SYMBOL_EXPORT long long isp_cl_batch_run(long long n_lanes, double* x,
    const double* const* knot_t, const double* const* knot_v, const long long* n_knots,
    double h, const double* p, long long n_p, long long n_steps, long long log_every,
    long long step_offset, long long sample_every, double* x_log, double* y_log,
    double* m_log, double* stats_log, long long n_log_max, double* tau_prev,
    long long* alive, long long* bad, long long* n_logged) {
  lane_work* lanes = malloc(sizeof(lane_work) * (size_t)n_lanes);
  /* Lane-major blocks: the state, the motion at the step's start, middle and end, the
   * hoisted parameters, and the step's results. */
  double* xb = malloc(sizeof(double) * NX * BL);
  double* m0b = malloc(sizeof(double) * MOTION_SIZE * BL);
  double* mhb = malloc(sizeof(double) * MOTION_SIZE * BL);
  double* m1b = malloc(sizeof(double) * MOTION_SIZE * BL);
  double* ppb = malloc(sizeof(double) * (NPP + 1) * BL);
  double* xnb = malloc(sizeof(double) * NX * BL);
  double* taub = malloc(sizeof(double) * NQ * BL);
  long long k, n_alive = 0;
  int l, i, filler = -1;
  (void)sample_every;
  for (l = 0; l < n_lanes; ++l) {
    lane_work* lw = lanes + l;
    lane_open(lw, h, p + l * n_p, knot_t[l], knot_v[l], n_knots[l], step_offset);
    for (i = 0; i < NX; ++i) lw->x[i] = x[l * NX + i];
    n_logged[l] = 0;
    bad[l] = -1;
    if (alive[l]) {
      ++n_alive;
      if (filler < 0) filler = l;
    }
  }
  if (filler < 0) filler = 0;
  /* Every lane of the blocks starts from a live lane's values: the filler's for those
   * that are not stepped (past n_lanes, or dead). */
  for (l = 0; l < BL; ++l) {
    const lane_work* src = lanes + ((l < n_lanes && alive[l]) ? l : filler);
    to_lanes(src->x, NX, l, xb);
    to_lanes(src->pp, NPP, l, ppb);
    to_lanes(src->m0, MOTION_SIZE, l, m0b);
  }
  for (k = 0; k < n_steps && n_alive > 0; ++k) {
    const long long global = step_offset + k;
    const double t_half = ((double)global + 0.5) * h, t_end = ((double)global + 1.0) * h;
    for (l = 0; l < n_lanes; ++l) {
      lane_work* lw = lanes + l;
      if (!alive[l]) continue;
#if SAMPLED
      if (global % sample_every == 0) {
        lw->arg[0] = lw->x; lw->arg[1] = lw->m0; lw->arg[2] = p + l * n_p;
        lw->res[0] = lw->x_next;
        isp_cl_sample(lw->arg, lw->res, lw->iw, lw->w, 0);
        for (i = 0; i < NX; ++i) lw->x[i] = lw->x_next[i];
        to_lanes(lw->x, NX, l, xb);
      }
#endif
      if (global % log_every == 0) {
        const long long row = n_logged[l];
        double* xl = x_log + (l * n_log_max + row) * NX;
        stats_open_row(&lw->stats, stats_log + l * n_log_max * N_STATS, row);
        for (i = 0; i < NX; ++i) xl[i] = lw->x[i];
        for (i = 0; i < MOTION_SIZE; ++i)
          m_log[(l * n_log_max + row) * MOTION_SIZE + i] = lw->m0[i];
        lw->arg[0] = lw->x; lw->arg[1] = lw->m0; lw->arg[2] = p + l * n_p;
        lw->res[0] = y_log + (l * n_log_max + row) * NY;
        isp_cl_output(lw->arg, lw->res, lw->iw, lw->w, 0);
        n_logged[l] = row + 1;
      }
      motion_at(knot_t[l], knot_v[l], n_knots[l], &lw->cursor, t_half, lw->m_half);
      motion_at(knot_t[l], knot_v[l], n_knots[l], &lw->cursor, t_end, lw->m1);
      to_lanes(lw->m_half, MOTION_SIZE, l, mhb);
      to_lanes(lw->m1, MOTION_SIZE, l, m1b);
    }
    {
      const double* in[5];
      double* out[2];
      in[0] = xb; in[1] = m0b; in[2] = mhb; in[3] = m1b; in[4] = ppb;
      out[0] = xnb; out[1] = taub;
      isp_cl_lanes(in, out);
    }
    for (l = 0; l < n_lanes; ++l) {
      lane_work* lw = lanes + l;
      if (!alive[l]) continue;
      from_lanes(xnb, NX, l, lw->x);
      from_lanes(taub, NQ, l, lw->tau);
      for (i = 0; i < MOTION_SIZE; ++i) lw->m0[i] = lw->m1[i];
      stats_add(&lw->stats, lw->tau, tau_prev + l * NQ);
      for (i = 0; i < NX; ++i) {
        if (!isfinite(lw->x[i])) break;
      }
      if (i < NX) {   /* diverged: the lane keeps this result and stops here */
        bad[l] = k;
        alive[l] = 0;
        --n_alive;
        continue;
      }
      for (i = 0; i < NX; ++i) xb[i * BL + l] = lw->x[i];
      for (i = 0; i < MOTION_SIZE; ++i) m0b[i * BL + l] = lw->m1[i];
    }
  }
  for (l = 0; l < n_lanes; ++l) {
    stats_close_row(&lanes[l].stats, stats_log + l * n_log_max * N_STATS, n_logged[l]);
    for (i = 0; i < NX; ++i) x[l * NX + i] = lanes[l].x[i];
    lane_free(lanes + l);
  }
  free(lanes); free(xb); free(m0b); free(mhb); free(m1b); free(ppb); free(xnb); free(taub);
  return n_alive;
}
