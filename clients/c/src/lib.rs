//! # handsim-c
//!
//! The C library for controllers: a C ABI (`include/handsim.h`, generated from this file by
//! cbindgen) over [`handsim_bus::client::ControllerClient`], the same protocol implementation
//! as `handsim controller`, so that C, C++, Julia (`ccall`), MATLAB and Octave controllers need
//! no Zenoh of their own.
//!
//! ```c
//! HandsimController *c;
//! if (handsim_open("tcp/127.0.0.1:7447", NULL, "default", "pd", NULL, 30.0, &c) != HANDSIM_STATUS_OK) …
//! HandsimState s;
//! while (handsim_next_state(c, -1.0, &s) == HANDSIM_STATUS_OK) {
//!     /* s.takeover: reset the law */ … handsim_send_command(c, s.k, tau, n, NULL, NULL, 0);
//! }
//! handsim_close(c);
//! ```
//!
//! Nothing unwinds across the boundary: every function catches panics
//! ([`HandsimStatus::Internal`]) and checks every pointer ([`HandsimStatus::InvalidArgument`]).
//! Thread safety: one handle is used by one thread at a time; handles are independent; the
//! last error message is per thread.

use std::cell::RefCell;
use std::ffi::{c_char, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::PathBuf;
use std::time::Duration;

use handsim_bus::client::{check_schema_version, ClientOptions, ControllerClient, Next};
use handsim_bus::zenoh::{Session, Wait};
use handsim_bus::{BusConfig, BusError, Role};
use handsim_schemas::{FinishReason, ObjectKind, Space, State, SCHEMA_VERSION};

/// What a call of this library returns.
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HandsimStatus {
    /// Done: the output arguments are filled.
    Ok = 0,
    /// The plant finished the run (`handsim_last_error_message` names how: `completed`,
    /// `aborted: …`, `plant error: …`). Close the handle.
    Finished = 1,
    /// Nothing arrived within the timeout (the description at open, a state in
    /// `handsim_next_state`). Not final: the call may be repeated.
    Timeout = 2,
    /// The plant's process left without finishing the run. Final: close the handle.
    PlantGone = 3,
    /// The plant rejected one of this controller's commands for a reason that ends its run
    /// (`duplicate_id`: another process drives this id; `no_token`, `wrong_length`,
    /// `non_finite`, `undecodable`). Final: close the handle.
    Rejected = 4,
    /// The plant does not speak this library's protocol (schema version), or a message
    /// could not be encoded.
    Protocol = 5,
    /// A null pointer, a bad string, a non-finite torque, a command for a state not given,
    /// a wrong number of torques…: nothing was done.
    InvalidArgument = 6,
    /// The bus configuration: a Zenoh config file, the endpoint, the credentials file.
    Config = 7,
    /// Zenoh failed (the session could not open or connect, a publication failed).
    Bus = 8,
    /// A bug in this library (a panic, caught): the message says where.
    Internal = 9,
}

/// The space a plant lives in (the description's `space`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HandsimSpace {
    /// Papers 000/001: the x–y plane, angles about z; states fill the planar object fields.
    Planar = 0,
    /// Paper 002: states fill the `object_*_3d` fields.
    Spatial = 1,
}

/// The grasped object (the description's `object`).
#[repr(C)]
#[derive(Debug, Clone, Copy, PartialEq, Eq)]
pub enum HandsimObject {
    None = 0,
    Disc = 1,
    Pivoted = 2,
    Slab = 3,
    Sphere = 4,
}

/// The plant's description. The strings stay valid until `handsim_close`.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct HandsimDescription {
    pub schema_version: u32,
    /// Simulation time between two states (torques are held over it).
    pub control_period_ns: u64,
    /// The length of `q_rad`, `qdot_rad_per_s` and of every command's torques.
    pub joint_count: u32,
    pub finger_count: u32,
    pub space: HandsimSpace,
    pub object: HandsimObject,
    /// States carry the object position (planar: `object_position_m`; 3-D: position and
    /// velocity).
    pub object_position_sensor: bool,
    /// States carry the object angle and angular velocity (3-D: orientation and angular
    /// velocity).
    pub object_angle_sensor: bool,
    /// The scenario's name.
    pub scenario: *const c_char,
    /// The plant's random id of this run (every state carries it).
    pub instance: *const c_char,
}

