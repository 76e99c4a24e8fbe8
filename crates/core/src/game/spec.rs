//! The game's configuration: [`GameSpec`], its JSON form, validation and the presets.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// The largest grid side the game accepts.
pub const MAX_SIDE: u32 = 64;

/// A cell of the grid: `x` is the column (0 = left), `y` the row (0 = top).
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(from = "[u8; 2]", into = "[u8; 2]")]
pub struct Cell {
    /// Column, 0 = left.
    pub x: u8,
    /// Row, 0 = top.
    pub y: u8,
}

impl Cell {
    /// The cell at column `x`, row `y`.
    pub const fn new(x: u8, y: u8) -> Self {
        Cell { x, y }
    }

    /// Manhattan distance to `other`.
    pub fn manhattan(self, other: Cell) -> u32 {
        self.x.abs_diff(other.x) as u32 + self.y.abs_diff(other.y) as u32
    }

    /// Chebyshev distance to `other`.
    pub fn chebyshev(self, other: Cell) -> u32 {
        self.x.abs_diff(other.x).max(self.y.abs_diff(other.y)) as u32
    }
}

impl From<[u8; 2]> for Cell {
    fn from([x, y]: [u8; 2]) -> Self {
        Cell { x, y }
    }
}

impl From<Cell> for [u8; 2] {
    fn from(c: Cell) -> Self {
        [c.x, c.y]
    }
}

impl fmt::Display for Cell {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        write!(f, "[{}, {}]", self.x, self.y)
    }
}

/// A move. Moving off the grid leaves the player where it is.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "lowercase")]
pub enum Action {
    /// `y - 1`.
    Up,
    /// `y + 1`.
    Down,
    /// `x - 1`.
    Left,
    /// `x + 1`.
    Right,
    /// No move.
    Stay,
}

impl Action {
    /// Every action, in the canonical order used for action indices.
    pub const ALL: [Action; 5] = [
        Action::Up,
        Action::Down,
        Action::Left,
        Action::Right,
        Action::Stay,
    ];

    /// The four moves (the default action set).
    pub const MOVES: [Action; 4] = [Action::Up, Action::Down, Action::Left, Action::Right];

    /// The lowercase name used in JSON and on the command line.
    pub fn name(self) -> &'static str {
        match self {
            Action::Up => "up",
            Action::Down => "down",
            Action::Left => "left",
            Action::Right => "right",
            Action::Stay => "stay",
        }
    }

    /// Where this action takes a player standing on `cell` in a `width` x `height` grid.
    pub fn apply(self, cell: Cell, width: u8, height: u8) -> Cell {
        let Cell { x, y } = cell;
        match self {
            Action::Up if y > 0 => Cell::new(x, y - 1),
            Action::Down if y + 1 < height => Cell::new(x, y + 1),
            Action::Left if x > 0 => Cell::new(x - 1, y),
            Action::Right if x + 1 < width => Cell::new(x + 1, y),
            _ => cell,
        }
    }
}

impl fmt::Display for Action {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Action {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Action::ALL
            .into_iter()
            .find(|a| a.name() == s)
            .ok_or_else(|| format!("unknown action {s:?} (expected up, down, left, right or stay)"))
    }
}

/// The two players.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "lowercase")]
pub enum Role {
    /// Wants to reach the territory (minimises the terminal distance).
    Invader,
    /// Guards the territory (maximises the terminal distance).
    Defender,
}

impl Role {
    /// Both roles.
    pub const BOTH: [Role; 2] = [Role::Invader, Role::Defender];

    /// The lowercase name.
    pub fn name(self) -> &'static str {
        match self {
            Role::Invader => "invader",
            Role::Defender => "defender",
        }
    }

    /// The other role.
    pub fn other(self) -> Role {
        match self {
            Role::Invader => Role::Defender,
            Role::Defender => Role::Invader,
        }
    }
}

