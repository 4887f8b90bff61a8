//! A server of the Foxglove WebSocket protocol (subprotocol `foxglove.sdk.v1`, the one
//! Foxglove's own SDK serves, or `foxglove.websocket.v1`), as much of it as the live view needs: the channels are fixed
//! when the server starts; a client is sent `serverInfo` and `advertise` on connecting,
//! subscribes and unsubscribes, and is sent `MessageData` (binary opcode 1: subscription id,
//! log time in ns, payload) of the channels it subscribed to, and `Time` (binary opcode 2:
//! the server's clock in ns). Nothing is sent to a channel no one subscribed to.
//!
//! The server declares the `time` capability, so a Foxglove viewer takes the clock of the
//! `Time` messages as its current time and stamps every message it receives with it (its
//! receive time); the live view sends the simulated time before each batch of messages.
//!
//! Threads: one accepts connections; each connection has a reader (the handshake, then
//! the client's requests) and a writer (its queue of outgoing frames). Publishing never
//! blocks the control loop: a client whose queue is full (it reads slower than the run
//! sends) loses that message, as the Foxglove SDK's server drops a slow client's backlog.
//! Stopping closes every connection with a close frame, waits briefly for the client's
//! reply, and returns once every thread has ended and the port is closed.

use super::websocket::{accept_handshake, base64, opcode, write_frame, Incoming, MessageReader};
use std::collections::HashMap;
use std::io;
use std::net::{Shutdown, TcpListener, TcpStream};
use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::mpsc::{sync_channel, Receiver, SyncSender};
use std::sync::{Arc, Mutex};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// The subprotocols a client may ask for (the first it offers is taken): the Foxglove
/// SDK's, and the ws-protocol specification's name for the same messages, which viewers
/// of the Foxglove family that predate the SDK offer.
pub(super) const SUBPROTOCOLS: [&str; 2] = ["foxglove.sdk.v1", "foxglove.websocket.v1"];
/// Frames queued per client before further messages to it are dropped.
const CLIENT_QUEUE: usize = 1024;
/// How often the accepting thread looks whether the server is stopping.
const ACCEPT_POLL: Duration = Duration::from_millis(20);
/// How long a client has for its opening request, and for answering the close frame.
const CLIENT_TIMEOUT: Duration = Duration::from_secs(2);

/// A channel the server advertises.
pub(super) struct ChannelSpec {
    pub topic: String,
    pub message_encoding: String,
    pub schema_name: String,
    pub schema_encoding: String,
    pub schema: Vec<u8>,
}

/// What the threads share.
struct Shared {
    stopping: AtomicBool,
    /// The `serverInfo` and `advertise` messages, sent to each client first.
    greeting: [String; 2],
    channel_count: u32,
    clients: Mutex<Vec<Arc<Client>>>,
}

/// One connection.
struct Client {
    /// Sent its `serverInfo` (what a `Time` message must follow).
    greeted: AtomicBool,
    /// Channel id -> the client's subscription id.
    subscriptions: Mutex<HashMap<u32, u32>>,
    outbox: SyncSender<Outgoing>,
    stream: TcpStream,
    threads: Mutex<Vec<JoinHandle<()>>>,
}

enum Outgoing {
    Text(String),
    Data {
        subscription: u32,
        log_time: u64,
        payload: Arc<[u8]>,
    },
    /// The server's clock, ns.
    Time(u64),
    Pong(Vec<u8>),
    Close,
}

/// A running server.
pub(super) struct FoxgloveServer {
    shared: Arc<Shared>,
    port: u16,
    accepting: Option<JoinHandle<()>>,
}

/// The server's clock, to publish on (see [`Clock::set`]).
#[derive(Clone)]
pub(super) struct Clock {
    shared: Arc<Shared>,
}

/// A channel to publish on (its id is its place in the list the server started with).
#[derive(Clone)]
pub(super) struct Channel {
    id: u32,
    shared: Arc<Shared>,
}