/// A state to answer. `q_rad` and `qdot_rad_per_s` point to `joint_count` values owned by the
/// handle, valid until the next `handsim_next_state` or `handsim_close`. An optional value
/// is meaningful only when its `has_…` flag is true (it is 0 otherwise).
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct HandsimState {
    /// Step index (0: the initial state); answer with the same `k`.
    pub k: u64,
    /// Simulation time, `k·control_period_ns`.
    pub time_ns: u64,
    /// This controller (re)became the active one at this state: reset the law's memory
    /// (filters, previous samples, a target taken from the first posture) before answering.
    pub takeover: bool,
    pub joint_count: u32,
    /// All joint angles, finger after finger in model order.
    pub q_rad: *const f64,
    /// All joint velocities.
    pub qdot_rad_per_s: *const f64,
    /// Planar: object centre (disc, slab) or pivot.
    pub has_object_position: bool,
    pub object_position_m: [f64; 2],
    /// Planar: object angle, counter-clockwise.
    pub has_object_angle: bool,
    pub object_angle_rad: f64,
    pub has_object_angular_velocity: bool,
    pub object_angular_velocity_rad_per_s: f64,
    /// 3-D: centre of the object in the world frame.
    pub has_object_position_3d: bool,
    pub object_position_in_world_m: [f64; 3],
    pub has_object_velocity_3d: bool,
    pub object_velocity_in_world_m_per_s: [f64; 3],
    /// 3-D: unit quaternion `[w, x, y, z]`, object frame to world.
    pub has_object_orientation_3d: bool,
    pub object_orientation_wxyz: [f64; 4],
    pub has_object_angular_velocity_3d: bool,
    pub object_angular_velocity_in_world_rad_per_s: [f64; 3],
}

/// What the controller did and ignored so far.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct HandsimSummary {
    /// Commands sent.
    pub answered: u64,
    /// Times this controller became the active one.
    pub takeovers: u64,
    /// States addressed to another controller.
    pub standby_states: u64,
    /// States of another plant instance (ignored).
    pub foreign_states: u64,
    /// States already answered or older than one seen (ignored).
    pub stale_states: u64,
    pub undecodable_states: u64,
    /// Rejections of its own commands that did not end the run (`wrong_step`, `not_active`).
    pub rejected: u64,
}

/// An open controller: its Zenoh session and the protocol's state. Opaque.
pub struct HandsimController {
    client: ControllerClient,
    session: Session,
    strings: DescriptionStrings,
    /// The last state handed out (what `HandsimState`'s pointers point into).
    state: Option<Box<State>>,
    /// The signals of the command being sent, reused.
    signals: Vec<(String, f64)>,
    /// A final outcome (finished, plant gone, rejected), given again by later calls.
    ended: Option<Failure>,
}

/// The description's strings as C strings.
struct DescriptionStrings {
    scenario: CString,
    instance: CString,
    fingers: Vec<(CString, u32)>,
    joints: Vec<CString>,
}

/// A status other than `Ok`, with its message.
type Failure = (HandsimStatus, String);

thread_local! {
    static LAST_ERROR: RefCell<CString> = RefCell::new(CString::default());
}

/// Records `message` as this thread's last error ⇒ `status`.
fn fail((status, message): Failure) -> HandsimStatus {
    // An interior NUL cannot be shown by C: cut there.
    let message = CString::new(message).unwrap_or_else(|e| {
        let end = e.nul_position();
        CString::new(&e.into_vec()[..end]).unwrap_or_default()
    });
    let _ = LAST_ERROR.try_with(|last| *last.borrow_mut() = message);
    status
}

/// Runs `body` with panics caught: `Ok` ⇒ `HANDSIM_STATUS_OK`, a failure ⇒ its status, with its
/// message recorded.
fn guarded(body: impl FnOnce() -> Result<(), Failure>) -> HandsimStatus {
    match catch_unwind(AssertUnwindSafe(body)) {
        Ok(Ok(())) => HandsimStatus::Ok,
        Ok(Err(failure)) => fail(failure),
        Err(panic) => fail(internal(panic)),
    }
}

/// A caught panic ⇒ its failure.
fn internal(panic: Box<dyn std::any::Any + Send>) -> Failure {
    let what = panic
        .downcast_ref::<&str>()
        .map(|s| s.to_string())
        .or_else(|| panic.downcast_ref::<String>().cloned())
        .unwrap_or_else(|| "a panic".into());
    (HandsimStatus::Internal, format!("internal error in handsim-c: {what}"))
}

