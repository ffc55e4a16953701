//! The C ABI's argument checks and messages, called as C would (no plant needed): every
//! pointer is checked, every refusal has a status and a message that names the problem.

use std::ffi::{c_char, CStr};
use std::ptr::{null, null_mut};

use handsim_c::*;

fn last_error() -> String {
    // SAFETY: never NULL, NUL-terminated, valid until the next failing call on this thread.
    unsafe { CStr::from_ptr(handsim_last_error_message()) }
        .to_str()
        .unwrap()
        .to_string()
}

fn open(
    endpoint: Option<&CStr>,
    config: Option<&CStr>,
    credentials: Option<&CStr>,
    timeout_s: f64,
) -> (HandsimStatus, String, *mut HandsimController) {
    let ptr = |s: Option<&CStr>| s.map_or(null(), CStr::as_ptr);
    // Not NULL before the call: a failing open must set it to NULL.
    let mut controller = std::ptr::dangling_mut::<HandsimController>();
    // SAFETY: NUL-terminated strings or NULL, a writable output.
    let status = unsafe {
        handsim_open(
            ptr(endpoint),
            ptr(config),
            null(),
            null(),
            ptr(credentials),
            timeout_s,
            &mut controller,
        )
    };
    (status, last_error(), controller)
}

#[test]
fn open_refuses_what_it_cannot_use_and_says_why() {
    let endpoint = Some(c"tcp/127.0.0.1:7447");
    for (status, said, what) in [
        (
            open(None, None, None, 1.0),
            "neither endpoint nor zenoh_config_file",
            "no bus",
        ),
        (
            open(endpoint, Some(c"z.json5"), None, 1.0),
            "both endpoint and zenoh_config_file",
            "two buses",
        ),
        (
            open(None, Some(c"z.json5"), Some(c"c.toml"), 1.0),
            "credentials_file is for an endpoint",
            "credentials with a file",
        ),
        (open(endpoint, None, None, 0.0), "start_timeout_s is 0", "no time"),
        (open(endpoint, None, None, f64::NAN), "start_timeout_s is NaN", "NaN"),
    ] {
        let (status, message, controller) = status;
        assert_eq!(status, HandsimStatus::InvalidArgument, "{what}: {message}");
        assert!(message.contains(said), "{what}: {message}");
        assert!(controller.is_null(), "{what}: the output is set to NULL");
    }
    let (status, message, _) = open(Some(c"127.0.0.1:7447"), None, None, 1.0);
    assert_eq!(status, HandsimStatus::Config, "{message}");
    assert!(message.contains("PROTOCOL/HOST:PORT"), "{message}");
    let (status, message, _) = open(None, Some(c"/nonexistent/zenoh.json5"), None, 1.0);
    assert_eq!(status, HandsimStatus::Config, "{message}");
    assert!(message.contains("/nonexistent/zenoh.json5"), "{message}");
    // SAFETY: a NULL output is refused before anything is written.
    let status = unsafe {
        handsim_open(
            c"tcp/127.0.0.1:1".as_ptr(),
            null(),
            null(),
            null(),
            null(),
            1.0,
            null_mut(),
        )
    };
    assert_eq!(status, HandsimStatus::InvalidArgument);
    assert!(last_error().contains("controller (the output) is NULL"));
    let bad_utf8: &[u8] = b"tcp/\xff:1\0";
    let (status, message, _) = open(Some(CStr::from_bytes_with_nul(bad_utf8).unwrap()), None, None, 1.0);
    assert_eq!(status, HandsimStatus::InvalidArgument);
    assert!(message.contains("endpoint is not UTF-8"), "{message}");
}

#[test]
fn a_null_handle_is_refused_by_every_call() {
    let mut state = std::mem::MaybeUninit::<HandsimState>::uninit();
    let mut description = std::mem::MaybeUninit::<HandsimDescription>::uninit();
    let mut summary = HandsimSummary::default();
    // SAFETY: NULL handles are refused; the outputs are writable.
    unsafe {
        assert_eq!(
            handsim_next_state(null_mut(), 0.0, state.as_mut_ptr()),
            HandsimStatus::InvalidArgument
        );
        assert_eq!(last_error(), "the controller handle is NULL");
        let torques = [0.0];
        assert_eq!(
            handsim_send_command(null_mut(), 0, torques.as_ptr(), 1, null(), null(), 0),
            HandsimStatus::InvalidArgument
        );
        assert_eq!(
            handsim_describe(null(), description.as_mut_ptr()),
            HandsimStatus::InvalidArgument
        );
        assert_eq!(handsim_summary(null(), &mut summary), HandsimStatus::InvalidArgument);
        assert!(handsim_finger_name(null(), 0).is_null());
        assert!(handsim_joint_name(null(), 0).is_null());
        assert_eq!(handsim_finger_joint_count(null(), 0), 0);
        assert_eq!(handsim_close(null_mut()), HandsimStatus::Ok, "closing NULL is a no-op");
    }
}

#[test]
fn statuses_have_names() {
    let name = |status: i32| -> &'static str {
        // SAFETY: a static string.
        unsafe { CStr::from_ptr(handsim_status_name(status) as *const c_char) }
            .to_str()
            .unwrap()
    };
    assert_eq!(name(HandsimStatus::Ok as i32), "ok");
    assert_eq!(name(HandsimStatus::Finished as i32), "finished");
    assert_eq!(name(HandsimStatus::PlantGone as i32), "plant_gone");
    assert_eq!(name(HandsimStatus::InvalidArgument as i32), "invalid_argument");
    assert_eq!(name(HandsimStatus::Internal as i32), "internal");
    assert_eq!(name(-1), "unknown");
    assert_eq!(name(10), "unknown");
    assert_eq!(handsim_schema_version(), handsim_schemas::SCHEMA_VERSION);
}
