/* Banner-style line array (EZ-ARRAY for the LAH, MINI-ARRAY for the LAV).
 *
 * Beam i (1-based) of an LAH lies at x = x_m + (i-1) pitch, at height_m above the
 * surface, running across the belt; beam i of an LAV lies at height_m + (i-1) pitch, at
 * x_m. A beam is blocked when its line crosses an object's side silhouette. Each scan
 * applies the faults (stuck beams) and the blanking, then the two outputs' measurement
 * modes; the analog outputs are proportional to the measured beam number b:
 *   signal = out_zero + (out_full - out_zero) * b / N,
 * and show the configured nothing-blocked value when b = 0. */
#include <math.h>
#include <string.h>

#include "physics.h"

/* Mark in blocked[1..N] the beams whose line crosses an object's silhouette. Only the
 * beams within an object's extent are tested, so a scan costs O(N + beams covered). */
static void mark_objects(const LineArray *la, unsigned char *blocked, const Object *objects,
                         int n_objects) {
    int k, beam;
    for (k = 0; k < n_objects; ++k) {
        const Object *o = &objects[k];
        const double rear = o->front_m - o->length_m;
        if (!o->in_use) continue; /* a free slot: nothing there */
        if (la->vertical) {
            /* beams y0 + (i-1) pitch at x: blocked from the silhouette's bottom to its top */
            const double top = object_top_m(o, la->x_m - rear);
            for (beam = 1; beam <= la->beams; ++beam) {
                const double y = la->height_m + (beam - 1) * la->pitch_m - o->y0_m;
                if (top < 0.0 || y > top) break;
                if (y >= 0.0) blocked[beam] = 1;
            }
        } else {
            /* one beam of margin each side; object_covers decides at the boundary */
            double lo = ceil((rear - la->x_m) / la->pitch_m);
            double hi = floor((o->front_m - la->x_m) / la->pitch_m) + 2.0;
            int first, last;
            lo = lo < 1.0 ? 1.0 : lo; /* clamped in double: no overflow on far objects */
            hi = hi > la->beams ? la->beams : hi;
            if (hi < lo) continue;
            first = (int)lo;
            last = (int)hi;
            for (beam = first; beam <= last; ++beam) {
                if (!blocked[beam] &&
                    object_covers(o, la->x_m + (beam - 1) * la->pitch_m, la->height_m))
                    blocked[beam] = 1;
            }
        }
    }
}

static int measure(MeasurementMode mode, int first, int last, int total) {
    if (total == 0) return 0;
    switch (mode) {
    case MODE_FBB: return first;
    case MODE_LBB: return last;
    case MODE_TBB: return total;
    case MODE_MBB: return (first + last) / 2;
    default: return 0;
    }
}

double line_array_output(const LineArray *la, int beam, double previous) {
    const double lo = la->out_zero < la->out_full ? la->out_zero : la->out_full;
    const double hi = la->out_zero < la->out_full ? la->out_full : la->out_zero;
    if (beam > 0) return la->out_zero + (la->out_full - la->out_zero) * beam / la->beams;
    switch (la->nothing_blocked) {
    case NOTHING_MAXIMUM: return hi;
    case NOTHING_HOLD: return previous;
    case NOTHING_MINIMUM:
    default: return lo;
    }
}

void line_array_scan(LineArray *la, const Object *objects, int n_objects) {
    unsigned char blocked[LINE_ARRAY_MAX_BEAMS + 1];
    int beam, first = 0, last = 0, total = 0;
    memset(blocked, 0, (size_t)la->beams + 1);
    mark_objects(la, blocked, objects, n_objects);
    if (la->blank_first > 0)
        for (beam = la->blank_first; beam <= la->blank_last; ++beam) blocked[beam] = 0;
    if (la->stuck_blocked_beam > 0) blocked[la->stuck_blocked_beam] = 1;
    if (la->stuck_made_beam > 0) blocked[la->stuck_made_beam] = 0;
    for (beam = 1; beam <= la->beams; ++beam) {
        if (blocked[beam]) {
            if (first == 0) first = beam;
            last = beam;
            ++total;
        }
    }
    la->leading_beam = measure(la->leading_mode, first, last, total);
    la->trailing_beam = measure(la->trailing_mode, first, last, total);
    la->leading_out = line_array_output(la, la->leading_beam, la->leading_out);
    la->trailing_out = line_array_output(la, la->trailing_beam, la->trailing_out);
}