fn invalid(message: impl Into<String>) -> Failure {
    (HandsimStatus::InvalidArgument, message.into())
}

/// A bus error ⇒ its status and message.
fn from_bus(error: BusError) -> Failure {
    let status = match &error {
        BusError::Zenoh(_) => HandsimStatus::Bus,
        BusError::Config(_) | BusError::Credentials { .. } => HandsimStatus::Config,
        BusError::Encode(_) | BusError::Protocol(_) => HandsimStatus::Protocol,
        BusError::Timeout(_) => HandsimStatus::Timeout,
        BusError::Rejected(_) => HandsimStatus::Rejected,
        BusError::PlantGone(_) => HandsimStatus::PlantGone,
        BusError::Usage(_) => HandsimStatus::InvalidArgument,
        // A law runs in the caller's code, never here.
        BusError::Law(_) => HandsimStatus::Internal,
    };
    (status, error.to_string())
}

/// How a run ended, as `handsim_last_error_message` names it.
fn finished(reason: &FinishReason) -> Failure {
    let how = match reason {
        FinishReason::Completed => "completed".to_string(),
        FinishReason::Aborted { detail } => format!("aborted: {detail}"),
        FinishReason::PlantError { detail } => format!("plant error: {detail}"),
    };
    (HandsimStatus::Finished, how)
}

/// A C string argument ⇒ `&str` (`None` for NULL), or why not.
///
/// # Safety
/// `text` is NULL or a NUL-terminated string valid for the call.
unsafe fn optional_str<'a>(text: *const c_char, what: &str) -> Result<Option<&'a str>, Failure> {
    if text.is_null() {
        return Ok(None);
    }
    // SAFETY: non-null, and NUL-terminated by the caller's contract.
    let text = unsafe { CStr::from_ptr(text) };
    text.to_str()
        .map(Some)
        .map_err(|e| invalid(format!("{what} is not UTF-8: {e}")))
}

/// A slice argument of `count` elements (`ptr` may be NULL when `count` is 0), or why not.
///
/// # Safety
/// `ptr` is NULL or points to `count` initialised elements valid for the call.
unsafe fn slice<'a, T>(ptr: *const T, count: usize, what: &str) -> Result<&'a [T], Failure> {
    if count == 0 {
        return Ok(&[]);
    }
    if ptr.is_null() {
        return Err(invalid(format!("{what} is NULL with {count} elements")));
    }
    // SAFETY: non-null and `count` elements long by the caller's contract.
    Ok(unsafe { std::slice::from_raw_parts(ptr, count) })
}

/// A timeout in seconds ⇒ a duration (`None`: wait for ever, for a negative or infinite one).
fn timeout(seconds: f64, what: &str) -> Result<Option<Duration>, Failure> {
    if seconds.is_nan() {
        return Err(invalid(format!("{what} is NaN")));
    }
    if seconds < 0.0 {
        return Ok(None);
    }
    Ok(Duration::try_from_secs_f64(seconds).ok())
}

/// # Safety
/// `controller` is NULL or a handle of `handsim_open` not yet closed.
unsafe fn controller_ref<'a>(controller: *const HandsimController) -> Result<&'a HandsimController, Failure> {
    // SAFETY: a live handle by the caller's contract.
    unsafe { controller.as_ref() }.ok_or_else(|| invalid("the controller handle is NULL"))
}

/// # Safety
/// As [`controller_ref`], and not used by another thread during the call.
unsafe fn controller_mut<'a>(controller: *mut HandsimController) -> Result<&'a mut HandsimController, Failure> {
    // SAFETY: a live handle used by one thread at a time, by the caller's contract.
    unsafe { controller.as_mut() }.ok_or_else(|| invalid("the controller handle is NULL"))
}

impl HandsimController {
    /// The final outcome if there was one (later calls give it again).
    fn live(&self) -> Result<(), Failure> {
        self.ended.clone().map_or(Ok(()), Err)
    }

    /// Remembers a final outcome (later calls give it again) ⇒ the failure.
    fn end_if_final(&mut self, failure: Failure) -> Failure {
        if matches!(
            failure.0,
            HandsimStatus::Finished | HandsimStatus::PlantGone | HandsimStatus::Rejected
        ) {
            self.ended = Some(failure.clone());
        }
        failure
    }
}

