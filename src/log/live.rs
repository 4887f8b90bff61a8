//! The live view: a run served over the Foxglove WebSocket protocol while it runs
//! (`millsim run --live`, `compare --live`), for Foxglove's "Open connection".
//!
//! The same messages as the log, at the display rate: `/step` (the full `millsim.Step`),
//! `/tf` and `/scene` every [`LIVE_RATE_HZ`] of simulated time, `/scene` again every
//! [`SCENE_REPEAT_S`] of wall time so that a viewer that connects late draws the robot. A
//! browser cannot take a message per plant step (10 000 a second in the paper's run): the
//! MCAP log keeps every step. With several controllers (`compare`) each has its own set,
//! `/<controller>/step`, `/<controller>/tf`, `/<controller>/scene`, and the plain set
//! carries the controller running now (they run one after the other), so that the layout
//! made for one run (`models/foxglove_layout.json`) shows `compare` too. Log times are the
//! simulated time in ns, as in the log, and the server's clock (its `Time` messages) is the
//! simulated time too, sent before each batch: a Foxglove viewer stamps what it receives
//! with that clock, so its current time, its plots' receive-time axis and its transform
//! lookups follow the run. (Declaring the clock and sending none left Foxglove at time 0.)
//! `--realtime` paces the loop so that simulated time does not run ahead of the wall clock
//! (a run that steps slower than real time is not slowed further).
//!
//! The server lives from before the first run to after the last; stopping it waits for
//! its connections to close, so no port stays open after the command.

use super::live_server::{Channel, ChannelSpec, Clock, FoxgloveServer};
use super::options::LogFields;
use super::scene::{stamp, Display};
use super::schema::{self, log_time_ns, proto};
use super::step_message::{empty_step, fill_step, Block, StepSample};
use crate::emit::Scene;
use crate::lockstep::{StepRecord, StepSink};
use crate::model::RobotModel;
use nalgebra::Vector3;
use prost::Message;
use std::time::{Duration, Instant};

/// Messages per topic per second of simulated time (the log's `/tf` rate).
pub const LIVE_RATE_HZ: f64 = 50.0;
/// `/scene` is sent again after this much wall time, s, for viewers that connect late.
pub const SCENE_REPEAT_S: f64 = 1.0;

/// Where to serve, and how fast.
#[derive(Clone, Debug, PartialEq, Eq)]
pub struct LiveOptions {
    pub host: String,
    pub port: u16,
    /// Simulated time not ahead of the wall clock.
    pub realtime: bool,
}

/// The default address of `--live` without a value: Foxglove's usual port, this machine
/// only.
pub const DEFAULT_LIVE_ADDRESS: &str = "127.0.0.1:8765";

impl LiveOptions {
    /// `HOST:PORT` (port 0: any free port).
    pub fn parse(text: &str, realtime: bool) -> Result<Self, String> {
        let (host, port) = text.rsplit_once(':').ok_or_else(|| {
            format!("--live {text}: expected HOST:PORT, such as {DEFAULT_LIVE_ADDRESS}")
        })?;
        let port = port.parse::<u16>().map_err(|_| {
            format!("--live {text}: the port '{port}' is not a number from 0 to 65535")
        })?;
        if host.is_empty() {
            return Err(format!(
                "--live {text}: no host; give one, such as 127.0.0.1:{port}"
            ));
        }
        Ok(Self {
            host: host.trim_matches(['[', ']']).to_string(),
            port,
            realtime,
        })
    }
}

/// A refusal to bind, with the fix its cause calls for.
fn bind_error(options: &LiveOptions, error: &std::io::Error) -> crate::Error {
    let (host, port) = (&options.host, options.port);
    let fix = match error.kind() {
        std::io::ErrorKind::AddrInUse | std::io::ErrorKind::PermissionDenied => {
            format!("give another port (--live {host}:0 picks a free one)")
        }
        // No such host, or an address that is not this machine's.
        _ => format!(
            "give an address of this machine (--live 127.0.0.1:{port}, or 0.0.0.0:{port} for every interface)"
        ),
    };
    crate::Error::Input(format!(
        "--live {host}:{port}: cannot serve there: {error}; {fix}"
    ))
}

