//! The engines a sweep's tasks run on. Both are child processes speaking the worker
//! protocol of [`super::task`] (a task per JSON line on stdin, a prefixed result line on
//! stdout):
//! - local: `--jobs` copies of this very binary in its hidden `sweep-worker` mode, each
//!   holding one task at a time. A persistent worker starts its interpreter and imports
//!   `mujoco` once, where a `millsim run` per point would pay that start-up (longer than a
//!   1 s run itself) for every point.
//! - ray: one Python driver (`python/millsim_ray.py`) that hands every task to Ray as a task
//!   calling the Python package, and writes the results back as they complete.
//!
//! Each child runs in its own process group: a Ctrl-C at the terminal reaches the parent
//! only, which forwards one SIGINT to each child, so that a run in progress stops at its
//! next step and its result comes back as "interrupted" (not finished, rerun next time).

use super::task::{Task, TaskResult, RESULT_PREFIX};
use crate::Error;
use std::collections::HashMap;
use std::io::{BufRead, BufReader, Write};
use std::os::unix::process::CommandExt;
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, Command, Stdio};
use std::sync::mpsc::{channel, Receiver, Sender};

/// Where the tasks run.
#[derive(Clone, Debug, PartialEq)]
pub enum Engine {
    Local {
        jobs: usize,
    },
    Ray {
        address: Option<String>,
        jobs: usize,
    },
}

/// What a child process reports to the parent.
pub enum Event {
    Result(usize, TaskResult),
    /// Its stdout closed: it exited (or crashed).
    Gone(usize),
}

struct Worker {
    child: Child,
    stdin: Option<ChildStdin>,
    /// Tasks sent and not yet answered, by id.
    in_flight: HashMap<String, Task>,
    capacity: usize,
    alive: bool,
}

/// The running children of an engine.
pub struct Pool {
    workers: Vec<Worker>,
    events: Receiver<Event>,
    sender: Sender<Event>,
}

fn spawn(
    mut command: Command,
    index: usize,
    log: &Path,
    sender: &Sender<Event>,
) -> Result<Child, Error> {
    let stderr = std::fs::OpenOptions::new()
        .create(true)
        .append(true)
        .open(log)
        .map_err(|e| Error::io(format!("cannot open the worker log {}", log.display()), e))?;
    command
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .stderr(stderr)
        .process_group(0);
    let mut child = command
        .spawn()
        .map_err(|e| Error::io(format!("cannot start the sweep worker {command:?}"), e))?;
    let Some(stdout) = child.stdout.take() else {
        return Err(Error::Usage("sweep worker without stdout".into()));
    };
    let sender = sender.clone();
    std::thread::spawn(move || {
        for line in BufReader::new(stdout).lines() {
            let Ok(line) = line else { break };
            let Some(json) = line.strip_prefix(RESULT_PREFIX) else {
                continue;
            };
            if let Ok(result) = serde_json::from_str::<TaskResult>(json) {
                if sender.send(Event::Result(index, result)).is_err() {
                    return;
                }
            }
        }
        let _ = sender.send(Event::Gone(index));
    });
    Ok(child)
}

impl Pool {
    /// Starts the engine's children; their stderr goes to `DIR/worker-<k>.log`.
    pub fn start(engine: &Engine, dir: &Path) -> Result<Self, Error> {
        let (sender, events) = channel();
        let mut workers = Vec::new();
        match engine {
            Engine::Local { jobs } => {
                let exe = std::env::current_exe()
                    .map_err(|e| Error::io("cannot find the millsim binary", e))?;
                for k in 0..*jobs {
                    let mut command = Command::new(&exe);
                    command.arg("sweep-worker");
                    let child = spawn(command, k, &dir.join(format!("worker-{k}.log")), &sender)?;
                    workers.push(Worker::new(child, 1));
                }
            }
            Engine::Ray { address, jobs } => {
                let python = crate::plant::venv_path().join("bin").join("python");
                let script = PathBuf::from(crate::plant::PYTHON_DIR).join("millsim_ray.py");
                let mut command = Command::new(&python);
                command.arg(&script).arg("--jobs").arg(jobs.to_string());
                if let Some(address) = address {
                    command.arg("--address").arg(address);
                }
                let child = spawn(command, 0, &dir.join("ray-driver.log"), &sender)?;
                // Ray schedules: the driver holds every task at once.
                workers.push(Worker::new(child, usize::MAX));
            }
        }
        Ok(Self {
            workers,
            events,
            sender,
        })
    }

