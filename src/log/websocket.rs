//! The WebSocket transport of the live view (RFC 6455) over a blocking `TcpStream`: the
//! opening handshake with a subprotocol, and frames (server frames unmasked, client frames
//! masked, fragmented messages joined). No extensions (no compression) are negotiated.
//!
//! Written here rather than taken from a crate: the one the live view used came with an
//! async runtime, about 90 s of compile units in every clean build, for a server that sends
//! a few hundred messages a second to a viewer or two.

use std::io::{self, Read, Write};

/// What the handshake's accept key is derived with (RFC 6455 section 1.3).
const ACCEPT_GUID: &str = "258EAFA5-E914-47DA-95CA-C5AB0DC85B11";
/// The longest opening request read, bytes: a browser's is under 2 KiB.
const MAX_REQUEST_BYTES: usize = 16 * 1024;
/// The longest message accepted from a client, bytes: clients send small JSON requests.
const MAX_MESSAGE_BYTES: u64 = 1 << 20;

/// Frame opcodes (RFC 6455 section 5.2).
pub(super) mod opcode {
    pub const CONTINUATION: u8 = 0x0;
    pub const TEXT: u8 = 0x1;
    pub const BINARY: u8 = 0x2;
    pub const CLOSE: u8 = 0x8;
    pub const PING: u8 = 0x9;
    pub const PONG: u8 = 0xA;
}

/// A message from a client.
#[derive(Debug, PartialEq, Eq)]
pub(super) enum Incoming {
    Text(String),
    Binary(Vec<u8>),
    Ping(Vec<u8>),
    Pong,
    Close,
}

/// Reads the opening request and answers it: `101 Switching Protocols` with the first of
/// `subprotocols` the client offers, or `400 Bad Request` (and an error) when the request
/// is no WebSocket upgrade or offers none of them.
pub(super) fn accept_handshake<S: Read + Write>(
    stream: &mut S,
    subprotocols: &[&'static str],
) -> io::Result<&'static str> {
    let request = read_request(stream)?;
    let answer = answer_request(&request, subprotocols);
    let (response, chosen) = match answer {
        Ok((key, protocol)) => (
            format!(
                "HTTP/1.1 101 Switching Protocols\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
                 Sec-WebSocket-Accept: {}\r\nSec-WebSocket-Protocol: {protocol}\r\n\r\n",
                accept_key(&key)
            ),
            Ok(protocol),
        ),
        Err(why) => (
            format!(
                "HTTP/1.1 400 Bad Request\r\nContent-Type: text/plain\r\nContent-Length: {}\r\n\
                 Connection: close\r\n\r\n{why}",
                why.len()
            ),
            Err(io::Error::new(io::ErrorKind::InvalidData, why)),
        ),
    };
    stream.write_all(response.as_bytes())?;
    stream.flush()?;
    chosen
}

/// The request's head, up to the blank line.
fn read_request(stream: &mut impl Read) -> io::Result<String> {
    let mut head = Vec::with_capacity(1024);
    let mut byte = [0u8; 1];
    // Byte by byte: what follows the head belongs to the frames, and is not to be consumed.
    while !head.ends_with(b"\r\n\r\n") {
        if head.len() >= MAX_REQUEST_BYTES {
            return Err(io::Error::new(
                io::ErrorKind::InvalidData,
                "the opening request is longer than 16 KiB",
            ));
        }
        if stream.read(&mut byte)? == 0 {
            return Err(io::ErrorKind::UnexpectedEof.into());
        }
        head.push(byte[0]);
    }
    String::from_utf8(head)
        .map_err(|_| io::Error::new(io::ErrorKind::InvalidData, "the request is not UTF-8"))
}

