//! What a dm_env_rpc client sends, read into the use cases' types: world and join
//! settings, the action a step carries, the observation UIDs it asks for. Every check the
//! protocol asks of a server (dtype, shape, bounds, unknown UIDs and setting names) is
//! made here, with `invalid_setting` / `invalid_tensor`; so is the check that a tensor's
//! shape agrees with its payload ([`elements`]). What the server sends back is
//! [`super::observations`].

use std::collections::HashMap;

use crate::app::{AppError, CreateWorld, ErrorCode, GameInput, Opponent};
use crate::game::{GameSpec, Role};

use super::super::dm_pb::{self as dm, tensor::Payload};
use super::observations::{ACTION, OBSERVATIONS};

fn bad_setting(message: impl Into<String>) -> AppError {
    AppError::invalid(ErrorCode::InvalidSetting, message)
}

fn bad_tensor(message: impl Into<String>) -> AppError {
    AppError::invalid(ErrorCode::InvalidTensor, message)
}

/// How many values a tensor's payload holds.
fn payload_len(t: &dm::Tensor) -> usize {
    match &t.payload {
        None => 0,
        Some(Payload::Floats(a)) => a.array.len(),
        Some(Payload::Doubles(a)) => a.array.len(),
        Some(Payload::Int8s(a)) => a.array.len(),
        Some(Payload::Int32s(a)) => a.array.len(),
        Some(Payload::Int64s(a)) => a.array.len(),
        Some(Payload::Uint8s(a)) => a.array.len(),
        Some(Payload::Uint32s(a)) => a.array.len(),
        Some(Payload::Uint64s(a)) => a.array.len(),
        Some(Payload::Bools(a)) => a.array.len(),
        Some(Payload::Strings(a)) => a.array.len(),
        Some(Payload::Protos(a)) => a.array.len(),
    }
}

/// `n` values, in words.
fn values(n: usize) -> String {
    if n == 1 {
        "1 value".into()
    } else {
        format!("{n} values")
    }
}

/// How many elements `t` holds, by the protocol's rules for its shape: an empty shape is
/// a scalar (one element), one `-1` dimension is inferred from the payload, and a single
/// value with a non-empty shape is broadcast to it; otherwise the shape's product must be
/// the payload's length. A shape that disagrees with the payload is refused with a message
/// naming both.
fn elements(t: &dm::Tensor) -> Result<usize, String> {
    let (shape, n) = (&t.shape, payload_len(t));
    let disagree = |what: String| {
        format!(
            "shape {shape:?} ({what}) disagrees with the payload's {}",
            values(n)
        )
    };
    if shape.iter().any(|&d| d < -1) || shape.iter().filter(|&&d| d == -1).count() > 1 {
        return Err(format!(
            "shape {shape:?} is not a shape: its dimensions are sizes, and at most one is -1 \
             (inferred); the payload holds {}",
            values(n)
        ));
    }
    let known = shape
        .iter()
        .filter(|&&d| d >= 0)
        .try_fold(1usize, |product, &d| product.checked_mul(d as usize))
        .ok_or_else(|| disagree("more elements than any payload holds".into()))?;
    if shape.contains(&-1) {
        return if known > 0 && n % known == 0 {
            Ok(n)
        } else {
            Err(disagree(format!("a multiple of {known} elements")))
        };
    }
    match n {
        _ if n == known => Ok(n),
        1 if !shape.is_empty() => Ok(known),
        _ => Err(disagree(format!(
            "{known} element{}",
            if known == 1 { "" } else { "s" }
        ))),
    }
}

/// Checks that setting `name` is one value (its shape and payload agree, and give one
/// element).
fn one_value(name: &str, t: &dm::Tensor) -> Result<(), AppError> {
    match elements(t) {
        Ok(1) => Ok(()),
        Ok(k) => Err(bad_setting(format!(
            "setting `{name}` is one value; got shape {:?} ({k} elements from a payload of {})",
            t.shape,
            values(payload_len(t))
        ))),
        Err(m) => Err(bad_setting(format!("setting `{name}`: {m}"))),
    }
}