impl fmt::Display for Role {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

impl FromStr for Role {
    type Err = String;
    fn from_str(s: &str) -> Result<Self, Self::Err> {
        match s {
            "invader" => Ok(Role::Invader),
            "defender" => Ok(Role::Defender),
            _ => Err(format!("unknown role {s:?} (expected invader or defender)")),
        }
    }
}

/// The set of cells from which the defender captures the invader.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[cfg_attr(feature = "openapi", derive(utoipa::ToSchema))]
#[serde(rename_all = "snake_case")]
pub enum Capture {
    /// The 3x3 block centred on the defender (Chebyshev distance <= 1).
    Neighbourhood,
    /// The defender's own cell only.
    SameCell,
}

impl Capture {
    /// The name used in JSON: `neighbourhood` or `same_cell`.
    pub fn name(self) -> &'static str {
        match self {
            Capture::Neighbourhood => "neighbourhood",
            Capture::SameCell => "same_cell",
        }
    }

    /// Whether an invader on `invader` is captured by a defender on `defender`.
    pub fn captures(self, defender: Cell, invader: Cell) -> bool {
        match self {
            Capture::Neighbourhood => defender.chebyshev(invader) <= 1,
            Capture::SameCell => defender == invader,
        }
    }
}

/// A start position: a fixed cell, or drawn uniformly among the valid starts.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Hash)]
pub enum Start {
    /// Always this cell.
    Fixed(Cell),
    /// Drawn uniformly at random (draws that would end the game at once are redrawn).
    Random,
}

impl Serialize for Start {
    fn serialize<S: serde::Serializer>(&self, s: S) -> Result<S::Ok, S::Error> {
        match self {
            Start::Fixed(c) => c.serialize(s),
            Start::Random => s.serialize_str("random"),
        }
    }
}

impl<'de> Deserialize<'de> for Start {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        #[derive(Deserialize)]
        #[serde(untagged)]
        enum Raw {
            Cell([u8; 2]),
            Word(String),
        }
        match Raw::deserialize(d)? {
            Raw::Cell(c) => Ok(Start::Fixed(c.into())),
            Raw::Word(w) if w == "random" => Ok(Start::Random),
            Raw::Word(w) => Err(serde::de::Error::custom(format!(
                "expected a cell [x, y] or \"random\", got {w:?}"
            ))),
        }
    }
}

impl fmt::Display for Start {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        match self {
            Start::Fixed(c) => c.fmt(f),
            Start::Random => f.write_str("random"),
        }
    }
}

/// Why a game specification was refused. The message names the field.
#[derive(Clone, Debug, PartialEq, thiserror::Error)]
#[error("invalid game spec: `{field}`: {message}")]
pub struct SpecError {
    /// The JSON field at fault.
    pub field: &'static str,
    /// What is wrong with it and what would be accepted.
    pub message: String,
    /// Whether the fault is between fields (a cell off the grid, a start that ends the
    /// game at once): a spec that its JSON Schema accepts may still have one.
    pub across_fields: bool,
}

impl SpecError {
    fn new(field: &'static str, message: impl Into<String>) -> Self {
        SpecError {
            field,
            message: message.into(),
            across_fields: false,
        }
    }

    fn across_fields(self) -> Self {
        SpecError {
            across_fields: true,
            ..self
        }
    }
}

/// The largest step cap of an episode.
pub const MAX_STEPS: u32 = 1_000_000;

/// The JSON form of a game specification as a user writes it: every field but the grid
/// and the cells is optional, absent or `null`, and takes its default.
#[derive(Clone, Debug, Deserialize)]
#[serde(deny_unknown_fields)]
#[serde(
    expecting = "a game spec object (width, height, territory, invader_start, defender_start, ...); a preset is named by `preset` beside it instead"
)]
struct RawSpec {
    width: u32,
    height: u32,
    territory: [u32; 2],
    invader_start: RawStart,
    defender_start: RawStart,
    #[serde(default)]
    capture: Option<Capture>,
    #[serde(default)]
    invader_actions: Option<Vec<Action>>,
    #[serde(default)]
    defender_actions: Option<Vec<Action>>,
    #[serde(default)]
    invasion_reward: Option<f64>,
    #[serde(default)]
    discount: Option<f64>,
    #[serde(default)]
    max_steps: Option<u32>,
}

/// A start as written, before the cell is checked against the grid.
#[derive(Clone, Debug, Deserialize)]
#[serde(untagged)]
enum RawStart {
    Cell([u32; 2]),
    Word(String),
}

fn default_capture() -> Capture {
    Capture::Neighbourhood
}
fn default_actions() -> Vec<Action> {
    Action::MOVES.to_vec()
}
fn default_invasion_reward() -> f64 {
    10.0
}
fn default_discount() -> f64 {
    0.9
}
fn default_max_steps() -> u32 {
    200
}

