//! Any bytes as `map.json`: parsed and checked as `Map::load` does, then indexed; an error,
//! never a panic.
#![no_main]

use libfuzzer_sys::fuzz_target;
use msas_track::map::MapFile;

fuzz_target!(|data: &[u8]| {
    if let Ok(mut file) = serde_json::from_slice::<MapFile>(data) {
        if file.check().is_ok() {
            file.network.index();
        }
    }
});
