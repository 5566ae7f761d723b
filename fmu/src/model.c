/* The conveyor plant: wires the physical parts (conveyor.c, platform.c, contact.c,
 * line_array.c, singulator.c) to the FMU variables declared in fmu/variables.py
 * (model_variables.h is generated from that declaration). No FMI calls here. */
#include <math.h>
#include <stdio.h>
#include <string.h>

#include "model.h"
#include "model_tables.h"

#define ARR_LAV 2

const char *model_variable_name(VarKind kind, unsigned int index) {
    switch (kind) {
    case KIND_REAL: return index < NUM_REALS ? REAL_NAMES[index] : "?";
    case KIND_INTEGER: return index < NUM_INTEGERS ? INTEGER_NAMES[index] : "?";
    case KIND_BOOLEAN: return index < NUM_BOOLEANS ? BOOLEAN_NAMES[index] : "?";
    default: return "?";
    }
}

int model_variable_index(VarKind kind, unsigned int vr, unsigned int *index) {
    switch (kind) {
    case KIND_REAL: *index = vr; return vr < NUM_REALS;
    case KIND_INTEGER:
        *index = vr - INTEGER_BASE;
        return vr >= INTEGER_BASE && *index < NUM_INTEGERS;
    case KIND_BOOLEAN:
        *index = vr - BOOLEAN_BASE;
        return vr >= BOOLEAN_BASE && *index < NUM_BOOLEANS;
    default: return 0;
    }
}

Causality model_variable_causality(VarKind kind, unsigned int index) {
    switch (kind) {
    case KIND_REAL: return (Causality)REAL_CAUSALITY[index];
    case KIND_INTEGER: return (Causality)INTEGER_CAUSALITY[index];
    default: return (Causality)BOOLEAN_CAUSALITY[index];
    }
}

void model_set_defaults(ModelState *s) {
    unsigned int n;
    memset(s, 0, sizeof(*s));
    for (n = 0; n < NUM_REALS; ++n) s->r[n] = REAL_STARTS[n];
    for (n = 0; n < NUM_INTEGERS; ++n) s->i[n] = INTEGER_STARTS[n];
    for (n = 0; n < NUM_BOOLEANS; ++n) s->b[n] = BOOLEAN_STARTS[n];
}

/* ---- parameter checks: each failure names the variable and the rule */

#define FAIL(...)                                    \
    do {                                             \
        snprintf(err, err_size, __VA_ARGS__);        \
        return 0;                                    \
    } while (0)

static int check_reals_finite(const ModelState *s, char *err, size_t err_size) {
    unsigned int n;
    for (n = 0; n < NUM_REALS; ++n) {
        if (!isfinite(s->r[n])) FAIL("%s = %g is not a finite number", REAL_NAMES[n], s->r[n]);
    }
    return 1;
}

