from google.protobuf.internal import containers as _containers
from google.protobuf.internal import enum_type_wrapper as _enum_type_wrapper
from google.protobuf import descriptor as _descriptor
from google.protobuf import message as _message
from collections.abc import Iterable as _Iterable, Mapping as _Mapping
from typing import ClassVar as _ClassVar, Optional as _Optional, Union as _Union

DESCRIPTOR: _descriptor.FileDescriptor

class Role(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    ROLE_UNSPECIFIED: _ClassVar[Role]
    ROLE_INVADER: _ClassVar[Role]
    ROLE_DEFENDER: _ClassVar[Role]

class Action(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    ACTION_UNSPECIFIED: _ClassVar[Action]
    ACTION_UP: _ClassVar[Action]
    ACTION_DOWN: _ClassVar[Action]
    ACTION_LEFT: _ClassVar[Action]
    ACTION_RIGHT: _ClassVar[Action]
    ACTION_STAY: _ClassVar[Action]

class OutcomeKind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    OUTCOME_KIND_UNSPECIFIED: _ClassVar[OutcomeKind]
    OUTCOME_KIND_CAPTURE: _ClassVar[OutcomeKind]
    OUTCOME_KIND_INVASION: _ClassVar[OutcomeKind]
    OUTCOME_KIND_TRUNCATED: _ClassVar[OutcomeKind]
    OUTCOME_KIND_ABANDONED: _ClassVar[OutcomeKind]

class MatchStatus(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    MATCH_STATUS_UNSPECIFIED: _ClassVar[MatchStatus]
    MATCH_STATUS_OPEN: _ClassVar[MatchStatus]
    MATCH_STATUS_FINISHED: _ClassVar[MatchStatus]
    MATCH_STATUS_CLOSED: _ClassVar[MatchStatus]
    MATCH_STATUS_ABANDONED: _ClassVar[MatchStatus]
    MATCH_STATUS_INTERRUPTED: _ClassVar[MatchStatus]
    MATCH_STATUS_FORFEITED: _ClassVar[MatchStatus]

class TournamentStatus(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    TOURNAMENT_STATUS_UNSPECIFIED: _ClassVar[TournamentStatus]
    TOURNAMENT_STATUS_PENDING: _ClassVar[TournamentStatus]
    TOURNAMENT_STATUS_RUNNING: _ClassVar[TournamentStatus]
    TOURNAMENT_STATUS_FINISHED: _ClassVar[TournamentStatus]
    TOURNAMENT_STATUS_CANCELLED: _ClassVar[TournamentStatus]
    TOURNAMENT_STATUS_FAILED: _ClassVar[TournamentStatus]
    TOURNAMENT_STATUS_CANCELLING: _ClassVar[TournamentStatus]

class TrainingStatus(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    TRAINING_STATUS_UNSPECIFIED: _ClassVar[TrainingStatus]
    TRAINING_STATUS_QUEUED: _ClassVar[TrainingStatus]
    TRAINING_STATUS_RUNNING: _ClassVar[TrainingStatus]
    TRAINING_STATUS_FINISHED: _ClassVar[TrainingStatus]
    TRAINING_STATUS_FAILED: _ClassVar[TrainingStatus]
    TRAINING_STATUS_INTERRUPTED: _ClassVar[TrainingStatus]
    TRAINING_STATUS_CANCELLING: _ClassVar[TrainingStatus]
    TRAINING_STATUS_CANCELLED: _ClassVar[TrainingStatus]

class RecordMode(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    RECORD_MODE_UNSPECIFIED: _ClassVar[RecordMode]
    RECORD_MODE_FULL: _ClassVar[RecordMode]
    RECORD_MODE_SUMMARY: _ClassVar[RecordMode]
    RECORD_MODE_NONE: _ClassVar[RecordMode]

class BatchEntry(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
    __slots__ = ()
    BATCH_ENTRY_UNSPECIFIED: _ClassVar[BatchEntry]
    BATCH_ENTRY_MOVED: _ClassVar[BatchEntry]
    BATCH_ENTRY_RESET: _ClassVar[BatchEntry]
    BATCH_ENTRY_OVER: _ClassVar[BatchEntry]
ROLE_UNSPECIFIED: Role
ROLE_INVADER: Role
ROLE_DEFENDER: Role
ACTION_UNSPECIFIED: Action
ACTION_UP: Action
ACTION_DOWN: Action
ACTION_LEFT: Action
ACTION_RIGHT: Action
ACTION_STAY: Action
OUTCOME_KIND_UNSPECIFIED: OutcomeKind
OUTCOME_KIND_CAPTURE: OutcomeKind
OUTCOME_KIND_INVASION: OutcomeKind
OUTCOME_KIND_TRUNCATED: OutcomeKind
OUTCOME_KIND_ABANDONED: OutcomeKind
MATCH_STATUS_UNSPECIFIED: MatchStatus
MATCH_STATUS_OPEN: MatchStatus
MATCH_STATUS_FINISHED: MatchStatus
MATCH_STATUS_CLOSED: MatchStatus
MATCH_STATUS_ABANDONED: MatchStatus
MATCH_STATUS_INTERRUPTED: MatchStatus
MATCH_STATUS_FORFEITED: MatchStatus
TOURNAMENT_STATUS_UNSPECIFIED: TournamentStatus
TOURNAMENT_STATUS_PENDING: TournamentStatus
TOURNAMENT_STATUS_RUNNING: TournamentStatus
TOURNAMENT_STATUS_FINISHED: TournamentStatus
TOURNAMENT_STATUS_CANCELLED: TournamentStatus
TOURNAMENT_STATUS_FAILED: TournamentStatus
TOURNAMENT_STATUS_CANCELLING: TournamentStatus
TRAINING_STATUS_UNSPECIFIED: TrainingStatus
TRAINING_STATUS_QUEUED: TrainingStatus
TRAINING_STATUS_RUNNING: TrainingStatus
TRAINING_STATUS_FINISHED: TrainingStatus
TRAINING_STATUS_FAILED: TrainingStatus
TRAINING_STATUS_INTERRUPTED: TrainingStatus
TRAINING_STATUS_CANCELLING: TrainingStatus
TRAINING_STATUS_CANCELLED: TrainingStatus
RECORD_MODE_UNSPECIFIED: RecordMode
RECORD_MODE_FULL: RecordMode
RECORD_MODE_SUMMARY: RecordMode
RECORD_MODE_NONE: RecordMode
BATCH_ENTRY_UNSPECIFIED: BatchEntry
BATCH_ENTRY_MOVED: BatchEntry
BATCH_ENTRY_RESET: BatchEntry
BATCH_ENTRY_OVER: BatchEntry

class Cell(_message.Message):
    __slots__ = ("x", "y")
    X_FIELD_NUMBER: _ClassVar[int]
    Y_FIELD_NUMBER: _ClassVar[int]
    x: int
    y: int
    def __init__(self, x: _Optional[int] = ..., y: _Optional[int] = ...) -> None: ...

class GameSelector(_message.Message):
    __slots__ = ("preset", "game_json")
    PRESET_FIELD_NUMBER: _ClassVar[int]
    GAME_JSON_FIELD_NUMBER: _ClassVar[int]
    preset: str
    game_json: str
    def __init__(self, preset: _Optional[str] = ..., game_json: _Optional[str] = ...) -> None: ...

class Preset(_message.Message):
    __slots__ = ("name", "game_json")
    NAME_FIELD_NUMBER: _ClassVar[int]
    GAME_JSON_FIELD_NUMBER: _ClassVar[int]
    name: str
    game_json: str
    def __init__(self, name: _Optional[str] = ..., game_json: _Optional[str] = ...) -> None: ...

class ListPresetsRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class ListPresetsResponse(_message.Message):
    __slots__ = ("presets",)
    PRESETS_FIELD_NUMBER: _ClassVar[int]
    presets: _containers.RepeatedCompositeFieldContainer[Preset]
    def __init__(self, presets: _Optional[_Iterable[_Union[Preset, _Mapping]]] = ...) -> None: ...

class GetPresetRequest(_message.Message):
    __slots__ = ("name",)
    NAME_FIELD_NUMBER: _ClassVar[int]
    name: str
    def __init__(self, name: _Optional[str] = ...) -> None: ...

class GetPresetResponse(_message.Message):
    __slots__ = ("preset",)
    PRESET_FIELD_NUMBER: _ClassVar[int]
    preset: Preset
    def __init__(self, preset: _Optional[_Union[Preset, _Mapping]] = ...) -> None: ...

class GetSolutionRequest(_message.Message):
    __slots__ = ("game",)
    GAME_FIELD_NUMBER: _ClassVar[int]
    game: GameSelector
    def __init__(self, game: _Optional[_Union[GameSelector, _Mapping]] = ...) -> None: ...

class ActionProbability(_message.Message):
    __slots__ = ("action", "probability")
    ACTION_FIELD_NUMBER: _ClassVar[int]
    PROBABILITY_FIELD_NUMBER: _ClassVar[int]
    action: Action
    probability: float
    def __init__(self, action: _Optional[_Union[Action, str]] = ..., probability: _Optional[float] = ...) -> None: ...

class StartPolicy(_message.Message):
    __slots__ = ("actions",)
    ACTIONS_FIELD_NUMBER: _ClassVar[int]
    actions: _containers.RepeatedCompositeFieldContainer[ActionProbability]
    def __init__(self, actions: _Optional[_Iterable[_Union[ActionProbability, _Mapping]]] = ...) -> None: ...

class Solution(_message.Message):
    __slots__ = ("game_name", "game_json", "value", "invader_value", "defender_policy", "invader_policy", "states", "sweeps", "tolerance")
    GAME_NAME_FIELD_NUMBER: _ClassVar[int]
    GAME_JSON_FIELD_NUMBER: _ClassVar[int]
    VALUE_FIELD_NUMBER: _ClassVar[int]
    INVADER_VALUE_FIELD_NUMBER: _ClassVar[int]
    DEFENDER_POLICY_FIELD_NUMBER: _ClassVar[int]
    INVADER_POLICY_FIELD_NUMBER: _ClassVar[int]
    STATES_FIELD_NUMBER: _ClassVar[int]
    SWEEPS_FIELD_NUMBER: _ClassVar[int]
    TOLERANCE_FIELD_NUMBER: _ClassVar[int]
    game_name: str
    game_json: str
    value: float
    invader_value: float
    defender_policy: StartPolicy
    invader_policy: StartPolicy
    states: int
    sweeps: int
    tolerance: float
    def __init__(self, game_name: _Optional[str] = ..., game_json: _Optional[str] = ..., value: _Optional[float] = ..., invader_value: _Optional[float] = ..., defender_policy: _Optional[_Union[StartPolicy, _Mapping]] = ..., invader_policy: _Optional[_Union[StartPolicy, _Mapping]] = ..., states: _Optional[int] = ..., sweeps: _Optional[int] = ..., tolerance: _Optional[float] = ...) -> None: ...

class GetSolutionResponse(_message.Message):
    __slots__ = ("solution",)
    SOLUTION_FIELD_NUMBER: _ClassVar[int]
    solution: Solution
    def __init__(self, solution: _Optional[_Union[Solution, _Mapping]] = ...) -> None: ...

class Policy(_message.Message):
    __slots__ = ("id", "name", "game", "role", "algorithm", "reference", "exploitability", "hash", "iterations", "seed", "params_json", "created_at_ms", "exploitability_all_starts", "starts", "reference_version", "note")
    ID_FIELD_NUMBER: _ClassVar[int]
    NAME_FIELD_NUMBER: _ClassVar[int]
    GAME_FIELD_NUMBER: _ClassVar[int]
    ROLE_FIELD_NUMBER: _ClassVar[int]
    ALGORITHM_FIELD_NUMBER: _ClassVar[int]
    REFERENCE_FIELD_NUMBER: _ClassVar[int]
    EXPLOITABILITY_FIELD_NUMBER: _ClassVar[int]
    HASH_FIELD_NUMBER: _ClassVar[int]
    ITERATIONS_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    PARAMS_JSON_FIELD_NUMBER: _ClassVar[int]
    CREATED_AT_MS_FIELD_NUMBER: _ClassVar[int]
    EXPLOITABILITY_ALL_STARTS_FIELD_NUMBER: _ClassVar[int]
    STARTS_FIELD_NUMBER: _ClassVar[int]
    REFERENCE_VERSION_FIELD_NUMBER: _ClassVar[int]
    NOTE_FIELD_NUMBER: _ClassVar[int]
    id: str
    name: str
    game: str
    role: Role
    algorithm: str
    reference: bool
    exploitability: float
    hash: str
    iterations: int
    seed: int
    params_json: str
    created_at_ms: int
    exploitability_all_starts: float
    starts: str
    reference_version: int
    note: str
    def __init__(self, id: _Optional[str] = ..., name: _Optional[str] = ..., game: _Optional[str] = ..., role: _Optional[_Union[Role, str]] = ..., algorithm: _Optional[str] = ..., reference: _Optional[bool] = ..., exploitability: _Optional[float] = ..., hash: _Optional[str] = ..., iterations: _Optional[int] = ..., seed: _Optional[int] = ..., params_json: _Optional[str] = ..., created_at_ms: _Optional[int] = ..., exploitability_all_starts: _Optional[float] = ..., starts: _Optional[str] = ..., reference_version: _Optional[int] = ..., note: _Optional[str] = ...) -> None: ...

class ListPoliciesRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class ListPoliciesResponse(_message.Message):
    __slots__ = ("policies",)
    POLICIES_FIELD_NUMBER: _ClassVar[int]
    policies: _containers.RepeatedCompositeFieldContainer[Policy]
    def __init__(self, policies: _Optional[_Iterable[_Union[Policy, _Mapping]]] = ...) -> None: ...

class GetPolicyRequest(_message.Message):
    __slots__ = ("policy",)
    POLICY_FIELD_NUMBER: _ClassVar[int]
    policy: str
    def __init__(self, policy: _Optional[str] = ...) -> None: ...

class GetPolicyResponse(_message.Message):
    __slots__ = ("policy", "document_json")
    POLICY_FIELD_NUMBER: _ClassVar[int]
    DOCUMENT_JSON_FIELD_NUMBER: _ClassVar[int]
    policy: Policy
    document_json: str
    def __init__(self, policy: _Optional[_Union[Policy, _Mapping]] = ..., document_json: _Optional[str] = ...) -> None: ...

class UploadPolicyRequest(_message.Message):
    __slots__ = ("name", "document_json")
    NAME_FIELD_NUMBER: _ClassVar[int]
    DOCUMENT_JSON_FIELD_NUMBER: _ClassVar[int]
    name: str
    document_json: str
    def __init__(self, name: _Optional[str] = ..., document_json: _Optional[str] = ...) -> None: ...

class UploadPolicyResponse(_message.Message):
    __slots__ = ("policy",)
    POLICY_FIELD_NUMBER: _ClassVar[int]
    policy: Policy
    def __init__(self, policy: _Optional[_Union[Policy, _Mapping]] = ...) -> None: ...

class Learner(_message.Message):
    __slots__ = ("algorithm", "params_json")
    ALGORITHM_FIELD_NUMBER: _ClassVar[int]
    PARAMS_JSON_FIELD_NUMBER: _ClassVar[int]
    algorithm: str
    params_json: str
    def __init__(self, algorithm: _Optional[str] = ..., params_json: _Optional[str] = ...) -> None: ...

class CurvePoint(_message.Message):
    __slots__ = ("iteration", "mean_distance", "capture_rate", "invasion_rate", "truncation_rate", "defender_start", "invader_start", "nash_conv", "nash_conv_all_starts")
    ITERATION_FIELD_NUMBER: _ClassVar[int]
    MEAN_DISTANCE_FIELD_NUMBER: _ClassVar[int]
    CAPTURE_RATE_FIELD_NUMBER: _ClassVar[int]
    INVASION_RATE_FIELD_NUMBER: _ClassVar[int]
    TRUNCATION_RATE_FIELD_NUMBER: _ClassVar[int]
    DEFENDER_START_FIELD_NUMBER: _ClassVar[int]
    INVADER_START_FIELD_NUMBER: _ClassVar[int]
    NASH_CONV_FIELD_NUMBER: _ClassVar[int]
    NASH_CONV_ALL_STARTS_FIELD_NUMBER: _ClassVar[int]
    iteration: int
    mean_distance: float
    capture_rate: float
    invasion_rate: float
    truncation_rate: float
    defender_start: _containers.RepeatedScalarFieldContainer[float]
    invader_start: _containers.RepeatedScalarFieldContainer[float]
    nash_conv: float
    nash_conv_all_starts: float
    def __init__(self, iteration: _Optional[int] = ..., mean_distance: _Optional[float] = ..., capture_rate: _Optional[float] = ..., invasion_rate: _Optional[float] = ..., truncation_rate: _Optional[float] = ..., defender_start: _Optional[_Iterable[float]] = ..., invader_start: _Optional[_Iterable[float]] = ..., nash_conv: _Optional[float] = ..., nash_conv_all_starts: _Optional[float] = ...) -> None: ...

class Training(_message.Message):
    __slots__ = ("id", "status", "game", "defender", "invader", "iterations", "seed", "done", "curve", "defender_policy", "invader_policy", "error", "created_at_ms", "updated_at_ms")
    ID_FIELD_NUMBER: _ClassVar[int]
    STATUS_FIELD_NUMBER: _ClassVar[int]
    GAME_FIELD_NUMBER: _ClassVar[int]
    DEFENDER_FIELD_NUMBER: _ClassVar[int]
    INVADER_FIELD_NUMBER: _ClassVar[int]
    ITERATIONS_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    DONE_FIELD_NUMBER: _ClassVar[int]
    CURVE_FIELD_NUMBER: _ClassVar[int]
    DEFENDER_POLICY_FIELD_NUMBER: _ClassVar[int]
    INVADER_POLICY_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    CREATED_AT_MS_FIELD_NUMBER: _ClassVar[int]
    UPDATED_AT_MS_FIELD_NUMBER: _ClassVar[int]
    id: str
    status: TrainingStatus
    game: str
    defender: Learner
    invader: Learner
    iterations: int
    seed: int
    done: int
    curve: _containers.RepeatedCompositeFieldContainer[CurvePoint]
    defender_policy: str
    invader_policy: str
    error: str
    created_at_ms: int
    updated_at_ms: int
    def __init__(self, id: _Optional[str] = ..., status: _Optional[_Union[TrainingStatus, str]] = ..., game: _Optional[str] = ..., defender: _Optional[_Union[Learner, _Mapping]] = ..., invader: _Optional[_Union[Learner, _Mapping]] = ..., iterations: _Optional[int] = ..., seed: _Optional[int] = ..., done: _Optional[int] = ..., curve: _Optional[_Iterable[_Union[CurvePoint, _Mapping]]] = ..., defender_policy: _Optional[str] = ..., invader_policy: _Optional[str] = ..., error: _Optional[str] = ..., created_at_ms: _Optional[int] = ..., updated_at_ms: _Optional[int] = ...) -> None: ...

class StartTrainingRequest(_message.Message):
    __slots__ = ("game", "defender", "invader", "iterations", "seed", "eval_every", "eval_episodes")
    GAME_FIELD_NUMBER: _ClassVar[int]
    DEFENDER_FIELD_NUMBER: _ClassVar[int]
    INVADER_FIELD_NUMBER: _ClassVar[int]
    ITERATIONS_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    EVAL_EVERY_FIELD_NUMBER: _ClassVar[int]
    EVAL_EPISODES_FIELD_NUMBER: _ClassVar[int]
    game: GameSelector
    defender: Learner
    invader: Learner
    iterations: int
    seed: int
    eval_every: int
    eval_episodes: int
    def __init__(self, game: _Optional[_Union[GameSelector, _Mapping]] = ..., defender: _Optional[_Union[Learner, _Mapping]] = ..., invader: _Optional[_Union[Learner, _Mapping]] = ..., iterations: _Optional[int] = ..., seed: _Optional[int] = ..., eval_every: _Optional[int] = ..., eval_episodes: _Optional[int] = ...) -> None: ...

class StartTrainingResponse(_message.Message):
    __slots__ = ("training", "owner_token")
    TRAINING_FIELD_NUMBER: _ClassVar[int]
    OWNER_TOKEN_FIELD_NUMBER: _ClassVar[int]
    training: Training
    owner_token: str
    def __init__(self, training: _Optional[_Union[Training, _Mapping]] = ..., owner_token: _Optional[str] = ...) -> None: ...

class CancelTrainingRequest(_message.Message):
    __slots__ = ("id",)
    ID_FIELD_NUMBER: _ClassVar[int]
    id: str
    def __init__(self, id: _Optional[str] = ...) -> None: ...

class CancelTrainingResponse(_message.Message):
    __slots__ = ("training",)
    TRAINING_FIELD_NUMBER: _ClassVar[int]
    training: Training
    def __init__(self, training: _Optional[_Union[Training, _Mapping]] = ...) -> None: ...

class GetTrainingRequest(_message.Message):
    __slots__ = ("id",)
    ID_FIELD_NUMBER: _ClassVar[int]
    id: str
    def __init__(self, id: _Optional[str] = ...) -> None: ...

class GetTrainingResponse(_message.Message):
    __slots__ = ("training",)
    TRAINING_FIELD_NUMBER: _ClassVar[int]
    training: Training
    def __init__(self, training: _Optional[_Union[Training, _Mapping]] = ...) -> None: ...

class ListTrainingsRequest(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class ListTrainingsResponse(_message.Message):
    __slots__ = ("trainings",)
    TRAININGS_FIELD_NUMBER: _ClassVar[int]
    trainings: _containers.RepeatedCompositeFieldContainer[Training]
    def __init__(self, trainings: _Optional[_Iterable[_Union[Training, _Mapping]]] = ...) -> None: ...

class WatchTrainingRequest(_message.Message):
    __slots__ = ("id",)
    ID_FIELD_NUMBER: _ClassVar[int]
    id: str
    def __init__(self, id: _Optional[str] = ...) -> None: ...

class WatchTrainingResponse(_message.Message):
    __slots__ = ("training",)
    TRAINING_FIELD_NUMBER: _ClassVar[int]
    training: Training
    def __init__(self, training: _Optional[_Union[Training, _Mapping]] = ...) -> None: ...

class Seat(_message.Message):
    __slots__ = ("remote", "policy")
    class Remote(_message.Message):
        __slots__ = ()
        def __init__(self) -> None: ...
    REMOTE_FIELD_NUMBER: _ClassVar[int]
    POLICY_FIELD_NUMBER: _ClassVar[int]
    remote: Seat.Remote
    policy: str
    def __init__(self, remote: _Optional[_Union[Seat.Remote, _Mapping]] = ..., policy: _Optional[str] = ...) -> None: ...

class Observation(_message.Message):
    __slots__ = ("role", "episode", "step", "invader", "defender", "territory", "state_id", "legal_actions", "done")
    ROLE_FIELD_NUMBER: _ClassVar[int]
    EPISODE_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    INVADER_FIELD_NUMBER: _ClassVar[int]
    DEFENDER_FIELD_NUMBER: _ClassVar[int]
    TERRITORY_FIELD_NUMBER: _ClassVar[int]
    STATE_ID_FIELD_NUMBER: _ClassVar[int]
    LEGAL_ACTIONS_FIELD_NUMBER: _ClassVar[int]
    DONE_FIELD_NUMBER: _ClassVar[int]
    role: Role
    episode: int
    step: int
    invader: Cell
    defender: Cell
    territory: Cell
    state_id: int
    legal_actions: _containers.RepeatedScalarFieldContainer[Action]
    done: bool
    def __init__(self, role: _Optional[_Union[Role, str]] = ..., episode: _Optional[int] = ..., step: _Optional[int] = ..., invader: _Optional[_Union[Cell, _Mapping]] = ..., defender: _Optional[_Union[Cell, _Mapping]] = ..., territory: _Optional[_Union[Cell, _Mapping]] = ..., state_id: _Optional[int] = ..., legal_actions: _Optional[_Iterable[_Union[Action, str]]] = ..., done: _Optional[bool] = ...) -> None: ...

class Outcome(_message.Message):
    __slots__ = ("kind", "distance")
    KIND_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_FIELD_NUMBER: _ClassVar[int]
    kind: OutcomeKind
    distance: int
    def __init__(self, kind: _Optional[_Union[OutcomeKind, str]] = ..., distance: _Optional[int] = ...) -> None: ...

class JointActions(_message.Message):
    __slots__ = ("invader", "defender")
    INVADER_FIELD_NUMBER: _ClassVar[int]
    DEFENDER_FIELD_NUMBER: _ClassVar[int]
    invader: Action
    defender: Action
    def __init__(self, invader: _Optional[_Union[Action, str]] = ..., defender: _Optional[_Union[Action, str]] = ...) -> None: ...

class StepResult(_message.Message):
    __slots__ = ("observation", "reward", "done", "outcome", "actions", "timeouts", "match_status")
    OBSERVATION_FIELD_NUMBER: _ClassVar[int]
    REWARD_FIELD_NUMBER: _ClassVar[int]
    DONE_FIELD_NUMBER: _ClassVar[int]
    OUTCOME_FIELD_NUMBER: _ClassVar[int]
    ACTIONS_FIELD_NUMBER: _ClassVar[int]
    TIMEOUTS_FIELD_NUMBER: _ClassVar[int]
    MATCH_STATUS_FIELD_NUMBER: _ClassVar[int]
    observation: Observation
    reward: float
    done: bool
    outcome: Outcome
    actions: JointActions
    timeouts: _containers.RepeatedScalarFieldContainer[Role]
    match_status: MatchStatus
    def __init__(self, observation: _Optional[_Union[Observation, _Mapping]] = ..., reward: _Optional[float] = ..., done: _Optional[bool] = ..., outcome: _Optional[_Union[Outcome, _Mapping]] = ..., actions: _Optional[_Union[JointActions, _Mapping]] = ..., timeouts: _Optional[_Iterable[_Union[Role, str]]] = ..., match_status: _Optional[_Union[MatchStatus, str]] = ...) -> None: ...

class SeatToken(_message.Message):
    __slots__ = ("role", "token")
    ROLE_FIELD_NUMBER: _ClassVar[int]
    TOKEN_FIELD_NUMBER: _ClassVar[int]
    role: Role
    token: str
    def __init__(self, role: _Optional[_Union[Role, str]] = ..., token: _Optional[str] = ...) -> None: ...

class SeatInfo(_message.Message):
    __slots__ = ("role", "kind", "policy", "policy_id", "timeouts", "consecutive_timeouts", "forfeited")
    class Kind(int, metaclass=_enum_type_wrapper.EnumTypeWrapper):
        __slots__ = ()
        KIND_UNSPECIFIED: _ClassVar[SeatInfo.Kind]
        KIND_REMOTE: _ClassVar[SeatInfo.Kind]
        KIND_POLICY: _ClassVar[SeatInfo.Kind]
    KIND_UNSPECIFIED: SeatInfo.Kind
    KIND_REMOTE: SeatInfo.Kind
    KIND_POLICY: SeatInfo.Kind
    ROLE_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    POLICY_FIELD_NUMBER: _ClassVar[int]
    POLICY_ID_FIELD_NUMBER: _ClassVar[int]
    TIMEOUTS_FIELD_NUMBER: _ClassVar[int]
    CONSECUTIVE_TIMEOUTS_FIELD_NUMBER: _ClassVar[int]
    FORFEITED_FIELD_NUMBER: _ClassVar[int]
    role: Role
    kind: SeatInfo.Kind
    policy: str
    policy_id: str
    timeouts: int
    consecutive_timeouts: int
    forfeited: bool
    def __init__(self, role: _Optional[_Union[Role, str]] = ..., kind: _Optional[_Union[SeatInfo.Kind, str]] = ..., policy: _Optional[str] = ..., policy_id: _Optional[str] = ..., timeouts: _Optional[int] = ..., consecutive_timeouts: _Optional[int] = ..., forfeited: _Optional[bool] = ...) -> None: ...

class Score(_message.Message):
    __slots__ = ("episodes", "captures", "invasions", "truncations", "abandoned", "total_distance", "mean_distance")
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    CAPTURES_FIELD_NUMBER: _ClassVar[int]
    INVASIONS_FIELD_NUMBER: _ClassVar[int]
    TRUNCATIONS_FIELD_NUMBER: _ClassVar[int]
    ABANDONED_FIELD_NUMBER: _ClassVar[int]
    TOTAL_DISTANCE_FIELD_NUMBER: _ClassVar[int]
    MEAN_DISTANCE_FIELD_NUMBER: _ClassVar[int]
    episodes: int
    captures: int
    invasions: int
    truncations: int
    abandoned: int
    total_distance: int
    mean_distance: float
    def __init__(self, episodes: _Optional[int] = ..., captures: _Optional[int] = ..., invasions: _Optional[int] = ..., truncations: _Optional[int] = ..., abandoned: _Optional[int] = ..., total_distance: _Optional[int] = ..., mean_distance: _Optional[float] = ...) -> None: ...

class Match(_message.Message):
    __slots__ = ("id", "status", "game_name", "game_json", "seats", "seed", "move_deadline_ms", "episode", "step", "invader", "defender", "done", "score", "forfeited_by", "created_at_ms", "updated_at_ms", "reproducible", "draw_secret")
    ID_FIELD_NUMBER: _ClassVar[int]
    STATUS_FIELD_NUMBER: _ClassVar[int]
    GAME_NAME_FIELD_NUMBER: _ClassVar[int]
    GAME_JSON_FIELD_NUMBER: _ClassVar[int]
    SEATS_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    MOVE_DEADLINE_MS_FIELD_NUMBER: _ClassVar[int]
    EPISODE_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    INVADER_FIELD_NUMBER: _ClassVar[int]
    DEFENDER_FIELD_NUMBER: _ClassVar[int]
    DONE_FIELD_NUMBER: _ClassVar[int]
    SCORE_FIELD_NUMBER: _ClassVar[int]
    FORFEITED_BY_FIELD_NUMBER: _ClassVar[int]
    CREATED_AT_MS_FIELD_NUMBER: _ClassVar[int]
    UPDATED_AT_MS_FIELD_NUMBER: _ClassVar[int]
    REPRODUCIBLE_FIELD_NUMBER: _ClassVar[int]
    DRAW_SECRET_FIELD_NUMBER: _ClassVar[int]
    id: str
    status: MatchStatus
    game_name: str
    game_json: str
    seats: _containers.RepeatedCompositeFieldContainer[SeatInfo]
    seed: int
    move_deadline_ms: int
    episode: int
    step: int
    invader: Cell
    defender: Cell
    done: bool
    score: Score
    forfeited_by: Role
    created_at_ms: int
    updated_at_ms: int
    reproducible: bool
    draw_secret: str
    def __init__(self, id: _Optional[str] = ..., status: _Optional[_Union[MatchStatus, str]] = ..., game_name: _Optional[str] = ..., game_json: _Optional[str] = ..., seats: _Optional[_Iterable[_Union[SeatInfo, _Mapping]]] = ..., seed: _Optional[int] = ..., move_deadline_ms: _Optional[int] = ..., episode: _Optional[int] = ..., step: _Optional[int] = ..., invader: _Optional[_Union[Cell, _Mapping]] = ..., defender: _Optional[_Union[Cell, _Mapping]] = ..., done: _Optional[bool] = ..., score: _Optional[_Union[Score, _Mapping]] = ..., forfeited_by: _Optional[_Union[Role, str]] = ..., created_at_ms: _Optional[int] = ..., updated_at_ms: _Optional[int] = ..., reproducible: _Optional[bool] = ..., draw_secret: _Optional[str] = ...) -> None: ...

class CreateMatchRequest(_message.Message):
    __slots__ = ("game", "invader", "defender", "seed", "move_deadline_ms", "reproducible")
    GAME_FIELD_NUMBER: _ClassVar[int]
    INVADER_FIELD_NUMBER: _ClassVar[int]
    DEFENDER_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    MOVE_DEADLINE_MS_FIELD_NUMBER: _ClassVar[int]
    REPRODUCIBLE_FIELD_NUMBER: _ClassVar[int]
    game: GameSelector
    invader: Seat
    defender: Seat
    seed: int
    move_deadline_ms: int
    reproducible: bool
    def __init__(self, game: _Optional[_Union[GameSelector, _Mapping]] = ..., invader: _Optional[_Union[Seat, _Mapping]] = ..., defender: _Optional[_Union[Seat, _Mapping]] = ..., seed: _Optional[int] = ..., move_deadline_ms: _Optional[int] = ..., reproducible: _Optional[bool] = ...) -> None: ...

class CreateMatchResponse(_message.Message):
    __slots__ = ("id", "seats", "observation", "observations")
    ID_FIELD_NUMBER: _ClassVar[int]
    SEATS_FIELD_NUMBER: _ClassVar[int]
    OBSERVATION_FIELD_NUMBER: _ClassVar[int]
    OBSERVATIONS_FIELD_NUMBER: _ClassVar[int]
    id: str
    seats: _containers.RepeatedCompositeFieldContainer[SeatToken]
    observation: Observation
    observations: _containers.RepeatedCompositeFieldContainer[Observation]
    def __init__(self, id: _Optional[str] = ..., seats: _Optional[_Iterable[_Union[SeatToken, _Mapping]]] = ..., observation: _Optional[_Union[Observation, _Mapping]] = ..., observations: _Optional[_Iterable[_Union[Observation, _Mapping]]] = ...) -> None: ...

class GetMatchRequest(_message.Message):
    __slots__ = ("id",)
    ID_FIELD_NUMBER: _ClassVar[int]
    id: str
    def __init__(self, id: _Optional[str] = ...) -> None: ...

class GetMatchResponse(_message.Message):
    __slots__ = ("match",)
    MATCH_FIELD_NUMBER: _ClassVar[int]
    match: Match
    def __init__(self, match: _Optional[_Union[Match, _Mapping]] = ...) -> None: ...

class ListMatchesRequest(_message.Message):
    __slots__ = ("limit",)
    LIMIT_FIELD_NUMBER: _ClassVar[int]
    limit: int
    def __init__(self, limit: _Optional[int] = ...) -> None: ...

class ListMatchesResponse(_message.Message):
    __slots__ = ("matches",)
    MATCHES_FIELD_NUMBER: _ClassVar[int]
    matches: _containers.RepeatedCompositeFieldContainer[Match]
    def __init__(self, matches: _Optional[_Iterable[_Union[Match, _Mapping]]] = ...) -> None: ...

class StepRequest(_message.Message):
    __slots__ = ("match_id", "action", "expected_step")
    MATCH_ID_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    EXPECTED_STEP_FIELD_NUMBER: _ClassVar[int]
    match_id: str
    action: Action
    expected_step: int
    def __init__(self, match_id: _Optional[str] = ..., action: _Optional[_Union[Action, str]] = ..., expected_step: _Optional[int] = ...) -> None: ...

class StepResponse(_message.Message):
    __slots__ = ("result",)
    RESULT_FIELD_NUMBER: _ClassVar[int]
    result: StepResult
    def __init__(self, result: _Optional[_Union[StepResult, _Mapping]] = ...) -> None: ...

class ResetRequest(_message.Message):
    __slots__ = ("match_id",)
    MATCH_ID_FIELD_NUMBER: _ClassVar[int]
    match_id: str
    def __init__(self, match_id: _Optional[str] = ...) -> None: ...

class ResetResponse(_message.Message):
    __slots__ = ("observation",)
    OBSERVATION_FIELD_NUMBER: _ClassVar[int]
    observation: Observation
    def __init__(self, observation: _Optional[_Union[Observation, _Mapping]] = ...) -> None: ...

class Move(_message.Message):
    __slots__ = ("invader", "defender", "timeouts")
    INVADER_FIELD_NUMBER: _ClassVar[int]
    DEFENDER_FIELD_NUMBER: _ClassVar[int]
    TIMEOUTS_FIELD_NUMBER: _ClassVar[int]
    invader: Action
    defender: Action
    timeouts: _containers.RepeatedScalarFieldContainer[Role]
    def __init__(self, invader: _Optional[_Union[Action, str]] = ..., defender: _Optional[_Union[Action, str]] = ..., timeouts: _Optional[_Iterable[_Union[Role, str]]] = ...) -> None: ...

class Episode(_message.Message):
    __slots__ = ("number", "invader_start", "defender_start", "moves", "outcome", "distance")
    NUMBER_FIELD_NUMBER: _ClassVar[int]
    INVADER_START_FIELD_NUMBER: _ClassVar[int]
    DEFENDER_START_FIELD_NUMBER: _ClassVar[int]
    MOVES_FIELD_NUMBER: _ClassVar[int]
    OUTCOME_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_FIELD_NUMBER: _ClassVar[int]
    number: int
    invader_start: Cell
    defender_start: Cell
    moves: _containers.RepeatedCompositeFieldContainer[Move]
    outcome: OutcomeKind
    distance: int
    def __init__(self, number: _Optional[int] = ..., invader_start: _Optional[_Union[Cell, _Mapping]] = ..., defender_start: _Optional[_Union[Cell, _Mapping]] = ..., moves: _Optional[_Iterable[_Union[Move, _Mapping]]] = ..., outcome: _Optional[_Union[OutcomeKind, str]] = ..., distance: _Optional[int] = ...) -> None: ...

class ReplayRequest(_message.Message):
    __slots__ = ("id",)
    ID_FIELD_NUMBER: _ClassVar[int]
    id: str
    def __init__(self, id: _Optional[str] = ...) -> None: ...

class ReplayResponse(_message.Message):
    __slots__ = ("id", "game_json", "episodes")
    ID_FIELD_NUMBER: _ClassVar[int]
    GAME_JSON_FIELD_NUMBER: _ClassVar[int]
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    id: str
    game_json: str
    episodes: _containers.RepeatedCompositeFieldContainer[Episode]
    def __init__(self, id: _Optional[str] = ..., game_json: _Optional[str] = ..., episodes: _Optional[_Iterable[_Union[Episode, _Mapping]]] = ...) -> None: ...

class CloseMatchRequest(_message.Message):
    __slots__ = ("id",)
    ID_FIELD_NUMBER: _ClassVar[int]
    id: str
    def __init__(self, id: _Optional[str] = ...) -> None: ...

class CloseMatchResponse(_message.Message):
    __slots__ = ("match",)
    MATCH_FIELD_NUMBER: _ClassVar[int]
    match: Match
    def __init__(self, match: _Optional[_Union[Match, _Mapping]] = ...) -> None: ...

class PlayRequest(_message.Message):
    __slots__ = ("seq", "join", "act", "reset", "close")
    class Join(_message.Message):
        __slots__ = ("match_id", "token")
        MATCH_ID_FIELD_NUMBER: _ClassVar[int]
        TOKEN_FIELD_NUMBER: _ClassVar[int]
        match_id: str
        token: str
        def __init__(self, match_id: _Optional[str] = ..., token: _Optional[str] = ...) -> None: ...
    class Act(_message.Message):
        __slots__ = ("action", "expected_step")
        ACTION_FIELD_NUMBER: _ClassVar[int]
        EXPECTED_STEP_FIELD_NUMBER: _ClassVar[int]
        action: Action
        expected_step: int
        def __init__(self, action: _Optional[_Union[Action, str]] = ..., expected_step: _Optional[int] = ...) -> None: ...
    class Reset(_message.Message):
        __slots__ = ()
        def __init__(self) -> None: ...
    class Close(_message.Message):
        __slots__ = ()
        def __init__(self) -> None: ...
    SEQ_FIELD_NUMBER: _ClassVar[int]
    JOIN_FIELD_NUMBER: _ClassVar[int]
    ACT_FIELD_NUMBER: _ClassVar[int]
    RESET_FIELD_NUMBER: _ClassVar[int]
    CLOSE_FIELD_NUMBER: _ClassVar[int]
    seq: int
    join: PlayRequest.Join
    act: PlayRequest.Act
    reset: PlayRequest.Reset
    close: PlayRequest.Close
    def __init__(self, seq: _Optional[int] = ..., join: _Optional[_Union[PlayRequest.Join, _Mapping]] = ..., act: _Optional[_Union[PlayRequest.Act, _Mapping]] = ..., reset: _Optional[_Union[PlayRequest.Reset, _Mapping]] = ..., close: _Optional[_Union[PlayRequest.Close, _Mapping]] = ...) -> None: ...

class PlayError(_message.Message):
    __slots__ = ("status_code", "code", "message")
    STATUS_CODE_FIELD_NUMBER: _ClassVar[int]
    CODE_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    status_code: int
    code: str
    message: str
    def __init__(self, status_code: _Optional[int] = ..., code: _Optional[str] = ..., message: _Optional[str] = ...) -> None: ...

class PlayResponse(_message.Message):
    __slots__ = ("seq", "joined", "step", "observation", "error", "end")
    class Joined(_message.Message):
        __slots__ = ("role", "observation", "match")
        ROLE_FIELD_NUMBER: _ClassVar[int]
        OBSERVATION_FIELD_NUMBER: _ClassVar[int]
        MATCH_FIELD_NUMBER: _ClassVar[int]
        role: Role
        observation: Observation
        match: Match
        def __init__(self, role: _Optional[_Union[Role, str]] = ..., observation: _Optional[_Union[Observation, _Mapping]] = ..., match: _Optional[_Union[Match, _Mapping]] = ...) -> None: ...
    class End(_message.Message):
        __slots__ = ("status", "match")
        STATUS_FIELD_NUMBER: _ClassVar[int]
        MATCH_FIELD_NUMBER: _ClassVar[int]
        status: MatchStatus
        match: Match
        def __init__(self, status: _Optional[_Union[MatchStatus, str]] = ..., match: _Optional[_Union[Match, _Mapping]] = ...) -> None: ...
    SEQ_FIELD_NUMBER: _ClassVar[int]
    JOINED_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    OBSERVATION_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    END_FIELD_NUMBER: _ClassVar[int]
    seq: int
    joined: PlayResponse.Joined
    step: StepResult
    observation: Observation
    error: PlayError
    end: PlayResponse.End
    def __init__(self, seq: _Optional[int] = ..., joined: _Optional[_Union[PlayResponse.Joined, _Mapping]] = ..., step: _Optional[_Union[StepResult, _Mapping]] = ..., observation: _Optional[_Union[Observation, _Mapping]] = ..., error: _Optional[_Union[PlayError, _Mapping]] = ..., end: _Optional[_Union[PlayResponse.End, _Mapping]] = ...) -> None: ...

class CreateBatchRequest(_message.Message):
    __slots__ = ("game", "role", "opponents", "num_matches", "seed", "record", "reproducible")
    GAME_FIELD_NUMBER: _ClassVar[int]
    ROLE_FIELD_NUMBER: _ClassVar[int]
    OPPONENTS_FIELD_NUMBER: _ClassVar[int]
    NUM_MATCHES_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    RECORD_FIELD_NUMBER: _ClassVar[int]
    REPRODUCIBLE_FIELD_NUMBER: _ClassVar[int]
    game: GameSelector
    role: Role
    opponents: _containers.RepeatedScalarFieldContainer[str]
    num_matches: int
    seed: int
    record: RecordMode
    reproducible: bool
    def __init__(self, game: _Optional[_Union[GameSelector, _Mapping]] = ..., role: _Optional[_Union[Role, str]] = ..., opponents: _Optional[_Iterable[str]] = ..., num_matches: _Optional[int] = ..., seed: _Optional[int] = ..., record: _Optional[_Union[RecordMode, str]] = ..., reproducible: _Optional[bool] = ...) -> None: ...

class Batch(_message.Message):
    __slots__ = ("id", "role", "game_name", "game_json", "match_ids", "opponents", "record", "seed", "actions", "opponent_actions", "open_matches", "steps", "created_at_ms", "reproducible")
    ID_FIELD_NUMBER: _ClassVar[int]
    ROLE_FIELD_NUMBER: _ClassVar[int]
    GAME_NAME_FIELD_NUMBER: _ClassVar[int]
    GAME_JSON_FIELD_NUMBER: _ClassVar[int]
    MATCH_IDS_FIELD_NUMBER: _ClassVar[int]
    OPPONENTS_FIELD_NUMBER: _ClassVar[int]
    RECORD_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    ACTIONS_FIELD_NUMBER: _ClassVar[int]
    OPPONENT_ACTIONS_FIELD_NUMBER: _ClassVar[int]
    OPEN_MATCHES_FIELD_NUMBER: _ClassVar[int]
    STEPS_FIELD_NUMBER: _ClassVar[int]
    CREATED_AT_MS_FIELD_NUMBER: _ClassVar[int]
    REPRODUCIBLE_FIELD_NUMBER: _ClassVar[int]
    id: str
    role: Role
    game_name: str
    game_json: str
    match_ids: _containers.RepeatedScalarFieldContainer[str]
    opponents: _containers.RepeatedScalarFieldContainer[str]
    record: RecordMode
    seed: int
    actions: _containers.RepeatedScalarFieldContainer[Action]
    opponent_actions: _containers.RepeatedScalarFieldContainer[Action]
    open_matches: int
    steps: int
    created_at_ms: int
    reproducible: bool
    def __init__(self, id: _Optional[str] = ..., role: _Optional[_Union[Role, str]] = ..., game_name: _Optional[str] = ..., game_json: _Optional[str] = ..., match_ids: _Optional[_Iterable[str]] = ..., opponents: _Optional[_Iterable[str]] = ..., record: _Optional[_Union[RecordMode, str]] = ..., seed: _Optional[int] = ..., actions: _Optional[_Iterable[_Union[Action, str]]] = ..., opponent_actions: _Optional[_Iterable[_Union[Action, str]]] = ..., open_matches: _Optional[int] = ..., steps: _Optional[int] = ..., created_at_ms: _Optional[int] = ..., reproducible: _Optional[bool] = ...) -> None: ...

class BatchObservations(_message.Message):
    __slots__ = ("entry", "state_id", "episode", "step", "reward", "terminated", "truncated", "outcome", "distance", "opponent_action", "errors")
    ENTRY_FIELD_NUMBER: _ClassVar[int]
    STATE_ID_FIELD_NUMBER: _ClassVar[int]
    EPISODE_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    REWARD_FIELD_NUMBER: _ClassVar[int]
    TERMINATED_FIELD_NUMBER: _ClassVar[int]
    TRUNCATED_FIELD_NUMBER: _ClassVar[int]
    OUTCOME_FIELD_NUMBER: _ClassVar[int]
    DISTANCE_FIELD_NUMBER: _ClassVar[int]
    OPPONENT_ACTION_FIELD_NUMBER: _ClassVar[int]
    ERRORS_FIELD_NUMBER: _ClassVar[int]
    entry: _containers.RepeatedScalarFieldContainer[BatchEntry]
    state_id: _containers.RepeatedScalarFieldContainer[int]
    episode: _containers.RepeatedScalarFieldContainer[int]
    step: _containers.RepeatedScalarFieldContainer[int]
    reward: _containers.RepeatedScalarFieldContainer[float]
    terminated: _containers.RepeatedScalarFieldContainer[bool]
    truncated: _containers.RepeatedScalarFieldContainer[bool]
    outcome: _containers.RepeatedScalarFieldContainer[OutcomeKind]
    distance: _containers.RepeatedScalarFieldContainer[int]
    opponent_action: _containers.RepeatedScalarFieldContainer[int]
    errors: _containers.RepeatedCompositeFieldContainer[BatchMatchError]
    def __init__(self, entry: _Optional[_Iterable[_Union[BatchEntry, str]]] = ..., state_id: _Optional[_Iterable[int]] = ..., episode: _Optional[_Iterable[int]] = ..., step: _Optional[_Iterable[int]] = ..., reward: _Optional[_Iterable[float]] = ..., terminated: _Optional[_Iterable[bool]] = ..., truncated: _Optional[_Iterable[bool]] = ..., outcome: _Optional[_Iterable[_Union[OutcomeKind, str]]] = ..., distance: _Optional[_Iterable[int]] = ..., opponent_action: _Optional[_Iterable[int]] = ..., errors: _Optional[_Iterable[_Union[BatchMatchError, _Mapping]]] = ...) -> None: ...

class BatchMatchError(_message.Message):
    __slots__ = ("index", "code", "message")
    INDEX_FIELD_NUMBER: _ClassVar[int]
    CODE_FIELD_NUMBER: _ClassVar[int]
    MESSAGE_FIELD_NUMBER: _ClassVar[int]
    index: int
    code: str
    message: str
    def __init__(self, index: _Optional[int] = ..., code: _Optional[str] = ..., message: _Optional[str] = ...) -> None: ...

class PlayBatchRequest(_message.Message):
    __slots__ = ("seq", "create", "join", "step", "reset", "close")
    class Join(_message.Message):
        __slots__ = ("batch_id", "token")
        BATCH_ID_FIELD_NUMBER: _ClassVar[int]
        TOKEN_FIELD_NUMBER: _ClassVar[int]
        batch_id: str
        token: str
        def __init__(self, batch_id: _Optional[str] = ..., token: _Optional[str] = ...) -> None: ...
    class Step(_message.Message):
        __slots__ = ("actions",)
        ACTIONS_FIELD_NUMBER: _ClassVar[int]
        actions: _containers.RepeatedScalarFieldContainer[int]
        def __init__(self, actions: _Optional[_Iterable[int]] = ...) -> None: ...
    class Reset(_message.Message):
        __slots__ = ("seed",)
        SEED_FIELD_NUMBER: _ClassVar[int]
        seed: int
        def __init__(self, seed: _Optional[int] = ...) -> None: ...
    class Close(_message.Message):
        __slots__ = ()
        def __init__(self) -> None: ...
    SEQ_FIELD_NUMBER: _ClassVar[int]
    CREATE_FIELD_NUMBER: _ClassVar[int]
    JOIN_FIELD_NUMBER: _ClassVar[int]
    STEP_FIELD_NUMBER: _ClassVar[int]
    RESET_FIELD_NUMBER: _ClassVar[int]
    CLOSE_FIELD_NUMBER: _ClassVar[int]
    seq: int
    create: CreateBatchRequest
    join: PlayBatchRequest.Join
    step: PlayBatchRequest.Step
    reset: PlayBatchRequest.Reset
    close: PlayBatchRequest.Close
    def __init__(self, seq: _Optional[int] = ..., create: _Optional[_Union[CreateBatchRequest, _Mapping]] = ..., join: _Optional[_Union[PlayBatchRequest.Join, _Mapping]] = ..., step: _Optional[_Union[PlayBatchRequest.Step, _Mapping]] = ..., reset: _Optional[_Union[PlayBatchRequest.Reset, _Mapping]] = ..., close: _Optional[_Union[PlayBatchRequest.Close, _Mapping]] = ...) -> None: ...

class PlayBatchResponse(_message.Message):
    __slots__ = ("seq", "opened", "observations", "error", "closed")
    class Opened(_message.Message):
        __slots__ = ("batch", "token", "observations")
        BATCH_FIELD_NUMBER: _ClassVar[int]
        TOKEN_FIELD_NUMBER: _ClassVar[int]
        OBSERVATIONS_FIELD_NUMBER: _ClassVar[int]
        batch: Batch
        token: str
        observations: BatchObservations
        def __init__(self, batch: _Optional[_Union[Batch, _Mapping]] = ..., token: _Optional[str] = ..., observations: _Optional[_Union[BatchObservations, _Mapping]] = ...) -> None: ...
    class Closed(_message.Message):
        __slots__ = ("batch",)
        BATCH_FIELD_NUMBER: _ClassVar[int]
        batch: Batch
        def __init__(self, batch: _Optional[_Union[Batch, _Mapping]] = ...) -> None: ...
    SEQ_FIELD_NUMBER: _ClassVar[int]
    OPENED_FIELD_NUMBER: _ClassVar[int]
    OBSERVATIONS_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    CLOSED_FIELD_NUMBER: _ClassVar[int]
    seq: int
    opened: PlayBatchResponse.Opened
    observations: BatchObservations
    error: PlayError
    closed: PlayBatchResponse.Closed
    def __init__(self, seq: _Optional[int] = ..., opened: _Optional[_Union[PlayBatchResponse.Opened, _Mapping]] = ..., observations: _Optional[_Union[BatchObservations, _Mapping]] = ..., error: _Optional[_Union[PlayError, _Mapping]] = ..., closed: _Optional[_Union[PlayBatchResponse.Closed, _Mapping]] = ...) -> None: ...

class GetBatchRequest(_message.Message):
    __slots__ = ("id",)
    ID_FIELD_NUMBER: _ClassVar[int]
    id: str
    def __init__(self, id: _Optional[str] = ...) -> None: ...

class GetBatchResponse(_message.Message):
    __slots__ = ("batch",)
    BATCH_FIELD_NUMBER: _ClassVar[int]
    batch: Batch
    def __init__(self, batch: _Optional[_Union[Batch, _Mapping]] = ...) -> None: ...

class CloseBatchRequest(_message.Message):
    __slots__ = ("id",)
    ID_FIELD_NUMBER: _ClassVar[int]
    id: str
    def __init__(self, id: _Optional[str] = ...) -> None: ...

class CloseBatchResponse(_message.Message):
    __slots__ = ("batch",)
    BATCH_FIELD_NUMBER: _ClassVar[int]
    batch: Batch
    def __init__(self, batch: _Optional[_Union[Batch, _Mapping]] = ...) -> None: ...

class TournamentEntrant(_message.Message):
    __slots__ = ("name", "policy", "policies", "learner", "remote")
    NAME_FIELD_NUMBER: _ClassVar[int]
    POLICY_FIELD_NUMBER: _ClassVar[int]
    POLICIES_FIELD_NUMBER: _ClassVar[int]
    LEARNER_FIELD_NUMBER: _ClassVar[int]
    REMOTE_FIELD_NUMBER: _ClassVar[int]
    name: str
    policy: str
    policies: PolicyPair
    learner: LearnerEntrant
    remote: RemoteEntrant
    def __init__(self, name: _Optional[str] = ..., policy: _Optional[str] = ..., policies: _Optional[_Union[PolicyPair, _Mapping]] = ..., learner: _Optional[_Union[LearnerEntrant, _Mapping]] = ..., remote: _Optional[_Union[RemoteEntrant, _Mapping]] = ...) -> None: ...

class PolicyPair(_message.Message):
    __slots__ = ("defender", "invader")
    DEFENDER_FIELD_NUMBER: _ClassVar[int]
    INVADER_FIELD_NUMBER: _ClassVar[int]
    defender: str
    invader: str
    def __init__(self, defender: _Optional[str] = ..., invader: _Optional[str] = ...) -> None: ...

class LearnerEntrant(_message.Message):
    __slots__ = ("learner", "iterations", "opponent")
    LEARNER_FIELD_NUMBER: _ClassVar[int]
    ITERATIONS_FIELD_NUMBER: _ClassVar[int]
    OPPONENT_FIELD_NUMBER: _ClassVar[int]
    learner: Learner
    iterations: int
    opponent: PolicyPair
    def __init__(self, learner: _Optional[_Union[Learner, _Mapping]] = ..., iterations: _Optional[int] = ..., opponent: _Optional[_Union[PolicyPair, _Mapping]] = ...) -> None: ...

class RemoteEntrant(_message.Message):
    __slots__ = ()
    def __init__(self) -> None: ...

class CreateTournamentRequest(_message.Message):
    __slots__ = ("game", "episodes", "seed", "move_deadline_ms", "grace_ms", "entrants")
    GAME_FIELD_NUMBER: _ClassVar[int]
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    MOVE_DEADLINE_MS_FIELD_NUMBER: _ClassVar[int]
    GRACE_MS_FIELD_NUMBER: _ClassVar[int]
    ENTRANTS_FIELD_NUMBER: _ClassVar[int]
    game: GameSelector
    episodes: int
    seed: int
    move_deadline_ms: int
    grace_ms: int
    entrants: _containers.RepeatedCompositeFieldContainer[TournamentEntrant]
    def __init__(self, game: _Optional[_Union[GameSelector, _Mapping]] = ..., episodes: _Optional[int] = ..., seed: _Optional[int] = ..., move_deadline_ms: _Optional[int] = ..., grace_ms: _Optional[int] = ..., entrants: _Optional[_Iterable[_Union[TournamentEntrant, _Mapping]]] = ...) -> None: ...

class CreatedEntrant(_message.Message):
    __slots__ = ("name", "kind", "token")
    NAME_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    TOKEN_FIELD_NUMBER: _ClassVar[int]
    name: str
    kind: str
    token: str
    def __init__(self, name: _Optional[str] = ..., kind: _Optional[str] = ..., token: _Optional[str] = ...) -> None: ...

class CreateTournamentResponse(_message.Message):
    __slots__ = ("id", "status", "entrants", "status_enum", "owner_token")
    ID_FIELD_NUMBER: _ClassVar[int]
    STATUS_FIELD_NUMBER: _ClassVar[int]
    ENTRANTS_FIELD_NUMBER: _ClassVar[int]
    STATUS_ENUM_FIELD_NUMBER: _ClassVar[int]
    OWNER_TOKEN_FIELD_NUMBER: _ClassVar[int]
    id: str
    status: str
    entrants: _containers.RepeatedCompositeFieldContainer[CreatedEntrant]
    status_enum: TournamentStatus
    owner_token: str
    def __init__(self, id: _Optional[str] = ..., status: _Optional[str] = ..., entrants: _Optional[_Iterable[_Union[CreatedEntrant, _Mapping]]] = ..., status_enum: _Optional[_Union[TournamentStatus, str]] = ..., owner_token: _Optional[str] = ...) -> None: ...

class GetTournamentRequest(_message.Message):
    __slots__ = ("id",)
    ID_FIELD_NUMBER: _ClassVar[int]
    id: str
    def __init__(self, id: _Optional[str] = ...) -> None: ...

class GetTournamentResponse(_message.Message):
    __slots__ = ("tournament",)
    TOURNAMENT_FIELD_NUMBER: _ClassVar[int]
    tournament: Tournament
    def __init__(self, tournament: _Optional[_Union[Tournament, _Mapping]] = ...) -> None: ...

class ListTournamentsRequest(_message.Message):
    __slots__ = ("limit",)
    LIMIT_FIELD_NUMBER: _ClassVar[int]
    limit: int
    def __init__(self, limit: _Optional[int] = ...) -> None: ...

class ListTournamentsResponse(_message.Message):
    __slots__ = ("tournaments",)
    TOURNAMENTS_FIELD_NUMBER: _ClassVar[int]
    tournaments: _containers.RepeatedCompositeFieldContainer[Tournament]
    def __init__(self, tournaments: _Optional[_Iterable[_Union[Tournament, _Mapping]]] = ...) -> None: ...

class CancelTournamentRequest(_message.Message):
    __slots__ = ("id",)
    ID_FIELD_NUMBER: _ClassVar[int]
    id: str
    def __init__(self, id: _Optional[str] = ...) -> None: ...

class CancelTournamentResponse(_message.Message):
    __slots__ = ("tournament",)
    TOURNAMENT_FIELD_NUMBER: _ClassVar[int]
    tournament: Tournament
    def __init__(self, tournament: _Optional[_Union[Tournament, _Mapping]] = ...) -> None: ...

class WatchTournamentRequest(_message.Message):
    __slots__ = ("id",)
    ID_FIELD_NUMBER: _ClassVar[int]
    id: str
    def __init__(self, id: _Optional[str] = ...) -> None: ...

class WatchTournamentResponse(_message.Message):
    __slots__ = ("tournament", "match_started", "match_finished")
    TOURNAMENT_FIELD_NUMBER: _ClassVar[int]
    MATCH_STARTED_FIELD_NUMBER: _ClassVar[int]
    MATCH_FINISHED_FIELD_NUMBER: _ClassVar[int]
    tournament: Tournament
    match_started: PairingEvent
    match_finished: PairingEvent
    def __init__(self, tournament: _Optional[_Union[Tournament, _Mapping]] = ..., match_started: _Optional[_Union[PairingEvent, _Mapping]] = ..., match_finished: _Optional[_Union[PairingEvent, _Mapping]] = ...) -> None: ...

class PairingEvent(_message.Message):
    __slots__ = ("tournament_id", "pairing", "defender", "invader", "match_id", "episodes", "mean_distance", "forfeited_by", "error")
    TOURNAMENT_ID_FIELD_NUMBER: _ClassVar[int]
    PAIRING_FIELD_NUMBER: _ClassVar[int]
    DEFENDER_FIELD_NUMBER: _ClassVar[int]
    INVADER_FIELD_NUMBER: _ClassVar[int]
    MATCH_ID_FIELD_NUMBER: _ClassVar[int]
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    MEAN_DISTANCE_FIELD_NUMBER: _ClassVar[int]
    FORFEITED_BY_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    tournament_id: str
    pairing: int
    defender: str
    invader: str
    match_id: str
    episodes: int
    mean_distance: float
    forfeited_by: Role
    error: str
    def __init__(self, tournament_id: _Optional[str] = ..., pairing: _Optional[int] = ..., defender: _Optional[str] = ..., invader: _Optional[str] = ..., match_id: _Optional[str] = ..., episodes: _Optional[int] = ..., mean_distance: _Optional[float] = ..., forfeited_by: _Optional[_Union[Role, str]] = ..., error: _Optional[str] = ...) -> None: ...

class Tournament(_message.Message):
    __slots__ = ("id", "status", "game_name", "game_json", "episodes", "seed", "move_deadline_ms", "grace_ms", "done", "total", "nash_distance", "entrants", "defender_standings", "invader_standings", "pairwise", "error", "created_at_ms", "updated_at_ms", "status_enum", "failed")
    ID_FIELD_NUMBER: _ClassVar[int]
    STATUS_FIELD_NUMBER: _ClassVar[int]
    GAME_NAME_FIELD_NUMBER: _ClassVar[int]
    GAME_JSON_FIELD_NUMBER: _ClassVar[int]
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    SEED_FIELD_NUMBER: _ClassVar[int]
    MOVE_DEADLINE_MS_FIELD_NUMBER: _ClassVar[int]
    GRACE_MS_FIELD_NUMBER: _ClassVar[int]
    DONE_FIELD_NUMBER: _ClassVar[int]
    TOTAL_FIELD_NUMBER: _ClassVar[int]
    NASH_DISTANCE_FIELD_NUMBER: _ClassVar[int]
    ENTRANTS_FIELD_NUMBER: _ClassVar[int]
    DEFENDER_STANDINGS_FIELD_NUMBER: _ClassVar[int]
    INVADER_STANDINGS_FIELD_NUMBER: _ClassVar[int]
    PAIRWISE_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    CREATED_AT_MS_FIELD_NUMBER: _ClassVar[int]
    UPDATED_AT_MS_FIELD_NUMBER: _ClassVar[int]
    STATUS_ENUM_FIELD_NUMBER: _ClassVar[int]
    FAILED_FIELD_NUMBER: _ClassVar[int]
    id: str
    status: str
    game_name: str
    game_json: str
    episodes: int
    seed: int
    move_deadline_ms: int
    grace_ms: int
    done: int
    total: int
    nash_distance: float
    entrants: _containers.RepeatedCompositeFieldContainer[EntrantInfo]
    defender_standings: _containers.RepeatedCompositeFieldContainer[StandingRow]
    invader_standings: _containers.RepeatedCompositeFieldContainer[StandingRow]
    pairwise: _containers.RepeatedCompositeFieldContainer[PairwiseRow]
    error: str
    created_at_ms: int
    updated_at_ms: int
    status_enum: TournamentStatus
    failed: int
    def __init__(self, id: _Optional[str] = ..., status: _Optional[str] = ..., game_name: _Optional[str] = ..., game_json: _Optional[str] = ..., episodes: _Optional[int] = ..., seed: _Optional[int] = ..., move_deadline_ms: _Optional[int] = ..., grace_ms: _Optional[int] = ..., done: _Optional[int] = ..., total: _Optional[int] = ..., nash_distance: _Optional[float] = ..., entrants: _Optional[_Iterable[_Union[EntrantInfo, _Mapping]]] = ..., defender_standings: _Optional[_Iterable[_Union[StandingRow, _Mapping]]] = ..., invader_standings: _Optional[_Iterable[_Union[StandingRow, _Mapping]]] = ..., pairwise: _Optional[_Iterable[_Union[PairwiseRow, _Mapping]]] = ..., error: _Optional[str] = ..., created_at_ms: _Optional[int] = ..., updated_at_ms: _Optional[int] = ..., status_enum: _Optional[_Union[TournamentStatus, str]] = ..., failed: _Optional[int] = ...) -> None: ...

class EntrantInfo(_message.Message):
    __slots__ = ("name", "kind", "defender_policy", "invader_policy", "connected", "defender_exploitability", "invader_exploitability")
    NAME_FIELD_NUMBER: _ClassVar[int]
    KIND_FIELD_NUMBER: _ClassVar[int]
    DEFENDER_POLICY_FIELD_NUMBER: _ClassVar[int]
    INVADER_POLICY_FIELD_NUMBER: _ClassVar[int]
    CONNECTED_FIELD_NUMBER: _ClassVar[int]
    DEFENDER_EXPLOITABILITY_FIELD_NUMBER: _ClassVar[int]
    INVADER_EXPLOITABILITY_FIELD_NUMBER: _ClassVar[int]
    name: str
    kind: str
    defender_policy: str
    invader_policy: str
    connected: bool
    defender_exploitability: float
    invader_exploitability: float
    def __init__(self, name: _Optional[str] = ..., kind: _Optional[str] = ..., defender_policy: _Optional[str] = ..., invader_policy: _Optional[str] = ..., connected: _Optional[bool] = ..., defender_exploitability: _Optional[float] = ..., invader_exploitability: _Optional[float] = ...) -> None: ...

class StandingRow(_message.Message):
    __slots__ = ("name", "episodes", "mean_distance", "ci95_low", "ci95_high", "capture_rate", "invasion_rate", "truncation_rate", "timeouts", "forfeits", "rating", "rating_se", "exploitability")
    NAME_FIELD_NUMBER: _ClassVar[int]
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    MEAN_DISTANCE_FIELD_NUMBER: _ClassVar[int]
    CI95_LOW_FIELD_NUMBER: _ClassVar[int]
    CI95_HIGH_FIELD_NUMBER: _ClassVar[int]
    CAPTURE_RATE_FIELD_NUMBER: _ClassVar[int]
    INVASION_RATE_FIELD_NUMBER: _ClassVar[int]
    TRUNCATION_RATE_FIELD_NUMBER: _ClassVar[int]
    TIMEOUTS_FIELD_NUMBER: _ClassVar[int]
    FORFEITS_FIELD_NUMBER: _ClassVar[int]
    RATING_FIELD_NUMBER: _ClassVar[int]
    RATING_SE_FIELD_NUMBER: _ClassVar[int]
    EXPLOITABILITY_FIELD_NUMBER: _ClassVar[int]
    name: str
    episodes: int
    mean_distance: float
    ci95_low: float
    ci95_high: float
    capture_rate: float
    invasion_rate: float
    truncation_rate: float
    timeouts: int
    forfeits: int
    rating: float
    rating_se: float
    exploitability: float
    def __init__(self, name: _Optional[str] = ..., episodes: _Optional[int] = ..., mean_distance: _Optional[float] = ..., ci95_low: _Optional[float] = ..., ci95_high: _Optional[float] = ..., capture_rate: _Optional[float] = ..., invasion_rate: _Optional[float] = ..., truncation_rate: _Optional[float] = ..., timeouts: _Optional[int] = ..., forfeits: _Optional[int] = ..., rating: _Optional[float] = ..., rating_se: _Optional[float] = ..., exploitability: _Optional[float] = ...) -> None: ...

class PairwiseRow(_message.Message):
    __slots__ = ("defender", "mean_distance")
    DEFENDER_FIELD_NUMBER: _ClassVar[int]
    MEAN_DISTANCE_FIELD_NUMBER: _ClassVar[int]
    defender: str
    mean_distance: _containers.RepeatedCompositeFieldContainer[OptionalDouble]
    def __init__(self, defender: _Optional[str] = ..., mean_distance: _Optional[_Iterable[_Union[OptionalDouble, _Mapping]]] = ...) -> None: ...

class OptionalDouble(_message.Message):
    __slots__ = ("value",)
    VALUE_FIELD_NUMBER: _ClassVar[int]
    value: float
    def __init__(self, value: _Optional[float] = ...) -> None: ...

class CompeteRequest(_message.Message):
    __slots__ = ("join", "move")
    JOIN_FIELD_NUMBER: _ClassVar[int]
    MOVE_FIELD_NUMBER: _ClassVar[int]
    join: CompeteJoin
    move: CompeteMove
    def __init__(self, join: _Optional[_Union[CompeteJoin, _Mapping]] = ..., move: _Optional[_Union[CompeteMove, _Mapping]] = ...) -> None: ...

class CompeteJoin(_message.Message):
    __slots__ = ("tournament_id", "token")
    TOURNAMENT_ID_FIELD_NUMBER: _ClassVar[int]
    TOKEN_FIELD_NUMBER: _ClassVar[int]
    tournament_id: str
    token: str
    def __init__(self, tournament_id: _Optional[str] = ..., token: _Optional[str] = ...) -> None: ...

class CompeteMove(_message.Message):
    __slots__ = ("match_id", "turn", "action")
    MATCH_ID_FIELD_NUMBER: _ClassVar[int]
    TURN_FIELD_NUMBER: _ClassVar[int]
    ACTION_FIELD_NUMBER: _ClassVar[int]
    match_id: str
    turn: int
    action: Action
    def __init__(self, match_id: _Optional[str] = ..., turn: _Optional[int] = ..., action: _Optional[_Union[Action, str]] = ...) -> None: ...

class CompeteResponse(_message.Message):
    __slots__ = ("joined", "match_started", "turn", "match_ended", "tournament_ended")
    JOINED_FIELD_NUMBER: _ClassVar[int]
    MATCH_STARTED_FIELD_NUMBER: _ClassVar[int]
    TURN_FIELD_NUMBER: _ClassVar[int]
    MATCH_ENDED_FIELD_NUMBER: _ClassVar[int]
    TOURNAMENT_ENDED_FIELD_NUMBER: _ClassVar[int]
    joined: CompeteJoined
    match_started: CompeteMatchStarted
    turn: CompeteTurn
    match_ended: CompeteMatchEnded
    tournament_ended: CompeteTournamentEnded
    def __init__(self, joined: _Optional[_Union[CompeteJoined, _Mapping]] = ..., match_started: _Optional[_Union[CompeteMatchStarted, _Mapping]] = ..., turn: _Optional[_Union[CompeteTurn, _Mapping]] = ..., match_ended: _Optional[_Union[CompeteMatchEnded, _Mapping]] = ..., tournament_ended: _Optional[_Union[CompeteTournamentEnded, _Mapping]] = ...) -> None: ...

class CompeteJoined(_message.Message):
    __slots__ = ("tournament_id", "entrant")
    TOURNAMENT_ID_FIELD_NUMBER: _ClassVar[int]
    ENTRANT_FIELD_NUMBER: _ClassVar[int]
    tournament_id: str
    entrant: str
    def __init__(self, tournament_id: _Optional[str] = ..., entrant: _Optional[str] = ...) -> None: ...

class CompeteMatchStarted(_message.Message):
    __slots__ = ("match_id", "role", "opponent", "episodes", "move_deadline_ms", "pairing")
    MATCH_ID_FIELD_NUMBER: _ClassVar[int]
    ROLE_FIELD_NUMBER: _ClassVar[int]
    OPPONENT_FIELD_NUMBER: _ClassVar[int]
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    MOVE_DEADLINE_MS_FIELD_NUMBER: _ClassVar[int]
    PAIRING_FIELD_NUMBER: _ClassVar[int]
    match_id: str
    role: Role
    opponent: str
    episodes: int
    move_deadline_ms: int
    pairing: int
    def __init__(self, match_id: _Optional[str] = ..., role: _Optional[_Union[Role, str]] = ..., opponent: _Optional[str] = ..., episodes: _Optional[int] = ..., move_deadline_ms: _Optional[int] = ..., pairing: _Optional[int] = ...) -> None: ...

class CompeteTurn(_message.Message):
    __slots__ = ("match_id", "turn", "observation", "last", "error")
    MATCH_ID_FIELD_NUMBER: _ClassVar[int]
    TURN_FIELD_NUMBER: _ClassVar[int]
    OBSERVATION_FIELD_NUMBER: _ClassVar[int]
    LAST_FIELD_NUMBER: _ClassVar[int]
    ERROR_FIELD_NUMBER: _ClassVar[int]
    match_id: str
    turn: int
    observation: Observation
    last: StepResult
    error: str
    def __init__(self, match_id: _Optional[str] = ..., turn: _Optional[int] = ..., observation: _Optional[_Union[Observation, _Mapping]] = ..., last: _Optional[_Union[StepResult, _Mapping]] = ..., error: _Optional[str] = ...) -> None: ...

class CompeteMatchEnded(_message.Message):
    __slots__ = ("match_id", "status", "episodes", "mean_distance", "last")
    MATCH_ID_FIELD_NUMBER: _ClassVar[int]
    STATUS_FIELD_NUMBER: _ClassVar[int]
    EPISODES_FIELD_NUMBER: _ClassVar[int]
    MEAN_DISTANCE_FIELD_NUMBER: _ClassVar[int]
    LAST_FIELD_NUMBER: _ClassVar[int]
    match_id: str
    status: MatchStatus
    episodes: int
    mean_distance: float
    last: StepResult
    def __init__(self, match_id: _Optional[str] = ..., status: _Optional[_Union[MatchStatus, str]] = ..., episodes: _Optional[int] = ..., mean_distance: _Optional[float] = ..., last: _Optional[_Union[StepResult, _Mapping]] = ...) -> None: ...

class CompeteTournamentEnded(_message.Message):
    __slots__ = ("tournament_id", "status", "status_enum")
    TOURNAMENT_ID_FIELD_NUMBER: _ClassVar[int]
    STATUS_FIELD_NUMBER: _ClassVar[int]
    STATUS_ENUM_FIELD_NUMBER: _ClassVar[int]
    tournament_id: str
    status: str
    status_enum: TournamentStatus
    def __init__(self, tournament_id: _Optional[str] = ..., status: _Optional[str] = ..., status_enum: _Optional[_Union[TournamentStatus, str]] = ...) -> None: ...