/// A validated game specification. Every value of this type describes a playable game:
/// the grid is 1..=64 on each side, every cell is on it, both action sets are non-empty
/// and duplicate-free (kept in the canonical order of [`Action::ALL`]), and at least one
/// valid start exists.
#[derive(Clone, Debug, PartialEq, Serialize)]
pub struct GameSpec {
    width: u8,
    height: u8,
    territory: Cell,
    invader_start: Start,
    defender_start: Start,
    capture: Capture,
    invader_actions: Vec<Action>,
    defender_actions: Vec<Action>,
    invasion_reward: f64,
    discount: f64,
    max_steps: u32,
}

impl<'de> Deserialize<'de> for GameSpec {
    fn deserialize<D: serde::Deserializer<'de>>(d: D) -> Result<Self, D::Error> {
        let raw = RawSpec::deserialize(d)?;
        GameSpec::from_raw(raw).map_err(serde::de::Error::custom)
    }
}

/// Everything needed to build a [`GameSpec`] in code; [`GameSpecBuilder::build`] validates.
#[derive(Clone, Debug)]
pub struct GameSpecBuilder {
    raw: RawSpec,
}

impl GameSpecBuilder {
    /// Sets the capture region.
    pub fn capture(mut self, capture: Capture) -> Self {
        self.raw.capture = Some(capture);
        self
    }
    /// Sets the invader's actions.
    pub fn invader_actions(mut self, actions: &[Action]) -> Self {
        self.raw.invader_actions = Some(actions.to_vec());
        self
    }
    /// Sets the defender's actions.
    pub fn defender_actions(mut self, actions: &[Action]) -> Self {
        self.raw.defender_actions = Some(actions.to_vec());
        self
    }
    /// Sets the reward for an invasion.
    pub fn invasion_reward(mut self, r: f64) -> Self {
        self.raw.invasion_reward = Some(r);
        self
    }
    /// Sets the discount factor.
    pub fn discount(mut self, g: f64) -> Self {
        self.raw.discount = Some(g);
        self
    }
    /// Sets the evaluation cap on steps per episode.
    pub fn max_steps(mut self, n: u32) -> Self {
        self.raw.max_steps = Some(n);
        self
    }
    /// Validates and builds the spec.
    pub fn build(self) -> Result<GameSpec, SpecError> {
        GameSpec::from_raw(self.raw)
    }
}

fn raw_start(s: Start) -> RawStart {
    match s {
        Start::Fixed(c) => RawStart::Cell([c.x as u32, c.y as u32]),
        Start::Random => RawStart::Word("random".into()),
    }
}

impl GameSpec {
    /// A builder for a `width` x `height` grid with the given cells; other fields take
    /// their defaults.
    pub fn builder(
        width: u32,
        height: u32,
        territory: [u32; 2],
        invader_start: Start,
        defender_start: Start,
    ) -> GameSpecBuilder {
        GameSpecBuilder {
            raw: RawSpec {
                width,
                height,
                territory,
                invader_start: raw_start(invader_start),
                defender_start: raw_start(defender_start),
                capture: None,
                invader_actions: None,
                defender_actions: None,
                invasion_reward: None,
                discount: None,
                max_steps: None,
            },
        }
    }

    /// Validates a JSON value (already parsed).
    pub fn from_value(value: serde_json::Value) -> Result<GameSpec, SpecJsonError> {
        let raw: RawSpec = serde_json::from_value(value).map_err(SpecJsonError::Json)?;
        GameSpec::from_raw(raw).map_err(SpecJsonError::Spec)
    }

    /// Parses and validates the JSON form.
    pub fn from_json(text: &str) -> Result<GameSpec, SpecJsonError> {
        let raw: RawSpec = serde_json::from_str(text).map_err(SpecJsonError::Json)?;
        GameSpec::from_raw(raw).map_err(SpecJsonError::Spec)
    }

    /// The JSON form, with every field written out.
    pub fn to_json(&self) -> serde_json::Value {
        serde_json::to_value(self).expect("a GameSpec always serialises")
    }