static int check_objects(const ModelState *s, char *err, size_t err_size) {
    const int n = s->i[I_N_OBJECTS];
    int k, j;
    if (n < 0 || n > PLANT_MAX_OBJECTS)
        FAIL("n_objects = %d is out of range: the plant holds 0 to %d objects", n,
             PLANT_MAX_OBJECTS);
    for (k = 0; k < n; ++k) {
        const int shape = s->i[I_OBJ_SHAPE(k)];
        const double length = s->r[R_OBJ_LENGTH_M(k)], height = s->r[R_OBJ_HEIGHT_M(k)];
        const double mass = s->r[R_OBJ_MASS_KG(k)];
        const double mu_s = s->r[R_OBJ_MU_S(k)], mu_k = s->r[R_OBJ_MU_K(k)];
        if (shape < SHAPE_BOX || shape > SHAPE_ROD)
            FAIL("%s = %d is not a shape (0 box, 1 triangle, 2 broiler, 3 rod)",
                 INTEGER_NAMES[I_OBJ_SHAPE(k)], shape);
        if (length <= 0.0) FAIL("%s = %g must be > 0", REAL_NAMES[R_OBJ_LENGTH_M(k)], length);
        if (height <= 0.0) FAIL("%s = %g must be > 0", REAL_NAMES[R_OBJ_HEIGHT_M(k)], height);
        if (mass < 0.0) FAIL("%s = %g must be >= 0 (a mass)", REAL_NAMES[R_OBJ_MASS_KG(k)], mass);
        if (mu_s < 0.0) FAIL("%s = %g must be >= 0", REAL_NAMES[R_OBJ_MU_S(k)], mu_s);
        if (mu_k < 0.0 || mu_k > mu_s)
            FAIL("%s = %g must lie in [0, %s = %g]", REAL_NAMES[R_OBJ_MU_K(k)], mu_k,
                 REAL_NAMES[R_OBJ_MU_S(k)], mu_s);
        if (s->r[R_OBJ_X0_M(k)] > s->r[R_C1_END_M])
            FAIL("%s = %g lies beyond c1_end_m = %g: objects start on C1",
                 REAL_NAMES[R_OBJ_X0_M(k)], s->r[R_OBJ_X0_M(k)], s->r[R_C1_END_M]);
    }
    /* rods are mounted under the platform, out of the objects' plane: not checked */
    for (k = 0; k < n; ++k) {
        const double front_k = s->r[R_OBJ_X0_M(k)];
        const double rear_k = front_k - s->r[R_OBJ_LENGTH_M(k)];
        if (s->i[I_OBJ_SHAPE(k)] == SHAPE_ROD) continue;
        for (j = k + 1; j < n; ++j) {
            const double front_j = s->r[R_OBJ_X0_M(j)];
            const double rear_j = front_j - s->r[R_OBJ_LENGTH_M(j)];
            if (s->i[I_OBJ_SHAPE(j)] == SHAPE_ROD) continue;
            if (rear_k < front_j && rear_j < front_k)
                FAIL("objects overlap at start: %s = %g (length %g) and %s = %g (length %g)",
                     REAL_NAMES[R_OBJ_X0_M(k)], front_k, s->r[R_OBJ_LENGTH_M(k)],
                     REAL_NAMES[R_OBJ_X0_M(j)], front_j, s->r[R_OBJ_LENGTH_M(j)]);
        }
    }
    return 1;
}

static int valid_mode(int mode) {
    return mode == MODE_FBB || mode == MODE_LBB || mode == MODE_TBB || mode == MODE_MBB;
}

static int check_arrays(const ModelState *s, char *err, size_t err_size) {
    int a;
    for (a = 0; a < PLANT_NUM_ARRAYS; ++a) {
        const int beams = s->i[I_ARR_BEAMS(a)];
        const int first = s->i[I_ARR_BLANK_FIRST(a)], last = s->i[I_ARR_BLANK_LAST(a)];
        const int nothing = s->i[I_ARR_NOTHING_BLOCKED(a)];
        if (beams < 1 || beams > LINE_ARRAY_MAX_BEAMS)
            FAIL("%s = %d must lie in 1..%d", INTEGER_NAMES[I_ARR_BEAMS(a)], beams,
                 LINE_ARRAY_MAX_BEAMS);
        if (s->r[R_ARR_PITCH_M(a)] <= 0.0)
            FAIL("%s = %g must be > 0", REAL_NAMES[R_ARR_PITCH_M(a)], s->r[R_ARR_PITCH_M(a)]);
        if (s->r[R_ARR_SCAN_PERIOD_S(a)] <= 0.0)
            FAIL("%s = %g must be > 0", REAL_NAMES[R_ARR_SCAN_PERIOD_S(a)],
                 s->r[R_ARR_SCAN_PERIOD_S(a)]);
        if (s->r[R_ARR_SCAN_PHASE_S(a)] < 0.0)
            FAIL("%s = %g must be >= 0", REAL_NAMES[R_ARR_SCAN_PHASE_S(a)],
                 s->r[R_ARR_SCAN_PHASE_S(a)]);
        if (!valid_mode(s->i[I_ARR_LEADING_MODE(a)]))
            FAIL("%s = %d is not a supported mode (1 FBB, 2 LBB, 3 TBB, 10 MBB)",
                 INTEGER_NAMES[I_ARR_LEADING_MODE(a)], s->i[I_ARR_LEADING_MODE(a)]);
        if (!valid_mode(s->i[I_ARR_TRAILING_MODE(a)]))
            FAIL("%s = %d is not a supported mode (1 FBB, 2 LBB, 3 TBB, 10 MBB)",
                 INTEGER_NAMES[I_ARR_TRAILING_MODE(a)], s->i[I_ARR_TRAILING_MODE(a)]);
        if (first != 0 && (first < 1 || last < first || last > beams))
            FAIL("%s = %d and %s = %d must satisfy 1 <= first <= last <= %d",
                 INTEGER_NAMES[I_ARR_BLANK_FIRST(a)], first, INTEGER_NAMES[I_ARR_BLANK_LAST(a)],
                 last, beams);
        if (nothing < NOTHING_MINIMUM || nothing > NOTHING_HOLD)
            FAIL("%s = %d must be 0 (minimum), 1 (maximum) or 2 (hold)",
                 INTEGER_NAMES[I_ARR_NOTHING_BLOCKED(a)], nothing);
        if (s->r[R_ARR_OUT_ZERO(a)] == s->r[R_ARR_OUT_FULL(a)])
            FAIL("%s and %s are both %g: the output would carry no information",
                 REAL_NAMES[R_ARR_OUT_ZERO(a)], REAL_NAMES[R_ARR_OUT_FULL(a)],
                 s->r[R_ARR_OUT_ZERO(a)]);
    }
    return 1;
}

