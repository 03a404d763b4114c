/* Feedthrough gain: y = k u. Value references: 0 u (input), 1 y (output), 2 k (parameter). */
#include <stddef.h>

const size_t MODEL_NR = 3;

void model_start(double *r) {
    r[0] = 0.0;
    r[1] = 0.0;
    r[2] = 1.0;
}

void model_update(double *r) { r[1] = r[2] * r[0]; }

int model_step(double *r, double t, double h) {
    (void)r; (void)t; (void)h;
    return 0;
}