    fn from_raw(raw: RawSpec) -> Result<GameSpec, SpecError> {
        let side = |field, v: u32| {
            if (1..=MAX_SIDE).contains(&v) {
                Ok(v as u8)
            } else {
                Err(SpecError::new(
                    field,
                    format!("must be between 1 and {MAX_SIDE}, got {v}"),
                ))
            }
        };
        let width = side("width", raw.width)?;
        let height = side("height", raw.height)?;
        let cell = |field, [x, y]: [u32; 2]| {
            if x < width as u32 && y < height as u32 {
                Ok(Cell::new(x as u8, y as u8))
            } else {
                let off = SpecError::new(
                    field,
                    format!(
                        "cell [{x}, {y}] is off the {width} x {height} grid (x must be < {width}, y < {height})"
                    ),
                );
                // Within 0..64 the schema accepts it; only the grid's size refuses it.
                Err(if x < MAX_SIDE && y < MAX_SIDE {
                    off.across_fields()
                } else {
                    off
                })
            }
        };
        let start = |field, s: RawStart| match s {
            RawStart::Cell(c) => cell(field, c).map(Start::Fixed),
            RawStart::Word(w) if w == "random" => Ok(Start::Random),
            RawStart::Word(w) => Err(SpecError::new(
                field,
                format!("expected a cell [x, y] or \"random\", got {w:?}"),
            )),
        };
        let territory = cell("territory", raw.territory)?;
        let invader_start = start("invader_start", raw.invader_start)?;
        let defender_start = start("defender_start", raw.defender_start)?;
        let actions = |field, list: Vec<Action>| {
            if list.is_empty() {
                return Err(SpecError::new(field, "must name at least one action"));
            }
            let mut sorted = list.clone();
            sorted.sort();
            sorted.dedup();
            if sorted.len() != list.len() {
                return Err(SpecError::new(field, "names an action more than once"));
            }
            Ok(sorted)
        };
        let invader_actions = actions(
            "invader_actions",
            raw.invader_actions.unwrap_or_else(default_actions),
        )?;
        let defender_actions = actions(
            "defender_actions",
            raw.defender_actions.unwrap_or_else(default_actions),
        )?;
        let invasion_reward = raw.invasion_reward.unwrap_or_else(default_invasion_reward);
        if !invasion_reward.is_finite() || invasion_reward < 0.0 {
            return Err(SpecError::new(
                "invasion_reward",
                format!("must be a finite number >= 0, got {invasion_reward}"),
            ));
        }
        let discount = raw.discount.unwrap_or_else(default_discount);
        if !(discount > 0.0 && discount < 1.0) {
            return Err(SpecError::new(
                "discount",
                format!("must be strictly between 0 and 1, got {discount}"),
            ));
        }
        let max_steps = raw.max_steps.unwrap_or_else(default_max_steps);
        if max_steps == 0 || max_steps > MAX_STEPS {
            return Err(SpecError::new(
                "max_steps",
                format!("must be between 1 and {MAX_STEPS}, got {max_steps}"),
            ));
        }
        let spec = GameSpec {
            width,
            height,
            territory,
            invader_start,
            defender_start,
            capture: raw.capture.unwrap_or_else(default_capture),
            invader_actions,
            defender_actions,
            invasion_reward,
            discount,
            max_steps,
        };
        spec.check_starts().map_err(SpecError::across_fields)?;
        Ok(spec)
    }

    /// A fixed start that ends the game at once is a configuration error; a random start
    /// needs at least one valid draw.
    fn check_starts(&self) -> Result<(), SpecError> {
        if let Start::Fixed(i) = self.invader_start {
            if i == self.territory {
                return Err(SpecError::new(
                    "invader_start",
                    format!("{i} is the territory: the game would be over before it starts"),
                ));
            }
            if let Start::Fixed(d) = self.defender_start
                && self.capture.captures(d, i)
            {
                return Err(SpecError::new(
                    "defender_start",
                    format!(
                        "the invader at {i} starts inside the capture region of a defender at {d}"
                    ),
                ));
            }
        }
        let any_valid = self
            .cells()
            .flat_map(|i| self.cells().map(move |d| (i, d)))
            .any(|(i, d)| self.is_valid_start(i, d));
        if !any_valid {
            let field = match self.invader_start {
                Start::Random => "invader_start",
                Start::Fixed(_) => "defender_start",
            };
            return Err(SpecError::new(
                field,
                "no start position is valid on this grid (every draw is already captured or invaded)",
            ));
        }
        Ok(())
    }