static int check_parameters(const ModelState *s, char *err, size_t err_size) {
    const double h = s->r[R_STEP_INTERNAL_S];
    if (!check_reals_finite(s, err, err_size)) return 0;
    if (h <= 0.0 || h > 1e-3) FAIL("step_internal_s = %g must lie in (0, 0.001] s", h);
    if (s->i[I_SURFACE] != 0 && s->i[I_SURFACE] != 1)
        FAIL("surface = %d must be 0 (conveyor C1) or 1 (spring platform)", s->i[I_SURFACE]);
    if (s->r[R_C1_TAU_S] <= 0.0) FAIL("c1_tau_s = %g must be > 0", s->r[R_C1_TAU_S]);
    if (s->r[R_C2_TAU_S] <= 0.0) FAIL("c2_tau_s = %g must be > 0", s->r[R_C2_TAU_S]);
    if (s->r[R_C2_ENTRY_M] < s->r[R_C1_END_M])
        FAIL("c2_entry_m = %g must be >= c1_end_m = %g", s->r[R_C2_ENTRY_M], s->r[R_C1_END_M]);
    if (s->r[R_C2_END_M] != 0.0) {
        /* off the end of C2 no array may see an object: its slot is reused then */
        int a;
        if (s->r[R_C2_END_M] <= s->r[R_C2_ENTRY_M])
            FAIL("c2_end_m = %g must be 0 (no end) or beyond c2_entry_m = %g",
                 s->r[R_C2_END_M], s->r[R_C2_ENTRY_M]);
        for (a = 0; a < PLANT_NUM_ARRAYS; ++a) {
            const double last_m = s->r[R_ARR_X_M(a)] +
                                  (a == ARR_LAV ? 0.0 : (s->i[I_ARR_BEAMS(a)] - 1) *
                                                            s->r[R_ARR_PITCH_M(a)]);
            if (s->r[R_C2_END_M] <= last_m)
                FAIL("c2_end_m = %g must lie beyond %s's last beam (x = %g m): an object "
                     "that left C2 must be out of every array's sight",
                     s->r[R_C2_END_M], REAL_NAMES[R_ARR_X_M(a)], last_m);
        }
    }
    if (s->r[R_GRAVITY_M_S2] <= 0.0) FAIL("gravity_m_s2 = %g must be > 0", s->r[R_GRAVITY_M_S2]);
    if (s->r[R_PLATFORM_MASS_KG] <= 0.0)
        FAIL("platform_mass_kg = %g must be > 0", s->r[R_PLATFORM_MASS_KG]);
    if (s->r[R_PLATFORM_DAMPING_N_S_M] < 0.0)
        FAIL("platform_damping_N_s_m = %g must be >= 0", s->r[R_PLATFORM_DAMPING_N_S_M]);
    if (s->r[R_PLATFORM_SPRING_N_M] <= 0.0)
        FAIL("platform_spring_N_m = %g must be > 0", s->r[R_PLATFORM_SPRING_N_M]);
    if (s->i[I_SINGULATOR_FINGERS] < 1)
        FAIL("singulator_fingers = %d must be >= 1", s->i[I_SINGULATOR_FINGERS]);
    if (s->r[R_SINGULATOR_REACH_M] < 0.0)
        FAIL("singulator_reach_m = %g must be >= 0", s->r[R_SINGULATOR_REACH_M]);
    return check_objects(s, err, err_size) && check_arrays(s, err, err_size);
}

static int check_placement(const ModelState *s, int k, char *err, size_t err_size);

