/* Replays recorded measurements through one embedded controller (tests/test_embedded.py).
 *
 * Build with the controller's folder on the include path and
 *   -DISP_CTRL=afsmc -DISP_HEADER='"isp_afsmc.h"' -DISP_N_JOINTS=ISP_AFSMC_N_JOINTS
 * (or pid, smc; add -DISP_REAL_FLOAT). With n = ISP_N_JOINTS, it reads from stdin
 *   line 1:   sample_time [s]  n_samples
 *   n lines:  q[n] [rad]  dq[n] [rad/s]  w[3] [rad/s]   (joints in state order; w = [p, q, r] in B)
 * and writes n lines to stdout: tau[n] [N m], then the controller's reference q_ref[n] [rad].
 * The parameters are the defaults of the controller's .c with the sample time read. */
#include <stdio.h>
#include ISP_HEADER

#define ISP_CAT3(a, b, c) a##b##c
#define ISP_NAME(ctrl, suffix) ISP_CAT3(isp_, ctrl, suffix)
#define ISP(suffix) ISP_NAME(ISP_CTRL, suffix)
#define N ISP_N_JOINTS

int main(void) {
  ISP(_params) p;
  ISP(_state) s;
  double sample_time, in[2 * N + 3];
  long n, k;
  int i;
  if (scanf("%lf %ld", &sample_time, &n) != 2 || n < 0) {
    fprintf(stderr, "replay: bad header\n");
    return 2;
  }
  ISP(_default_params)(&p);
  p.sample_time = (isp_real)sample_time;
  ISP(_init)(&s, &p);
  for (k = 0; k < n; ++k) {
    isp_real q[N], dq[N], w[3], tau[N];
    for (i = 0; i < 2 * N + 3; ++i) {
      if (scanf("%lf", &in[i]) != 1) {
        fprintf(stderr, "replay: sample %ld is short\n", k);
        return 2;
      }
    }
    for (i = 0; i < N; ++i) {
      q[i] = (isp_real)in[i];
      dq[i] = (isp_real)in[N + i];
    }
    for (i = 0; i < 3; ++i) w[i] = (isp_real)in[2 * N + i];
    ISP(_step)(&s, &p, q, dq, w, tau);
    for (i = 0; i < N; ++i) printf("%.17g ", (double)tau[i]);
    for (i = 0; i < N; ++i) printf(i + 1 < N ? "%.17g " : "%.17g\n", (double)s.q_ref[i]);
  }
  return 0;
}