/// The one string of a scalar string setting.
fn text(name: &str, t: &dm::Tensor) -> Result<String, AppError> {
    one_value(name, t)?;
    match &t.payload {
        Some(Payload::Strings(s)) if s.array.len() == 1 => Ok(s.array[0].clone()),
        _ => Err(bad_setting(format!("setting `{name}` must be one string"))),
    }
}

/// The one integer of a scalar integer setting (any integer dtype).
fn integer(name: &str, t: &dm::Tensor) -> Result<i128, AppError> {
    one_value(name, t)?;
    let one = |v: Vec<i128>| match v.as_slice() {
        [x] => Ok(*x),
        _ => Err(bad_setting(format!("setting `{name}` must be one integer"))),
    };
    match &t.payload {
        Some(Payload::Int32s(a)) => one(a.array.iter().map(|&x| x.into()).collect()),
        Some(Payload::Int64s(a)) => one(a.array.iter().map(|&x| x.into()).collect()),
        Some(Payload::Uint32s(a)) => one(a.array.iter().map(|&x| x.into()).collect()),
        Some(Payload::Uint64s(a)) => one(a.array.iter().map(|&x| x.into()).collect()),
        _ => Err(bad_setting(format!("setting `{name}` must be one integer"))),
    }
}

fn non_negative(name: &str, t: &dm::Tensor) -> Result<u64, AppError> {
    u64::try_from(integer(name, t)?)
        .map_err(|_| bad_setting(format!("setting `{name}` must be a non-negative integer")))
}

/// A `CreateWorld`'s settings: `preset`, `game`, `opponent`, `seed`, `reproducible`,
/// `move_deadline_ms`.
pub(crate) fn create_settings(
    settings: &HashMap<String, dm::Tensor>,
) -> Result<CreateWorld, AppError> {
    let mut req = CreateWorld::default();
    let mut names: Vec<&String> = settings.keys().collect();
    names.sort();
    if settings.contains_key("preset") && settings.contains_key("game") {
        return Err(bad_setting("set `preset` or `game`, not both"));
    }
    for name in names {
        let t = &settings[name];
        match name.as_str() {
            "preset" => req.game = GameInput::Preset(text(name, t)?),
            "game" => {
                let spec = GameSpec::from_json(&text(name, t)?).map_err(|e| {
                    AppError::invalid(ErrorCode::InvalidSpec, format!("`game`: {e}"))
                })?;
                req.game = GameInput::Spec(spec);
            }
            "opponent" => {
                let o = text(name, t)?;
                req.opponent = match o.as_str() {
                    "remote" => Opponent::Remote,
                    "" => return Err(bad_setting("setting `opponent` is empty")),
                    _ => Opponent::Policy(o),
                };
            }
            "seed" => req.seed = Some(non_negative(name, t)?),
            // An integer, 0 or 1: the opponent's moves draw from the seed too.
            "reproducible" => {
                req.reproducible = match non_negative(name, t)? {
                    0 => false,
                    1 => true,
                    _ => return Err(bad_setting("setting `reproducible` must be 0 or 1")),
                }
            }
            "move_deadline_ms" => req.move_deadline_ms = Some(non_negative(name, t)?),
            other => {
                return Err(bad_setting(format!(
                    "unknown setting {other:?}; CreateWorld takes preset, game, opponent, seed, reproducible and move_deadline_ms"
                )));
            }
        }
    }
    Ok(req)
}

/// A `JoinWorld`'s settings: `role` (`invader` or `defender`).
pub(crate) fn join_settings(
    settings: &HashMap<String, dm::Tensor>,
) -> Result<Option<Role>, AppError> {
    let mut role = None;
    for (name, t) in settings {
        match name.as_str() {
            "role" => {
                role = Some(match text(name, t)?.as_str() {
                    "invader" => Role::Invader,
                    "defender" => Role::Defender,
                    other => {
                        return Err(bad_setting(format!(
                            "setting `role` must be \"invader\" or \"defender\", got {other:?}"
                        )));
                    }
                })
            }
            other => {
                return Err(bad_setting(format!(
                    "unknown setting {other:?}; JoinWorld takes role"
                )));
            }
        }
    }
    Ok(role)
}

