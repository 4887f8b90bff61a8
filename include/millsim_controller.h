/*
 * millsim controller plug-in interface, version 1.
 *
 * A shared library that exports the five functions below runs in millsim's closed loop as
 * `millsim run --controller plugin:PATH.so`. millsim calls it once per control period (never
 * from a MuJoCo callback), from one thread; the torque it writes is held until the next call.
 * Units are SI (rad, rad/s, rad/s^2, N*m, s). Arrays are double, length n unless said;
 * matrices are row-major. The full contract: docs/controllers.md.
 *
 * A function that fails returns a non-zero status and may write a NUL-terminated message of
 * at most `error_len` bytes (including the NUL) into `error`: millsim stops the run and
 * reports it with the plant step and time.
 */
#ifndef MILLSIM_CONTROLLER_H
#define MILLSIM_CONTROLLER_H

#include <stddef.h>
#include <stdint.h>

#ifdef __cplusplus
extern "C" {
#endif

#define MILLSIM_CONTROLLER_ABI_VERSION 1u

/* The controller-side model services: our dynamics of the controller's (nominal) model.
 * Each returns 0, or non-zero when an argument is NULL. `context` is `robot->services`. */
typedef struct millsim_measurement millsim_measurement;

typedef struct millsim_robot {
    uint32_t abi_version;   /* MILLSIM_CONTROLLER_ABI_VERSION */
    uint32_t n;             /* joints */
    double dt;              /* control period, s */
    const double *kp;       /* the scenario's k_P, 1/s^2 (n) */
    const double *kd;       /* the scenario's k_D, 1/s (n) */
    void *services;         /* passed back to every service */
    /* tau = M(q) qdd + psi(q, qd) + G(q) */
    int (*rnea)(void *services, const double *q, const double *qd, const double *qdd,
                double *tau);
    /* M(q): n x n */
    int (*mass_matrix)(void *services, const double *q, double *mass_matrix);
    /* psi(q, qd) + G(q) */
    int (*bias)(void *services, const double *q, const double *qd, double *bias);
    /* G(q) */
    int (*gravity)(void *services, const double *q, double *gravity);
    /* J_E(q): 6 x n, rows v_x v_y v_z w_x w_y w_z, world axes, at the tool tip */
    int (*tool_jacobian)(void *services, const double *q, double *jacobian);
    /* the tool frame in the world: position x y z (m), then R_WE as a quaternion w x y z */
    int (*tool_pose)(void *services, const double *q, double *pose7);
    /* the paper's Q_hat = -J_E(q)^T W_hat of the controller's empirical cutting model at
     * m->time and m->q, eq. (1)'s sign (U = M u + psi + G + Q_hat): what IDPD compensates */
    int (*empirical_load)(void *services, const millsim_measurement *m, double *q_hat);
} millsim_robot;

/* What the controller sees at a control instant (valid during the call only). */
struct millsim_measurement {
    double time;                /* s */
    const double *q;            /* measured, through the sensing stage */
    const double *qd;
    int32_t has_last;           /* 0 on the first call; then the last_* arrays are valid */
    const double *last_q;       /* the previous plant step's measured q, qd, */
    const double *last_qd;
    const double *last_qdd;     /* the qdd that step produced, */
    const double *last_torque;  /* and the torque applied during it (IDPD-HC's inputs) */
    const double *desired_q;    /* the reference at `time` */
    const double *desired_qd;
    const double *desired_qdd;
    int32_t cutting;            /* non-zero while the path has the tool cutting */
    double feed_in_tool[4];     /* R_EF, the feed frame in the tool frame: w x y z */
};

/* Exported by the plug-in. */
uint32_t millsim_controller_abi_version(void);
void *millsim_controller_create(const millsim_robot *robot, char *error, size_t error_len);
int millsim_controller_reset(void *controller, const millsim_robot *robot, char *error,
                             size_t error_len);
int millsim_controller_update(void *controller, const millsim_robot *robot,
                              const millsim_measurement *m, double *torque, char *error,
                              size_t error_len);
void millsim_controller_destroy(void *controller);

/* Optional: the generalized load Q_hat (n) the last update compensated, for the log and the
 * metrics. Without it the log holds no estimate and says so. Returns 0 when it
 * wrote one. */
int millsim_controller_load_estimate(void *controller, double *q_hat);

#ifdef __cplusplus
}
#endif

#endif /* MILLSIM_CONTROLLER_H */