impl FoxgloveServer {
    /// Binds `host:port` (port 0: a free one) and serves `channels`, ids from 1 in order.
    pub(super) fn start(
        host: &str,
        port: u16,
        name: &str,
        channels: &[ChannelSpec],
    ) -> io::Result<(Self, Vec<Channel>)> {
        let listener = TcpListener::bind((host, port))?;
        let port = listener.local_addr()?.port();
        listener.set_nonblocking(true)?;
        let advertised: Vec<serde_json::Value> = channels
            .iter()
            .zip(1u32..)
            .map(|(c, id)| {
                serde_json::json!({
                    "id": id,
                    "topic": c.topic,
                    "encoding": c.message_encoding,
                    "schemaName": c.schema_name,
                    // A binary schema (a protobuf FileDescriptorSet) travels as base64.
                    "schema": base64(&c.schema),
                    "schemaEncoding": c.schema_encoding,
                })
            })
            .collect();
        let greeting = [
            serde_json::json!({"op": "serverInfo", "name": name, "capabilities": ["time"]})
                .to_string(),
            serde_json::json!({"op": "advertise", "channels": advertised}).to_string(),
        ];
        let shared = Arc::new(Shared {
            stopping: AtomicBool::new(false),
            greeting,
            channel_count: channels.len() as u32,
            clients: Mutex::new(Vec::new()),
        });
        let accepting = {
            let shared = Arc::clone(&shared);
            std::thread::Builder::new()
                .name("millsim-live-accept".into())
                .spawn(move || accept_loop(&listener, &shared))?
        };
        let handles = (1..=shared.channel_count)
            .map(|id| Channel {
                id,
                shared: Arc::clone(&shared),
            })
            .collect();
        Ok((
            Self {
                shared,
                port,
                accepting: Some(accepting),
            },
            handles,
        ))
    }

    pub(super) fn port(&self) -> u16 {
        self.port
    }

    pub(super) fn clock(&self) -> Clock {
        Clock {
            shared: Arc::clone(&self.shared),
        }
    }
}

impl Drop for FoxgloveServer {
    /// Stops accepting, closes every connection (a close frame, then a short wait for the
    /// client's answer) and waits for every thread.
    fn drop(&mut self) {
        self.shared.stopping.store(true, Ordering::SeqCst);
        if let Some(accepting) = self.accepting.take() {
            let _ = accepting.join();
        }
        let clients = std::mem::take(&mut *lock(&self.shared.clients));
        for client in &clients {
            // The writer sends the close frame; a full queue gets the socket shut instead.
            if client.outbox.try_send(Outgoing::Close).is_err() {
                let _ = client.stream.shutdown(Shutdown::Both);
            }
        }
        let deadline = Instant::now() + CLIENT_TIMEOUT;
        let all_finished = || {
            clients
                .iter()
                .all(|client| lock(&client.threads).iter().all(JoinHandle::is_finished))
        };
        while !all_finished() && Instant::now() < deadline {
            std::thread::sleep(Duration::from_millis(10));
        }
        for client in clients {
            // Ends a read or write still blocked (a client that did not answer in time).
            let _ = client.stream.shutdown(Shutdown::Both);
            let threads = std::mem::take(&mut *lock(&client.threads));
            for thread in threads {
                let _ = thread.join();
            }
        }
    }
}

impl Channel {
    /// Sends `payload` with `log_time` (ns) to every client subscribed to this channel.
    pub(super) fn log(&self, payload: &[u8], log_time: u64) {
        let clients = lock(&self.shared.clients);
        let mut shared_payload: Option<Arc<[u8]>> = None;
        for client in clients.iter() {
            let Some(&subscription) = lock(&client.subscriptions).get(&self.id) else {
                continue;
            };
            let payload = shared_payload
                .get_or_insert_with(|| Arc::from(payload))
                .clone();
            let message = Outgoing::Data {
                subscription,
                log_time,
                payload,
            };
            // A full queue drops this message for this client; a closed one is a client
            // that left (its reader removes it). Neither is an error of the run.
            let _ = client.outbox.try_send(message);
        }
    }
}

impl Clock {
    /// Sends the server's time, `time` ns, to every client greeted: a Foxglove viewer
    /// stamps the messages that follow with it. A time before the previous one is a seek
    /// back (a new run of `compare`): the viewer drops what it holds.
    pub(super) fn set(&self, time: u64) {
        for client in lock(&self.shared.clients).iter() {
            if client.greeted.load(Ordering::SeqCst) {
                // Dropped on a full queue, as a message is (see `Channel::log`).
                let _ = client.outbox.try_send(Outgoing::Time(time));
            }
        }
    }
}

