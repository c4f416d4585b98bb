//! Any text as a network's `tracks.geojson`: a network or a one-line error, never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    if let Ok(text) = std::str::from_utf8(data) {
        if let Ok(network) = msas_track::network::Network::from_geojson(text, "fuzz") {
            let _ = network.check();
        }
    }
});