int model_check_inputs(const ModelState *s, char *err, size_t err_size) {
    int a, k;
    if (!isfinite(s->r[R_C1_SPEED_CMD_M_S]))
        FAIL("c1_speed_cmd_m_s = %g is not finite", s->r[R_C1_SPEED_CMD_M_S]);
    if (!isfinite(s->r[R_C2_SPEED_CMD_M_S]))
        FAIL("c2_speed_cmd_m_s = %g is not finite", s->r[R_C2_SPEED_CMD_M_S]);
    if (!isfinite(s->r[R_SINGULATOR_SPEED_CMD_RAD_S]))
        FAIL("singulator_speed_cmd_rad_s = %g is not finite",
             s->r[R_SINGULATOR_SPEED_CMD_RAD_S]);
    for (k = 0; k < PLANT_MAX_OBJECTS; ++k) {
        if (!isfinite(s->r[R_OBJ_WALK_SPEED_M_S(k)]))
            FAIL("%s is not finite", REAL_NAMES[R_OBJ_WALK_SPEED_M_S(k)]);
    }
    for (k = 0; k < PLANT_MAX_OBJECTS; ++k) {
        if (!check_placement(s, k, err, err_size)) return 0;
    }
    for (a = 0; a < PLANT_NUM_ARRAYS; ++a) {
        const int beams = s->i[I_ARR_BEAMS(a)];
        if (s->i[I_ARR_STUCK_BLOCKED_BEAM(a)] < 0 || s->i[I_ARR_STUCK_BLOCKED_BEAM(a)] > beams)
            FAIL("%s = %d must lie in 0..%d", INTEGER_NAMES[I_ARR_STUCK_BLOCKED_BEAM(a)],
                 s->i[I_ARR_STUCK_BLOCKED_BEAM(a)], beams);
        if (s->i[I_ARR_STUCK_MADE_BEAM(a)] < 0 || s->i[I_ARR_STUCK_MADE_BEAM(a)] > beams)
            FAIL("%s = %d must lie in 0..%d", INTEGER_NAMES[I_ARR_STUCK_MADE_BEAM(a)],
                 s->i[I_ARR_STUCK_MADE_BEAM(a)], beams);
    }
    return 1;
}

/* ---- state set-up and outputs */

static void read_array_inputs(ModelState *s) {
    int a;
    for (a = 0; a < PLANT_NUM_ARRAYS; ++a) {
        s->la[a].stuck_blocked_beam = s->i[I_ARR_STUCK_BLOCKED_BEAM(a)];
        s->la[a].stuck_made_beam = s->i[I_ARR_STUCK_MADE_BEAM(a)];
    }
}

static void scan_due_arrays(ModelState *s) {
    int a;
    for (a = 0; a < PLANT_NUM_ARRAYS; ++a) {
        LineArray *la = &s->la[a];
        /* 1e-9 s: absorbs the rounding of summed internal steps */
        if (la->next_scan_s <= s->time_s + 1e-9) {
            line_array_scan(la, s->obj, s->n_objects);
            while (la->next_scan_s <= s->time_s + 1e-9) la->next_scan_s += la->scan_period_s;
        }
    }
}

void model_write_outputs(ModelState *s) {
    static const unsigned int leading[PLANT_NUM_ARRAYS] = {R_LAH1_LEADING_MA, R_LAH2_LEADING_MA,
                                                           R_LAV_LEADING_V};
    static const unsigned int trailing[PLANT_NUM_ARRAYS] = {
        R_LAH1_TRAILING_MA, R_LAH2_TRAILING_MA, R_LAV_TRAILING_V};
    int a, k;
    s->r[R_C1_SPEED_M_S] = s->c1.speed_m_s;
    s->r[R_C1_POSITION_M] = s->c1.position_m;
    s->r[R_C1_ACCEL_M_S2] = conveyor_accel(&s->c1, s->r[R_C1_SPEED_CMD_M_S]);
    s->r[R_C2_SPEED_M_S] = s->c2.speed_m_s;
    s->r[R_C2_POSITION_M] = s->c2.position_m;
    s->r[R_PLATFORM_POSITION_M] = s->platform.position_m;
    s->r[R_PLATFORM_SPEED_M_S] = s->platform.speed_m_s;
    s->r[R_PLATFORM_ACCEL_M_S2] = s->platform.accel_m_s2;
    s->r[R_SINGULATOR_ANGLE_RAD] = s->drum.angle_rad;
    s->i[I_SINGULATOR_TRANSFERS] = s->drum.transfers;
    for (k = 0; k < PLANT_MAX_OBJECTS; ++k) {
        const Object *o = &s->obj[k];
        /* a slot whose object left the end of C2 shows where it left, at rest, on C2 */
        const int used = k < s->n_objects;
        s->r[R_OBJ_FRONT_M(k)] = used ? o->front_m : 0.0;
        s->r[R_OBJ_REAR_M(k)] = used ? o->front_m - o->length_m : 0.0;
        s->r[R_OBJ_SPEED_M_S(k)] = used && o->in_use ? o->speed_m_s : 0.0;
        s->b[B_OBJ_SLIPPING(k)] = used && o->in_use && !o->sticking;
        s->b[B_OBJ_ON_C2(k)] = used && o->on_c2;
        s->b[B_OBJ_HELD(k)] = used && o->in_use && o->held;
        s->b[B_OBJ_IN_USE(k)] = used && o->in_use;
        s->i[I_OBJ_PLACED(k)] = o->placed;
    }
    for (a = 0; a < PLANT_NUM_ARRAYS; ++a) {
        s->i[I_ARR_LEADING_BEAM(a)] = s->la[a].leading_beam;
        s->i[I_ARR_TRAILING_BEAM(a)] = s->la[a].trailing_beam;
        s->r[leading[a]] = s->la[a].leading_out;
        s->r[trailing[a]] = s->la[a].trailing_out;
    }
}

