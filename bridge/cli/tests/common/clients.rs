//! The controllers in other languages, built or found for a test: the C library's examples
//! compiled with the system compiler against the `libhandsim_c.so` cargo built beside the test,
//! the MATLAB/Octave gateway built with Octave's `mkoctfile --mex`, and a Python 3 that has the
//! Python client's dependencies.
//!
//! Without the tool each one needs, a helper says so on stderr and returns `None` (the test
//! passes), except under `CI=true`, where it fails with the reason.

use std::path::{Path, PathBuf};
use std::process::Command;

/// `clients/c`.
pub fn clients_c() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../clients/c")
}

/// `clients/matlab`.
pub fn clients_matlab() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../clients/matlab")
}

/// `clients/python`.
pub fn clients_python() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("../../clients/python")
}

/// `why` on stderr (the test is skipped), or a failure under `CI=true`.
fn unavailable(why: &str) {
    assert!(std::env::var("CI").as_deref() != Ok("true"), "CI: {why}");
    eprintln!("SKIPPED: {why}");
}

/// The directory of the `libhandsim_c.so` built with this test: cargo builds a dependency's
/// cdylib beside the test executable, in `target/debug/deps`.
pub fn library_dir() -> PathBuf {
    let deps = std::env::current_exe().unwrap().parent().unwrap().to_path_buf();
    assert!(
        deps.join("libhandsim_c.so").is_file(),
        "no libhandsim_c.so in {} (handsim-c is a dev-dependency of this crate: cargo builds it there)",
        deps.display()
    );
    deps
}

/// The gains of `scenarios/demo-disc-grasp-hold.toml`, as `joint_pd.c` takes them.
pub const JOINT_PD_GAINS: [&str; 2] = ["5.0", "0.02"];

/// `examples/joint_pd.c` compiled into `dir` ⇒ the executable, or `None` without a C compiler
/// outside CI.
pub fn joint_pd(dir: &Path) -> Option<PathBuf> {
    compile("cc", "joint_pd.c", "c11", dir)
}

/// `compiler` with `-Wall -Werror` and no floating-point contraction, `source` (of
/// `clients/c/examples`) ⇒ an executable in `out` linked to libhandsim_c.so, or `None` when there
/// is no such compiler outside CI.
pub fn compile(compiler: &str, source: &str, standard: &str, out: &Path) -> Option<PathBuf> {
    if Command::new(compiler).arg("--version").output().is_err() {
        unavailable(&format!(
            "no C/C++ compiler `{compiler}` on PATH: the C library's examples cannot be built"
        ));
        return None;
    }
    let lib = library_dir();
    let exe = out.join(Path::new(source).file_stem().unwrap());
    let output = Command::new(compiler)
        .arg(format!("-std={standard}"))
        .args(["-Wall", "-Wextra", "-Werror", "-O2", "-ffp-contract=off", "-I"])
        .arg(clients_c().join("include"))
        .arg(clients_c().join("examples").join(source))
        .arg("-L")
        .arg(&lib)
        .arg(format!("-Wl,-rpath,{}", lib.display()))
        .args(["-lhandsim_c", "-o"])
        .arg(&exe)
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "{compiler} {source}:\n{}",
        String::from_utf8_lossy(&output.stderr)
    );
    Some(exe)
}

/// `clients/matlab/handsim_mex.c` built with Octave's `mkoctfile --mex` into `dir` against
/// libhandsim_c.so, or `None` without Octave outside CI.
pub fn octave_mex(dir: &Path) -> Option<()> {
    let missing = ["octave", "mkoctfile"]
        .into_iter()
        .find(|tool| Command::new(tool).arg("--version").output().is_err());
    if let Some(tool) = missing {
        unavailable(&format!(
            "no `{tool}` on PATH (Debian: octave, liboctave-dev): the Octave client cannot be built"
        ));
        return None;
    }
    std::fs::create_dir_all(dir).unwrap();
    let lib = library_dir();
    let output = Command::new("mkoctfile")
        .arg("--mex")
        .env("CFLAGS", "-Wall -Wextra -Werror -O2 -ffp-contract=off -fPIC")
        .arg(format!("-I{}", clients_c().join("include").display()))
        .arg(clients_matlab().join("handsim_mex.c"))
        .arg(format!("-L{}", lib.display()))
        .arg(format!("-Wl,-rpath,{}", lib.display()))
        .args(["-lhandsim_c", "-o"])
        .arg(dir.join("handsim_mex.mex"))
        .output()
        .unwrap();
    assert!(
        output.status.success(),
        "mkoctfile --mex handsim_mex.c:\n{}{}",
        String::from_utf8_lossy(&output.stdout),
        String::from_utf8_lossy(&output.stderr)
    );
    Some(())
}

/// The Octave command line that runs paper 000's orientation law (`clients/matlab/examples`)
/// with the gateway of `mex_dir`, as controller `id` of the plant at `endpoint`.
pub fn octave_paper000(mex_dir: &Path, endpoint: &str, session: &str, id: &str, credentials: &str) -> Vec<String> {
    let matlab = clients_matlab();
    let script = format!(
        "addpath('{}', '{}', '{}'); run_paper000_orientation('{endpoint}', '{session}', '{id}', '{credentials}')",
        matlab.display(),
        matlab.join("examples").display(),
        mex_dir.display(),
    );
    [
        "octave",
        "--no-gui",
        "--no-window-system",
        "--norc",
        "--quiet",
        "--eval",
        &script,
    ]
    .map(String::from)
    .into()
}

/// `python3` if it imports the Python client's dependencies (`zenoh`, `msgpack`), else `None`
/// outside CI. Run it with [`python_path`] in `PYTHONPATH` for the client of this checkout.
pub fn python() -> Option<&'static str> {
    let found = Command::new("python3")
        .args(["-c", "import zenoh, msgpack"])
        .output()
        .map(|o| o.status.success());
    if found.unwrap_or(false) {
        Some("python3")
    } else {
        unavailable("no python3 with eclipse-zenoh and msgpack (pip install eclipse-zenoh==1.10.2 msgpack)");
        None
    }
}

/// `PYTHONPATH` with the Python client of this checkout first.
pub fn python_path() -> String {
    match std::env::var("PYTHONPATH") {
        Ok(path) if !path.is_empty() => format!("{}:{path}", clients_python().display()),
        _ => clients_python().display().to_string(),
    }
}
