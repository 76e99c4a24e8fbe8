//! The rules of the game: the validated [`GameSpec`], the presets, dense state ids and the
//! simultaneous step. Pure: no I/O, no clock, randomness only as an argument.
//!
//! ```
//! use territory_core::game::{preset, Action, Game, OutcomeKind};
//!
//! let game = Game::new(preset("paper-2x2").unwrap());
//! let s1 = game.start_state().unwrap();
//! // The invader steps right onto the defender's new cell: captured one cell from the territory.
//! let i = game.action_index(territory_core::game::Role::Invader, Action::Right).unwrap();
//! let d = game.action_index(territory_core::game::Role::Defender, Action::Up).unwrap();
//! let step = game.step(s1, i, d);
//! assert_eq!(step.outcome.kind, OutcomeKind::Capture);
//! assert_eq!(step.outcome.distance, 1);
//! assert_eq!(step.outcome.defender_reward, 1.0);
//! ```

#[cfg(feature = "openapi")]
mod schema;
mod spec;

pub use spec::{
    Action, Capture, Cell, GameSpec, GameSpecBuilder, MAX_SIDE, PRESET_NAMES, Role, SpecError,
    SpecJsonError, Start, preset, preset_or_err,
};

use rand::Rng;

use crate::rng::below;

/// Dense index of a position (invader cell, defender cell): `invader * cells + defender`,
/// where a cell's index is `y * width + x`.
pub type StateId = u32;

/// How a step left the game.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, serde::Serialize, serde::Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "lowercase")]
pub enum OutcomeKind {
    /// The game goes on.
    Ongoing,
    /// The invader is inside the defender's capture region (and not on the territory).
    Capture,
    /// The invader stands on the territory.
    Invasion,
    /// Evaluation play reached `max_steps`; scored by the distance at that moment.
    Truncated,
}

impl OutcomeKind {
    /// Whether the episode is over.
    pub fn is_done(self) -> bool {
        self != OutcomeKind::Ongoing
    }

    /// The lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            OutcomeKind::Ongoing => "ongoing",
            OutcomeKind::Capture => "capture",
            OutcomeKind::Invasion => "invasion",
            OutcomeKind::Truncated => "truncated",
        }
    }
}

/// The result of one joint move.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Outcome {
    /// How the move left the game.
    pub kind: OutcomeKind,
    /// Manhattan distance from the invader to the territory after the move.
    pub distance: u32,
    /// The defender's learning reward: `+distance` on capture, `-invasion_reward` on
    /// invasion, 0 otherwise (truncation pays nothing).
    pub defender_reward: f64,
    /// The invader's learning reward: always `-defender_reward` (zero-sum).
    pub invader_reward: f64,
}

impl Outcome {
    /// The reward of `role`.
    pub fn reward(&self, role: Role) -> f64 {
        match role {
            Role::Invader => self.invader_reward,
            Role::Defender => self.defender_reward,
        }
    }
}

/// A position and the outcome that led to it.
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct Step {
    /// The position after the move.
    pub state: StateId,
    /// What the move did.
    pub outcome: Outcome,
}

/// A game ready to play: the spec plus the tables that make a step a few lookups.
#[derive(Clone, Debug)]
pub struct Game {
    spec: GameSpec,
    cells: u32,
    width: u8,
    /// `invader_next[cell * n_invader + k]`: the invader's cell after its action `k`.
    invader_next: Vec<u16>,
    /// `defender_next[cell * n_defender + k]`: the defender's cell after its action `k`.
    defender_next: Vec<u16>,
    /// Manhattan distance of each cell to the territory.
    distance: Vec<u8>,
    /// Column and row of each cell (no division on the hot path).
    xy: Vec<(u8, u8)>,
    territory: u16,
    /// `ceil(2^64 / cells)`: splits a state id without a division (Lemire's fastdiv,
    /// exact for every 32-bit numerator).
    div_cells: u64,
    neighbourhood: bool,
    invasion_reward: f64,
}

impl Game {
    /// Builds the lookup tables for `spec`.
    pub fn new(spec: GameSpec) -> Game {
        let (w, h) = (spec.width(), spec.height());
        let cells: Vec<Cell> = spec.cells().collect();
        let index = |c: Cell| c.y as u16 * w as u16 + c.x as u16;
        let table = |actions: &[Action]| {
            cells
                .iter()
                .flat_map(|&c| actions.iter().map(move |a| index(a.apply(c, w, h))))
                .collect::<Vec<u16>>()
        };
        Game {
            invader_next: table(spec.actions(Role::Invader)),
            defender_next: table(spec.actions(Role::Defender)),
            distance: cells
                .iter()
                .map(|c| c.manhattan(spec.territory()) as u8)
                .collect(),
            xy: cells.iter().map(|c| (c.x, c.y)).collect(),
            territory: index(spec.territory()),
            div_cells: u64::MAX / cells.len() as u64 + 1,
            neighbourhood: spec.capture() == Capture::Neighbourhood,
            invasion_reward: spec.invasion_reward(),
            cells: cells.len() as u32,
            width: w,
            spec,
        }
    }

    /// The spec this game was built from.
    pub fn spec(&self) -> &GameSpec {
        &self.spec
    }

    /// Number of cells.
    pub fn cells(&self) -> u32 {
        self.cells
    }

    /// Number of positions (terminal ones included): `cells^2`.
    pub fn num_states(&self) -> usize {
        (self.cells as usize) * (self.cells as usize)
    }

    /// Number of actions of `role`.
    pub fn num_actions(&self, role: Role) -> usize {
        self.spec.actions(role).len()
    }

    /// The index of `action` among `role`'s actions, if the role has it.
    pub fn action_index(&self, role: Role, action: Action) -> Option<usize> {
        self.spec.actions(role).iter().position(|&a| a == action)
    }

