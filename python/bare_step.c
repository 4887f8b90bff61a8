/* The floor of python/bench_process.sh: MuJoCo's mj_step alone on an MJCF, as a whole
 * process. Loads the model, sets the timestep, starts at rest at the joint angles given,
 * and steps STEPS times with zero ctrl; prints nothing unless something fails (the caller
 * times the process).
 *
 *   bare_step MJCF DT STEPS [Q1 ... QN]
 *
 * Compiled by the bench script against the libmujoco of the venv's `mujoco` package (the
 * very library the millsim plant steps), with its headers. */
#include <stdio.h>
#include <stdlib.h>

#include <mujoco/mujoco.h>

int main(int argc, char **argv) {
    if (argc < 4) {
        fprintf(stderr, "usage: bare_step MJCF DT STEPS [Q1 ... QN]\n");
        return 2;
    }
    char error[1000] = "";
    mjModel *model = mj_loadXML(argv[1], NULL, error, sizeof error);
    if (!model) {
        fprintf(stderr, "bare_step: cannot load %s: %s\n", argv[1], error);
        return 1;
    }
    model->opt.timestep = atof(argv[2]);
    /* At rest without gravity: the same computations per step as with it, without a fall
     * that would bring the joints to their limits (and the constraint solver in). */
    model->opt.gravity[0] = model->opt.gravity[1] = model->opt.gravity[2] = 0;
    long steps = atol(argv[3]);
    mjData *data = mj_makeData(model);
    for (int i = 0; i + 4 < argc && i < model->nq; i++) {
        data->qpos[i] = atof(argv[i + 4]);
    }
    mj_forward(model, data);
    for (long k = 0; k < steps; k++) {
        mj_step(model, data);
    }
    /* Read the state, so that the loop cannot be optimised away. */
    if (data->qpos[0] != data->qpos[0]) {
        fprintf(stderr, "bare_step: the state diverged\n");
        return 1;
    }
    mj_deleteData(data);
    mj_deleteModel(model);
    return 0;
}
