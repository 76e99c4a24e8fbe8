//! Accepting TCP connections, for both front ends: every accepted connection is counted
//! by [`Connections::admit`] before anything is read from it, and must send its first 24
//! bytes (an HTTP/1 request line and more, or the HTTP/2 preface) within the header-read
//! timeout. An error of the listener (out of descriptors) pauses accepting for a moment
//! instead of ending the server.

use std::io;
use std::net::SocketAddr;
use std::pin::Pin;
use std::sync::Arc;
use std::task::{Context, Poll, ready};
use std::time::Duration;

use tokio::io::{AsyncRead, AsyncWrite, ReadBuf};
use tokio::net::{TcpListener, TcpStream};
use tokio::time::Sleep;
use tokio_stream::Stream;

use crate::app::{Admission, Connections, Slot};

/// Bytes a new connection sends within the header-read timeout: the length of the
/// HTTP/2 preface, and less than any HTTP/1 request's head.
pub const FIRST_BYTES: usize = 24;

/// How long accepting pauses after a listener error.
const ACCEPT_PAUSE: Duration = Duration::from_millis(100);

/// What the listener gave.
pub enum Accepted {
    /// A counted connection (health checks only where its slot says so).
    Admitted(Admitted),
    /// A connection over a limit, with the reason: answer it if the protocol allows, and
    /// close it.
    Refused(TcpStream, String),
}

/// The accepted connections of `listener`, counted by `connections`.
pub struct Incoming {
    listener: TcpListener,
    connections: Arc<Connections>,
    pause: Option<Pin<Box<Sleep>>>,
}

impl Incoming {
    pub fn new(listener: TcpListener, connections: Arc<Connections>) -> Incoming {
        Incoming {
            listener,
            connections,
            pause: None,
        }
    }

    /// The next connection.
    pub async fn accept(&mut self) -> Accepted {
        std::future::poll_fn(|cx| self.poll_accept(cx)).await
    }

    fn poll_accept(&mut self, cx: &mut Context<'_>) -> Poll<Accepted> {
        loop {
            if let Some(pause) = &mut self.pause {
                ready!(pause.as_mut().poll(cx));
                self.pause = None;
            }
            match ready!(self.listener.poll_accept(cx)) {
                Ok((stream, peer)) => {
                    // Agents exchange small frames in lock step.
                    let _ = stream.set_nodelay(true);
                    return Poll::Ready(match self.connections.admit(peer) {
                        Admission::Admitted(slot) | Admission::HealthOnly(slot) => {
                            let timeout = self.connections.limits().header_read_timeout;
                            Accepted::Admitted(Admitted::new(stream, peer, slot, timeout))
                        }
                        Admission::Refused(why) => {
                            tracing::debug!(%peer, reason = %why, "connection refused");
                            Accepted::Refused(stream, why)
                        }
                    });
                }
                // The peer gave up before the accept: nothing to do.
                Err(e)
                    if matches!(
                        e.kind(),
                        io::ErrorKind::ConnectionAborted
                            | io::ErrorKind::ConnectionReset
                            | io::ErrorKind::ConnectionRefused
                    ) => {}
                Err(e) => {
                    tracing::warn!(error = %e, "cannot accept a connection: pausing");
                    self.pause = Some(Box::pin(tokio::time::sleep(ACCEPT_PAUSE)));
                }
            }
        }
    }
}

/// The admitted connections only (a refused one is closed), as tonic takes them.
impl Stream for Incoming {
    type Item = io::Result<Admitted>;

    fn poll_next(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<Option<Self::Item>> {
        let this = self.get_mut();
        loop {
            match ready!(this.poll_accept(cx)) {
                Accepted::Admitted(conn) => return Poll::Ready(Some(Ok(conn))),
                Accepted::Refused(..) => {}
            }
        }
    }
}

/// A counted connection: its slot is released when it is dropped, and it fails its reads
/// when its first [`FIRST_BYTES`] bytes do not come within the header-read timeout.
pub struct Admitted {
    stream: TcpStream,
    peer: SocketAddr,
    slot: Slot,
    /// Until the first bytes came.
    deadline: Option<Pin<Box<Sleep>>>,
    received: usize,
}

impl Admitted {
    fn new(stream: TcpStream, peer: SocketAddr, slot: Slot, timeout: Duration) -> Admitted {
        Admitted {
            stream,
            peer,
            slot,
            deadline: Some(Box::pin(tokio::time::sleep(timeout))),
            received: 0,
        }
    }

    /// The client's address.
    pub fn peer(&self) -> SocketAddr {
        self.peer
    }

    /// Whether this connection serves health checks only.
    pub fn health_only(&self) -> bool {
        self.slot.health_only()
    }
}

impl AsyncRead for Admitted {
    fn poll_read(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &mut ReadBuf<'_>,
    ) -> Poll<io::Result<()>> {
        let this = self.get_mut();
        if let Some(deadline) = &mut this.deadline
            && deadline.as_mut().poll(cx).is_ready()
        {
            return Poll::Ready(Err(io::Error::new(
                io::ErrorKind::TimedOut,
                "no request within the header-read timeout",
            )));
        }
        let before = buf.filled().len();
        let read = Pin::new(&mut this.stream).poll_read(cx, buf);
        if this.deadline.is_some() && matches!(read, Poll::Ready(Ok(()))) {
            this.received += buf.filled().len() - before;
            if this.received >= FIRST_BYTES {
                this.deadline = None;
            }
        }
        read
    }
}

impl AsyncWrite for Admitted {
    fn poll_write(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        buf: &[u8],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.get_mut().stream).poll_write(cx, buf)
    }

    fn poll_flush(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().stream).poll_flush(cx)
    }

    fn poll_shutdown(self: Pin<&mut Self>, cx: &mut Context<'_>) -> Poll<io::Result<()>> {
        Pin::new(&mut self.get_mut().stream).poll_shutdown(cx)
    }

    fn poll_write_vectored(
        self: Pin<&mut Self>,
        cx: &mut Context<'_>,
        bufs: &[io::IoSlice<'_>],
    ) -> Poll<io::Result<usize>> {
        Pin::new(&mut self.get_mut().stream).poll_write_vectored(cx, bufs)
    }

    fn is_write_vectored(&self) -> bool {
        self.stream.is_write_vectored()
    }
}

impl tonic::transport::server::Connected for Admitted {
    type ConnectInfo = tonic::transport::server::TcpConnectInfo;

    fn connect_info(&self) -> Self::ConnectInfo {
        self.stream.connect_info()
    }
}
