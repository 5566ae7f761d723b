/* Objects on a moving surface: side-profile silhouettes and stick-slip contact.
 *
 * Coulomb friction (8): static friction can transmit at most mu_s g of acceleration.
 * While |a_surface| <= mu_s g the object sticks and moves with the surface (plus its own
 * walking speed, for live objects); beyond it the object slides, accelerated by mu_k g
 * toward the surface speed, and sticks again once the relative speed crosses zero while
 * static friction can hold it. */
#include <math.h>

#include "physics.h"

double object_top_m(const Object *o, double u_m) {
    const double length = o->length_m, height = o->height_m;
    double s, body, head;
    if (u_m < 0.0 || u_m > length) return -1.0;
    s = u_m / length; /* 0 at the rear, 1 at the front */
    switch (o->shape) {
    case SHAPE_TRIANGLE:
        /* right triangle, vertical face at the front, hypotenuse rising rear to front */
        return height * s;
    case SHAPE_BROILER: {
        /* a body ellipse over the rear 84 % and a head circle at the front, the head
         * the highest point: a coarse side view of a standing broiler */
        const double body_c = 0.42, body_a = 0.42;
        const double head_c = 0.86, head_a = 0.14;
        const double db = (s - body_c) / body_a, dh = (s - head_c) / head_a;
        body = (fabs(db) <= 1.0) ? 0.75 * height * sqrt(1.0 - db * db) : -1.0;
        head = (fabs(dh) <= 1.0) ? height * (0.7 + 0.3 * sqrt(1.0 - dh * dh)) : -1.0;
        if (s > 0.78 && head < 0.0) head = 0.0;
        return body > head ? body : head;
    }
    case SHAPE_BOX:
    case SHAPE_ROD:
    default:
        return height;
    }
}

int object_covers(const Object *o, double x_m, double y_m) {
    const double rear = o->front_m - o->length_m;
    const double top = object_top_m(o, x_m - rear);
    const double y = y_m - o->y0_m; /* height above the silhouette's bottom */
    return top >= 0.0 && y >= 0.0 && y <= top;
}

int object_can_stick(const Object *o, double surface_accel_m_s2, double g_m_s2) {
    if (o->shape == SHAPE_ROD) return 1;
    return fabs(surface_accel_m_s2) <= o->mu_s * g_m_s2;
}

static double sign_of(double x) { return (x > 0.0) - (x < 0.0); }

void object_step(Object *o, const SurfaceMotion *s, double walk_speed_m_s, double g_m_s2,
                 double h_s) {
    double rel0, dir, a_obj, v_new, rel1;
    if (o->held) {
        /* pressed against the drum: no travel; it slides if the belt moves under it */
        o->speed_m_s = 0.0;
        o->sticking = fabs(s->speed_end_m_s) < 1e-9;
        return;
    }
    if (o->shape == SHAPE_ROD) {
        o->sticking = 1;
        o->speed_m_s = s->speed_end_m_s;
        o->front_m += s->travel_m;
        return;
    }
    if (o->sticking && !object_can_stick(o, s->accel_m_s2, g_m_s2)) o->sticking = 0;
    if (o->sticking) {
        o->speed_m_s = s->speed_end_m_s + walk_speed_m_s;
        o->front_m += s->travel_m + walk_speed_m_s * h_s;
        return;
    }
    rel0 = s->speed_start_m_s + walk_speed_m_s - o->speed_m_s;
    dir = rel0 != 0.0 ? sign_of(rel0) : sign_of(s->accel_m_s2);
    a_obj = dir * o->mu_k * g_m_s2;
    v_new = o->speed_m_s + a_obj * h_s;
    rel1 = s->speed_end_m_s + walk_speed_m_s - v_new;
    if (sign_of(rel1) != dir) {
        /* the relative speed crossed zero within the step: caught up with the surface */
        v_new = s->speed_end_m_s + walk_speed_m_s;
        o->sticking = object_can_stick(o, s->accel_m_s2, g_m_s2);
    }
    o->front_m += 0.5 * (o->speed_m_s + v_new) * h_s;
    o->speed_m_s = v_new;
}