/// The running server and every controller's channels, advertised from the start so that
/// a viewer can subscribe to all of them at once.
pub struct LiveServer {
    server: FoxgloveServer,
    options: LiveOptions,
    /// (controller, its channels), in the order of the runs.
    channels: Vec<(String, Channels)>,
    /// With several controllers: the plain `/step`, `/tf`, `/scene`, which carry the one
    /// running now.
    running: Option<Channels>,
}

/// One controller's topics.
#[derive(Clone)]
struct Channels {
    step: Channel,
    transforms: Channel,
    scene: Channel,
}

/// `PREFIX/step`, `PREFIX/tf`, `PREFIX/scene` with their protobuf schemas.
fn channel_specs(prefix: &str) -> [ChannelSpec; 3] {
    let spec = |topic: &str, name: &str, data: &[u8]| ChannelSpec {
        topic: format!("{prefix}{topic}"),
        message_encoding: schema::ENCODING.to_string(),
        schema_name: name.to_string(),
        schema_encoding: schema::ENCODING.to_string(),
        schema: data.to_vec(),
    };
    [
        spec(schema::STEP, schema::STEP_SCHEMA, schema::DESCRIPTORS),
        spec(
            schema::TRANSFORMS,
            schema::TRANSFORMS_SCHEMA,
            schema::TRANSFORMS_DESCRIPTORS,
        ),
        spec(
            schema::SCENE,
            schema::SCENE_SCHEMA,
            schema::SCENE_DESCRIPTORS,
        ),
    ]
}

impl LiveServer {
    /// Binds and starts the server, with the channels of `controllers` (prefixed with
    /// their names when there are several); a port in use is a one-line error naming it.
    pub fn start(options: &LiveOptions, controllers: &[String]) -> Result<Self, crate::Error> {
        let prefix = |controller: &str| {
            if controllers.len() > 1 {
                format!("/{controller}")
            } else {
                String::new()
            }
        };
        let several = controllers.len() > 1;
        let mut specs = Vec::new();
        if several {
            specs.extend(channel_specs(""));
        }
        for controller in controllers {
            specs.extend(channel_specs(&prefix(controller)));
        }
        let (server, handles) =
            FoxgloveServer::start(&options.host, options.port, "millsim", &specs)
                .map_err(|e| bind_error(options, &e))?;
        let set_of = |set: &[Channel]| Channels {
            step: set[0].clone(),
            transforms: set[1].clone(),
            scene: set[2].clone(),
        };
        let mut sets = handles.chunks_exact(3);
        let running = if several {
            sets.next().map(set_of)
        } else {
            None
        };
        let channels = controllers
            .iter()
            .zip(sets)
            .map(|(controller, set)| (controller.clone(), set_of(set)))
            .collect();
        Ok(Self {
            server,
            options: options.clone(),
            channels,
            running,
        })
    }

    /// The port it listens on (the one given, or the one picked for port 0).
    pub fn port(&self) -> u16 {
        self.server.port()
    }

    /// `ws://HOST:PORT`, what a viewer opens.
    pub fn url(&self) -> String {
        format!("ws://{}:{}", self.options.host, self.port())
    }

    /// A sink serving one controller's run.
    pub fn sink(
        &self,
        controller: &str,
        model: &RobotModel,
        scene: &Scene,
        tool_path: &[Vector3<f64>],
        plant_dt_s: f64,
    ) -> Result<LiveSink, crate::Error> {
        let channels = self
            .channels
            .iter()
            .find(|(name, _)| name == controller)
            .map(|(_, channels)| channels.clone())
            .ok_or_else(|| {
                crate::Error::Input(format!(
                    "live view: no channels for controller '{controller}'"
                ))
            })?;
        let display = Display::new(model.clone());
        Ok(LiveSink {
            clock: self.server.clock(),
            sets: std::iter::once(channels)
                .chain(self.running.clone())
                .collect(),
            scene_message: display.scene(scene, tool_path),
            scene_sent: None,
            display,
            sample: StepSample::new(model.dof_count()),
            message: empty_step(),
            buf: Vec::with_capacity(4096),
            display_every: ((1.0 / (LIVE_RATE_HZ * plant_dt_s)).round() as usize).max(1),
            realtime: self.options.realtime,
            started: Instant::now(),
        })
    }

    /// Stops serving and waits until every connection is closed (what dropping it does:
    /// an early return stops the server too).
    pub fn stop(self) {
        drop(self);
    }
}