/* Mass riding rigidly on the platform and the friction force of the objects sliding on
 * it, for the sticking set as it stands. */
static void platform_load(const ModelState *s, double *mass_kg, double *force_N) {
    const double g = s->r[R_GRAVITY_M_S2];
    int k;
    *mass_kg = 0.0;
    *force_N = 0.0;
    for (k = 0; k < s->n_objects; ++k) {
        const Object *o = &s->obj[k];
        if (!o->in_use || o->on_c2) continue;
        if (o->sticking || o->shape == SHAPE_ROD) {
            *mass_kg += o->mass_kg;
        } else {
            const double rel = s->platform.speed_m_s + s->r[R_OBJ_WALK_SPEED_M_S(k)] - o->speed_m_s;
            /* at zero relative speed the platform is about to pull away in the direction
             * of its spring and damper force: kinetic friction opposes that */
            const double pull = rel != 0.0 ? rel
                                           : -2.0 * s->platform.spring_N_m * s->platform.position_m -
                                                 s->platform.damping_N_s_m * s->platform.speed_m_s;
            const double dir = (pull > 0.0) - (pull < 0.0);
            *force_N -= o->mass_kg * dir * o->mu_k * g;
        }
    }
}

/* Release the objects that static friction cannot hold at the platform's acceleration;
 * their mass leaves the rigid load, which changes the acceleration: repeat until stable. */
static double platform_settle_sticking(ModelState *s, double *mass_kg, double *force_N) {
    const double g = s->r[R_GRAVITY_M_S2];
    double accel = 0.0;
    int changed = 1, k, rounds = 0;
    while (changed && rounds++ <= PLANT_MAX_OBJECTS) {
        changed = 0;
        platform_load(s, mass_kg, force_N);
        accel = platform_accel(&s->platform, s->platform.position_m, s->platform.speed_m_s,
                               *mass_kg, *force_N);
        for (k = 0; k < s->n_objects; ++k) {
            Object *o = &s->obj[k];
            if (o->in_use && !o->on_c2 && o->sticking && !object_can_stick(o, accel, g)) {
                o->sticking = 0;
                changed = 1;
            }
        }
    }
    return accel;
}

