"""A plain-Python IDPD loop on a MuJoCo model: the baseline `millsim bench` compares with.

Per plant step, in a Python loop: mj_step1 (position and velocity stages), the reference
q_d(t) = q0 + A sin(w t) (and its derivatives), the PD law u = q''_d + K_D e' + K_P e, the
inverse dynamics U = M(q) u + qfrc_bias (mj_fullM, MuJoCo's own bias forces), ctrl = U, mj_step2.
No cutting load, no load reconstruction, no logging: the usual way to write a computed-torque
loop with MuJoCo's Python bindings, doing less than millsim's lockstep.

Prints one line per repeat and a final `us_per_step <median wall> cpu_us_per_step <median
CPU>` line that the bench parses (CPU: this thread's time, time.thread_time).

    python bench_python_idpd.py MJCF --steps N --dt DT --q0 a,b,... --kp ... --kd ... [--repeats R]
"""

from __future__ import annotations

import argparse
import statistics
import time

import mujoco
import numpy as np


def _floats(text: str) -> np.ndarray:
    return np.array([float(x) for x in text.split(",")], dtype=np.float64)


def run(model: mujoco.MjModel, data: mujoco.MjData, q0, kp, kd, steps: int):
    """`steps` IDPD steps from q0 at rest; returns (wall, CPU) seconds."""
    nv = model.nv
    amplitude = np.full(nv, 0.05)
    omega = 2.0 * np.pi * 0.5
    mass = np.zeros((nv, nv))
    mujoco.mj_resetData(model, data)
    data.qpos[:] = q0
    mujoco.mj_forward(model, data)
    start, start_cpu = time.perf_counter(), time.thread_time()
    for _ in range(steps):
        mujoco.mj_step1(model, data)
        t = data.time
        s, c = np.sin(omega * t), np.cos(omega * t)
        q_d = q0 + amplitude * s
        qd_d = amplitude * omega * c
        qdd_d = -amplitude * omega * omega * s
        u = qdd_d + kd * (qd_d - data.qvel) + kp * (q_d - data.qpos)
        mujoco.mj_fullM(model, data, mass)
        data.ctrl[:] = mass @ u + data.qfrc_bias
        mujoco.mj_step2(model, data)
    elapsed, elapsed_cpu = time.perf_counter() - start, time.thread_time() - start_cpu
    if not np.all(np.isfinite(data.qpos)):
        raise SystemExit("the IDPD loop diverged")
    return elapsed, elapsed_cpu


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("mjcf")
    parser.add_argument("--steps", type=int, required=True)
    parser.add_argument("--dt", type=float, required=True)
    parser.add_argument("--q0", type=_floats, required=True)
    parser.add_argument("--kp", type=_floats, required=True)
    parser.add_argument("--kd", type=_floats, required=True)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args()

    model = mujoco.MjModel.from_xml_path(args.mjcf)
    model.opt.timestep = args.dt
    data = mujoco.MjData(model)
    for name, values in (("q0", args.q0), ("kp", args.kp), ("kd", args.kd)):
        if values.shape != (model.nv,):
            raise SystemExit(f"--{name} has {values.shape[0]} values, the model {model.nv} dofs")
    run(model, data, args.q0, args.kp, args.kd, min(args.steps, 2000))  # warm-up
    wall, cpu = [], []
    for repeat in range(args.repeats):
        seconds, cpu_seconds = run(model, data, args.q0, args.kp, args.kd, args.steps)
        wall.append(seconds * 1e6 / args.steps)
        cpu.append(cpu_seconds * 1e6 / args.steps)
        print(f"repeat {repeat + 1}: {wall[-1]:.3f} us/step ({cpu[-1]:.3f} CPU)", flush=True)
    print(
        f"us_per_step {statistics.median(wall):.6f} "
        f"cpu_us_per_step {statistics.median(cpu):.6f}"
    )


if __name__ == "__main__":
    main()
