//! Remote entrants: the session an entrant holds while it is connected (a REST long-poll
//! or a gRPC `Compete` stream), the next match it is to play, and [`App::compete`], the
//! turn-by-turn play of a whole tournament for a streaming agent. A turn is an ordinary
//! step of the entrant's seat ([`App::step`] with the step it answers), the same the REST
//! match endpoints take; the stream only adds the turn numbers that pair answers with
//! questions, and notices when the deadline played for the agent.

use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};

use tokio::sync::watch;

use super::{Live, MAX_POLL_WAIT};
use crate::app::defaults;
use crate::app::error::{AppError, ErrorCode, ErrorKind};
use crate::app::limits::{Caller, Held, Permit};
use crate::app::tokens::{self, Refused};
use crate::app::views::{Assignment, NextMatch, Observation, StepResult};
use crate::app::{App, detached};
use crate::game::Action;
use crate::states::{MatchStatus, TournamentStatus};

/// A remote entrant's connection (a Compete stream or a long-poll) while it lasts.
pub struct EntrantSession {
    live: Arc<Live>,
    /// The entrant's index.
    entrant: usize,
    /// Its share of the stream limits.
    _permit: Permit,
}

impl Drop for EntrantSession {
    fn drop(&mut self) {
        self.live
            .lock()
            .presence
            .disconnect(self.entrant, Instant::now());
        self.live.presence_changed.notify_one();
    }
}

impl EntrantSession {
    /// The entrant's name.
    pub fn entrant(&self) -> &str {
        &self.live.spec.entrants[self.entrant].name
    }

    /// The tournament's id.
    pub fn tournament_id(&self) -> &str {
        &self.live.id
    }

    fn assignment(&self) -> &watch::Sender<Option<Assignment>> {
        self.live.assignments[self.entrant]
            .as_ref()
            .expect("a session is a remote entrant's")
    }

    /// The next match to play: the one waiting now, else the first assigned within
    /// `wait`. `assignment` is `None` when the wait ran out or the tournament is over
    /// (see `status`). A match is offered until it is over, so asking again after a
    /// disconnect gives the same match; `after` skips the match of that id (the one the
    /// entrant just finished).
    pub async fn next(&self, wait: Duration, after: Option<&str>) -> NextMatch {
        let mut rx = self.assignment().subscribe();
        let mut status_rx = self.live.view.subscribe();
        let deadline = tokio::time::Instant::now() + wait.min(MAX_POLL_WAIT);
        loop {
            let status = status_rx.borrow_and_update().status;
            let current = rx.borrow_and_update().clone();
            if let Some(a) = current
                && Some(a.match_id.as_str()) != after
            {
                return self.answer(status, Some(a));
            }
            if status.is_final() {
                return self.answer(status, None);
            }
            tokio::select! {
                _ = rx.changed() => {}
                _ = status_rx.changed() => {}
                _ = tokio::time::sleep_until(deadline) => return self.answer(status, None),
            }
        }
    }

    fn answer(&self, status: TournamentStatus, assignment: Option<Assignment>) -> NextMatch {
        NextMatch {
            status,
            entrant: self.entrant().to_string(),
            assignment,
        }
    }
}

/// What the server tells a competing agent.
#[derive(Clone, Debug, PartialEq)]
pub enum CompeteEvent {
    /// The session is open.
    Joined {
        /// The tournament.
        tournament_id: String,
        /// The entrant.
        entrant: String,
    },
    /// A match begins.
    MatchStarted(Assignment),
    /// A move to answer.
    Turn(Turn),
    /// A match is over.
    MatchEnded {
        /// The match.
        match_id: String,
        /// How it ended.
        status: MatchStatus,
        /// Episodes played.
        episodes: u32,
        /// Their mean terminal distance.
        mean_distance: Option<f64>,
        /// The result of the agent's last move in it.
        last: Option<Box<StepResult>>,
    },
    /// The tournament is over: no more matches.
    TournamentEnded {
        /// The tournament.
        tournament_id: String,
        /// Its final status.
        status: TournamentStatus,
    },
}