/// A poisoned lock (a panicked connection thread) still holds consistent data here: the
/// maps and lists are changed by single calls.
fn lock<T>(mutex: &Mutex<T>) -> std::sync::MutexGuard<'_, T> {
    mutex
        .lock()
        .unwrap_or_else(|poisoned| poisoned.into_inner())
}

fn accept_loop(listener: &TcpListener, shared: &Arc<Shared>) {
    while !shared.stopping.load(Ordering::SeqCst) {
        match listener.accept() {
            Ok((stream, _)) => {
                if let Err(error) = connect(stream, shared) {
                    eprintln!("live view: a connection failed: {error}");
                }
            }
            Err(error) if error.kind() == io::ErrorKind::WouldBlock => {
                std::thread::sleep(ACCEPT_POLL)
            }
            Err(error) if error.kind() == io::ErrorKind::Interrupted => {}
            Err(error) => {
                eprintln!("live view: cannot accept connections: {error}");
                return;
            }
        }
    }
}

/// Starts a connection's reader (which does the handshake) and writer.
fn connect(stream: TcpStream, shared: &Arc<Shared>) -> io::Result<()> {
    stream.set_nonblocking(false)?;
    stream.set_nodelay(true)?;
    let (outbox, queue) = sync_channel(CLIENT_QUEUE);
    let client = Arc::new(Client {
        greeted: AtomicBool::new(false),
        subscriptions: Mutex::new(HashMap::new()),
        outbox,
        stream: stream.try_clone()?,
        threads: Mutex::new(Vec::new()),
    });
    let reader = {
        let client = Arc::clone(&client);
        let shared = Arc::clone(shared);
        let writer_stream = stream.try_clone()?;
        std::thread::Builder::new()
            .name("millsim-live-client".into())
            .spawn(move || serve_client(stream, writer_stream, queue, &client, &shared))?
    };
    lock(&client.threads).push(reader);
    lock(&shared.clients).push(client);
    Ok(())
}

/// A connection's reader: the handshake, the greeting, then the client's requests until it
/// closes or the server stops.
fn serve_client(
    mut stream: TcpStream,
    writer_stream: TcpStream,
    queue: Receiver<Outgoing>,
    client: &Arc<Client>,
    shared: &Arc<Shared>,
) {
    let _ = stream.set_read_timeout(Some(CLIENT_TIMEOUT));
    if accept_handshake(&mut stream, &SUBPROTOCOLS).is_err() {
        let _ = stream.shutdown(Shutdown::Both);
        return forget(client, shared);
    }
    let _ = stream.set_read_timeout(None);
    if shared.stopping.load(Ordering::SeqCst) {
        let _ = stream.shutdown(Shutdown::Both);
        return;
    }
    for text in &shared.greeting {
        let _ = client.outbox.try_send(Outgoing::Text(text.clone()));
    }
    client.greeted.store(true, Ordering::SeqCst);
    let writer = std::thread::Builder::new()
        .name("millsim-live-send".into())
        .spawn(move || write_loop(writer_stream, &queue));
    match writer {
        Ok(writer) => lock(&client.threads).push(writer),
        Err(_) => return forget(client, shared),
    }
    let mut reader = MessageReader::default();
    loop {
        match reader.next(&mut stream) {
            Ok(Incoming::Text(text)) => handle_request(&text, client, shared.channel_count),
            Ok(Incoming::Ping(payload)) => {
                let _ = client.outbox.try_send(Outgoing::Pong(payload));
            }
            Ok(Incoming::Binary(_)) | Ok(Incoming::Pong) => {}
            Ok(Incoming::Close) => {
                let _ = client.outbox.try_send(Outgoing::Close);
                break;
            }
            Err(_) => break,
        }
    }
    lock(&client.subscriptions).clear();
    if !shared.stopping.load(Ordering::SeqCst) {
        forget(client, shared);
    }
}

/// Drops a client that left from the server's list (its threads end on their own).
fn forget(client: &Arc<Client>, shared: &Shared) {
    lock(&shared.clients).retain(|other| !Arc::ptr_eq(other, client));
}

