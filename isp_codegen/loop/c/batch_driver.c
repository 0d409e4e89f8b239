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
 * cursor and its motion at the step's start, middle and end. */
typedef struct {
  const casadi_real** arg;
  casadi_real** res;
  casadi_int* iw;
  casadi_real* w;
  double pp[NPP + 1], x[NX], x_next[NX];
  double m0[MOTION_SIZE], m_half[MOTION_SIZE], m1[MOTION_SIZE];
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

/* motion_at for every lane at once, for lanes whose knots share their times knot_t:
 * kv holds knot i's value c of lane l at [(i * KNOT_SIZE + c) * BL + l], and the motion
 * goes to the lane-major block mb ([c * BL + l]). The interval and its basis are found
 * once; each lane's values are then motion_at's to the last bit (the same operations on
 * the same operands in the same order, vector for scalar, no contraction). */
static ISP_LANE_CLONES void motion_at_lanes(const double* knot_t, const double* kv,
                                            long long n_knots, long long* cursor, double t,
                                            double* mb) {
  const long long i = knot_interval(knot_t, n_knots, cursor, t);
  const isp_vu* v0 = (const isp_vu*)(kv + i * KNOT_SIZE * BL);
  const isp_vu* v1 = v0 + KNOT_SIZE;
  const isp_vu* r = v0 + KNOT_LEVER_AT;
  isp_vu* m = (isp_vu*)mb;
  const double h = knot_t[i + 1] - knot_t[i];
  const double s = (t - knot_t[i]) / h;
  ISP_MOTION_BASIS(s, h);
  ISP_MOTION_AT(isp_v, v0, v1, r, h, m);
}

/* stats_add for every lane: lane l's sums of the block's torques, as stats_add sums a
 * single run's (the same operations in the same order). A lane's row, once closed
 * (when it diverges), is not read again. */
typedef struct { double sum[NQ * BL], sq[NQ * BL], peak[NQ * BL], tv[NQ * BL]; long long n; }
  lane_stats;

static ISP_LANE_CLONES void stats_add_lanes(lane_stats* s, const double* taub,
                                            double* tau_prevb) {
  int i;
  for (i = 0; i < NQ; ++i) {
    const isp_v tau = *(const isp_vu*)(taub + i * BL);
    const isp_v prev = *(const isp_vu*)(tau_prevb + i * BL);
    const isp_v magnitude = isp_fabs(tau);
    isp_vu* sum = (isp_vu*)(s->sum + i * BL);
    isp_vu* sq = (isp_vu*)(s->sq + i * BL);
    isp_vu* peak = (isp_vu*)(s->peak + i * BL);
    isp_vu* tv = (isp_vu*)(s->tv + i * BL);
    *sum = *sum + tau;
    *sq = *sq + tau * tau;
    *peak = isp_sel(magnitude > *peak, magnitude, *peak);
    /* isfinite(prev): |prev| below infinity (false for NaN) */
    *tv = isp_sel(isp_fabs(prev) < INFINITY, *tv + isp_fabs(tau - prev), *tv);
    *(isp_vu*)(tau_prevb + i * BL) = tau;
  }
  s->n += 1;
}

/* Lane l's statistics as a single run's interval_stats (for stats_write). */
static void lane_stats_of(const lane_stats* s, int l, interval_stats* out) {
  int i;
  for (i = 0; i < NQ; ++i) {
    out->sum[i] = s->sum[i * BL + l];
    out->sq[i] = s->sq[i * BL + l];
    out->peak[i] = s->peak[i * BL + l];
    out->tv[i] = s->tv[i * BL + l];
  }
  out->n = s->n;
}

static void lane_stats_reset(lane_stats* s) {
  int i;
  for (i = 0; i < NQ * BL; ++i) s->sum[i] = s->sq[i] = s->peak[i] = s->tv[i] = 0.0;
  s->n = 0;
}

/* Close lane l's row `logged - 1` (as stats_close_row). */
static void lane_stats_close(const lane_stats* s, int l, double* stats_log, long long logged) {
  interval_stats one;
  lane_stats_of(s, l, &one);
  stats_close_row(&one, stats_log, logged);
}

/* Which lanes of the block xb (NX values a lane) are all finite: bit l of the result
 * for lane l (|x| < infinity is false for an infinity and for NaN). */
static ISP_LANE_CLONES unsigned lanes_finite(const double* xb) {
  isp_m ok = isp_splat(0.0) == 0.0;   /* every lane true */
  unsigned bits = 0;
  int i, l;
  for (i = 0; i < NX; ++i) ok &= isp_fabs(*(const isp_vu*)(xb + i * BL)) < INFINITY;
  for (l = 0; l < BL; ++l) bits |= (ok[l] != 0) << l;
  return bits;
}

/* n_steps RK4 steps of n_lanes runs (n_lanes <= BL), each as isp_cl_run would step it.
 * Per lane l: x + l NX (updated in place), its knots knot_t[l], knot_v[l] (n_knots[l]
 * rows), its parameters p + l n_p, its logs from x_logs[l] (rows of NX; and the same for
 * y_logs, m_logs, stats_logs: a lane's rows may go straight into its run's log),
 * tau_prev + l NQ. alive[l] is 1 for a lane to step; a lane
 * whose state goes non-finite gets bad[l] = the index (in this call) of that step, its
 * x the non-finite result (as a single run's), alive[l] = 0, and is not stepped again,
 * while the others go on. n_logged[l]: the rows lane l logged. Lanes past n_lanes, and
 * dead lanes, compute on a copy of a live lane's inputs and are discarded.
 * knot_lanes: NULL, or (when every lane's knots share the times knot_t[0]) all BL
 * lanes' knot values lane-major, [(i * KNOT_SIZE + c) * BL + l] (lanes past n_lanes a
 * live lane's): the motion of all lanes is then interpolated at once (motion_at_lanes).
 * Returns the number of lanes still alive. */
CASADI_SYMBOL_EXPORT long long isp_cl_batch_run(long long n_lanes, double* x,
    const double* const* knot_t, const double* const* knot_v, const long long* n_knots,
    const double* knot_lanes,
    double h, const double* p, long long n_p, long long n_steps, long long log_every,
    long long step_offset, long long sample_every, double* const* x_logs,
    double* const* y_logs, double* const* m_logs, double* const* stats_logs, double* tau_prev,
    long long* alive, long long* bad, long long* n_logged) {
  lane_work* lanes = malloc(sizeof(lane_work) * (size_t)n_lanes);
  lane_stats* stats = malloc(sizeof(lane_stats));
  /* Lane-major blocks: the state, the motion at the step's start, middle and end, the
   * hoisted parameters, the step's results and the torque before it. */
  double* xb = malloc(sizeof(double) * NX * BL);
  double* m0b = malloc(sizeof(double) * MOTION_SIZE * BL);
  double* mhb = malloc(sizeof(double) * MOTION_SIZE * BL);
  double* m1b = malloc(sizeof(double) * MOTION_SIZE * BL);
  double* ppb = malloc(sizeof(double) * (NPP + 1) * BL);
  double* xnb = malloc(sizeof(double) * NX * BL);
  double* taub = malloc(sizeof(double) * NQ * BL);
  double* tau_prevb = malloc(sizeof(double) * NQ * BL);
  long long k, n_alive = 0, cursor = 0;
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
    const int from = (l < n_lanes && alive[l]) ? l : filler;
    const lane_work* src = lanes + from;
    to_lanes(src->x, NX, l, xb);
    to_lanes(src->pp, NPP, l, ppb);
    to_lanes(src->m0, MOTION_SIZE, l, m0b);
    to_lanes(tau_prev + from * NQ, NQ, l, tau_prevb);
  }
  /* Lanes whose motion is not interpolated (past n_lanes, dead) start with the motion
   * at the step's start, finite, in every block. */
  for (i = 0; i < MOTION_SIZE * BL; ++i) mhb[i] = m1b[i] = m0b[i];
  lane_stats_reset(stats);
  if (knot_lanes) {   /* the cursor motion_at_lanes starts from: the lanes' own */
    cursor = lanes[filler].cursor;
  }
  for (k = 0; k < n_steps && n_alive > 0; ++k) {
    const long long global = step_offset + k;
    const double t_half = ((double)global + 0.5) * h, t_end = ((double)global + 1.0) * h;
#if SAMPLED
    if (global % sample_every == 0) {
      for (l = 0; l < n_lanes; ++l) {
        lane_work* lw = lanes + l;
        if (!alive[l]) continue;
        from_lanes(xb, NX, l, lw->x);
        from_lanes(m0b, MOTION_SIZE, l, lw->m0);
        lw->arg[0] = lw->x; lw->arg[1] = lw->m0; lw->arg[2] = p + l * n_p;
        lw->res[0] = lw->x_next;
        isp_cl_sample(lw->arg, lw->res, lw->iw, lw->w, 0);
        to_lanes(lw->x_next, NX, l, xb);
      }
    }
#endif
    if (global % log_every == 0) {
      for (l = 0; l < n_lanes; ++l) {
        lane_work* lw = lanes + l;
        const long long row = n_logged[l];
        double* xl = x_logs[l] + row * NX;
        double* ml = m_logs[l] + row * MOTION_SIZE;
        if (!alive[l]) continue;
        lane_stats_close(stats, l, stats_logs[l], row);
        for (i = 0; i < N_STATS; ++i) stats_logs[l][row * N_STATS + i] = NAN;
        from_lanes(xb, NX, l, xl);
        from_lanes(m0b, MOTION_SIZE, l, ml);
        lw->arg[0] = xl; lw->arg[1] = ml; lw->arg[2] = p + l * n_p;
        lw->res[0] = y_logs[l] + row * NY;
        isp_cl_output(lw->arg, lw->res, lw->iw, lw->w, 0);
        n_logged[l] = row + 1;
      }
      lane_stats_reset(stats);
    }
    if (knot_lanes) {
      motion_at_lanes(knot_t[0], knot_lanes, n_knots[0], &cursor, t_half, mhb);
      motion_at_lanes(knot_t[0], knot_lanes, n_knots[0], &cursor, t_end, m1b);
    } else {
      for (l = 0; l < n_lanes; ++l) {
        lane_work* lw = lanes + l;
        if (!alive[l]) continue;
        motion_at(knot_t[l], knot_v[l], n_knots[l], &lw->cursor, t_half, lw->m_half);
        motion_at(knot_t[l], knot_v[l], n_knots[l], &lw->cursor, t_end, lw->m1);
        to_lanes(lw->m_half, MOTION_SIZE, l, mhb);
        to_lanes(lw->m1, MOTION_SIZE, l, m1b);
      }
    }
    {
      const double* in[5];
      double* out[2];
      in[0] = xb; in[1] = m0b; in[2] = mhb; in[3] = m1b; in[4] = ppb;
      out[0] = xnb; out[1] = taub;
      isp_cl_lanes(in, out);
    }
    stats_add_lanes(stats, taub, tau_prevb);
    {
      /* The new state becomes the state: the blocks swap, unless a live lane's new state
       * is not finite. That lane keeps this result and stops here: its row is closed,
       * and its columns take a live lane's state and parameters from now on. */
      double* swap;
      int died = 0;
      const unsigned finite = lanes_finite(xnb);
      for (l = 0; l < n_lanes; ++l) {
        if (!alive[l]) continue;
        if (!((finite >> l) & 1u)) {
          from_lanes(xnb, NX, l, lanes[l].x);
          lane_stats_close(stats, l, stats_logs[l], n_logged[l]);
          for (i = 0; i < NQ; ++i) tau_prev[l * NQ + i] = taub[i * BL + l];
          bad[l] = k;
          alive[l] = 0;
          --n_alive;
          died = 1;
        }
      }
      swap = xb; xb = xnb; xnb = swap;
      swap = m0b; m0b = m1b; m1b = swap;
      if (died && n_alive > 0) {
        for (l = 0; l < n_lanes; ++l) if (alive[l]) { filler = l; break; }
        for (l = 0; l < BL; ++l) {
          if (l < n_lanes && alive[l]) continue;
          for (i = 0; i < NX; ++i) xb[i * BL + l] = xb[i * BL + filler];
          for (i = 0; i < NPP; ++i) ppb[i * BL + l] = ppb[i * BL + filler];
        }
      }
    }
  }
  for (l = 0; l < n_lanes; ++l) {
    if (alive[l]) {
      lane_stats_close(stats, l, stats_logs[l], n_logged[l]);
      from_lanes(xb, NX, l, x + l * NX);
      from_lanes(tau_prevb, NQ, l, tau_prev + l * NQ);
    } else if (bad[l] >= 0) {
      for (i = 0; i < NX; ++i) x[l * NX + i] = lanes[l].x[i];
    }
    lane_free(lanes + l);
  }
  free(lanes); free(stats); free(xb); free(m0b); free(mhb); free(m1b); free(ppb); free(xnb);
  free(taub); free(tau_prevb);
  return n_alive;
}
