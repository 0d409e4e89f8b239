/* A bare-metal image that calls one embedded controller, for `make embedded-arm`: linked
 * with newlib, its size against the same image without the controller (ISP_CTRL undefined)
 * is what the controller and the math functions it calls add to a firmware.
 * Build: -DISP_CTRL=afsmc -DISP_HEADER='"isp_afsmc.h"' -DISP_N_JOINTS=ISP_AFSMC_N_JOINTS
 * -DISP_REAL_FLOAT. */
#ifdef ISP_CTRL
#include ISP_HEADER

#define ISP_CAT3(a, b, c) a##b##c
#define ISP_NAME(ctrl, suffix) ISP_CAT3(isp_, ctrl, suffix)
#define ISP(suffix) ISP_NAME(ISP_CTRL, suffix)
#define N ISP_N_JOINTS

/* volatile: the measurements come from outside, the torques go out. */
volatile isp_real measured[2 * N + 3];
volatile isp_real torque[N];

int main(void) {
  ISP(_params) p;
  ISP(_state) s;
  isp_real q[N], dq[N], w[3], tau[N];
  int i;
  ISP(_default_params)(&p);
  ISP(_init)(&s, &p);
  for (;;) {
    for (i = 0; i < N; ++i) {
      q[i] = measured[i];
      dq[i] = measured[N + i];
    }
    for (i = 0; i < 3; ++i) w[i] = measured[2 * N + i];
    ISP(_step)(&s, &p, q, dq, w, tau);
    for (i = 0; i < N; ++i) torque[i] = tau[i];
  }
}
#else
volatile float torque[3];

int main(void) {
  for (;;) torque[0] = 0.0f;
}
#endif
