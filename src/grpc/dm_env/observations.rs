//! What the server sends a dm_env_rpc client: the specs of a seat (its action and its
//! observations, by UID) and the observations a step answers with, as typed tensors.

use std::collections::HashMap;

use crate::app::views::Observation;
use crate::game::{Action, GameSpec, Role};

use super::super::dm_pb::{self as dm, tensor::Payload, tensor_spec};

/// The UID of the one action, `action`.
pub(crate) const ACTION: u64 = 1;

/// The observations, by UID: name, shape, dtype.
pub(super) const OBSERVATIONS: [(u64, &str); 7] = [
    (1, "invader"),
    (2, "defender"),
    (3, "territory"),
    (4, "state_id"),
    (5, "legal_actions"),
    (6, "reward"),
    (7, "discount"),
];

fn int32s(v: Vec<i32>) -> tensor_spec::Value {
    tensor_spec::Value {
        payload: Some(tensor_spec::value::Payload::Int32s(
            dm::tensor::Int32Array { array: v },
        )),
    }
}

fn spec(
    name: &str,
    shape: Vec<i32>,
    dtype: dm::DataType,
    bounds: Option<(i32, i32)>,
) -> dm::TensorSpec {
    dm::TensorSpec {
        name: name.into(),
        shape,
        dtype: dtype.into(),
        min: bounds.map(|(lo, _)| int32s(vec![lo])),
        max: bounds.map(|(_, hi)| int32s(vec![hi])),
    }
}

/// The specs of `role`'s seat in `game`.
pub(crate) fn specs(game: &GameSpec, role: Role) -> dm::ActionObservationSpecs {
    let n = game.actions(role).len() as i32;
    let cell_max = i32::from(game.width().max(game.height())) - 1;
    // State ids are dense over both players' cells (see the game core).
    let cells = i64::from(game.width()) * i64::from(game.height());
    let state_max = i32::try_from(cells * cells - 1).unwrap_or(i32::MAX);
    let actions = HashMap::from([(
        ACTION,
        spec("action", vec![], dm::DataType::Int32, Some((0, n - 1))),
    )]);
    let observations = OBSERVATIONS
        .iter()
        .map(|&(uid, name)| {
            let s = match name {
                "invader" | "defender" | "territory" => {
                    spec(name, vec![2], dm::DataType::Int32, Some((0, cell_max)))
                }
                "state_id" => spec(name, vec![], dm::DataType::Int32, Some((0, state_max))),
                "legal_actions" => spec(name, vec![n], dm::DataType::Bool, None),
                _ => spec(name, vec![], dm::DataType::Double, None),
            };
            (uid, s)
        })
        .collect();
    dm::ActionObservationSpecs {
        actions,
        observations,
    }
}

/// What a step answers with, before it is cut to the requested UIDs.
pub(crate) struct Seen<'a> {
    /// The seat's observation.
    pub observation: &'a Observation,
    /// The seat's reward for the step.
    pub reward: f64,
    /// 0 at a terminal step, else 1.
    pub discount: f64,
}

pub(super) fn int32_tensor(v: Vec<i32>, shape: Vec<i32>) -> dm::Tensor {
    dm::Tensor {
        payload: Some(Payload::Int32s(dm::tensor::Int32Array { array: v })),
        shape,
    }
}

fn double(v: f64) -> dm::Tensor {
    dm::Tensor {
        payload: Some(Payload::Doubles(dm::tensor::DoubleArray { array: vec![v] })),
        shape: vec![],
    }
}

/// The requested observations.
pub(crate) fn observations(
    requested: &[u64],
    seen: &Seen<'_>,
    actions: &[Action],
) -> HashMap<u64, dm::Tensor> {
    let o = seen.observation;
    let cell = |c: crate::game::Cell| int32_tensor(vec![c.x.into(), c.y.into()], vec![2]);
    requested
        .iter()
        .filter_map(|&uid| {
            let t = match uid {
                1 => cell(o.invader),
                2 => cell(o.defender),
                3 => cell(o.territory),
                4 => int32_tensor(vec![i32::try_from(o.state_id).unwrap_or(i32::MAX)], vec![]),
                5 => dm::Tensor {
                    payload: Some(Payload::Bools(dm::tensor::BoolArray {
                        array: actions
                            .iter()
                            .map(|a| o.legal_actions.contains(a))
                            .collect(),
                    })),
                    shape: vec![actions.len() as i32],
                },
                6 => double(seen.reward),
                7 => double(seen.discount),
                _ => return None,
            };
            Some((uid, t))
        })
        .collect()
}
