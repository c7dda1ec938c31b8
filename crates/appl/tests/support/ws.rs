//! A minimal blocking WebSocket client (RFC 6455: the handshake, masked client frames,
//! unfragmented or fragmented server frames) over `std::net::TcpStream`, so the tests that
//! drive the real `appl teach` binary need no async runtime. It also writes broken frames on
//! purpose (a connection dropped mid-frame).

use std::io::{self, Read, Write};
use std::net::TcpStream;
use std::time::Duration;

pub const TEXT: u8 = 0x1;
pub const BINARY: u8 = 0x2;
pub const CLOSE: u8 = 0x8;
const PING: u8 = 0x9;
const PONG: u8 = 0xA;

/// A client frame: FIN, `opcode`, masked `payload`.
pub fn frame(opcode: u8, payload: &[u8]) -> Vec<u8> {
    let mut f = vec![0x80 | opcode];
    let n = payload.len();
    if n < 126 {
        f.push(0x80 | n as u8);
    } else if n <= u16::MAX as usize {
        f.push(0x80 | 126);
        f.extend_from_slice(&(n as u16).to_be_bytes());
    } else {
        f.push(0x80 | 127);
        f.extend_from_slice(&(n as u64).to_be_bytes());
    }
    let mask = [0x37, 0xfa, 0x21, 0x3d];
    f.extend_from_slice(&mask);
    f.extend(payload.iter().enumerate().map(|(i, b)| b ^ mask[i % 4]));
    f
}

/// The upgrade request for `/ws` on `addr`.
pub fn handshake_request(addr: &str) -> String {
    format!(
        "GET /ws HTTP/1.1\r\nHost: {addr}\r\nUpgrade: websocket\r\nConnection: Upgrade\r\n\
         Sec-WebSocket-Key: dGhlIHNhbXBsZSBub25jZQ==\r\nSec-WebSocket-Version: 13\r\n\r\n"
    )
}

/// One connection (a tab).
pub struct Ws {
    pub stream: TcpStream,
    buf: Vec<u8>,
    partial: Option<(u8, Vec<u8>)>,
    /// Payload bytes received so far (every frame).
    pub bytes_in: u64,
}

impl Ws {
    pub fn connect(addr: &str) -> io::Result<Ws> {
        let mut stream = TcpStream::connect(addr)?;
        stream.set_nodelay(true)?;
        stream.write_all(handshake_request(addr).as_bytes())?;
        stream.set_read_timeout(Some(Duration::from_secs(10)))?;
        let mut buf = Vec::new();
        let mut chunk = [0u8; 4096];
        let end = loop {
            if let Some(i) = buf.windows(4).position(|w| w == b"\r\n\r\n") {
                break i + 4;
            }
            let n = stream.read(&mut chunk)?;
            if n == 0 {
                return Err(io::Error::new(io::ErrorKind::UnexpectedEof, "closed during the handshake"));
            }
            buf.extend_from_slice(&chunk[..n]);
        };
        let head = String::from_utf8_lossy(&buf[..end]).into_owned();
        if !head.starts_with("HTTP/1.1 101") {
            return Err(io::Error::other(format!("no upgrade: {head}")));
        }
        buf.drain(..end);
        Ok(Ws { stream, buf, partial: None, bytes_in: 0 })
    }

    /// A second handle on the same socket, for a writer thread.
    pub fn writer(&self) -> io::Result<TcpStream> {
        self.stream.try_clone()
    }

    pub fn send_text(&mut self, text: &str) -> io::Result<()> {
        self.stream.write_all(&frame(TEXT, text.as_bytes()))
    }

    /// The next whole message (opcode, payload), waiting at most `timeout`; `None` on timeout.
    /// Pings are answered; a close frame is returned as such.
    pub fn recv(&mut self, timeout: Duration) -> io::Result<Option<(u8, Vec<u8>)>> {
        let deadline = std::time::Instant::now() + timeout;
        let mut message = self.partial.take();
        loop {
            while let Some((fin, opcode, payload, used)) = parse(&self.buf) {
                self.buf.drain(..used);
                self.bytes_in += payload.len() as u64;
                match opcode {
                    PING => self.stream.write_all(&frame(PONG, &payload))?,
                    PONG => {}
                    0 => {
                        let m = message.as_mut().ok_or_else(|| io::Error::other("continuation without a start"))?;
                        m.1.extend_from_slice(&payload);
                        if fin {
                            return Ok(message.take());
                        }
                    }
                    op if fin => return Ok(Some((op, payload))),
                    op => message = Some((op, payload)),
                }
            }
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            if left.is_zero() {
                // A fragmented message cut by the timeout is kept for the next call.
                self.partial = message.take();
                return Ok(None);
            }
            self.stream.set_read_timeout(Some(left.max(Duration::from_millis(1))))?;
            let mut chunk = [0u8; 65536];
            match self.stream.read(&mut chunk) {
                Ok(0) => return Err(io::Error::new(io::ErrorKind::UnexpectedEof, "the server closed the socket")),
                Ok(n) => self.buf.extend_from_slice(&chunk[..n]),
                Err(e) if matches!(e.kind(), io::ErrorKind::WouldBlock | io::ErrorKind::TimedOut) => {}
                Err(e) => return Err(e),
            }
        }
    }

    /// The next text message as a string, or `None` on timeout.
    pub fn recv_text(&mut self, timeout: Duration) -> io::Result<Option<String>> {
        let deadline = std::time::Instant::now() + timeout;
        loop {
            let left = deadline.saturating_duration_since(std::time::Instant::now());
            match self.recv(left)? {
                Some((TEXT, p)) => return Ok(Some(String::from_utf8_lossy(&p).into_owned())),
                Some((CLOSE, _)) => return Err(io::Error::new(io::ErrorKind::ConnectionAborted, "closed")),
                Some(_) => continue,
                None => return Ok(None),
            }
        }
    }
}

/// One server frame at the start of `buf`: (fin, opcode, payload, bytes used), or `None` if
/// it is not all there yet.
fn parse(buf: &[u8]) -> Option<(bool, u8, Vec<u8>, usize)> {
    if buf.len() < 2 {
        return None;
    }
    let fin = buf[0] & 0x80 != 0;
    let opcode = buf[0] & 0x0f;
    let masked = buf[1] & 0x80 != 0;
    let (len, mut at) = match buf[1] & 0x7f {
        126 => (u16::from_be_bytes(buf.get(2..4)?.try_into().ok()?) as usize, 4),
        127 => (u64::from_be_bytes(buf.get(2..10)?.try_into().ok()?) as usize, 10),
        n => (n as usize, 2),
    };
    let mask = if masked {
        let m: [u8; 4] = buf.get(at..at + 4)?.try_into().ok()?;
        at += 4;
        Some(m)
    } else {
        None
    };
    let payload = buf.get(at..at + len)?;
    let payload = match mask {
        Some(m) => payload.iter().enumerate().map(|(i, b)| b ^ m[i % 4]).collect(),
        None => payload.to_vec(),
    };
    Some((fin, opcode, payload, at + len))
}