/// Refuses any setting (`Reset`, `ResetWorld` take none).
pub(crate) fn no_settings(
    call: &str,
    settings: &HashMap<String, dm::Tensor>,
) -> Result<(), AppError> {
    match settings.keys().min() {
        Some(name) => Err(bad_setting(format!(
            "unknown setting {name:?}; {call} takes no settings"
        ))),
        None => Ok(()),
    }
}

/// The action index a step's `actions` carry for a seat with `n` actions; `None` when the
/// step carries none.
pub(crate) fn action_index(
    actions: &HashMap<u64, dm::Tensor>,
    n: usize,
) -> Result<Option<usize>, AppError> {
    if let Some(uid) = actions.keys().copied().filter(|&u| u != ACTION).min() {
        return Err(bad_tensor(format!(
            "no action has UID {uid}; the one action, `action`, has UID {ACTION}"
        )));
    }
    let Some(t) = actions.get(&ACTION) else {
        return Ok(None);
    };
    elements(t).map_err(|m| bad_tensor(format!("`action`: {m}")))?;
    if !t.shape.is_empty() {
        return Err(bad_tensor(format!(
            "`action` is a scalar (shape []); got shape {:?} with a payload of {}",
            t.shape,
            values(payload_len(t))
        )));
    }
    // An empty shape that agrees with the payload holds one value.
    let value = match &t.payload {
        Some(Payload::Int32s(a)) if a.array.len() == 1 => a.array[0],
        _ => {
            return Err(bad_tensor("`action` must be an int32 tensor (dtype INT32)"));
        }
    };
    usize::try_from(value)
        .ok()
        .filter(|&i| i < n)
        .map(Some)
        .ok_or_else(|| {
            bad_tensor(format!(
                "`action` must be between 0 and {}, got {value}",
                n - 1
            ))
        })
}

/// Checks the requested UIDs (before anything is played).
pub(crate) fn check_requested(requested: &[u64]) -> Result<(), AppError> {
    match requested
        .iter()
        .find(|u| !OBSERVATIONS.iter().any(|(uid, _)| uid == *u))
    {
        Some(uid) => Err(bad_tensor(format!(
            "no observation has UID {uid}; the observations' UIDs are 1 to {}",
            OBSERVATIONS.len()
        ))),
        None => Ok(()),
    }
}

#[cfg(test)]
mod tests {
    use super::super::observations::int32_tensor;
    use super::*;

    fn ints(n: usize, shape: &[i32]) -> dm::Tensor {
        int32_tensor(vec![0; n], shape.to_vec())
    }

    #[test]
    fn a_shape_agrees_with_its_payload_by_the_protocols_rules() {
        let agree: [(&[i32], usize, usize); 9] = [
            (&[], 1, 1),
            (&[3], 3, 3),
            (&[2, 3], 6, 6),
            (&[3], 1, 3),
            (&[2, 2], 1, 4),
            (&[-1], 5, 5),
            (&[2, -1], 4, 4),
            (&[0], 0, 0),
            (&[1, 1], 1, 1),
        ];
        for (shape, n, want) in agree {
            assert_eq!(elements(&ints(n, shape)), Ok(want), "{shape:?} with {n}");
        }
        let disagree: [(&[i32], usize); 8] = [
            (&[], 0),
            (&[], 2),
            (&[3], 2),
            (&[2, 2], 3),
            (&[2, -1], 3),
            (&[0, -1], 0),
            (&[-1, -1], 2),
            (&[-2], 1),
        ];
        for (shape, n) in disagree {
            let m = elements(&ints(n, shape)).expect_err("refused");
            assert!(
                m.contains(&format!("{shape:?}")) && m.contains(&values(n)),
                "{shape:?} with {n}: {m}"
            );
        }
        let huge = elements(&ints(2, &[i32::MAX, i32::MAX, i32::MAX])).expect_err("refused");
        assert!(huge.contains("2 values"), "{huge}");
    }
}