/// One move for the agent to answer.
#[derive(Clone, Debug, PartialEq)]
pub struct Turn {
    /// The match.
    pub match_id: String,
    /// The turn's number in the match, from 1: the answer names it.
    pub turn: u64,
    /// What the agent's seat sees.
    pub observation: Observation,
    /// The result of the agent's previous move, when it made one.
    pub last: Option<Box<StepResult>>,
    /// What went wrong with the agent's previous answer, if anything.
    pub error: Option<String>,
}

/// What a competing agent sends.
#[derive(Clone, Debug, PartialEq)]
pub enum AgentMessage {
    /// An answer to a turn; `action` is the agent's action, or why it is not one.
    Move {
        /// The match it answers.
        match_id: String,
        /// The turn it answers.
        turn: u64,
        /// The action.
        action: Result<Action, AppError>,
    },
    /// Anything else: refused in the next turn.
    Other,
}

/// Why a competing agent's session stopped early.
#[derive(Clone, Copy, Debug, PartialEq, Eq)]
pub enum Stop {
    /// The agent went away (or broke the protocol at the transport level).
    Gone,
    /// The server is shutting down.
    Shutdown,
}

/// The transport side of a competing agent (a gRPC stream): it carries events out and
/// messages in, and says when the agent or the server goes away.
pub trait Agent {
    /// Sends an event to the agent.
    fn send(&mut self, event: CompeteEvent) -> impl Future<Output = Result<(), Stop>> + Send;
    /// The agent's next message.
    fn recv(&mut self) -> impl Future<Output = Result<AgentMessage, Stop>> + Send;
    /// Resolves when the agent goes away or the server stops, whichever comes first.
    fn gone(&mut self) -> impl Future<Output = Stop> + Send;
}

impl App {
    /// Opens a remote entrant's session for `caller`: the token names the entrant.
    pub async fn join_tournament(
        &self,
        id: &str,
        token: Option<&str>,
        caller: &Caller,
    ) -> Result<EntrantSession, AppError> {
        let Some(token) = token.filter(|t| !t.is_empty()) else {
            return Err(self.refused(Refused::Missing, "this tournament").await);
        };
        let Some(live) = self.inner.tournaments.get(id) else {
            return Err(self.not_live(id).await);
        };
        let hash = tokens::hash(token);
        let Some(entrant) = live
            .token_hashes
            .iter()
            .position(|h| h.as_ref().is_some_and(|h| tokens::same(h, &hash)))
        else {
            return Err(self
                .refused(Refused::NotHere(hash), "this tournament")
                .await);
        };
        let limits = &self.inner.config.limits;
        let permit = self.inner.limiter.acquire(
            Held::Stream,
            caller,
            limits.streams_per_address,
            Some((&hash, limits.streams_per_token)),
        )?;
        live.lock().presence.connect(entrant);
        live.presence_changed.notify_one();
        Ok(EntrantSession {
            live,
            entrant,
            _permit: permit,
        })
    }

    /// Long-poll for a remote entrant's next match (`wait_ms` absent:
    /// [`defaults::POLL_WAIT`]).
    pub async fn next_match(
        &self,
        id: &str,
        token: Option<&str>,
        wait_ms: Option<u64>,
        after: Option<&str>,
        caller: &Caller,
    ) -> Result<NextMatch, AppError> {
        let wait = defaults::poll_wait(wait_ms)?;
        let session = self.join_tournament(id, token, caller).await?;
        Ok(session.next(wait, after).await)
    }

