//! The game spec JSON (`POST /v1/solutions`, `game` in match, training and tournament
//! requests): any bytes either parse into a valid spec or are refused with an error, never
//! a panic; a spec that parses builds its game, and its JSON form reads back to itself.
#![no_main]

use libfuzzer_sys::fuzz_target;
use territory::game::{Game, GameSpec};

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(spec) = GameSpec::from_json(text) else {
        return;
    };
    let again = GameSpec::from_value(spec.to_json()).expect("a spec's own JSON reads back");
    assert_eq!(again, spec);
    let game = Game::new(spec);
    assert!(game.num_states() > 0);
});