impl DescriptionStrings {
    fn new(description: &handsim_schemas::Description) -> Result<Self, Failure> {
        let c = |text: &str| CString::new(text).map_err(|_| (HandsimStatus::Protocol, format!("{text:?} holds a NUL")));
        Ok(Self {
            scenario: c(&description.scenario)?,
            instance: c(&description.instance)?,
            fingers: description
                .fingers
                .iter()
                .map(|f| Ok((c(&f.name)?, f.dof)))
                .collect::<Result<_, Failure>>()?,
            joints: description
                .fingers
                .iter()
                .flat_map(|f| &f.joints)
                .map(|j| c(j))
                .collect::<Result<_, Failure>>()?,
        })
    }
}

/// Opens a controller: a Zenoh session to the plant (given exactly one of `endpoint` and
/// `zenoh_config_file`), the plant's description (waiting up to `start_timeout_s` seconds for
/// it), and this controller's liveliness token: from here the plant may make it the active
/// controller. On `HANDSIM_STATUS_OK`, `*controller` is the handle (close it with
/// `handsim_close`); otherwise it is set to NULL and `handsim_last_error_message` says why.
///
/// - `endpoint`: the plant's loopback endpoint, e.g. `"tcp/127.0.0.1:7447"` (what `handsim
///   plant --port 7447` listens on), or NULL.
/// - `zenoh_config_file`: a Zenoh JSON5 config file used verbatim (routers, TLS), or NULL.
/// - `session`: the session name (`handsim plant --session`); NULL: `"default"`.
/// - `controller_id`: this controller's id; NULL: `"controller"`.
/// - `credentials_file`: with `endpoint`, the bus credentials file (TOML `user`, `password`,
///   mode 0600); NULL: this user's file of the endpoint's port, which the plant creates. Must
///   be NULL with `zenoh_config_file`.
/// - `start_timeout_s`: how long to wait for the plant's description (e.g. 30), more than 0
///   (the wait for the credentials file and for the connection is 10 s each).
///
/// # Safety
/// Every string is NULL or NUL-terminated; `controller` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn handsim_open(
    endpoint: *const c_char,
    zenoh_config_file: *const c_char,
    session: *const c_char,
    controller_id: *const c_char,
    credentials_file: *const c_char,
    start_timeout_s: f64,
    controller: *mut *mut HandsimController,
) -> HandsimStatus {
    guarded(|| {
        // SAFETY: writable by the caller's contract; NULL is refused.
        let out = unsafe { controller.as_mut() }.ok_or_else(|| invalid("controller (the output) is NULL"))?;
        *out = std::ptr::null_mut();
        // SAFETY: each string is NULL or NUL-terminated by the caller's contract.
        let (endpoint, config_file, session_name, id, credentials) = unsafe {
            (
                optional_str(endpoint, "endpoint")?,
                optional_str(zenoh_config_file, "zenoh_config_file")?,
                optional_str(session, "session")?,
                optional_str(controller_id, "controller_id")?,
                optional_str(credentials_file, "credentials_file")?,
            )
        };
        let bus = match (endpoint, config_file, credentials) {
            (Some(endpoint), None, credentials) => {
                BusConfig::at_endpoint(endpoint, credentials.map(PathBuf::from)).map_err(from_bus)?
            }
            (None, Some(file), None) => BusConfig {
                user_file: Some(file.into()),
                ..BusConfig::default()
            },
            (None, Some(_), Some(_)) => {
                return Err(invalid(
                    "credentials_file is for an endpoint; a Zenoh config file sets its own",
                ))
            }
            (Some(_), Some(_), _) => return Err(invalid("both endpoint and zenoh_config_file are given: one only")),
            (None, None, _) => return Err(invalid("neither endpoint nor zenoh_config_file is given")),
        };
        let start_timeout = match timeout(start_timeout_s, "start_timeout_s")? {
            Some(t) if !t.is_zero() => t,
            _ => {
                return Err(invalid(format!(
                    "start_timeout_s is {start_timeout_s}: more than 0 and finite"
                )))
            }
        };
        let defaults = ClientOptions::default();
        let options = ClientOptions {
            session: session_name.map_or(defaults.session, String::from),
            id: id.map_or(defaults.id, String::from),
            start_timeout,
            ..defaults
        };
        let session = bus.open(Role::Controller).map_err(from_bus)?;
        let opened = ControllerClient::open(&session, &options, &check_schema_version)
            .map_err(from_bus)
            .and_then(|client| Ok((DescriptionStrings::new(client.description())?, client)));
        let (strings, client) = match opened {
            Ok(opened) => opened,
            Err(failure) => {
                let _ = session.close().wait();
                return Err(failure);
            }
        };
        *out = Box::into_raw(Box::new(HandsimController {
            client,
            session,
            strings,
            state: None,
            signals: Vec::new(),
            ended: None,
        }));
        Ok(())
    })
}

