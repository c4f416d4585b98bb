//! The committed simulated captures are what the generator makes today.
#![allow(clippy::unwrap_used)]

use msas_sim::{fixtures, simulate_to_dir};

#[test]
fn committed_sim_captures_match_the_generator() {
    let root = std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../testdata/sim");
    for (name, scenario, options) in fixtures::committed() {
        let dir = tempfile::tempdir().unwrap();
        let (written, _) = simulate_to_dir(&scenario, &options, dir.path()).unwrap();
        for file in [Some(written.capture), Some(written.truth), written.poses]
            .into_iter()
            .flatten()
        {
            let file_name = file.file_name().unwrap().to_owned();
            let committed = std::fs::read(root.join(name).join(&file_name)).unwrap_or_else(|e| {
                panic!("testdata/sim/{name}/{file_name:?}: {e}; run `cargo xtask testdata`")
            });
            assert!(
                std::fs::read(&file).unwrap() == committed,
                "testdata/sim/{name}/{file_name:?} is out of date: run `cargo xtask testdata`"
            );
        }
    }
}
