/* Banner-style line array (EZ-ARRAY for the LAH, MINI-ARRAY for the LAV).
 *
 * Beam i (1-based) of an LAH lies at x = x_m + (i-1) pitch, at height_m above the
 * surface, running across the belt; beam i of an LAV lies at height_m + (i-1) pitch, at
 * x_m. A beam is blocked when its line crosses an object's side silhouette. Each scan
 * applies the faults (stuck beams) and the blanking, then the two outputs' measurement
 * modes; the analog outputs are proportional to the measured beam number b:
 *   signal = out_zero + (out_full - out_zero) * b / N,
 * and show the configured nothing-blocked value when b = 0. */
#include "physics.h"

static int beam_blocked(const LineArray *la, int beam, const Object *objects,
                        const int *active, int n_objects) {
    const double offset = (beam - 1) * la->pitch_m;
    const double x = la->vertical ? la->x_m : la->x_m + offset;
    const double y = la->vertical ? la->height_m + offset : la->height_m;
    int k;
    if (beam == la->stuck_made_beam) return 0;
    if (beam == la->stuck_blocked_beam) return 1;
    if (la->blank_first > 0 && beam >= la->blank_first && beam <= la->blank_last) return 0;
    for (k = 0; k < n_objects; ++k) {
        if (active[k] && object_covers(&objects[k], x, y)) return 1;
    }
    return 0;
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

void line_array_scan(LineArray *la, const Object *objects, const int *active, int n_objects) {
    int beam, first = 0, last = 0, total = 0;
    for (beam = 1; beam <= la->beams; ++beam) {
        if (beam_blocked(la, beam, objects, active, n_objects)) {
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