/// Fills `*description` with the plant's description.
///
/// # Safety
/// `controller` is a live handle (or NULL); `description` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn handsim_describe(
    controller: *const HandsimController,
    description: *mut HandsimDescription,
) -> HandsimStatus {
    guarded(|| {
        // SAFETY: by the caller's contract.
        let (c, out) = unsafe { (controller_ref(controller)?, description.as_mut()) };
        let out = out.ok_or_else(|| invalid("description (the output) is NULL"))?;
        let d = c.client.description();
        *out = HandsimDescription {
            schema_version: d.schema_version,
            control_period_ns: d.control_period_ns,
            joint_count: d.joint_count,
            finger_count: d.fingers.len() as u32,
            space: match d.space {
                Space::Planar => HandsimSpace::Planar,
                Space::Spatial => HandsimSpace::Spatial,
            },
            object: match d.object {
                ObjectKind::None => HandsimObject::None,
                ObjectKind::Disc => HandsimObject::Disc,
                ObjectKind::Pivoted => HandsimObject::Pivoted,
                ObjectKind::Slab => HandsimObject::Slab,
                ObjectKind::Sphere => HandsimObject::Sphere,
            },
            object_position_sensor: d.sensors.object_position,
            object_angle_sensor: d.sensors.object_angle,
            scenario: c.strings.scenario.as_ptr(),
            instance: c.strings.instance.as_ptr(),
        };
        Ok(())
    })
}

/// The name of finger `index` (model order), or NULL when there is no such finger or
/// `controller` is NULL. Valid until `handsim_close`.
///
/// # Safety
/// `controller` is a live handle or NULL.
#[no_mangle]
pub unsafe extern "C" fn handsim_finger_name(controller: *const HandsimController, index: u32) -> *const c_char {
    // SAFETY: by the caller's contract.
    let c = unsafe { controller.as_ref() };
    c.and_then(|c| c.strings.fingers.get(index as usize))
        .map_or(std::ptr::null(), |(name, _)| name.as_ptr())
}

/// The number of joints of finger `index`, or 0 when there is no such finger or `controller`
/// is NULL.
///
/// # Safety
/// `controller` is a live handle or NULL.
#[no_mangle]
pub unsafe extern "C" fn handsim_finger_joint_count(controller: *const HandsimController, index: u32) -> u32 {
    // SAFETY: by the caller's contract.
    let c = unsafe { controller.as_ref() };
    c.and_then(|c| c.strings.fingers.get(index as usize))
        .map_or(0, |&(_, dof)| dof)
}

/// The name of joint `index` (over all joints, finger after finger, proximal to distal: the
/// index into `q_rad` and the torques), or NULL when there is no such joint or `controller`
/// is NULL. Valid until `handsim_close`.
///
/// # Safety
/// `controller` is a live handle or NULL.
#[no_mangle]
pub unsafe extern "C" fn handsim_joint_name(controller: *const HandsimController, index: u32) -> *const c_char {
    // SAFETY: by the caller's contract.
    let c = unsafe { controller.as_ref() };
    c.and_then(|c| c.strings.joints.get(index as usize))
        .map_or(std::ptr::null(), |name| name.as_ptr())
}