int model_initialize(ModelState *s, char *err, size_t err_size) {
    int a, k;
    double mass_kg, force_N;
    if (!check_parameters(s, err, err_size)) return 0;
    if (!model_check_inputs(s, err, err_size)) return 0;
    s->time_s = 0.0;
    s->n_objects = s->i[I_N_OBJECTS];
    s->c1.tau_s = s->r[R_C1_TAU_S];
    s->c1.speed_m_s = s->r[R_C1_INITIAL_SPEED_M_S];
    s->c1.position_m = 0.0;
    s->c2.tau_s = s->r[R_C2_TAU_S];
    s->c2.speed_m_s = s->r[R_C2_INITIAL_SPEED_M_S];
    s->c2.position_m = 0.0;
    s->platform.mass_kg = s->r[R_PLATFORM_MASS_KG];
    s->platform.damping_N_s_m = s->r[R_PLATFORM_DAMPING_N_S_M];
    s->platform.spring_N_m = s->r[R_PLATFORM_SPRING_N_M];
    s->platform.position_m = s->r[R_PLATFORM_X0_M];
    s->platform.speed_m_s = 0.0;
    s->drum.fingers = s->i[I_SINGULATOR_FINGERS];
    s->drum.reach_m = s->r[R_SINGULATOR_REACH_M];
    s->drum.x_m = s->r[R_C1_END_M];
    s->drum.c2_entry_m = s->r[R_C2_ENTRY_M];
    s->drum.angle_rad = s->r[R_SINGULATOR_INITIAL_ANGLE_RAD];
    s->drum.pitches_done = (long)floor(s->drum.angle_rad / (2.0 * PLANT_PI / s->drum.fingers));
    s->drum.transfers = 0;
    for (k = 0; k < PLANT_MAX_OBJECTS; ++k) {
        Object *o = &s->obj[k];
        memset(o, 0, sizeof(*o));
        o->shape = (Shape)s->i[I_OBJ_SHAPE(k)];
        o->length_m = s->r[R_OBJ_LENGTH_M(k)];
        o->height_m = s->r[R_OBJ_HEIGHT_M(k)];
        o->y0_m = s->r[R_OBJ_Y0_M(k)];
        o->mass_kg = s->r[R_OBJ_MASS_KG(k)];
        o->mu_s = s->r[R_OBJ_MU_S(k)];
        o->mu_k = s->r[R_OBJ_MU_K(k)];
        o->front_m = s->r[R_OBJ_X0_M(k)];
        o->speed_m_s = (s->i[I_SURFACE] == 1 ? 0.0 : s->c1.speed_m_s) +
                       s->r[R_OBJ_WALK_SPEED_M_S(k)];
        o->sticking = 1;
        o->in_use = k < s->n_objects;
        o->placed = s->i[I_OBJ_PLACE(k)]; /* the count a placement moves on from */
    }
    if (s->i[I_SURFACE] == 1) {
        s->platform.accel_m_s2 = platform_settle_sticking(s, &mass_kg, &force_N);
    } else {
        s->platform.accel_m_s2 =
            platform_accel(&s->platform, s->platform.position_m, 0.0, 0.0, 0.0);
        for (k = 0; k < s->n_objects; ++k) {
            Object *o = &s->obj[k];
            if (!object_can_stick(o, conveyor_accel(&s->c1, s->r[R_C1_SPEED_CMD_M_S]),
                                  s->r[R_GRAVITY_M_S2]))
                o->sticking = 0;
        }
    }
    for (a = 0; a < PLANT_NUM_ARRAYS; ++a) {
        LineArray *la = &s->la[a];
        memset(la, 0, sizeof(*la));
        la->vertical = a == ARR_LAV;
        la->beams = s->i[I_ARR_BEAMS(a)];
        la->pitch_m = s->r[R_ARR_PITCH_M(a)];
        la->x_m = s->r[R_ARR_X_M(a)];
        la->height_m = s->r[R_ARR_HEIGHT_M(a)];
        la->scan_period_s = s->r[R_ARR_SCAN_PERIOD_S(a)];
        la->next_scan_s = s->r[R_ARR_SCAN_PHASE_S(a)];
        la->leading_mode = (MeasurementMode)s->i[I_ARR_LEADING_MODE(a)];
        la->trailing_mode = (MeasurementMode)s->i[I_ARR_TRAILING_MODE(a)];
        la->blank_first = s->i[I_ARR_BLANK_FIRST(a)];
        la->blank_last = s->i[I_ARR_BLANK_LAST(a)];
        la->out_zero = s->r[R_ARR_OUT_ZERO(a)];
        la->out_full = s->r[R_ARR_OUT_FULL(a)];
        la->nothing_blocked = (NothingBlocked)s->i[I_ARR_NOTHING_BLOCKED(a)];
        la->leading_out = line_array_output(la, 0, la->out_zero);
        la->trailing_out = la->leading_out;
    }
    read_array_inputs(s);
    scan_due_arrays(s);
    model_write_outputs(s);
    return 1;
}