/// `subscribe` and `unsubscribe`; other requests (this server offers no publishing,
/// services or parameters) are ignored.
fn handle_request(text: &str, client: &Client, channel_count: u32) {
    let Ok(request) = serde_json::from_str::<serde_json::Value>(text) else {
        return;
    };
    let mut subscriptions = lock(&client.subscriptions);
    match request["op"].as_str() {
        Some("subscribe") => {
            for entry in request["subscriptions"].as_array().into_iter().flatten() {
                let (Some(id), Some(channel)) = (entry["id"].as_u64(), entry["channelId"].as_u64())
                else {
                    continue;
                };
                if (1..=u64::from(channel_count)).contains(&channel) && id <= u64::from(u32::MAX) {
                    subscriptions.insert(channel as u32, id as u32);
                }
            }
        }
        Some("unsubscribe") => {
            let ids: Vec<u64> = request["subscriptionIds"]
                .as_array()
                .into_iter()
                .flatten()
                .filter_map(serde_json::Value::as_u64)
                .collect();
            subscriptions.retain(|_, subscription| !ids.contains(&u64::from(*subscription)));
        }
        _ => {}
    }
}

/// A connection's writer: the queued frames, in order, until a close frame or an error.
fn write_loop(mut stream: TcpStream, queue: &Receiver<Outgoing>) {
    let mut frame = Vec::new();
    while let Ok(outgoing) = queue.recv() {
        let written = match outgoing {
            Outgoing::Text(text) => write_frame(&mut stream, opcode::TEXT, text.as_bytes()),
            Outgoing::Data {
                subscription,
                log_time,
                payload,
            } => {
                frame.clear();
                frame.push(1); // MessageData
                frame.extend_from_slice(&subscription.to_le_bytes());
                frame.extend_from_slice(&log_time.to_le_bytes());
                frame.extend_from_slice(&payload);
                write_frame(&mut stream, opcode::BINARY, &frame)
            }
            Outgoing::Time(time) => {
                frame.clear();
                frame.push(2); // Time
                frame.extend_from_slice(&time.to_le_bytes());
                write_frame(&mut stream, opcode::BINARY, &frame)
            }
            Outgoing::Pong(payload) => write_frame(&mut stream, opcode::PONG, &payload),
            Outgoing::Close => {
                // 1001: going away (the run ended).
                let _ = write_frame(&mut stream, opcode::CLOSE, &1001u16.to_be_bytes());
                let _ = stream.shutdown(Shutdown::Write);
                return;
            }
        };
        if written.is_err() {
            let _ = stream.shutdown(Shutdown::Both);
            return;
        }
    }
}

#[cfg(test)]
mod tests {
    use super::*;
    use std::io::{Read, Write};

    fn spec(topic: &str) -> ChannelSpec {
        ChannelSpec {
            topic: topic.into(),
            message_encoding: "protobuf".into(),
            schema_name: format!("test{topic}"),
            schema_encoding: "protobuf".into(),
            schema: vec![0, 1, 2, 250],
        }
    }

    /// A client past the handshake, asking for `protocol`.
    fn connect_client(port: u16, protocol: &str) -> (TcpStream, String) {
        let mut stream = TcpStream::connect(("127.0.0.1", port)).unwrap();
        stream
            .set_read_timeout(Some(Duration::from_secs(10)))
            .unwrap();
        write!(
            stream,
            "GET / HTTP/1.1\r\nHost: x\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
             Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\
             Sec-WebSocket-Protocol: {protocol}\r\n\r\n"
        )
        .unwrap();
        let mut head = Vec::new();
        let mut byte = [0u8; 1];
        while !head.ends_with(b"\r\n\r\n") {
            stream.read_exact(&mut byte).unwrap();
            head.push(byte[0]);
        }
        (stream, String::from_utf8(head).unwrap())
    }

    fn text(reader: &mut MessageReader, stream: &mut TcpStream) -> serde_json::Value {
        match reader.next(stream).unwrap() {
            Incoming::Text(text) => serde_json::from_str(&text).unwrap(),
            other => panic!("expected text, got {other:?}"),
        }
    }