/// Waits for the next state this controller must answer. `HANDSIM_STATUS_OK`: `*state` is
/// filled; answer it with `handsim_send_command(controller, state->k, …)` (first resetting
/// the law when `state->takeover`). States for other controllers (standby), of another plant
/// instance, stale or repeated ones are skipped and counted (`handsim_summary`).
///
/// `timeout_s` bounds the wait for each message (negative or infinite: for ever); a silence
/// that long is `HANDSIM_STATUS_TIMEOUT` (the call may be repeated). The end of the run is
/// `HANDSIM_STATUS_FINISHED`; the plant leaving `HANDSIM_STATUS_PLANT_GONE`; a rejection of
/// this controller's own command that ends its run `HANDSIM_STATUS_REJECTED` (a
/// `wrong_step` or `not_active` rejection, of a late answer, is only counted). After one of
/// these three the handle gives the same status again: close it.
///
/// # Safety
/// `controller` is a live handle (or NULL) used by no other thread during the call; `state`
/// is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn handsim_next_state(
    controller: *mut HandsimController,
    timeout_s: f64,
    state: *mut HandsimState,
) -> HandsimStatus {
    guarded(|| {
        // SAFETY: by the caller's contract.
        let (c, out) = unsafe { (controller_mut(controller)?, state.as_mut()) };
        let out = out.ok_or_else(|| invalid("state (the output) is NULL"))?;
        let timeout = timeout(timeout_s, "timeout_s")?;
        c.live()?;
        match c.client.next(timeout) {
            Ok(Next::State { state, takeover }) => {
                *out = c_state(&state, takeover);
                // The pointers of `out` point into this box's vectors: kept until the next call.
                c.state = Some(state);
                Ok(())
            }
            Ok(Next::Finished(reason)) => Err(c.end_if_final(finished(&reason))),
            Err(e) => Err(c.end_if_final(from_bus(e))),
        }
    })
}

/// A state ⇒ its C view (pointing into `state`).
fn c_state(state: &State, takeover: bool) -> HandsimState {
    fn part<const N: usize>(value: Option<[f64; N]>) -> (bool, [f64; N]) {
        (value.is_some(), value.unwrap_or([0.0; N]))
    }
    let o3 = state.object_3d.unwrap_or_default();
    let (has_object_position, object_position_m) = part(state.object_position_m);
    let (has_object_angle, [object_angle_rad]) = part(state.object_angle_rad.map(|a| [a]));
    let (has_object_angular_velocity, [object_angular_velocity_rad_per_s]) =
        part(state.object_angular_velocity_rad_per_s.map(|w| [w]));
    let (has_object_position_3d, object_position_in_world_m) = part(o3.position_in_world_m);
    let (has_object_velocity_3d, object_velocity_in_world_m_per_s) = part(o3.velocity_in_world_m_per_s);
    let (has_object_orientation_3d, object_orientation_wxyz) = part(o3.orientation_wxyz);
    let (has_object_angular_velocity_3d, object_angular_velocity_in_world_rad_per_s) =
        part(o3.angular_velocity_in_world_rad_per_s);
    HandsimState {
        k: state.k,
        time_ns: state.time_ns,
        takeover,
        joint_count: state.q_rad.len() as u32,
        q_rad: state.q_rad.as_ptr(),
        qdot_rad_per_s: state.qdot_rad_per_s.as_ptr(),
        has_object_position,
        object_position_m,
        has_object_angle,
        object_angle_rad,
        has_object_angular_velocity,
        object_angular_velocity_rad_per_s,
        has_object_position_3d,
        object_position_in_world_m,
        has_object_velocity_3d,
        object_velocity_in_world_m_per_s,
        has_object_orientation_3d,
        object_orientation_wxyz,
        has_object_angular_velocity_3d,
        object_angular_velocity_in_world_rad_per_s,
    }
}

/// Answers state `k` (the one `handsim_next_state` gave last) with `torque_count` torques
/// (N·m, one per joint: `joint_count`, all finite) and `signal_count` optional named values
/// (recorded by the plant as `controller.<name>` columns; `signal_names` and `signal_values`
/// may be NULL when `signal_count` is 0). A command for another state, a second command for
/// one state, a wrong number of torques, a non-finite torque or a NULL or empty name is
/// `HANDSIM_STATUS_INVALID_ARGUMENT`, and nothing is sent.
///
/// # Safety
/// `controller` is a live handle (or NULL) used by no other thread during the call;
/// `torques_nm` points to `torque_count` values, `signal_names` to `signal_count` strings and
/// `signal_values` to `signal_count` values (or NULL when the count is 0).
#[no_mangle]
pub unsafe extern "C" fn handsim_send_command(
    controller: *mut HandsimController,
    k: u64,
    torques_nm: *const f64,
    torque_count: usize,
    signal_names: *const *const c_char,
    signal_values: *const f64,
    signal_count: usize,
) -> HandsimStatus {
    guarded(|| {
        // SAFETY: by the caller's contract.
        let (c, torques, names, values) = unsafe {
            (
                controller_mut(controller)?,
                slice(torques_nm, torque_count, "torques_nm")?,
                slice(signal_names, signal_count, "signal_names")?,
                slice(signal_values, signal_count, "signal_values")?,
            )
        };
        if let Some(index) = torques.iter().position(|t| !t.is_finite()) {
            return Err(invalid(format!("torque {index} is {}: not finite", torques[index])));
        }
        // Names are copied into the reused strings (no allocation once they have grown).
        c.signals.truncate(signal_count);
        for (i, (&name, &value)) in names.iter().zip(values).enumerate() {
            let what = format!("signal name {i}");
            // SAFETY: NULL or NUL-terminated by the caller's contract.
            let name = unsafe { optional_str(name, &what)? }.ok_or_else(|| invalid(format!("{what} is NULL")))?;
            if name.is_empty() {
                return Err(invalid(format!("{what} is empty")));
            }
            match c.signals.get_mut(i) {
                Some(slot) => {
                    slot.0.clear();
                    slot.0.push_str(name);
                    slot.1 = value;
                }
                None => c.signals.push((name.to_string(), value)),
            }
        }
        c.live()?;
        c.client.send(k, torques, &c.signals).map_err(from_bus)
    })
}