static void substep(ModelState *s, double h_s) {
    const double g = s->r[R_GRAVITY_M_S2];
    const double c2_end_m = s->r[R_C2_END_M];
    SurfaceMotion c1, c2, plat;
    const SurfaceMotion *surface;
    double mass_kg = 0.0, force_N = 0.0;
    int k;

    c1.speed_start_m_s = s->c1.speed_m_s;
    c1.accel_m_s2 = conveyor_accel(&s->c1, s->r[R_C1_SPEED_CMD_M_S]);
    c1.travel_m = conveyor_step(&s->c1, s->r[R_C1_SPEED_CMD_M_S], h_s);
    c1.speed_end_m_s = s->c1.speed_m_s;
    c2.speed_start_m_s = s->c2.speed_m_s;
    c2.accel_m_s2 = conveyor_accel(&s->c2, s->r[R_C2_SPEED_CMD_M_S]);
    c2.travel_m = conveyor_step(&s->c2, s->r[R_C2_SPEED_CMD_M_S], h_s);
    c2.speed_end_m_s = s->c2.speed_m_s;

    if (s->i[I_SURFACE] == 1) {
        plat.speed_start_m_s = s->platform.speed_m_s;
        plat.accel_m_s2 = platform_settle_sticking(s, &mass_kg, &force_N);
    } else {
        plat.speed_start_m_s = s->platform.speed_m_s;
        plat.accel_m_s2 = 0.0;
    }
    /* without objects on it the platform still swings freely (its free response) */
    plat.travel_m = platform_step(&s->platform, mass_kg, force_N, h_s);
    plat.speed_end_m_s = s->platform.speed_m_s;

    surface = s->i[I_SURFACE] == 1 ? &plat : &c1;
    for (k = 0; k < s->n_objects; ++k) {
        Object *o = &s->obj[k];
        if (!o->in_use) continue;
        object_step(o, o->on_c2 ? &c2 : surface, s->r[R_OBJ_WALK_SPEED_M_S(k)], g, h_s);
        if (o->on_c2 && c2_end_m > 0.0 && o->front_m - o->length_m >= c2_end_m) {
            /* left the modelled length off the end of C2: the slot is free */
            o->in_use = 0;
            o->speed_m_s = 0.0;
            continue;
        }
        if (!o->on_c2 && s->i[I_SURFACE] == 0 && o->shape != SHAPE_ROD &&
            o->front_m >= s->drum.x_m) {
            o->front_m = s->drum.x_m;
            o->held = 1;
            o->speed_m_s = 0.0;
            o->sticking = fabs(s->c1.speed_m_s) < 1e-9;
        }
    }
    singulator_step(&s->drum, s->r[R_SINGULATOR_SPEED_CMD_RAD_S], h_s, s->obj, s->n_objects,
                    s->c2.speed_m_s);
    s->time_s += h_s;
    scan_due_arrays(s);
}

/* ---- slot reuse (docs/plant.md "Slots"): obj<k>_place counted up by one puts the
 * next object (obj<k>_next_*) into slot k, which must be free: never used, or its
 * object has left the modelled length off the end of C2 (c2_end_m), where no line
 * array sees it and the drum does not hold it. model_check_inputs refuses the rest. */

static double upstream_of_arrays_m(const ModelState *s) {
    double x = s->r[R_ARR_X_M(0)];
    int a;
    for (a = 1; a < PLANT_NUM_ARRAYS; ++a)
        if (s->r[R_ARR_X_M(a)] < x) x = s->r[R_ARR_X_M(a)];
    return x;
}

