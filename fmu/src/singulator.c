/* Singulator drum with finger sets at the C1 discharge end.
 *
 * The drum turns at its commanded speed. Each completed finger pitch (2 pi / fingers)
 * sweeps the transfer zone once: the front-most object still on C1 whose front lies
 * within reach_m upstream of the drum centreline is lifted over and set down on C2 with
 * its rear at c2_entry_m, moving at C2's speed. Objects not taken are held at the drum. */
#include <math.h>

#include "physics.h"

void singulator_step(Singulator *d, double speed_rad_s, double h_s, Object *objects,
                     int n_objects, double c2_speed_m_s) {
    const double pitch_rad = 2.0 * PLANT_PI / d->fingers;
    long pitches;
    int k, best;
    d->angle_rad += speed_rad_s * h_s;
    pitches = (long)floor(d->angle_rad / pitch_rad);
    while (d->pitches_done < pitches) {
        ++d->pitches_done;
        best = -1;
        for (k = 0; k < n_objects; ++k) {
            Object *o = &objects[k];
            if (!o->in_use || o->on_c2 || o->shape == SHAPE_ROD) continue;
            if (o->front_m < d->x_m - d->reach_m) continue;
            if (best < 0 || o->front_m > objects[best].front_m) best = k;
        }
        if (best >= 0) {
            Object *o = &objects[best];
            o->on_c2 = 1;
            o->held = 0;
            o->sticking = 1;
            o->front_m = d->c2_entry_m + o->length_m;
            o->speed_m_s = c2_speed_m_s;
            ++d->transfers;
        }
    }
    /* a reversing drum does not un-sweep: count only forward pitches */
    if (pitches < d->pitches_done) d->pitches_done = pitches;
}
