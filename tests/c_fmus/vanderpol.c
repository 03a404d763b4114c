/* Van der Pol oscillator: der(x0) = x1, der(x1) = mu (1 - x0^2) x1 - x0.
 * Value references: 0 x0, 1 x1 (outputs, states), 2 mu (parameter).
 * Each communication step is integrated with SUBSTEPS classical Runge-Kutta steps. */
#include <stddef.h>

const size_t MODEL_NR = 3;
#define SUBSTEPS 20

void model_start(double *r) {
    r[0] = 2.0;
    r[1] = 0.0;
    r[2] = 1.0;
}

void model_update(double *r) { (void)r; }

static void rhs(const double *x, double mu, double *dx) {
    dx[0] = x[1];
    dx[1] = mu * (1.0 - x[0] * x[0]) * x[1] - x[0];
}

int model_step(double *r, double t, double h) {
    (void)t;
    const double mu = r[2], dt = h / SUBSTEPS;
    double x[2] = {r[0], r[1]}, k1[2], k2[2], k3[2], k4[2], y[2];
    for (int s = 0; s < SUBSTEPS; s++) {
        rhs(x, mu, k1);
        for (int i = 0; i < 2; i++) y[i] = x[i] + 0.5 * dt * k1[i];
        rhs(y, mu, k2);
        for (int i = 0; i < 2; i++) y[i] = x[i] + 0.5 * dt * k2[i];
        rhs(y, mu, k3);
        for (int i = 0; i < 2; i++) y[i] = x[i] + dt * k3[i];
        rhs(y, mu, k4);
        for (int i = 0; i < 2; i++) x[i] += dt / 6.0 * (k1[i] + 2.0 * k2[i] + 2.0 * k3[i] + k4[i]);
    }
    r[0] = x[0];
    r[1] = x[1];
    return 0;
}
