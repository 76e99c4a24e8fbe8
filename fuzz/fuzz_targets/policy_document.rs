//! The policy document (`POST /v1/policies`, `territory policy` files): any bytes either
//! read as a policy checked against its game or are refused with an error, never a panic;
//! a policy that reads writes a document that reads back to the same content hash.
#![no_main]

use libfuzzer_sys::fuzz_target;
use territory::policy::Policy;

fuzz_target!(|data: &[u8]| {
    let Ok(text) = std::str::from_utf8(data) else {
        return;
    };
    let Ok(policy) = Policy::from_json(text) else {
        return;
    };
    let written = policy.to_json().to_string();
    let again = Policy::from_json(&written).expect("a policy's own document reads back");
    assert_eq!(again.content_hash(), policy.content_hash());
});
