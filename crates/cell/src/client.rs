//! A client of the cell's server, in either encoding (what `binpick robot-sim`, the demo and
//! the tests talk through).

use tokio::io::{AsyncReadExt, AsyncWriteExt};
use tokio::net::TcpStream;

use crate::protocol::{FrameReader, JsonRequest, JsonResponse, MessageType, Reply, Request, Status, RESPONSE_BIT};

/// Which encoding a client speaks.
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum Encoding {
    /// Fixed-size frames, as a robot controller.
    Frames,
    /// JSON lines, as a PC.
    Json,
}

/// What went wrong with a call.
#[derive(Debug, thiserror::Error)]
pub enum ClientError {
    /// The connection failed or closed.
    #[error("connection: {0}")]
    Io(#[from] std::io::Error),
    /// The cell answered with a status other than ok.
    #[error("the cell answered {status:?}{}", message.as_deref().map(|m| format!(": {m}")).unwrap_or_default())]
    Refused {
        /// The status.
        status: Status,
        /// Its message (JSON lines only).
        message: Option<String>,
    },
    /// The answer made no sense.
    #[error("protocol: {0}")]
    Protocol(String),
}

impl ClientError {
    /// The refusal's status, if the cell refused.
    pub fn status(&self) -> Option<Status> {
        match self {
            ClientError::Refused { status, .. } => Some(*status),
            _ => None,
        }
    }
}

/// A connection to the cell.
#[derive(Debug)]
pub struct Client {
    stream: TcpStream,
    encoding: Encoding,
    frames: FrameReader,
    lines: Vec<u8>,
    seq: i32,
}

impl Client {
    /// Connects.
    ///
    /// # Errors
    /// The socket's.
    pub async fn connect(addr: &str, encoding: Encoding) -> std::io::Result<Client> {
        let stream = TcpStream::connect(addr).await?;
        stream.set_nodelay(true)?;
        Ok(Client { stream, encoding, frames: FrameReader::new(), lines: Vec::new(), seq: 0 })
    }

    /// Sends a request and waits for its answer.
    ///
    /// # Errors
    /// [`ClientError::Refused`] with the cell's status; connection and protocol errors.
    pub async fn call(&mut self, request: Request) -> Result<Reply, ClientError> {
        self.seq = self.seq.wrapping_add(1);
        let seq = self.seq;
        match self.encoding {
            Encoding::Frames => {
                self.stream.write_all(&request.to_frame(seq).encode()).await?;
                let kind = request.kind();
                loop {
                    let f = self.read_frame().await?;
                    if f.seq != seq || f.kind & RESPONSE_BIT == 0 {
                        continue;
                    }
                    if MessageType::from_word(f.kind) != Some(kind) && f.kind & !RESPONSE_BIT != 0 {
                        return Err(ClientError::Protocol(format!("answer of type {} to a {kind:?}", f.kind)));
                    }
                    return match Status::from_word(f.status) {
                        Some(Status::Ok) => Ok(Reply::from_frame(kind, &f)),
                        Some(status) => Err(ClientError::Refused { status, message: None }),
                        None => Err(ClientError::Protocol(format!("unknown status {}", f.status))),
                    };
                }
            }
            Encoding::Json => {
                let mut line = serde_json::to_string(&JsonRequest { id: seq as i64, request })
                    .map_err(|e| ClientError::Protocol(e.to_string()))?;
                line.push('\n');
                self.stream.write_all(line.as_bytes()).await?;
                loop {
                    let text = self.read_line().await?;
                    let r: JsonResponse =
                        serde_json::from_str(&text).map_err(|e| ClientError::Protocol(format!("{e}: {text}")))?;
                    if r.id != seq as i64 {
                        continue;
                    }
                    return match (r.status, r.reply) {
                        (Status::Ok, Some(reply)) => Ok(reply),
                        (Status::Ok, None) => Err(ClientError::Protocol(format!("ok without a reply: {text}"))),
                        (status, _) => Err(ClientError::Refused { status, message: r.error }),
                    };
                }
            }
        }
    }

    /// Sends raw bytes (for tests of what the server does with garbage).
    ///
    /// # Errors
    /// The socket's.
    pub async fn send_raw(&mut self, bytes: &[u8]) -> std::io::Result<()> {
        self.stream.write_all(bytes).await
    }

    /// The next frame, whatever it answers.
    ///
    /// # Errors
    /// The socket's; a closed connection.
    pub async fn read_frame(&mut self) -> Result<crate::protocol::Frame, ClientError> {
        let mut buf = [0u8; 4096];
        loop {
            if let Some(f) = self.frames.next_frame() {
                match f {
                    Ok(f) => return Ok(f),
                    Err(e) => return Err(ClientError::Protocol(e.to_string())),
                }
            }
            let n = self.stream.read(&mut buf).await?;
            if n == 0 {
                return Err(ClientError::Io(std::io::ErrorKind::UnexpectedEof.into()));
            }
            self.frames.push(&buf[..n]);
        }
    }

    /// The next JSON line, whatever it answers.
    ///
    /// # Errors
    /// The socket's; a closed connection.
    pub async fn read_line(&mut self) -> Result<String, ClientError> {
        let mut buf = [0u8; 4096];
        loop {
            if let Some(k) = self.lines.iter().position(|&b| b == b'\n') {
                let line: Vec<u8> = self.lines.drain(..=k).collect();
                return Ok(String::from_utf8_lossy(&line[..k]).into_owned());
            }
            let n = self.stream.read(&mut buf).await?;
            if n == 0 {
                return Err(ClientError::Io(std::io::ErrorKind::UnexpectedEof.into()));
            }
            self.lines.extend_from_slice(&buf[..n]);
        }
    }
}
