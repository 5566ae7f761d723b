/* The plant model's state and its entry points, independent of FMI. */
#ifndef CONVEYOR_PLANT_MODEL_H
#define CONVEYOR_PLANT_MODEL_H

#include <stddef.h>

#include "model_variables.h" /* generated from fmu/variables.py */
#include "physics.h"

typedef enum { KIND_REAL, KIND_INTEGER, KIND_BOOLEAN } VarKind;
typedef enum { CAUSALITY_PARAMETER = 0, CAUSALITY_INPUT = 1, CAUSALITY_OUTPUT = 2 } Causality;

/* Everything that evolves or is set, and nothing else: no pointers, so that the FMU state
 * is a plain copy of this struct (fmi2GetFMUstate / fmi2SerializeFMUstate). */
typedef struct {
    double r[NUM_REALS];
    int i[NUM_INTEGERS];
    int b[NUM_BOOLEANS];
    double time_s;
    int n_objects;
    Conveyor c1, c2;
    Platform platform;
    Object obj[PLANT_MAX_OBJECTS];
    LineArray la[PLANT_NUM_ARRAYS];
    Singulator drum;
} ModelState;

void model_set_defaults(ModelState *s);
/* Check the parameters and set the parts up; returns 0 with a message naming the variable. */
int model_initialize(ModelState *s, char *err, size_t err_size);
/* Check the inputs (finite speeds, beam faults within the array). */
int model_check_inputs(const ModelState *s, char *err, size_t err_size);
void model_do_step(ModelState *s, double h_s);
void model_write_outputs(ModelState *s);

const char *model_variable_name(VarKind kind, unsigned int index);
/* Map a value reference to an index into r/i/b; returns 0 when there is no such variable. */
int model_variable_index(VarKind kind, unsigned int vr, unsigned int *index);
Causality model_variable_causality(VarKind kind, unsigned int index);

#endif