/// One controller's channels; a [`StepSink`] of the lockstep loop.
pub struct LiveSink {
    clock: Clock,
    /// The controller's own channels, and with several controllers the plain set.
    sets: Vec<Channels>,
    scene_message: schema::fox::SceneUpdate,
    /// Wall time the scene was last sent.
    scene_sent: Option<Instant>,
    display: Display,
    sample: StepSample,
    message: proto::Step,
    buf: Vec<u8>,
    display_every: usize,
    realtime: bool,
    started: Instant,
}

impl LiveSink {
    /// Encodes `message` once and sends it on the `topic` of every set.
    fn send(
        sets: &[Channels],
        topic: fn(&Channels) -> &Channel,
        buf: &mut Vec<u8>,
        message: &impl Message,
        log_time: u64,
    ) {
        buf.clear();
        // Cannot fail: a Vec grows as needed.
        let _ = message.encode(buf);
        for set in sets {
            topic(set).log(buf, log_time);
        }
    }
}

impl StepSink for LiveSink {
    fn record(&mut self, record: &StepRecord) -> Result<(), crate::Error> {
        if record.step % self.display_every != 0 {
            return Ok(());
        }
        if self.realtime {
            let ahead = record.time - self.started.elapsed().as_secs_f64();
            if ahead > 0.0 {
                std::thread::sleep(Duration::from_secs_f64(ahead));
            }
        }
        self.sample.fill(record)?;
        let s = &self.sample;
        let log_time = log_time_ns(s.time);
        self.clock.set(log_time);
        fill_step(&mut self.message, s, LogFields::Full);
        let sets = &self.sets;
        Self::send(sets, |c| &c.step, &mut self.buf, &self.message, log_time);
        let repeat = Duration::from_secs_f64(SCENE_REPEAT_S);
        if self.scene_sent.is_none_or(|sent| sent.elapsed() >= repeat) {
            stamp(&mut self.scene_message, log_time);
            Self::send(
                sets,
                |c| &c.scene,
                &mut self.buf,
                &self.scene_message,
                log_time,
            );
            self.scene_sent = Some(Instant::now());
        }
        let transforms = self
            .display
            .transforms(s.block(Block::Q), &s.tool_desired, log_time);
        Self::send(sets, |c| &c.transforms, &mut self.buf, transforms, log_time);
        Ok(())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_refused_address_names_the_fix_its_cause_calls_for() {
        let busy = std::net::TcpListener::bind(("127.0.0.1", 0)).unwrap();
        let port = busy.local_addr().unwrap().port();
        let in_use = LiveServer::start(
            &LiveOptions::parse(&format!("127.0.0.1:{port}"), false).unwrap(),
            &["idpd".into()],
        )
        .err()
        .unwrap()
        .to_string();
        assert!(in_use.contains("Address already in use"), "{in_use}");
        assert!(
            in_use.ends_with("give another port (--live 127.0.0.1:0 picks a free one)"),
            "{in_use}"
        );
        // 192.0.2.1 (TEST-NET-1, RFC 5737) is no machine's own address.
        let elsewhere = LiveServer::start(
            &LiveOptions::parse("192.0.2.1:0", false).unwrap(),
            &["idpd".into()],
        )
        .err()
        .unwrap()
        .to_string();
        assert!(
            elsewhere.ends_with("give an address of this machine (--live 127.0.0.1:0, or 0.0.0.0:0 for every interface)"),
            "{elsewhere}"
        );
    }

    #[test]
    fn an_address_is_host_and_port_and_a_bad_one_says_what_it_expects() {
        assert_eq!(
            LiveOptions::parse("127.0.0.1:8765", false).unwrap(),
            LiveOptions {
                host: "127.0.0.1".into(),
                port: 8765,
                realtime: false
            }
        );
        assert_eq!(LiveOptions::parse("[::1]:0", true).unwrap().host, "::1");
        let no_port = LiveOptions::parse("localhost", false).unwrap_err();
        assert!(no_port.contains("expected HOST:PORT"), "{no_port}");
        let bad_port = LiveOptions::parse("localhost:99999", false).unwrap_err();
        assert!(bad_port.contains("'99999' is not a number"), "{bad_port}");
        assert!(LiveOptions::parse(":80", false)
            .unwrap_err()
            .contains("no host"));
    }
}
