/* Spring-mounted platform of Example 2, (10): (m_p + m_load) x'' + c x' + 2 k x = F.
 * m_load is the mass of the objects that stick to it; F is the friction force of the
 * objects sliding on it. Integrated with classical RK4 with the load held over the step:
 * at h = 1 ms and omega_n = 15.6 rad/s the local error is ~(omega h)^5 / 120 ~ 1e-11. */
#include "physics.h"

double platform_accel(const Platform *p, double x_m, double v_m_s, double extra_mass_kg,
                      double force_N) {
    const double m = p->mass_kg + extra_mass_kg;
    return (force_N - p->damping_N_s_m * v_m_s - 2.0 * p->spring_N_m * x_m) / m;
}

double platform_step(Platform *p, double extra_mass_kg, double force_N, double h_s) {
    const double x0 = p->position_m, v0 = p->speed_m_s;
    const double k1x = v0;
    const double k1v = platform_accel(p, x0, v0, extra_mass_kg, force_N);
    const double k2x = v0 + 0.5 * h_s * k1v;
    const double k2v = platform_accel(p, x0 + 0.5 * h_s * k1x, k2x, extra_mass_kg, force_N);
    const double k3x = v0 + 0.5 * h_s * k2v;
    const double k3v = platform_accel(p, x0 + 0.5 * h_s * k2x, k3x, extra_mass_kg, force_N);
    const double k4x = v0 + h_s * k3v;
    const double k4v = platform_accel(p, x0 + h_s * k3x, k4x, extra_mass_kg, force_N);
    const double dx = h_s / 6.0 * (k1x + 2.0 * k2x + 2.0 * k3x + k4x);
    p->position_m = x0 + dx;
    p->speed_m_s = v0 + h_s / 6.0 * (k1v + 2.0 * k2v + 2.0 * k3v + k4v);
    p->accel_m_s2 = platform_accel(p, p->position_m, p->speed_m_s, extra_mass_kg, force_N);
    return dx;
}
