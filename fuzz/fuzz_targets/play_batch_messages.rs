//! One message of the gRPC `PlayBatch` stream: any bytes either decode and are read as the
//! session reads them (a `create` into the use case's request, its game spec included) or
//! are refused with an error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use territory::grpc::inbound;

fuzz_target!(|data: &[u8]| {
    let _ = inbound::play_batch(data);
});
