//! Time the plant's lockstep step (`begin_step` + `finish_step`) on the Table 1 MJCF with a
//! trivial controller (joint PD around the start pose) and a constant tool wrench.
//!
//! `cargo run --release --example plant_step_timing [STEPS] [REPEATS] [python|direct]`
//! (default 20000 x 5, direct); prints µs per step for every repeat, then the best and the
//! median. `millsim bench` measures the whole lockstep loop.

use std::path::Path;
use std::time::Instant;

use millsim::plant::{Bridge, MujocoPlant};
use millsim::spatial::Wrench;
use nalgebra::Vector3;

const Q0: [f64; 6] = [0.31, -0.52, 0.83, 0.44, -0.61, 1.12];

fn main() -> Result<(), Box<dyn std::error::Error>> {
    let mut args = std::env::args().skip(1);
    let steps: usize = args.next().map_or(Ok(20_000), |a| a.parse())?;
    let repeats: usize = args.next().map_or(Ok(5), |a| a.parse())?;
    let bridge: Bridge = args.next().map_or(Ok(Bridge::Direct), |a| a.parse())?;
    let mjcf = Path::new(env!("CARGO_MANIFEST_DIR")).join("models/table1_milling_robot.xml");
    let mut plant = MujocoPlant::load_mjcf(&mjcf)?;
    plant.set_bridge(bridge)?;
    let wrench = Wrench {
        force: Vector3::new(120.0, -80.0, 300.0),
        moment: Vector3::new(0.0, 0.0, 4.0),
    };
    let mut ctrl = [0.0; 6];
    let mut per_step = Vec::with_capacity(repeats);
    for repeat in 0..=repeats {
        plant.reset(&Q0, &[0.0; 6])?;
        let start = Instant::now();
        for _ in 0..steps {
            let s = plant.begin_step()?;
            for i in 0..6 {
                ctrl[i] = 22_500.0 * (Q0[i] - s.q[i]) - 300.0 * s.qd[i];
            }
            plant.finish_step(&ctrl, &wrench)?;
        }
        let us = start.elapsed().as_secs_f64() * 1e6 / steps as f64;
        // Repeat 0 warms up (first-use setup, caches) and is not counted.
        if repeat > 0 {
            println!(
                "repeat {repeat}: {steps} steps, {us:.3} µs/step (t = {:.3} s)",
                plant.time()
            );
            per_step.push(us);
        }
    }
    per_step.sort_by(f64::total_cmp);
    if let (Some(best), Some(median)) = (per_step.first(), per_step.get(per_step.len() / 2)) {
        println!("begin_step + finish_step ({bridge} bridge): best {best:.3} µs/step, median {median:.3} µs/step");
    }
    Ok(())
}