/// The client's key and the subprotocol chosen, or why the request is refused.
fn answer_request(
    request: &str,
    subprotocols: &[&'static str],
) -> Result<(String, &'static str), String> {
    let mut lines = request.split("\r\n");
    let request_line = lines.next().unwrap_or_default();
    if !request_line.starts_with("GET ") {
        return Err(format!("expected a GET request, got '{request_line}'"));
    }
    let mut key = None;
    let mut upgrade = false;
    let mut offered = Vec::new();
    for line in lines {
        let Some((name, value)) = line.split_once(':') else {
            continue;
        };
        let value = value.trim();
        match name.trim().to_ascii_lowercase().as_str() {
            "upgrade" => upgrade = value.eq_ignore_ascii_case("websocket"),
            "sec-websocket-key" => key = Some(value.to_string()),
            "sec-websocket-protocol" => offered.extend(value.split(',').map(|p| p.trim())),
            _ => {}
        }
    }
    if !upgrade {
        return Err("not a WebSocket upgrade (no 'Upgrade: websocket')".to_string());
    }
    let key = key.ok_or_else(|| "no Sec-WebSocket-Key".to_string())?;
    let chosen = offered
        .iter()
        .find_map(|p| subprotocols.iter().find(|ours| *ours == p))
        .ok_or_else(|| {
            format!(
                "missing expected sec-websocket-protocol header: offer one of {}",
                subprotocols.join(", ")
            )
        })?;
    Ok((key, chosen))
}

/// `Sec-WebSocket-Accept` for a client's `Sec-WebSocket-Key`: base64 of the SHA-1 of the
/// key and the protocol's GUID.
pub(super) fn accept_key(key: &str) -> String {
    base64(&sha1(format!("{key}{ACCEPT_GUID}").as_bytes()))
}

/// Writes one unfragmented, unmasked frame (what a server sends).
pub(super) fn write_frame(stream: &mut impl Write, opcode: u8, payload: &[u8]) -> io::Result<()> {
    let mut header = [0u8; 10];
    header[0] = 0x80 | opcode; // FIN
    let length = payload.len();
    let header_len = if length < 126 {
        header[1] = length as u8;
        2
    } else if length <= usize::from(u16::MAX) {
        header[1] = 126;
        header[2..4].copy_from_slice(&(length as u16).to_be_bytes());
        4
    } else {
        header[1] = 127;
        header[2..10].copy_from_slice(&(length as u64).to_be_bytes());
        10
    };
    stream.write_all(&header[..header_len])?;
    stream.write_all(payload)?;
    stream.flush()
}

/// Reads a client's messages, joining continuation frames and unmasking. Control frames
/// (ping, pong, close) may come between the fragments of a message: they are returned as
/// they come, and the message's fragments read so far are kept for the next call.
#[derive(Default)]
pub(super) struct MessageReader {
    partial: Vec<u8>,
    partial_opcode: Option<u8>,
}

impl MessageReader {
    pub(super) fn next(&mut self, stream: &mut impl Read) -> io::Result<Incoming> {
        loop {
            let mut head = [0u8; 2];
            stream.read_exact(&mut head)?;
            let fin = head[0] & 0x80 != 0;
            let opcode = head[0] & 0x0F;
            let masked = head[1] & 0x80 != 0;
            let length = match head[1] & 0x7F {
                126 => {
                    let mut bytes = [0u8; 2];
                    stream.read_exact(&mut bytes)?;
                    u64::from(u16::from_be_bytes(bytes))
                }
                127 => {
                    let mut bytes = [0u8; 8];
                    stream.read_exact(&mut bytes)?;
                    u64::from_be_bytes(bytes)
                }
                short => u64::from(short),
            };
            if length + self.partial.len() as u64 > MAX_MESSAGE_BYTES {
                return Err(io::Error::new(
                    io::ErrorKind::InvalidData,
                    format!("a client message of over {MAX_MESSAGE_BYTES} bytes"),
                ));
            }
            let mut mask = [0u8; 4];
            if masked {
                stream.read_exact(&mut mask)?;
            }
            let mut payload = vec![0u8; length as usize];
            stream.read_exact(&mut payload)?;
            if masked {
                for (i, byte) in payload.iter_mut().enumerate() {
                    *byte ^= mask[i % 4];
                }
            }
            match opcode {
                opcode::CLOSE => return Ok(Incoming::Close),
                opcode::PING => return Ok(Incoming::Ping(payload)),
                opcode::PONG => return Ok(Incoming::Pong),
                opcode::TEXT | opcode::BINARY if self.partial_opcode.is_none() => {
                    self.partial_opcode = Some(opcode)
                }
                opcode::CONTINUATION if self.partial_opcode.is_some() => {}
                other => {
                    return Err(io::Error::new(
                        io::ErrorKind::InvalidData,
                        format!("unexpected WebSocket opcode {other:#x}"),
                    ))
                }
            }
            self.partial.extend_from_slice(&payload);
            if fin {
                let message = std::mem::take(&mut self.partial);
                return match self.partial_opcode.take() {
                    Some(opcode::TEXT) => String::from_utf8(message)
                        .map(Incoming::Text)
                        .map_err(|_| io::Error::new(io::ErrorKind::InvalidData, "text not UTF-8")),
                    _ => Ok(Incoming::Binary(message)),
                };
            }
        }
    }
}

/// SHA-1 (FIPS 180-4), for the handshake's accept key only.
fn sha1(data: &[u8]) -> [u8; 20] {
    let mut h: [u32; 5] = [
        0x6745_2301,
        0xEFCD_AB89,
        0x98BA_DCFE,
        0x1032_5476,
        0xC3D2_E1F0,
    ];
    let mut padded = data.to_vec();
    padded.push(0x80);
    while padded.len() % 64 != 56 {
        padded.push(0);
    }
    padded.extend_from_slice(&((data.len() as u64) * 8).to_be_bytes());
    for block in padded.chunks_exact(64) {
        let mut w = [0u32; 80];
        for (i, word) in block.chunks_exact(4).enumerate() {
            w[i] = u32::from_be_bytes([word[0], word[1], word[2], word[3]]);
        }
        for i in 16..80 {
            w[i] = (w[i - 3] ^ w[i - 8] ^ w[i - 14] ^ w[i - 16]).rotate_left(1);
        }
        let [mut a, mut b, mut c, mut d, mut e] = h;
        for (i, word) in w.iter().enumerate() {
            let (f, k) = match i {
                0..=19 => ((b & c) | (!b & d), 0x5A82_7999),
                20..=39 => (b ^ c ^ d, 0x6ED9_EBA1),
                40..=59 => ((b & c) | (b & d) | (c & d), 0x8F1B_BCDC),
                _ => (b ^ c ^ d, 0xCA62_C1D6),
            };
            let next = a
                .rotate_left(5)
                .wrapping_add(f)
                .wrapping_add(e)
                .wrapping_add(k)
                .wrapping_add(*word);
            e = d;
            d = c;
            c = b.rotate_left(30);
            b = a;
            a = next;
        }
        for (state, value) in h.iter_mut().zip([a, b, c, d, e]) {
            *state = state.wrapping_add(value);
        }
    }
    let mut digest = [0u8; 20];
    for (bytes, word) in digest.chunks_exact_mut(4).zip(h) {
        bytes.copy_from_slice(&word.to_be_bytes());
    }
    digest
}

/// Base64 with padding (RFC 4648 section 4): the accept key, and the schemas the live view
/// advertises in JSON.
pub(super) fn base64(data: &[u8]) -> String {
    const ALPHABET: &[u8; 64] = b"ABCDEFGHIJKLMNOPQRSTUVWXYZabcdefghijklmnopqrstuvwxyz0123456789+/";
    let mut text = String::with_capacity(data.len().div_ceil(3) * 4);
    for group in data.chunks(3) {
        let bits = (u32::from(group[0]) << 16)
            | (u32::from(*group.get(1).unwrap_or(&0)) << 8)
            | u32::from(*group.get(2).unwrap_or(&0));
        for (i, shift) in [18, 12, 6, 0].into_iter().enumerate() {
            if i <= group.len() {
                text.push(ALPHABET[((bits >> shift) & 0x3F) as usize] as char);
            } else {
                text.push('=');
            }
        }
    }
    text
}

#[cfg(test)]
mod tests {
    use super::*;

    fn hex(bytes: &[u8]) -> String {
        bytes.iter().map(|b| format!("{b:02x}")).collect()
    }

    #[test]
    fn sha1_gives_the_published_digests() {
        // FIPS 180 examples, and the empty message.
        assert_eq!(
            hex(&sha1(b"abc")),
            "a9993e364706816aba3e25717850c26c9cd0d89d"
        );
        assert_eq!(
            hex(&sha1(
                b"abcdbcdecdefdefgefghfghighijhijkijkljklmklmnlmnomnopnopq"
            )),
            "84983e441c3bd26ebaae4aa1f95129e5e54670f1"
        );
        assert_eq!(hex(&sha1(b"")), "da39a3ee5e6b4b0d3255bfef95601890afd80709");
        let million_a = vec![b'a'; 1_000_000];
        assert_eq!(
            hex(&sha1(&million_a)),
            "34aa973cd4c4daa4f61eeb2bdbad27316534016f"
        );
    }

    #[test]
    fn base64_gives_the_rfc_vectors() {
        // RFC 4648 section 10.
        for (plain, coded) in [
            ("", ""),
            ("f", "Zg=="),
            ("fo", "Zm8="),
            ("foo", "Zm9v"),
            ("foob", "Zm9vYg=="),
            ("fooba", "Zm9vYmE="),
            ("foobar", "Zm9vYmFy"),
        ] {
            assert_eq!(base64(plain.as_bytes()), coded, "{plain}");
        }
    }

    #[test]
    fn the_accept_key_is_the_rfcs_example() {
        // RFC 6455 section 1.3.
        assert_eq!(
            accept_key("dGhlIHNhbXBsZSBub25jZQ=="),
            "s3pPLMBiTxaQ9kYGzzhZRbK+xOo="
        );
    }

    /// A stream reading `input` and collecting what is written.
    struct Pipe {
        input: io::Cursor<Vec<u8>>,
        output: Vec<u8>,
    }

    impl Read for Pipe {
        fn read(&mut self, buf: &mut [u8]) -> io::Result<usize> {
            self.input.read(buf)
        }
    }

    impl Write for Pipe {
        fn write(&mut self, buf: &[u8]) -> io::Result<usize> {
            self.output.write(buf)
        }
        fn flush(&mut self) -> io::Result<()> {
            Ok(())
        }
    }

    fn pipe(input: &[u8]) -> Pipe {
        Pipe {
            input: io::Cursor::new(input.to_vec()),
            output: Vec::new(),
        }
    }

    const REQUEST: &str = "GET / HTTP/1.1\r\nHost: 127.0.0.1:8765\r\nUpgrade: websocket\r\n\
        Connection: Upgrade\r\nSec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\n\
        Sec-WebSocket-Version: 13\r\nSec-WebSocket-Protocol: other, foxglove.sdk.v1\r\n\r\n";

    #[test]
    fn the_handshake_answers_with_the_key_and_the_offered_subprotocol() {
        let mut stream = pipe(format!("{REQUEST}\u{81}\u{0}").as_bytes());
        let chosen = accept_handshake(&mut stream, &["foxglove.sdk.v1"]).unwrap();
        assert_eq!(chosen, "foxglove.sdk.v1");
        let response = String::from_utf8(stream.output).unwrap();
        assert!(response.starts_with("HTTP/1.1 101 Switching Protocols\r\n"));
        assert!(response.contains("Sec-WebSocket-Accept: s3pPLMBiTxaQ9kYGzzhZRbK+xOo=\r\n"));
        assert!(response.contains("Sec-WebSocket-Protocol: foxglove.sdk.v1\r\n"));
        // The bytes after the head are left for the frames.
        assert_eq!(stream.input.position() as usize, REQUEST.len());
    }

    #[test]
    fn a_request_without_our_subprotocol_or_upgrade_is_a_400() {
        let other = REQUEST.replace(", foxglove.sdk.v1", "");
        let mut stream = pipe(other.as_bytes());
        let error = accept_handshake(&mut stream, &["foxglove.sdk.v1"]).unwrap_err();
        assert!(error.to_string().contains("foxglove.sdk.v1"), "{error}");
        assert!(String::from_utf8(stream.output)
            .unwrap()
            .starts_with("HTTP/1.1 400 Bad Request\r\n"));
        let plain = REQUEST.replace("Upgrade: websocket\r\n", "");
        let error = accept_handshake(&mut pipe(plain.as_bytes()), &["foxglove.sdk.v1"]);
        assert!(error.unwrap_err().to_string().contains("Upgrade"));
    }

    /// A client frame: masked, as RFC 6455 requires of clients.
    fn client_frame(fin: bool, opcode: u8, payload: &[u8]) -> Vec<u8> {
        let mask = [0x37, 0xfa, 0x21, 0x3d];
        let mut frame = vec![(u8::from(fin) << 7) | opcode];
        if payload.len() < 126 {
            frame.push(0x80 | payload.len() as u8);
        } else {
            frame.push(0x80 | 126);
            frame.extend_from_slice(&(payload.len() as u16).to_be_bytes());
        }
        frame.extend_from_slice(&mask);
        frame.extend(payload.iter().enumerate().map(|(i, b)| b ^ mask[i % 4]));
        frame
    }

    #[test]
    fn client_frames_are_unmasked_and_fragments_joined() {
        // RFC 6455 section 5.7: a masked "Hello".
        let hello = [
            0x81, 0x85, 0x37, 0xfa, 0x21, 0x3d, 0x7f, 0x9f, 0x4d, 0x51, 0x58,
        ];
        assert_eq!(
            MessageReader::default().next(&mut pipe(&hello)).unwrap(),
            Incoming::Text("Hello".into())
        );
        let mut fragments = client_frame(false, opcode::TEXT, b"{\"op\":");
        fragments.extend(client_frame(true, opcode::PING, b"p"));
        fragments.extend(client_frame(true, opcode::CONTINUATION, b"\"subscribe\"}"));
        let long = vec![b'x'; 300];
        fragments.extend(client_frame(true, opcode::BINARY, &long));
        fragments.extend(client_frame(true, opcode::CLOSE, &[0x03, 0xe8]));
        let mut stream = pipe(&fragments);
        let mut reader = MessageReader::default();
        // A ping between fragments comes first; the message comes whole after it.
        assert_eq!(
            reader.next(&mut stream).unwrap(),
            Incoming::Ping(b"p".to_vec())
        );
        assert_eq!(
            reader.next(&mut stream).unwrap(),
            Incoming::Text("{\"op\":\"subscribe\"}".into())
        );
        assert_eq!(reader.next(&mut stream).unwrap(), Incoming::Binary(long));
        assert_eq!(reader.next(&mut stream).unwrap(), Incoming::Close);
        assert!(reader.next(&mut stream).is_err(), "end of stream");
        let stray = client_frame(true, opcode::CONTINUATION, b"x");
        assert!(MessageReader::default().next(&mut pipe(&stray)).is_err());
    }

    #[test]
    fn server_frames_take_the_three_length_forms() {
        for (length, header) in [
            (5usize, vec![0x82, 5]),
            (300, vec![0x82, 126, 0x01, 0x2c]),
            (70_000, vec![0x82, 127, 0, 0, 0, 0, 0, 0x01, 0x11, 0x70]),
        ] {
            let payload = vec![7u8; length];
            let mut out = Vec::new();
            write_frame(&mut out, opcode::BINARY, &payload).unwrap();
            assert_eq!(out[..header.len()], header[..], "{length}");
            assert_eq!(out.len(), header.len() + length);
        }
    }
}
