//! `include/handsim.h` is the header cbindgen generates from `src/lib.rs`: a change of the ABI
//! that is not in the checked-in header fails here, with the lines that differ and the
//! command that updates it.

use std::path::Path;

const UPDATE: &str = "HANDSIM_UPDATE_HEADER=1 cargo test -p handsim-c --test header";

#[test]
fn the_checked_in_header_is_the_generated_one() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR"));
    let config = cbindgen::Config::from_file(dir.join("cbindgen.toml")).unwrap();
    let mut generated = Vec::new();
    cbindgen::Builder::new()
        .with_config(config)
        .with_src(dir.join("src/lib.rs"))
        .generate()
        .expect("cbindgen reads src/lib.rs")
        .write(&mut generated);
    let generated = String::from_utf8(generated).unwrap();
    let path = dir.join("include/handsim.h");
    if std::env::var_os("HANDSIM_UPDATE_HEADER").is_some() {
        std::fs::write(&path, &generated).unwrap();
    }
    let checked_in = std::fs::read_to_string(&path).unwrap_or_default();
    let differences = line_differences(&checked_in, &generated);
    assert!(
        differences.is_empty(),
        "{} is not the header src/lib.rs generates (update it with `{UPDATE}`):\n{}",
        path.display(),
        differences.join("\n")
    );
}

/// The lines that differ, as `line N: - checked in / + generated` (at most 40).
fn line_differences(checked_in: &str, generated: &str) -> Vec<String> {
    let (old, new): (Vec<&str>, Vec<&str>) = (checked_in.lines().collect(), generated.lines().collect());
    (0..old.len().max(new.len()))
        .filter(|&i| old.get(i) != new.get(i))
        .take(40)
        .map(|i| {
            format!(
                "line {}:\n  - {}\n  + {}",
                i + 1,
                old.get(i).unwrap_or(&"(none)"),
                new.get(i).unwrap_or(&"(none)")
            )
        })
        .collect()
}

#[test]
fn differences_name_their_lines() {
    assert_eq!(line_differences("a\nb\n", "a\nb\n"), Vec::<String>::new());
    assert_eq!(
        line_differences("a\nb\n", "a\nc\nd\n"),
        ["line 2:\n  - b\n  + c", "line 3:\n  - (none)\n  + d"]
    );
}