    /// Plays a whole tournament for a streaming agent: every match it is given, a turn per
    /// move, until the tournament is over. Returns when the tournament ended (the agent was
    /// told), or with the reason the agent or the server stopped it.
    pub async fn compete<A: Agent + Send>(
        &self,
        session: &EntrantSession,
        agent: &mut A,
    ) -> Result<(), Stop> {
        agent
            .send(CompeteEvent::Joined {
                tournament_id: session.tournament_id().into(),
                entrant: session.entrant().into(),
            })
            .await?;
        let mut after: Option<String> = None;
        loop {
            let next = tokio::select! {
                n = session.next(MAX_POLL_WAIT, after.as_deref()) => n,
                stop = agent.gone() => return Err(stop),
            };
            match next.assignment {
                Some(a) => {
                    self.compete_match(&a, agent).await?;
                    after = Some(a.match_id);
                }
                None if next.status.is_final() => {
                    let ended = CompeteEvent::TournamentEnded {
                        tournament_id: session.tournament_id().into(),
                        status: next.status,
                    };
                    return agent.send(ended).await;
                }
                None => {}
            }
        }
    }

    /// Plays one match for the agent: a turn per move until the match is over.
    async fn compete_match<A: Agent + Send>(
        &self,
        a: &Assignment,
        agent: &mut A,
    ) -> Result<(), Stop> {
        agent.send(CompeteEvent::MatchStarted(a.clone())).await?;
        let mut follower = self.follow_match(&a.match_id).await.ok();
        let mut turn = 0u64;
        let mut last: Option<Box<StepResult>> = None;
        let mut error: Option<String> = None;
        'turns: loop {
            let Ok(obs) = self.observe(&a.match_id, Some(&a.token)).await else {
                break;
            };
            turn += 1;
            agent
                .send(CompeteEvent::Turn(Turn {
                    match_id: a.match_id.clone(),
                    turn,
                    observation: obs.clone(),
                    last: last.take(),
                    error: error.take(),
                }))
                .await?;
            // The agent's answer, unless the match moves on without it (its deadline).
            let action = 'answer: loop {
                let message = tokio::select! {
                    m = agent.recv() => m?,
                    view = async {
                        match follower.as_mut() {
                            Some(f) => f.next().await,
                            None => std::future::pending().await,
                        }
                    } => {
                        match view {
                            None => break 'turns,
                            Some(v) if !v.info.status.is_open() => break 'turns,
                            Some(v) if v.info.episode != obs.episode || v.info.step != obs.step => {
                                error = Some("the deadline passed: the default action was played".into());
                                continue 'turns;
                            }
                            Some(_) => continue 'answer,
                        }
                    }
                };
                let AgentMessage::Move {
                    match_id,
                    turn: answered,
                    action,
                } = message
                else {
                    error = Some("expected a `move` answering the turn".into());
                    continue 'turns;
                };
                if match_id == a.match_id && answered < turn {
                    // A late answer to an earlier turn (the deadline played it): drop it
                    // and wait for the answer to this one.
                    continue 'answer;
                }
                if match_id != a.match_id || answered != turn {
                    error = Some(format!(
                        "the move answers turn {answered} of match {match_id:?}; this is turn {turn} of {:?}",
                        a.match_id
                    ));
                    continue 'turns;
                }
                break action;
            };
            let step = match action {
                Ok(act) => {
                    let (app, id, token) = (self.clone(), a.match_id.clone(), a.token.clone());
                    detached(async move { app.step(&id, Some(&token), act, Some(obs.step)).await })
                        .await
                }
                Err(e) => Err(e),
            };
            match step {
                Ok(r) => {
                    let open = r.match_status.is_open();
                    last = Some(Box::new(r));
                    if !open {
                        break;
                    }
                }
                Err(e) if e.code == ErrorCode::MatchOver || e.kind == ErrorKind::NotFound => break,
                Err(e) => error = Some(format!("{}: {}", e.code, e.public_message())),
            }
        }
        let view = self.get_match(&a.match_id).await;
        let (status, episodes, mean_distance) = match &view {
            Ok(v) => (v.status, v.score.episodes, v.score.mean_distance),
            Err(_) => (MatchStatus::Closed, 0, None),
        };
        agent
            .send(CompeteEvent::MatchEnded {
                match_id: a.match_id.clone(),
                status,
                episodes,
                mean_distance,
                last,
            })
            .await
    }
}