/// Fills `*summary` with what the controller did and ignored so far.
///
/// # Safety
/// `controller` is a live handle (or NULL); `summary` is NULL or writable.
#[no_mangle]
pub unsafe extern "C" fn handsim_summary(
    controller: *const HandsimController,
    summary: *mut HandsimSummary,
) -> HandsimStatus {
    guarded(|| {
        // SAFETY: by the caller's contract.
        let (c, out) = unsafe { (controller_ref(controller)?, summary.as_mut()) };
        let out = out.ok_or_else(|| invalid("summary (the output) is NULL"))?;
        let s = c.client.summary();
        *out = HandsimSummary {
            answered: s.answered,
            takeovers: s.takeovers,
            standby_states: s.standby_states,
            foreign_states: s.foreign_states,
            stale_states: s.stale_states,
            undecodable_states: s.undecodable_states,
            rejected: s.rejected,
        };
        Ok(())
    })
}

/// Closes the controller: withdraws its liveliness token (the plant sees it leave), closes
/// its Zenoh session and frees the handle (also when an error is returned). NULL is a no-op.
///
/// # Safety
/// `controller` is NULL or a live handle, not used again after this call.
#[no_mangle]
pub unsafe extern "C" fn handsim_close(controller: *mut HandsimController) -> HandsimStatus {
    guarded(|| {
        if controller.is_null() {
            return Ok(());
        }
        // SAFETY: a handle of `handsim_open`, given back once by the caller's contract.
        let c = unsafe { Box::from_raw(controller) };
        let HandsimController { client, session, .. } = *c;
        let closed = client.close();
        let session_closed = session.close().wait();
        closed.map_err(from_bus)?;
        session_closed.map_err(|e| (HandsimStatus::Bus, format!("zenoh: closing the session: {e}")))
    })
}

/// The message of the last call on this thread that did not return `HANDSIM_STATUS_OK` (empty
/// before any): it names the problem (the argument, the rejection reason, the missing file, how
/// the run finished). Valid until the next such call on this thread; never NULL.
#[no_mangle]
pub extern "C" fn handsim_last_error_message() -> *const c_char {
    // (`try_with`: during the thread's teardown there is no message, and no panic either.)
    LAST_ERROR
        .try_with(|last| last.borrow().as_ptr())
        .unwrap_or(c"".as_ptr())
}

/// The name of a status (`"ok"`, `"finished"`, `"timeout"`, …), a static string; `"unknown"` for
/// a value that is not a status.
#[no_mangle]
pub extern "C" fn handsim_status_name(status: i32) -> *const c_char {
    // An `int`, not the enum: C may pass any value, and an enum out of range is undefined in Rust.
    STATUS_NAMES
        .iter()
        .find(|(s, _)| *s as i32 == status)
        .map_or(c"unknown", |(_, name)| name)
        .as_ptr()
}

/// Every status and its name.
const STATUS_NAMES: [(HandsimStatus, &CStr); 10] = [
    (HandsimStatus::Ok, c"ok"),
    (HandsimStatus::Finished, c"finished"),
    (HandsimStatus::Timeout, c"timeout"),
    (HandsimStatus::PlantGone, c"plant_gone"),
    (HandsimStatus::Rejected, c"rejected"),
    (HandsimStatus::Protocol, c"protocol"),
    (HandsimStatus::InvalidArgument, c"invalid_argument"),
    (HandsimStatus::Config, c"config"),
    (HandsimStatus::Bus, c"bus"),
    (HandsimStatus::Internal, c"internal"),
];

