/*
 * isp_codegen: the direction of gravity in the base frame B, integrated from the base's
 * body rates: d(g_B)/dt = -w x g_B, by RK4 (motion/gravity.py, GravityFromRates).
 * Written operation for operation as that module's Python twin, which runs where no C
 * compiler is found: the two agree to the bit under the default flags (no contraction
 * into fused multiply-adds in ISO C mode).
 */

/* count RK4 steps of h from g[0..2]: w holds the body rates [rad/s] at every half step
 * of them, (2 count + 1) rows of [p, q, r]; g gets the count following knots, rows 1 to
 * count of (count + 1) rows of three. */
void isp_gravity_rk4(const double* w, long long count, double h, double* g) {
  long long k;
  double x = g[0], y = g[1], z = g[2];
  for (k = 0; k < count; ++k) {
    const double* a = w + 6 * k;    /* the step's start */
    const double* m = a + 3;        /* its middle */
    const double* b = a + 6;        /* its end */
    double k1[3], k2[3], k3[3], k4[3], x2, y2, z2, x3, y3, z3, x4, y4, z4;
    k1[0] = a[2] * y - a[1] * z; k1[1] = a[0] * z - a[2] * x; k1[2] = a[1] * x - a[0] * y;
    x2 = x + h / 2 * k1[0]; y2 = y + h / 2 * k1[1]; z2 = z + h / 2 * k1[2];
    k2[0] = m[2] * y2 - m[1] * z2; k2[1] = m[0] * z2 - m[2] * x2; k2[2] = m[1] * x2 - m[0] * y2;
    x3 = x + h / 2 * k2[0]; y3 = y + h / 2 * k2[1]; z3 = z + h / 2 * k2[2];
    k3[0] = m[2] * y3 - m[1] * z3; k3[1] = m[0] * z3 - m[2] * x3; k3[2] = m[1] * x3 - m[0] * y3;
    x4 = x + h * k3[0]; y4 = y + h * k3[1]; z4 = z + h * k3[2];
    k4[0] = b[2] * y4 - b[1] * z4; k4[1] = b[0] * z4 - b[2] * x4; k4[2] = b[1] * x4 - b[0] * y4;
    x += h / 6 * (k1[0] + 2 * k2[0] + 2 * k3[0] + k4[0]);
    y += h / 6 * (k1[1] + 2 * k2[1] + 2 * k3[1] + k4[1]);
    z += h / 6 * (k1[2] + 2 * k2[2] + 2 * k3[2] + k4[2]);
    g[3 * (k + 1)] = x; g[3 * (k + 1) + 1] = y; g[3 * (k + 1) + 2] = z;
  }
}
