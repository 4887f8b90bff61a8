"""millsim from Python: IDPD against IDPD-HC on 1 s of the paper's scenario, then a small
study of the coefficient error, printed as a table. Run with `.venv/bin/python
examples/python_run.py` after `python/setup.sh`."""

import numpy as np

import millsim

c = millsim.compare(controllers=["idpd", "idpd-hc"], overrides={"timing.duration_s": 1.0})
for name, run in c.runs.items():
    rms = np.sqrt(np.mean(run.e[run.time >= 0.1] ** 2, axis=0))
    print(f"{name:8s} tool rms {run.metrics['tool_position_rms_mm']:.4f} mm, "
          f"joint rms from the arrays {np.array2string(rms, precision=2)} rad")

print("\ncoefficient scale   idpd [mm]   idpd-hc [mm]")
for scale in (0.5, 1.0, 1.5):
    overrides = {"timing.duration_s": 1.0, "controller.cutting_case": 1,
                 "controller.coefficient_scale": scale}
    row = [millsim.run(controller=k, overrides=overrides, every=100).metrics["tool_position_rms_mm"]
           for k in ("idpd", "idpd-hc")]
    print(f"{scale:17.1f}   {row[0]:9.4f}   {row[1]:12.4f}")