    /// Every cell of the grid, row by row.
    pub fn cells(&self) -> impl Iterator<Item = Cell> + use<> {
        let (w, h) = (self.width, self.height);
        (0..h).flat_map(move |y| (0..w).map(move |x| Cell::new(x, y)))
    }

    /// Whether `(invader, defender)` is a position the game may start from: it matches the
    /// start fields and the game is not already over.
    pub fn is_valid_start(&self, invader: Cell, defender: Cell) -> bool {
        let matches = |s: Start, c: Cell| match s {
            Start::Fixed(f) => f == c,
            Start::Random => true,
        };
        matches(self.invader_start, invader)
            && matches(self.defender_start, defender)
            && invader != self.territory
            && !self.capture.captures(defender, invader)
    }

    /// Grid width.
    pub fn width(&self) -> u8 {
        self.width
    }
    /// Grid height.
    pub fn height(&self) -> u8 {
        self.height
    }
    /// The territory cell.
    pub fn territory(&self) -> Cell {
        self.territory
    }
    /// The invader's start.
    pub fn invader_start(&self) -> Start {
        self.invader_start
    }
    /// The defender's start.
    pub fn defender_start(&self) -> Start {
        self.defender_start
    }
    /// The capture region.
    pub fn capture(&self) -> Capture {
        self.capture
    }
    /// The actions of `role`, in canonical order; action index `k` of that role is
    /// `actions(role)[k]`.
    pub fn actions(&self, role: Role) -> &[Action] {
        match role {
            Role::Invader => &self.invader_actions,
            Role::Defender => &self.defender_actions,
        }
    }
    /// The reward magnitude of an invasion.
    pub fn invasion_reward(&self) -> f64 {
        self.invasion_reward
    }
    /// The discount factor.
    pub fn discount(&self) -> f64 {
        self.discount
    }
    /// The step cap of evaluation play.
    pub fn max_steps(&self) -> u32 {
        self.max_steps
    }

    /// The same game with another step cap.
    pub fn with_max_steps(mut self, max_steps: u32) -> Result<GameSpec, SpecError> {
        if max_steps == 0 || max_steps > 1_000_000 {
            return Err(SpecError::new(
                "max_steps",
                format!("must be between 1 and 1000000, got {max_steps}"),
            ));
        }
        self.max_steps = max_steps;
        Ok(self)
    }

    /// The same game with other start fields.
    pub fn with_starts(mut self, invader: Start, defender: Start) -> Result<GameSpec, SpecError> {
        self.invader_start = invader;
        self.defender_start = defender;
        self.check_starts()?;
        Ok(self)
    }
}

/// Why a JSON game specification was refused.
#[derive(Debug, thiserror::Error)]
pub enum SpecJsonError {
    /// Not JSON, or not the shape of a spec.
    #[error("malformed game spec JSON: {0}")]
    Json(serde_json::Error),
    /// Well-formed but not a playable game.
    #[error(transparent)]
    Spec(SpecError),
}

/// The names of the presets.
pub const PRESET_NAMES: [&str; 2] = ["paper-2x2", "paper-6x6"];

/// A preset by name: `paper-2x2` or `paper-6x6` (GAME.md).
pub fn preset(name: &str) -> Option<GameSpec> {
    let spec = match name {
        "paper-2x2" => GameSpec::builder(
            2,
            2,
            [1, 1],
            Start::Fixed(Cell::new(0, 0)),
            Start::Fixed(Cell::new(1, 1)),
        )
        .capture(Capture::SameCell)
        .invader_actions(&[Action::Down, Action::Right])
        .defender_actions(&[Action::Up, Action::Left])
        .build(),
        "paper-6x6" => GameSpec::builder(
            6,
            6,
            [4, 4],
            Start::Fixed(Cell::new(0, 0)),
            Start::Fixed(Cell::new(0, 5)),
        )
        .build(),
        _ => return None,
    };
    Some(spec.expect("presets are valid"))
}

/// A preset by name, or an error that lists the known ones.
pub fn preset_or_err(name: &str) -> Result<GameSpec, String> {
    preset(name).ok_or_else(|| {
        format!(
            "unknown preset {name:?} (known presets: {})",
            PRESET_NAMES.join(", ")
        )
    })
}