    /// (subscription, log time, payload) of the next MessageData.
    fn data(reader: &mut MessageReader, stream: &mut TcpStream) -> (u32, u64, Vec<u8>) {
        match reader.next(stream).unwrap() {
            Incoming::Binary(frame) => {
                assert_eq!(frame[0], 1, "MessageData");
                let subscription = u32::from_le_bytes(frame[1..5].try_into().unwrap());
                let log_time = u64::from_le_bytes(frame[5..13].try_into().unwrap());
                (subscription, log_time, frame[13..].to_vec())
            }
            other => panic!("expected binary, got {other:?}"),
        }
    }

    #[test]
    fn a_client_is_sent_what_it_subscribed_to_and_stopping_closes_it() {
        let (server, channels) =
            FoxgloveServer::start("127.0.0.1", 0, "test", &[spec("/a"), spec("/b")]).unwrap();
        let port = server.port();
        let (mut stream, head) = connect_client(port, "foxglove.websocket.v1");
        assert!(head.starts_with("HTTP/1.1 101 "), "{head}");
        assert!(head.contains("Sec-WebSocket-Protocol: foxglove.websocket.v1\r\n"));
        let mut reader = MessageReader::default();
        let info = text(&mut reader, &mut stream);
        assert_eq!(info["op"], "serverInfo");
        assert_eq!(info["name"], "test");
        assert_eq!(info["capabilities"], serde_json::json!(["time"]));
        let advertise = text(&mut reader, &mut stream);
        assert_eq!(advertise["op"], "advertise");
        let advertised = advertise["channels"].as_array().unwrap();
        assert_eq!(advertised.len(), 2);
        assert_eq!(advertised[1]["id"], 2);
        assert_eq!(advertised[1]["topic"], "/b");
        assert_eq!(advertised[1]["schemaName"], "test/b");
        assert_eq!(advertised[1]["schema"], "AAEC+g==");

        // Subscribe to /b; until the server has read it, /b's messages go nowhere.
        let subscribe = r#"{"op":"subscribe","subscriptions":[{"id":7,"channelId":2}]}"#;
        write_frame(&mut stream, opcode::TEXT, subscribe.as_bytes()).unwrap();
        let deadline = Instant::now() + Duration::from_secs(10);
        while lock(&server.shared.clients)
            .iter()
            .all(|c| lock(&c.subscriptions).is_empty())
        {
            assert!(Instant::now() < deadline, "the subscription was not read");
            std::thread::sleep(Duration::from_millis(5));
        }
        channels[0].log(b"not subscribed", 1);
        server.clock().set(40);
        channels[1].log(b"hello", 42);
        // The clock first (opcode 2, ns little-endian), then the message it stamps.
        let mut time = vec![2u8];
        time.extend_from_slice(&40u64.to_le_bytes());
        assert_eq!(reader.next(&mut stream).unwrap(), Incoming::Binary(time));
        assert_eq!(data(&mut reader, &mut stream), (7, 42, b"hello".to_vec()));

        // A ping is answered.
        write_frame(&mut stream, opcode::PING, b"p").unwrap();
        assert_eq!(reader.next(&mut stream).unwrap(), Incoming::Pong);

        // The client does not answer the close frame: stopping still ends, after the wait.
        let started = Instant::now();
        drop(server);
        assert!(started.elapsed() < CLIENT_TIMEOUT + Duration::from_secs(5));
        assert_eq!(reader.next(&mut stream).unwrap(), Incoming::Close);
        assert!(
            TcpStream::connect(("127.0.0.1", port)).is_err(),
            "port closed"
        );
        // Publishing after the stop reaches no one and does not fail.
        channels[1].log(b"late", 43);
    }

    #[test]
    fn a_client_offering_another_subprotocol_is_refused() {
        let (server, _channels) = FoxgloveServer::start("127.0.0.1", 0, "test", &[]).unwrap();
        let (_stream, head) = connect_client(server.port(), "something.else");
        assert!(head.starts_with("HTTP/1.1 400 "), "{head}");
    }

    #[test]
    fn a_port_in_use_is_the_bind_error() {
        let busy = TcpListener::bind(("127.0.0.1", 0)).unwrap();
        let port = busy.local_addr().unwrap().port();
        let error = FoxgloveServer::start("127.0.0.1", port, "test", &[])
            .err()
            .unwrap();
        assert_eq!(error.kind(), io::ErrorKind::AddrInUse);
    }
}
