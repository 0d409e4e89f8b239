/* Replays recorded inputs through a written law's embedded C: each stdin line holds
 * q[N], dq[N], w[3], dw[3], specific_force[3] (doubles); each stdout line the torques
 * tau[N] and the reference q_ref[N] after the step, with 17 significant digits.
 * Compiled with -DLAW_HEADER='"isp_<law>.h"' -DLAW=isp_<law> -DN=<joints>. */
#include <stdio.h>
#include LAW_HEADER

#define CAT2(a, b) a##b
#define CAT(a, b) CAT2(a, b)
#define FN(suffix) CAT(LAW, suffix)

int main(void) {
  CAT(LAW, _params) p;
  CAT(LAW, _state) s;
  double in[2 * N + 9];
  isp_real q[N], dq[N], w[3], dw[3], f[3], tau[N];
  int i;
  FN(_default_params)(&p);
  FN(_init)(&s, &p);
  for (;;) {
    for (i = 0; i < 2 * N + 9; ++i)
      if (scanf("%lf", &in[i]) != 1) return 0;
    for (i = 0; i < N; ++i) { q[i] = (isp_real)in[i]; dq[i] = (isp_real)in[N + i]; }
    for (i = 0; i < 3; ++i) {
      w[i] = (isp_real)in[2 * N + i];
      dw[i] = (isp_real)in[2 * N + 3 + i];
      f[i] = (isp_real)in[2 * N + 6 + i];
    }
    FN(_step)(&s, &p, q, dq, w, dw, f, tau);
    for (i = 0; i < N; ++i) printf("%.17g ", (double)tau[i]);
    for (i = 0; i < N; ++i) printf("%.17g ", (double)s.q_ref[i]);
    printf("\n");
  }
}
