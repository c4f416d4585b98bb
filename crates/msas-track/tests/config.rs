//! The tracker's settings file: what `docs/tracker.toml` documents is what the tracker uses,
//! a file changes only what it names, and a bad setting is refused with its key.

use msas_track::config::TrackerConfig;

fn documented() -> String {
    let path = concat!(env!("CARGO_MANIFEST_DIR"), "/../../docs/tracker.toml");
    std::fs::read_to_string(path).expect("docs/tracker.toml")
}

#[test]
fn the_documented_settings_file_holds_every_key_at_its_default() {
    let text = documented();
    assert_eq!(
        TrackerConfig::from_toml(&text).unwrap(),
        TrackerConfig::default()
    );
    // Every key the tracker has is written out in the file (not left to its default).
    let written: toml::Table = toml::from_str(&text).unwrap();
    let all: toml::Table = toml::from_str(&TrackerConfig::default().to_toml()).unwrap();
    for (section, keys) in &all {
        let keys = keys.as_table().unwrap();
        let in_file = written[section].as_table().unwrap();
        for key in keys.keys() {
            assert!(
                in_file.contains_key(key),
                "docs/tracker.toml lacks {section}.{key}"
            );
        }
        assert_eq!(
            in_file.len(),
            keys.len(),
            "[{section}] of docs/tracker.toml"
        );
    }
    assert_eq!(written.len(), all.len());
}

#[test]
fn a_file_changes_only_the_keys_it_names() {
    let config =
        TrackerConfig::from_toml("[field]\nwindow_m = 40.0\n\n[gnss]\nsigma_m = 4\n").unwrap();
    let mut expected = TrackerConfig::default();
    expected.field.window_m = 40.0;
    expected.gnss.sigma_m = 4.0;
    assert_eq!(config, expected);
    assert_eq!(
        TrackerConfig::from_toml("").unwrap(),
        TrackerConfig::default()
    );
}

#[test]
fn the_settings_written_out_read_back_the_same() {
    let mut config = TrackerConfig::default();
    config.search.decoys = 128;
    config.field.gain_range = [0.5, 2.0];
    assert_eq!(TrackerConfig::from_toml(&config.to_toml()).unwrap(), config);
}

fn refused(text: &str) -> String {
    let error = TrackerConfig::from_toml(text)
        .expect_err("the settings are refused")
        .to_string();
    assert!(!error.contains('\n'), "one line: {error:?}");
    error
}

#[test]
fn a_misspelt_key_or_section_is_refused_with_its_name() {
    let error = refused("[field]\nwindow = 40.0\n");
    assert!(
        error.contains("window") && error.contains("line 2"),
        "{error}"
    );
    let error = refused("[feild]\nwindow_m = 40.0\n");
    assert!(error.contains("feild"), "{error}");
}

#[test]
fn a_value_of_the_wrong_kind_or_range_is_refused_with_its_key() {
    let error = refused("[field]\nwindow_m = \"long\"\n");
    assert!(
        error.contains("line 2") && error.contains("string"),
        "{error}"
    );
    assert!(refused("[gnss]\nsigma_m = -1.0\n").contains("gnss.sigma_m"));
    assert!(refused("[status]\nlocked = 1.5\n").contains("status.locked"));
    assert!(refused("[field]\nupdate_m = 50.0\n").contains("field.update_m"));
    assert!(refused("[search]\nmin_speed_mps = 0.1\n").contains("search.min_speed_mps"));
    assert!(refused("[field]\ngain_range = [1.2, 1.6]\n").contains("field.gain_range"));
    assert!(refused("[search]\ndecoy_every = 0\n").contains("search.decoy_every"));
}