    /// The action with index `k` of `role`.
    pub fn action(&self, role: Role, k: usize) -> Action {
        self.spec.actions(role)[k]
    }

    /// (invader cell, defender cell) of a state id.
    #[inline]
    fn split(&self, s: StateId) -> (u32, u32) {
        let i = ((self.div_cells as u128 * s as u128) >> 64) as u32;
        (i, s - i * self.cells)
    }

    fn cell_index(&self, c: Cell) -> u32 {
        c.y as u32 * self.width as u32 + c.x as u32
    }

    fn cell_at(&self, i: u32) -> Cell {
        Cell::new((i % self.width as u32) as u8, (i / self.width as u32) as u8)
    }

    /// The state id of a position. Cells must be on the grid.
    pub fn state_id(&self, invader: Cell, defender: Cell) -> StateId {
        self.cell_index(invader) * self.cells + self.cell_index(defender)
    }

    /// The position of a state id: (invader, defender).
    pub fn position(&self, s: StateId) -> (Cell, Cell) {
        let (i, d) = self.split(s);
        (self.cell_at(i), self.cell_at(d))
    }

    /// Whether a state ends the game (invasion or capture), and how; `None` for a state
    /// in which play goes on.
    #[inline]
    pub fn end_of(&self, s: StateId) -> Option<(OutcomeKind, u32)> {
        let (i, d) = self.split(s);
        let distance = self.distance[i as usize] as u32;
        if i == self.territory as u32 {
            Some((OutcomeKind::Invasion, 0))
        } else if self.captured(i, d) {
            Some((OutcomeKind::Capture, distance))
        } else {
            None
        }
    }

    /// Whether the game goes on from `s`.
    #[inline]
    pub fn is_live(&self, s: StateId) -> bool {
        self.end_of(s).is_none()
    }

    #[inline]
    fn captured(&self, i: u32, d: u32) -> bool {
        if self.neighbourhood {
            let ((ix, iy), (dx, dy)) = (self.xy[i as usize], self.xy[d as usize]);
            ix.abs_diff(dx) <= 1 && iy.abs_diff(dy) <= 1
        } else {
            i == d
        }
    }

    /// One simultaneous move from the live state `s`: the invader plays its action
    /// `invader` and the defender its action `defender` (indices into their action sets).
    /// Never truncates; see [`Game::step_capped`].
    #[inline]
    pub fn step(&self, s: StateId, invader: usize, defender: usize) -> Step {
        let (i, d) = self.split(s);
        let ni = self.invader_next[i as usize * self.spec.actions(Role::Invader).len() + invader];
        let nd =
            self.defender_next[d as usize * self.spec.actions(Role::Defender).len() + defender];
        let state = ni as u32 * self.cells + nd as u32;
        let distance = self.distance[ni as usize] as u32;
        let (kind, defender_reward) = if ni == self.territory {
            (OutcomeKind::Invasion, -self.invasion_reward)
        } else if self.captured(ni as u32, nd as u32) {
            (OutcomeKind::Capture, distance as f64)
        } else {
            (OutcomeKind::Ongoing, 0.0)
        };
        Step {
            state,
            outcome: Outcome {
                kind,
                distance,
                defender_reward,
                invader_reward: -defender_reward,
            },
        }
    }

    /// [`Game::step`] for evaluation play: the move numbered `step_number` (1 for the
    /// first move of an episode) that would otherwise leave the game going on ends it as
    /// truncated when `step_number >= max_steps`.
    #[inline]
    pub fn step_capped(
        &self,
        s: StateId,
        invader: usize,
        defender: usize,
        step_number: u32,
    ) -> Step {
        let mut step = self.step(s, invader, defender);
        if step.outcome.kind == OutcomeKind::Ongoing && step_number >= self.spec.max_steps() {
            step.outcome.kind = OutcomeKind::Truncated;
        }
        step
    }

    /// The start state, when both starts are fixed.
    pub fn start_state(&self) -> Option<StateId> {
        match (self.spec.invader_start(), self.spec.defender_start()) {
            (Start::Fixed(i), Start::Fixed(d)) => Some(self.state_id(i, d)),
            _ => None,
        }
    }

    /// Every valid start state (one when both starts are fixed), each equally likely.
    pub fn start_states(&self) -> Vec<StateId> {
        if let Some(s) = self.start_state() {
            return vec![s];
        }
        (0..self.num_states() as StateId)
            .filter(|&s| {
                let (i, d) = self.position(s);
                self.spec.is_valid_start(i, d)
            })
            .collect()
    }

    /// Draws a start state: the fixed one, or uniformly among the valid ones (draws that
    /// would end the game at once are redrawn).
    pub fn sample_start<R: Rng + ?Sized>(&self, rng: &mut R) -> StateId {
        if let Some(s) = self.start_state() {
            return s;
        }
        loop {
            let pick = |start: Start, rng: &mut R| match start {
                Start::Fixed(c) => self.cell_index(c),
                Start::Random => below(rng, self.cells as usize) as u32,
            };
            let i = pick(self.spec.invader_start(), rng);
            let d = pick(self.spec.defender_start(), rng);
            let s = i * self.cells + d;
            if self.is_live(s) {
                return s;
            }
        }
    }

    /// Every live state.
    pub fn live_states(&self) -> impl Iterator<Item = StateId> + '_ {
        (0..self.num_states() as StateId).filter(|&s| self.is_live(s))
    }

    /// The legal actions of `role`: its whole action set, in every live state (a move
    /// into a wall is legal and leaves the player where it is).
    pub fn legal_actions(&self, role: Role) -> &[Action] {
        self.spec.actions(role)
    }
}

#[cfg(test)]
pub(crate) mod testing;
#[cfg(test)]
mod tests;
