//! Learning curves as CSV: the one format `territory train` and the reproduction write.

use crate::game::{Game, Role};
use crate::learn::CurvePoint;

/// The curve as CSV, one row per test: the iteration, the mean terminal distance, the
/// capture, invasion and truncation rates, then (when the game has a fixed start) each
/// role's probability of every action at the start, defender first (`defender_up`, ...),
/// and, when the tests were exact, NashConv from the start and over every start.
pub fn curve_csv(game: &Game, curve: &[CurvePoint]) -> String {
    let mut head = vec![
        "iteration".to_string(),
        "mean_distance".into(),
        "capture_rate".into(),
        "invasion_rate".into(),
        "truncation_rate".into(),
    ];
    let exact = curve.iter().any(|p| p.nash_conv.is_some());
    if game.start_state().is_some() {
        for role in [Role::Defender, Role::Invader] {
            for a in game.spec().actions(role) {
                head.push(format!("{role}_{}", a.name()));
            }
        }
    }
    if exact {
        head.push("nash_conv".into());
        head.push("nash_conv_all_starts".into());
    }
    let mut out = head.join(",") + "\n";
    for p in curve {
        let mut row = vec![
            p.iteration.to_string(),
            format!("{:.6}", p.mean_distance),
            format!("{:.6}", p.capture_rate),
            format!("{:.6}", p.invasion_rate),
            format!("{:.6}", p.truncation_rate),
        ];
        row.extend(
            p.defender_start
                .iter()
                .chain(&p.invader_start)
                .map(|x| format!("{x:.6}")),
        );
        if exact {
            for x in [p.nash_conv, p.nash_conv_all_starts] {
                row.push(x.map(|x| format!("{x:.6}")).unwrap_or_default());
            }
        }
        out += &(row.join(",") + "\n");
    }
    out
}

#[cfg(test)]
mod tests {
    use super::*;
    use crate::game::preset;

    #[test]
    fn one_row_per_test_with_the_start_policies_of_both_roles() {
        // paper-2x2: the defender moves up or left, the invader down or right (GAME.md).
        let game = Game::new(preset("paper-2x2").unwrap());
        let point = CurvePoint {
            iteration: 500,
            mean_distance: 0.25,
            capture_rate: 0.75,
            invasion_rate: 0.25,
            truncation_rate: 0.0,
            defender_start: vec![0.5, 0.5],
            invader_start: vec![1.0 / 3.0, 2.0 / 3.0],
            nash_conv: None,
            nash_conv_all_starts: None,
        };
        assert_eq!(
            curve_csv(&game, std::slice::from_ref(&point)),
            "iteration,mean_distance,capture_rate,invasion_rate,truncation_rate,\
             defender_up,defender_left,invader_down,invader_right\n\
             500,0.250000,0.750000,0.250000,0.000000,0.500000,0.500000,0.333333,0.666667\n"
        );
        // Exact tests add the two NashConv columns.
        let exact = CurvePoint {
            nash_conv: Some(0.125),
            nash_conv_all_starts: Some(0.25),
            ..point
        };
        let csv = curve_csv(&game, &[exact]);
        assert!(
            csv.lines()
                .next()
                .unwrap()
                .ends_with(",nash_conv,nash_conv_all_starts"),
            "{csv}"
        );
        assert!(
            csv.lines().nth(1).unwrap().ends_with(",0.125000,0.250000"),
            "{csv}"
        );
    }
}
