//! Server-Sent Events from a use case's follower ("the next view, when there is one").

use std::convert::Infallible;
use std::future::Future;

use axum::response::IntoResponse;
use axum::response::sse::{Event, KeepAlive, Sse};
use serde::Serialize;
use tokio::sync::mpsc;
use tokio_stream::wrappers::ReceiverStream;

/// Something that yields named events until it ends.
pub trait Source: Send + 'static {
    /// The data of an event, sent as JSON.
    type Data: Serialize + Send;
    /// The next event, or `None` when the stream is over.
    fn next_event(&mut self) -> impl Future<Output = Option<(&'static str, Self::Data)>> + Send;
}

/// An event stream fed by `source` until it ends, holding `permit` (the client's share of
/// the stream limits) as long. A task feeds the stream, so that a client that goes away
/// is noticed (the channel closes) and the task ends instead of waiting forever.
pub fn feed<S: Source>(mut source: S, permit: crate::app::Permit) -> impl IntoResponse {
    let (tx, rx) = mpsc::channel::<Result<Event, Infallible>>(16);
    tokio::spawn(async move {
        let _permit = permit;
        loop {
            let item = tokio::select! {
                item = source.next_event() => item,
                _ = tx.closed() => return,
            };
            let Some((name, data)) = item else { return };
            let event = match Event::default().event(name).json_data(&data) {
                Ok(e) => e,
                Err(e) => {
                    tracing::error!(error = %e, "cannot encode an event");
                    return;
                }
            };
            if tx.send(Ok(event)).await.is_err() {
                return;
            }
        }
    });
    Sse::new(ReceiverStream::new(rx)).keep_alive(KeepAlive::default())
}

impl Source for crate::app::MatchFollower {
    type Data = crate::app::views::LiveMatchView;
    async fn next_event(&mut self) -> Option<(&'static str, Self::Data)> {
        self.next().await.map(|v| ("match", v))
    }
}

impl Source for crate::app::TournamentFollower {
    type Data = serde_json::Value;
    async fn next_event(&mut self) -> Option<(&'static str, Self::Data)> {
        use crate::app::TournamentEvent as E;
        Some(match self.next().await? {
            E::Updated(v) => ("tournament", serde_json::to_value(&*v).ok()?),
            E::MatchStarted(p) => ("match_started", serde_json::to_value(&p).ok()?),
            E::MatchFinished(p) => ("match_finished", serde_json::to_value(&p).ok()?),
        })
    }
}
