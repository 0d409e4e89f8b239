/* Replays recorded measurements through one embedded controller (tests/test_embedded.py).
 *
 * Build with the controller's folder on the include path and
 *   -DISP_CTRL=afsmc -DISP_HEADER='"isp_afsmc.h"'   (or pid, smc; add -DISP_REAL_FLOAT)
 * Reads from stdin
 *   line 1:   sample_time [s]  n_samples
 *   n lines:  q[3] [rad]  dq[3] [rad/s]  w[3] [rad/s]   ([roll, pitch, yaw]; w = [p, q, r] in B)
 * and writes n lines to stdout: tau[3] [N m], then the controller's reference q_ref[3] [rad].
 * The parameters are the defaults (the paper's Table 3) with the sample time read. */
#include <stdio.h>
#include ISP_HEADER

#define ISP_CAT3(a, b, c) a##b##c
#define ISP_NAME(ctrl, suffix) ISP_CAT3(isp_, ctrl, suffix)
#define ISP(suffix) ISP_NAME(ISP_CTRL, suffix)

int main(void) {
  ISP(_params) p;
  ISP(_state) s;
  double sample_time, in[9];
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
    isp_real q[3], dq[3], w[3], tau[3];
    for (i = 0; i < 9; ++i) {
      if (scanf("%lf", &in[i]) != 1) {
        fprintf(stderr, "replay: sample %ld is short\n", k);
        return 2;
      }
    }
    for (i = 0; i < 3; ++i) {
      q[i] = (isp_real)in[i];
      dq[i] = (isp_real)in[3 + i];
      w[i] = (isp_real)in[6 + i];
    }
    ISP(_step)(&s, &p, q, dq, w, tau);
    printf("%.17g %.17g %.17g %.17g %.17g %.17g\n", (double)tau[0], (double)tau[1],
           (double)tau[2], (double)s.q_ref[0], (double)s.q_ref[1], (double)s.q_ref[2]);
  }
  return 0;
}