/// The bus schema version this library speaks (a plant of another version is refused at open
/// with `HANDSIM_STATUS_PROTOCOL`).
#[no_mangle]
pub extern "C" fn handsim_schema_version() -> u32 {
    SCHEMA_VERSION
}

#[cfg(test)]
mod tests {
    use super::*;
    use handsim_schemas::ObjectState3d;

    #[test]
    fn a_state_maps_every_present_value_with_its_flag_and_zeros_the_absent_ones() {
        let planar = State {
            k: 7,
            time_ns: 3_500_000,
            q_rad: vec![0.1, 0.2],
            qdot_rad_per_s: vec![-1.0, 2.0],
            object_position_m: Some([0.075, 0.21]),
            ..State::default()
        };
        let c = c_state(&planar, true);
        assert_eq!((c.k, c.time_ns, c.takeover, c.joint_count), (7, 3_500_000, true, 2));
        // SAFETY: two values each, in `planar`.
        let (q, qdot) = unsafe {
            (
                std::slice::from_raw_parts(c.q_rad, 2),
                std::slice::from_raw_parts(c.qdot_rad_per_s, 2),
            )
        };
        assert_eq!((q, qdot), (&[0.1, 0.2][..], &[-1.0, 2.0][..]));
        assert!(c.has_object_position && c.object_position_m == [0.075, 0.21]);
        assert!(!c.has_object_angle && c.object_angle_rad == 0.0 && !c.has_object_angular_velocity);
        assert!(!c.has_object_position_3d && !c.has_object_orientation_3d);

        let spatial = State {
            object_3d: Some(ObjectState3d {
                position_in_world_m: Some([1.0, 2.0, 3.0]),
                velocity_in_world_m_per_s: None,
                orientation_wxyz: Some([0.5, 0.5, 0.5, 0.5]),
                angular_velocity_in_world_rad_per_s: Some([0.0, -0.1, 0.2]),
            }),
            ..State::default()
        };
        let c = c_state(&spatial, false);
        assert!(!c.takeover && !c.has_object_position);
        assert!(c.has_object_position_3d && c.object_position_in_world_m == [1.0, 2.0, 3.0]);
        assert!(!c.has_object_velocity_3d && c.object_velocity_in_world_m_per_s == [0.0; 3]);
        assert!(c.has_object_orientation_3d && c.object_orientation_wxyz == [0.5; 4]);
        assert!(c.has_object_angular_velocity_3d && c.object_angular_velocity_in_world_rad_per_s == [0.0, -0.1, 0.2]);
    }

    #[test]
    fn bus_errors_map_to_their_statuses_with_their_messages() {
        let (status, message) = from_bus(BusError::Rejected("the plant rejected command 3".into()));
        assert_eq!(
            (status, message.as_str()),
            (HandsimStatus::Rejected, "rejected: the plant rejected command 3")
        );
        assert_eq!(from_bus(BusError::PlantGone("x".into())).0, HandsimStatus::PlantGone);
        assert_eq!(from_bus(BusError::Timeout("x".into())).0, HandsimStatus::Timeout);
        assert_eq!(from_bus(BusError::Usage("x".into())).0, HandsimStatus::InvalidArgument);
        assert_eq!(from_bus(BusError::Protocol("x".into())).0, HandsimStatus::Protocol);
        assert_eq!(from_bus(BusError::Config("x".into())).0, HandsimStatus::Config);
        assert_eq!(from_bus(BusError::Zenoh("x".into())).0, HandsimStatus::Bus);
        let aborted = FinishReason::Aborted {
            detail: "deadline".into(),
        };
        assert_eq!(
            finished(&aborted),
            (HandsimStatus::Finished, "aborted: deadline".into())
        );
    }

    #[test]
    fn a_panic_becomes_an_internal_status_with_its_message() {
        let status = guarded(|| panic!("boom"));
        assert_eq!(status, HandsimStatus::Internal);
        // SAFETY: never NULL, NUL-terminated, valid until this thread's next failing call.
        let message = unsafe { CStr::from_ptr(handsim_last_error_message()) };
        assert_eq!(message.to_str().unwrap(), "internal error in handsim-c: boom");
    }
}
