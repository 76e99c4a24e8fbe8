//! One message of the gRPC `Play` and `Compete` streams: any bytes either decode and are
//! read as the handlers read them (the action checked against the `Action` values) or are
//! refused with an error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use territory::grpc::inbound;

fuzz_target!(|data: &[u8]| {
    let _ = inbound::play(data);
    let _ = inbound::compete(data);
});
