/* Conveyor belt, first order (9) of Lee & Foong: tau dv/dt + v = u.
 * With u held over a step h the solution is exact:
 *   v(h) = u + (v0 - u) e^{-h/tau}
 *   x(h) = u h + (v0 - u) tau (1 - e^{-h/tau})
 * so the step response matches 1 - exp(-t/tau) to rounding, whatever h is. */
#include <math.h>

#include "physics.h"

double conveyor_accel(const Conveyor *c, double speed_cmd_m_s) {
    return (speed_cmd_m_s - c->speed_m_s) / c->tau_s;
}

double conveyor_step(Conveyor *c, double speed_cmd_m_s, double h_s) {
    const double decay = exp(-h_s / c->tau_s);
    const double dv0 = c->speed_m_s - speed_cmd_m_s;
    const double travel_m = speed_cmd_m_s * h_s + dv0 * c->tau_s * (1.0 - decay);
    c->speed_m_s = speed_cmd_m_s + dv0 * decay;
    c->position_m += travel_m;
    return travel_m;
}
