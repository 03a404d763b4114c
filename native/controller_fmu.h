/*
 * controller_fmu.h -- the model state of AntiSwayControllerNative for the shared
 * FMI 2.0 layer.
 *
 * Written for crane-cosim. Included by the generated fmu_variables.h; the layer
 * (fmi2_layer.c) saves FmuModelState with the variable values as plain data.
 */
#ifndef CONTROLLER_FMU_H
#define CONTROLLER_FMU_H

#include "controller_ext.h"

typedef struct {
    AcxController ctl; /* the paper's controller and the options beyond it: plain data */
} FmuModelState;

#endif