    /// A worker that can take a task now, if any.
    pub fn free(&self) -> Option<usize> {
        self.workers
            .iter()
            .position(|w| w.alive && w.in_flight.len() < w.capacity)
    }

    pub fn in_flight(&self) -> usize {
        self.workers.iter().map(|w| w.in_flight.len()).sum()
    }

    pub fn any_alive(&self) -> bool {
        self.workers.iter().any(|w| w.alive)
    }

    pub fn send(&mut self, index: usize, task: Task) -> Result<(), Error> {
        let worker = &mut self.workers[index];
        let text = serde_json::to_string(&task)
            .map_err(|e| Error::Usage(format!("cannot encode a task: {e}")))?;
        let Some(stdin) = worker.stdin.as_mut() else {
            return Err(Error::Usage("the worker's stdin is closed".into()));
        };
        writeln!(stdin, "{text}")
            .and_then(|_| stdin.flush())
            .map_err(|e| Error::io("cannot hand a task to a sweep worker", e))?;
        worker.in_flight.insert(task.id.clone(), task);
        Ok(())
    }

    /// The next event, or `None` after `timeout`.
    pub fn next(&self, timeout: std::time::Duration) -> Option<Event> {
        self.events.recv_timeout(timeout).ok()
    }

    /// Bookkeeping of a result: the task is no longer in flight.
    pub fn answered(&mut self, index: usize, id: &str) -> Option<Task> {
        self.workers[index].in_flight.remove(id)
    }

    /// A worker is gone: its tasks in flight, which it will never answer.
    pub fn gone(&mut self, index: usize) -> Vec<Task> {
        let worker = &mut self.workers[index];
        worker.alive = false;
        worker.stdin = None;
        let _ = worker.child.wait();
        worker.in_flight.drain().map(|(_, t)| t).collect()
    }

    /// One SIGINT to each child: its run in progress stops at the next step.
    pub fn interrupt(&mut self) {
        for worker in self.workers.iter().filter(|w| w.alive) {
            if let Ok(pid) = i32::try_from(worker.child.id()) {
                // SAFETY: kill(2) on a child we started and have not reaped.
                unsafe {
                    libc::kill(pid, libc::SIGINT);
                }
            }
        }
    }

    /// Closes every stdin (a worker ends at EOF) and waits for the children; after `grace`
    /// the ones still running are killed.
    pub fn shut_down(mut self, grace: std::time::Duration) {
        for worker in &mut self.workers {
            worker.stdin = None;
        }
        let deadline = std::time::Instant::now() + grace;
        for worker in &mut self.workers {
            loop {
                match worker.child.try_wait() {
                    Ok(Some(_)) | Err(_) => break,
                    Ok(None) if std::time::Instant::now() < deadline => {
                        std::thread::sleep(std::time::Duration::from_millis(50))
                    }
                    Ok(None) => {
                        let _ = worker.child.kill();
                        let _ = worker.child.wait();
                        break;
                    }
                }
            }
        }
        drop(self.sender);
    }
}

impl Worker {
    fn new(mut child: Child, capacity: usize) -> Self {
        let stdin = child.stdin.take();
        Self {
            child,
            stdin,
            in_flight: HashMap::new(),
            capacity,
            alive: true,
        }
    }
}