static int check_placement(const ModelState *s, int k, char *err, size_t err_size) {
    const Object *o = &s->obj[k];
    const int shape = s->i[I_OBJ_NEXT_SHAPE(k)];
    const double length = s->r[R_OBJ_NEXT_LENGTH_M(k)], height = s->r[R_OBJ_NEXT_HEIGHT_M(k)];
    const double mass = s->r[R_OBJ_NEXT_MASS_KG(k)];
    const double mu_s = s->r[R_OBJ_NEXT_MU_S(k)], mu_k = s->r[R_OBJ_NEXT_MU_K(k)];
    const double x0 = s->r[R_OBJ_NEXT_X0_M(k)];
    const double first_array_m = upstream_of_arrays_m(s);
    const int place = s->i[I_OBJ_PLACE(k)];
    int j;
    if (place == o->placed) return 1;
    if (place != o->placed + 1)
        FAIL("%s = %d must count up by one from %d", INTEGER_NAMES[I_OBJ_PLACE(k)], place,
             o->placed);
    if (s->i[I_SURFACE] != 0)
        FAIL("%s: slots are reused on conveyor C1 only (surface = 0)",
             INTEGER_NAMES[I_OBJ_PLACE(k)]);
    if (o->in_use)
        FAIL("%s: slot %d still holds an object (front %g m%s): a slot is reused only once its "
             "object has left the end of C2 (c2_end_m = %g)",
             INTEGER_NAMES[I_OBJ_PLACE(k)], k + 1, o->front_m,
             o->held ? ", held at the drum" : (o->on_c2 ? ", on C2" : ", on C1"),
             s->r[R_C2_END_M]);
    if (shape < SHAPE_BOX || shape > SHAPE_BROILER)
        FAIL("%s = %d is not a shape of a placed object (0 box, 1 triangle, 2 broiler)",
             INTEGER_NAMES[I_OBJ_NEXT_SHAPE(k)], shape);
    if (!(length > 0.0)) FAIL("%s = %g must be > 0", REAL_NAMES[R_OBJ_NEXT_LENGTH_M(k)], length);
    if (!(height > 0.0)) FAIL("%s = %g must be > 0", REAL_NAMES[R_OBJ_NEXT_HEIGHT_M(k)], height);
    if (!(mass >= 0.0))
        FAIL("%s = %g must be >= 0 (a mass)", REAL_NAMES[R_OBJ_NEXT_MASS_KG(k)], mass);
    if (!(mu_s >= 0.0)) FAIL("%s = %g must be >= 0", REAL_NAMES[R_OBJ_NEXT_MU_S(k)], mu_s);
    if (!(mu_k >= 0.0 && mu_k <= mu_s))
        FAIL("%s = %g must lie in [0, %s = %g]", REAL_NAMES[R_OBJ_NEXT_MU_K(k)], mu_k,
             REAL_NAMES[R_OBJ_NEXT_MU_S(k)], mu_s);
    if (!(x0 < first_array_m))
        FAIL("%s = %g must lie upstream of every line array (the first at x = %g m): a "
             "placed object enters the sensors from upstream",
             REAL_NAMES[R_OBJ_NEXT_X0_M(k)], x0, first_array_m);
    for (j = 0; j < s->n_objects; ++j) {
        const Object *other = &s->obj[j];
        if (j == k || !other->in_use || other->on_c2 || other->shape == SHAPE_ROD) continue;
        if (x0 - length < other->front_m && other->front_m - other->length_m < x0)
            FAIL("%s = %g (length %g) overlaps object %d (front %g m, length %g)",
                 REAL_NAMES[R_OBJ_NEXT_X0_M(k)], x0, length, j + 1, other->front_m,
                 other->length_m);
    }
    return 1;
}

static void place_objects(ModelState *s) {
    int k;
    for (k = 0; k < PLANT_MAX_OBJECTS; ++k) {
        Object *o = &s->obj[k];
        const int placed = o->placed;
        if (s->i[I_OBJ_PLACE(k)] == placed) continue;
        memset(o, 0, sizeof(*o));
        o->shape = (Shape)s->i[I_OBJ_NEXT_SHAPE(k)];
        o->length_m = s->r[R_OBJ_NEXT_LENGTH_M(k)];
        o->height_m = s->r[R_OBJ_NEXT_HEIGHT_M(k)];
        o->mass_kg = s->r[R_OBJ_NEXT_MASS_KG(k)];
        o->mu_s = s->r[R_OBJ_NEXT_MU_S(k)];
        o->mu_k = s->r[R_OBJ_NEXT_MU_K(k)];
        o->front_m = s->r[R_OBJ_NEXT_X0_M(k)];
        o->speed_m_s = s->c1.speed_m_s + s->r[R_OBJ_WALK_SPEED_M_S(k)];
        o->sticking = object_can_stick(o, conveyor_accel(&s->c1, s->r[R_C1_SPEED_CMD_M_S]),
                                       s->r[R_GRAVITY_M_S2]);
        o->in_use = 1;
        o->placed = placed + 1;
        if (k >= s->n_objects) s->n_objects = k + 1;
    }
}

void model_do_step(ModelState *s, double h_s) {
    const double end_s = s->time_s + h_s;
    const double step_s = s->r[R_STEP_INTERNAL_S];
    read_array_inputs(s);
    place_objects(s);
    /* 1e-12 s: the remainder left by rounding; never take a step shorter than that */
    while (end_s - s->time_s > 1e-12) {
        const double remaining_s = end_s - s->time_s;
        substep(s, remaining_s < step_s ? remaining_s : step_s);
    }
    s->time_s = end_s;
    model_write_outputs(s);
}
