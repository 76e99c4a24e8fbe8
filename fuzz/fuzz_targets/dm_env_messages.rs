//! One dm_env_rpc `EnvironmentRequest` of the `Process` stream: any bytes either decode and
//! are read as the session reads them (settings, requested observations and the action's
//! tensor, its shape checked against its payload) or are refused with an error, never a
//! panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use territory::grpc::inbound;

fuzz_target!(|data: &[u8]| {
    let _ = inbound::dm_env(data);
});
