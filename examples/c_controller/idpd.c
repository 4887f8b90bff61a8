/*
 * IDPD, the paper's inverse dynamics plus PD with the empirical cutting-load estimate
 * (eqs. 2-3), as a millsim controller plug-in written against include/millsim_controller.h
 * with its model services only. From the repository's root:
 *
 *   cc -shared -fPIC -O2 -I include -o libidpd.so examples/c_controller/idpd.c
 *   millsim run --controller plugin:./libidpd.so
 *
 * (on a target with fused multiply-add, such as aarch64 or -march=native, add
 * -ffp-contract=off: C compilers may fuse `a + b * c` into one rounding, Rust never does, and
 * the sums below are then rounded as the built-in's are).
 *
 *   u = qdd_d + K_D (qd_d - qd) + K_P (q_d - q)        eq. (3)
 *   U = rnea(q, qd, u) + Q_hat,  Q_hat = empirical_load(m)   eq. (2)
 *
 * The built-in `idpd` computes the same U in one RNEA pass with the empirical wrench at the
 * tool tip; here the load is added after the pass, so the two differ by the rounding of one
 * addition per joint.
 */
#include "millsim_controller.h"

#include <stdio.h>
#include <stdlib.h>
#include <string.h>

typedef struct {
    uint32_t n;
    double *u;     /* the PD acceleration of eq. (3), rad/s^2 */
    double *q_hat; /* the load the last update compensated, N*m */
    int has_estimate;
} idpd;

/* Writes `text` as the call's message (truncated to the buffer, NUL-terminated). */
static void say(char *error, size_t error_len, const char *text) {
    if (error != NULL && error_len > 0) {
        snprintf(error, error_len, "%s", text);
    }
}

uint32_t millsim_controller_abi_version(void) {
    return MILLSIM_CONTROLLER_ABI_VERSION;
}

void *millsim_controller_create(const millsim_robot *robot, char *error, size_t error_len) {
    if (robot == NULL || robot->abi_version != MILLSIM_CONTROLLER_ABI_VERSION) {
        say(error, error_len, "idpd.c: a robot of another interface version");
        return NULL;
    }
    idpd *c = calloc(1, sizeof *c);
    if (c == NULL) {
        say(error, error_len, "idpd.c: out of memory");
        return NULL;
    }
    c->n = robot->n;
    c->u = calloc(robot->n, sizeof *c->u);
    c->q_hat = calloc(robot->n, sizeof *c->q_hat);
    if (c->u == NULL || c->q_hat == NULL) {
        free(c->u);
        free(c->q_hat);
        free(c);
        say(error, error_len, "idpd.c: out of memory");
        return NULL;
    }
    return c;
}

int millsim_controller_reset(void *controller, const millsim_robot *robot, char *error,
                             size_t error_len) {
    (void)robot;
    (void)error;
    (void)error_len;
    idpd *c = controller;
    memset(c->q_hat, 0, c->n * sizeof *c->q_hat);
    c->has_estimate = 0;
    return 0;
}

int millsim_controller_update(void *controller, const millsim_robot *robot,
                              const millsim_measurement *m, double *torque, char *error,
                              size_t error_len) {
    idpd *c = controller;
    /* eq. (3), the terms summed in the order of millsim's pd_acceleration. */
    for (uint32_t i = 0; i < c->n; ++i) {
        double e = m->desired_q[i] - m->q[i];
        double e_dot = m->desired_qd[i] - m->qd[i];
        c->u[i] = m->desired_qdd[i] + robot->kd[i] * e_dot + robot->kp[i] * e;
    }
    /* eq. (2): M u + psi + G from one RNEA pass, then the empirical load. */
    if (robot->rnea(robot->services, m->q, m->qd, c->u, torque) != 0) {
        say(error, error_len, "idpd.c: the rnea service failed");
        return 1;
    }
    if (robot->empirical_load(robot->services, m, c->q_hat) != 0) {
        say(error, error_len, "idpd.c: the empirical_load service failed");
        return 1;
    }
    for (uint32_t i = 0; i < c->n; ++i) {
        torque[i] += c->q_hat[i];
    }
    c->has_estimate = 1;
    return 0;
}

int millsim_controller_load_estimate(void *controller, double *q_hat) {
    const idpd *c = controller;
    if (!c->has_estimate) {
        return 1;
    }
    memcpy(q_hat, c->q_hat, c->n * sizeof *q_hat);
    return 0;
}

void millsim_controller_destroy(void *controller) {
    idpd *c = controller;
    if (c != NULL) {
        free(c->u);
        free(c->q_hat);
        free(c);
    }
}
