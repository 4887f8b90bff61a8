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
//!
//! A child can die at any moment (a crash in a run, a Ray cluster that cannot be reached).
//! While the pool lives SIGPIPE is ignored, so that handing a task to a dead child is an
//! error the pool handles (the task goes back to the queue) and not the parent's death.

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

/// What the death of a child means for the tasks it held.
pub enum Loss {
    /// A local worker died during its task: that run crashed it (a row, `crashed`).
    /// `replaced`: a new worker took its place (it had finished tasks before, so it starts).
    Worker { tasks: Vec<Task>, replaced: bool },
    /// The Ray driver exited: the engine is gone, its tasks say nothing about their points
    /// (not recorded; a rerun computes them). `why`: the last line of its log.
    Engine { tasks: Vec<Task>, why: String },
}

struct Worker {
    child: Child,
    stdin: Option<ChildStdin>,
    /// Tasks sent and not yet answered, by id.
    in_flight: HashMap<String, Task>,
    capacity: usize,
    alive: bool,
    /// Tasks it answered: a worker that answered one has shown that it starts.
    answered: usize,
    log: PathBuf,
}

/// The running children of an engine.
pub struct Pool {
    engine: Engine,
    workers: Vec<Worker>,
    events: Receiver<Event>,
    sender: Sender<Event>,
    /// SIGPIPE's disposition before the pool, restored when it ends.
    broken_pipe_before: libc::sighandler_t,
}

/// The last non-empty line of a child's log (why it exited, as it said it).
pub fn last_line(log: &Path) -> Option<String> {
    let text = std::fs::read_to_string(log).ok()?;
    text.lines()
        .rev()
        .map(str::trim)
        .find(|l| !l.is_empty())
        .map(str::to_string)
}

fn local_worker(index: usize, dir: &Path, sender: &Sender<Event>) -> Result<Worker, Error> {
    let (program, leading) = crate::resources::millsim_command()
        .map_err(|e| Error::io("cannot find the millsim binary", e))?;
    let mut command = Command::new(&program);
    command.args(&leading).arg("sweep-worker");
    let log = dir.join(format!("worker-{index}.log"));
    let child = spawn(command, index, &log, sender)?;
    Ok(Worker::new(child, 1, log))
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
        // SAFETY: SIG_IGN installs no handler code; restored by Drop.
        let broken_pipe_before = unsafe { libc::signal(libc::SIGPIPE, libc::SIG_IGN) };
        let mut workers = Vec::new();
        match engine {
            Engine::Local { jobs } => {
                for k in 0..*jobs {
                    workers.push(local_worker(k, dir, &sender)?);
                }
            }
            Engine::Ray { address, jobs } => {
                let python = crate::resources::python_executable();
                let script = crate::resources::python_dir().join("millsim_ray.py");
                let mut command = Command::new(&python);
                command.arg(&script).arg("--jobs").arg(jobs.to_string());
                if let Some(address) = address {
                    command.arg("--address").arg(address);
                }
                // A `python:MODULE:CLASS` controller is imported from the current directory,
                // then PYTHONPATH: a local Ray's workers inherit the driver's environment but
                // not its directory, so the directory goes first on their PYTHONPATH. (A
                // running cluster's workers have their own: docs/controllers.md.)
                if let Ok(cwd) = std::env::current_dir() {
                    let mut path = std::ffi::OsString::from(cwd.as_os_str());
                    if let Some(old) = std::env::var_os("PYTHONPATH").filter(|p| !p.is_empty()) {
                        path.push(":");
                        path.push(old);
                    }
                    command.env("PYTHONPATH", path);
                }
                let log = dir.join("ray-driver.log");
                let child = spawn(command, 0, &log, &sender)?;
                // Ray schedules: the driver holds every task at once.
                workers.push(Worker::new(child, usize::MAX, log));
            }
        }
        Ok(Self {
            engine: engine.clone(),
            workers,
            events,
            sender,
            broken_pipe_before,
        })
    }

    /// A worker that can take a task now, if any.
    pub fn free(&self) -> Option<usize> {
        self.workers
            .iter()
            .position(|w| w.alive && w.stdin.is_some() && w.in_flight.len() < w.capacity)
    }

    pub fn in_flight(&self) -> usize {
        self.workers.iter().map(|w| w.in_flight.len()).sum()
    }

    pub fn any_alive(&self) -> bool {
        self.workers.iter().any(|w| w.alive)
    }

    /// Hands `task` to worker `index`; false: the worker could not take it (it has exited,
    /// its `Gone` event follows) and the task is still to run.
    pub fn send(&mut self, index: usize, task: &Task) -> bool {
        let worker = &mut self.workers[index];
        let (Ok(text), Some(stdin)) = (serde_json::to_string(task), worker.stdin.as_mut()) else {
            return false;
        };
        if writeln!(stdin, "{text}")
            .and_then(|_| stdin.flush())
            .is_err()
        {
            worker.stdin = None;
            return false;
        }
        worker.in_flight.insert(task.id.clone(), task.clone());
        true
    }

    /// The next event, or `None` after `timeout`.
    pub fn next(&self, timeout: std::time::Duration) -> Option<Event> {
        self.events.recv_timeout(timeout).ok()
    }

    /// Bookkeeping of a result: the task is no longer in flight.
    pub fn answered(&mut self, index: usize, id: &str) -> Option<Task> {
        let worker = &mut self.workers[index];
        worker.answered += 1;
        worker.in_flight.remove(id)
    }

    /// A child is gone: what becomes of the tasks it held, which it will never answer. A
    /// local worker that had answered tasks before is replaced unless `replace` is false (an
    /// interrupted sweep); one that never answered may not start at all, and is not.
    pub fn gone(&mut self, index: usize, dir: &Path, replace: bool) -> Loss {
        let worker = &mut self.workers[index];
        worker.alive = false;
        worker.stdin = None;
        let _ = worker.child.wait();
        let tasks: Vec<Task> = worker.in_flight.drain().map(|(_, t)| t).collect();
        match self.engine {
            Engine::Ray { .. } => Loss::Engine {
                tasks,
                why: last_line(&worker.log)
                    .unwrap_or_else(|| "it wrote nothing to its log".to_string()),
            },
            Engine::Local { .. } => {
                let replaced = replace
                    && worker.answered > 0
                    && match local_worker(index, dir, &self.sender) {
                        Ok(new) => {
                            self.workers[index] = new;
                            true
                        }
                        Err(_) => false,
                    };
                Loss::Worker { tasks, replaced }
            }
        }
    }

    /// Why the workers exited, from their logs' last lines (for the error that ends a
    /// sweep without workers).
    pub fn exit_reasons(&self) -> String {
        let reasons: Vec<String> = self
            .workers
            .iter()
            .filter_map(|w| last_line(&w.log).map(|l| format!("{}: {l}", w.log.display())))
            .collect();
        if reasons.is_empty() {
            "they wrote nothing to their logs".to_string()
        } else {
            reasons.join("; ")
        }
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
    }
}

impl Drop for Pool {
    fn drop(&mut self) {
        // SAFETY: restores the disposition `start` found; no handler code of ours.
        unsafe {
            libc::signal(libc::SIGPIPE, self.broken_pipe_before);
        }
    }
}

impl Worker {
    fn new(mut child: Child, capacity: usize, log: PathBuf) -> Self {
        let stdin = child.stdin.take();
        Self {
            child,
            stdin,
            in_flight: HashMap::new(),
            capacity,
            alive: true,
            answered: 0,
            log,
        }
    }
}
