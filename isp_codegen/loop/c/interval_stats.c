/*
 * isp_codegen: the torque statistics of one log interval (the steps from one logged
 * state to the next), from the torque each step integrates: mean, mean square,
 * peak |tau|, and total variation (including the jump from the previous interval's
 * last step). compiled.IntervalStats is its Python twin.
 *
 * Not compiled alone: it is concatenated, before the driver loop, into both drivers'
 * translation units (the closed loop's, compiled.c_source, and the hardware-in-the-loop
 * one, hardware.c_source), so that both log the same statistics. NQ (joints) is
 * #defined before it.
 *
 * A row of the log (N_STATS doubles): [mean (NQ), mean square (NQ), peak (NQ), tv (NQ)].
 * A driver opens a row at each logged state (stats_open_row) and closes the last one
 * when it returns (stats_close_row); a row whose interval has no step stays NaN.
 */
#include <math.h>

#define N_STATS (4 * NQ)
typedef struct { double sum[NQ], sq[NQ], peak[NQ], tv[NQ]; long long n; } interval_stats;

static void stats_reset(interval_stats* s) {
  int i;
  for (i = 0; i < NQ; ++i) s->sum[i] = s->sq[i] = s->peak[i] = s->tv[i] = 0.0;
  s->n = 0;
}

/* One step's torque; tau_prev (the last step's, NaN before the first step of the run)
 * is carried across intervals and calls for the total variation, and updated. */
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

/* The statistics of row `logged - 1` are written once they are complete. */
static void stats_close_row(const interval_stats* s, double* stats_log, long long logged) {
  if (logged > 0 && s->n > 0) stats_write(s, stats_log + (logged - 1) * N_STATS);
}

/* At a logged state: close the row before, start row `logged` (NaN until its interval
 * has a step). */
static void stats_open_row(interval_stats* s, double* stats_log, long long logged) {
  int i;
  stats_close_row(s, stats_log, logged);
  stats_reset(s);
  for (i = 0; i < N_STATS; ++i) stats_log[logged * N_STATS + i] = NAN;
}
