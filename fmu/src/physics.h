/* The plant's physical parts. Each part is a plain struct advanced by its own module;
 * model.c wires them to the FMU variables, fmi2_glue.c speaks FMI. No FMI types here.
 * Units are SI throughout; names carry them. */
#ifndef CONVEYOR_PLANT_PHYSICS_H
#define CONVEYOR_PLANT_PHYSICS_H

#define PLANT_MAX_OBJECTS 8
#define PLANT_NUM_ARRAYS 3
#define PLANT_PI 3.14159265358979323846

/* ---- conveyor.c: first-order belt (9), tau dv/dt + v = u */
typedef struct {
    double tau_s;
    double speed_m_s;
    double position_m;
} Conveyor;

/* Exact zero-order-hold step of (9) over h_s with the command held; returns the
 * belt travel during the step. */
double conveyor_step(Conveyor *c, double speed_cmd_m_s, double h_s);
/* Acceleration at the current instant for a held command. */
double conveyor_accel(const Conveyor *c, double speed_cmd_m_s);

/* ---- platform.c: spring-mounted platform (10): m x'' + c x' + 2k x = F */
typedef struct {
    double mass_kg;
    double damping_N_s_m;
    double spring_N_m; /* each of the two springs */
    double position_m;
    double speed_m_s;
    double accel_m_s2;
} Platform;

/* Acceleration of the platform carrying extra_mass_kg rigidly and pushed by force_N. */
double platform_accel(const Platform *p, double x_m, double v_m_s, double extra_mass_kg,
                      double force_N);
/* RK4 step over h_s with the load held; returns the platform travel during the step. */
double platform_step(Platform *p, double extra_mass_kg, double force_N, double h_s);

/* ---- contact.c: objects, their side profiles, stick-slip friction */
typedef enum { SHAPE_BOX = 0, SHAPE_TRIANGLE = 1, SHAPE_BROILER = 2, SHAPE_ROD = 3 } Shape;

typedef struct {
    Shape shape;
    double length_m;
    double height_m;
    double y0_m; /* bottom of the silhouette above the surface; < 0: under it (rods) */
    double mass_kg;
    double mu_s;
    double mu_k;
    double front_m;
    double speed_m_s;
    int sticking;  /* 1 while static friction holds it to its surface */
    int on_c2;     /* 0 on C1 (or the platform), 1 after the singulator moved it */
    int held;      /* 1 while the drum stops it at the C1 end */
    int in_use;    /* 1 while the slot holds an object within the modelled length */
    int placed;    /* objects placed in this slot by slot reuse (obj<k>_place) */
} Object;

/* Height of the silhouette at local coordinate u_m from the rear (0..length), or a
 * negative number outside the object. The silhouette spans [y0, y0 + height]. */
double object_top_m(const Object *o, double u_m);
/* True when the point (x_m, y_m) lies inside the object's side silhouette. */
int object_covers(const Object *o, double x_m, double y_m);

/* The surface's motion over one internal step, as seen by the objects on it. */
typedef struct {
    double speed_start_m_s;
    double speed_end_m_s;
    double accel_m_s2;   /* at the start of the step */
    double travel_m;     /* surface travel during the step */
} SurfaceMotion;

/* Advance one object on its surface over h_s (stick-slip with Coulomb friction):
 * it sticks while |a_surface| <= mu_s g, slides with mu_k g toward the surface speed
 * plus walk_speed_m_s otherwise, and sticks again when the relative speed crosses zero.
 * Rods are mounted: they always move with the surface. (Its load on a platform is
 * platform_load's.) */
void object_step(Object *o, const SurfaceMotion *s, double walk_speed_m_s, double g_m_s2,
                 double h_s);
/* Static friction can hold the object at this surface acceleration. */
int object_can_stick(const Object *o, double surface_accel_m_s2, double g_m_s2);

/* ---- line_array.c: Banner-style line array with analog outputs */
#define LINE_ARRAY_MAX_BEAMS 4096
typedef enum { MODE_FBB = 1, MODE_LBB = 2, MODE_TBB = 3, MODE_MBB = 10 } MeasurementMode;
typedef enum { NOTHING_MINIMUM = 0, NOTHING_MAXIMUM = 1, NOTHING_HOLD = 2 } NothingBlocked;

typedef struct {
    int vertical; /* 0: LAH, beams along x at one height; 1: LAV, beams up at one x */
    int beams;
    double pitch_m;
    double x_m;
    double height_m;
    double scan_period_s;
    double next_scan_s;
    MeasurementMode leading_mode;
    MeasurementMode trailing_mode;
    int blank_first;
    int blank_last;
    double out_zero;
    double out_full;
    NothingBlocked nothing_blocked;
    int stuck_blocked_beam;
    int stuck_made_beam;
    int leading_beam;
    int trailing_beam;
    double leading_out;
    double trailing_out;
} LineArray;

/* Scan the array against the first n_objects objects and update its measured beams and
 * analog outputs. */
void line_array_scan(LineArray *la, const Object *objects, int n_objects);
/* Analog value for measured beam number b (0 = nothing blocked) and the previous value. */
double line_array_output(const LineArray *la, int beam, double previous);

/* ---- singulator.c: drum with finger sets */
typedef struct {
    int fingers;
    double reach_m;
    double x_m;       /* drum centreline = C1 discharge end */
    double c2_entry_m;
    double angle_rad;
    long pitches_done;
    int transfers;
} Singulator;

/* Turn the drum over h_s. Each finger pitch completed sweeps the transfer zone once and
 * moves the front-most C1 object whose front lies within reach of the drum onto C2. */
void singulator_step(Singulator *d, double speed_rad_s, double h_s, Object *objects,
                     int n_objects, double c2_speed_m_s);

#endif
