/*
 * plant_fmu.h -- the model state of CranePlantNative for the shared FMI 2.0 layer.
 *
 * Written for crane-cosim. Included by the generated fmu_variables.h; the layer
 * (fmi2_layer.c) saves FmuModelState with the variable values as plain data.
 */
#ifndef PLANT_FMU_H
#define PLANT_FMU_H

#include "crane_model.h"

typedef struct {
    CmState st;  /* the ten states */
    CmModel mdl; /* parameters and step-size cache (a function of h and the parameters) */
} FmuModelState;

#endif
