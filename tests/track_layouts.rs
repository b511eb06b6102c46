//! Layouts beyond the built-in circuits: a figure-eight whose center line
//! crosses itself, a track given by sparse points, a hairpin; and tracks
//! too small or degenerate to race on, refused with a message naming the
//! point.

mod layouts;

use std::path::PathBuf;

fn data_file(name: &str) -> PathBuf {
    PathBuf::from(env!("CARGO_MANIFEST_DIR"))
        .join("tests/data")
        .join(name)
}

#[test]
fn the_layout_files_are_what_the_generator_makes() {
    for (name, track) in layouts::all() {
        let text = serde_json::to_string(&track).unwrap() + "\n";
        let path = data_file(name);
        if std::env::var_os("RACELINE_WRITE_LAYOUTS").is_some() {
            std::fs::write(&path, &text).unwrap();
        }
        let stored = std::fs::read_to_string(&path).unwrap();
        assert!(stored == text, "{name} differs from the generator's");
    }
}
