//! A controller of one's own, written in Rust outside the crate and run by millsim's run API
//! beside the built-in IDPD on the paper's scenario.
//!
//! `cargo run --release --example custom_controller [OUT_DIR] [DURATION_S]`
//! (default `logs/custom_controller`, 0.5 s): writes `OUT_DIR/metrics.json` with both runs
//! and prints their tool errors.
//!
//! The controller is a PD with gravity compensation, `U = G(q) + D (K_P e + K_D e')`, D the
//! diagonal of M at the first measurement: no inverse dynamics and no cutting load, so the
//! cut pushes the tool off the path where IDPD holds it. It reports no load estimate (the
//! trait's default), which the log and the metrics record as such.

use millsim::control::services::ModelServices;
use millsim::control::{ControlError, Controller, ControllerContext, Desired, Gains, Measurement};
use millsim::run::{execute, RunRequest};
use millsim::scenario::overrides::Setting;
use std::path::PathBuf;

struct GravityPd {
    services: ModelServices,
    gains: Gains,
    /// diag M(q) at the first update, kg*m^2.
    inertia: Option<Vec<f64>>,
    gravity: Vec<f64>,
    mass_matrix: Vec<f64>,
}

impl GravityPd {
    fn new(context: &ControllerContext) -> Result<Self, ControlError> {
        let n = context.model.dof_count();
        Ok(Self {
            services: ModelServices::new(context)?,
            gains: context.gains.clone(),
            inertia: None,
            gravity: vec![0.0; n],
            mass_matrix: vec![0.0; n * n],
        })
    }

    fn failed(message: impl std::fmt::Display) -> ControlError {
        ControlError::Failed {
            controller: "gravity-pd".into(),
            message: message.to_string(),
        }
    }
}

impl Controller for GravityPd {
    fn name(&self) -> &str {
        "gravity-pd"
    }

    fn update(
        &mut self,
        measurement: &Measurement,
        desired: &Desired,
        torque: &mut [f64],
    ) -> Result<(), ControlError> {
        let n = torque.len();
        if self.inertia.is_none() {
            self.services
                .mass_matrix(measurement.q, &mut self.mass_matrix)
                .map_err(Self::failed)?;
            self.inertia = Some((0..n).map(|i| self.mass_matrix[i * n + i]).collect());
        }
        let inertia = self.inertia.as_deref().unwrap_or_default();
        self.services
            .gravity(measurement.q, &mut self.gravity)
            .map_err(Self::failed)?;
        for i in 0..n {
            let e = desired.q[i] - measurement.q[i];
            let e_dot = desired.qd[i] - measurement.qd[i];
            torque[i] =
                self.gravity[i] + inertia[i] * (self.gains.kp[i] * e + self.gains.kd[i] * e_dot);
        }
        Ok(())
    }
}

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let out = args
        .next()
        .map_or_else(|| PathBuf::from("logs/custom_controller"), PathBuf::from);
    let duration: f64 = args.next().map_or(Ok(0.5), |a| a.parse())?;
    let request = RunRequest {
        controllers: vec!["idpd".into()],
        settings: vec![format!("timing.duration_s={duration}").parse::<Setting>()?],
        out: Some(out),
        progress: false,
        ..RunRequest::default()
    }
    .with_controller("gravity-pd", |context: ControllerContext| {
        Ok(Box::new(GravityPd::new(&context)?) as Box<dyn Controller>)
    });
    let report = execute(&request)?;
    for run in &report.runs {
        let m = &run.metrics;
        println!(
            "{:<12} tool position error after the transient: RMS {:.4} mm, max {:.4} mm",
            m.controller, m.tool_position_rms_mm, m.tool_position_max_mm
        );
    }
    println!("wrote {}", report.metrics_path.display());
    Ok(())
}
