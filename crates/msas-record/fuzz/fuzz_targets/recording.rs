//! Any bytes as a recording: opening it and reading every message of every topic either
//! works or is an error, never a panic or an allocation the file's own size does not back.
#![no_main]

use libfuzzer_sys::fuzz_target;

fuzz_target!(|data: &[u8]| {
    let path = std::env::temp_dir().join(format!("msas-fuzz-{}.mcap", std::process::id()));
    if std::fs::write(&path, data).is_err() {
        return;
    }
    if let Ok(mut recording) = msas_mcap::Recording::open(&path) {
        let _ = recording.array_config();
        let topics: Vec<String> = recording.topics().into_iter().map(|t| t.topic).collect();
        let refs: Vec<&str> = topics.iter().map(String::as_str).collect();
        if let Ok(mut messages) = recording.raw_messages(&refs) {
            while let Ok(Some(_)) = messages.next_raw() {}
        }
    }
});
