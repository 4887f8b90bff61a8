//! A controller in a shared library (`--controller plugin:PATH.so`) implementing the C
//! interface of `include/millsim_controller.h`, version 1.
//!
//! The life of a plug-in controller, one per run:
//! 1. when the run builds its controller (before the plant is loaded): `dlopen`, the interface
//!    version, the required symbols, then `create(robot)` and `reset(robot)` once;
//! 2. at every control instant: `update(robot, m, U)`, then `load_estimate(Q_hat)` when the
//!    library exports it;
//! 3. when the run ends (the controller is dropped): `destroy`, then `dlclose`.
//!
//! Every refusal and failure is one [`ControlError`] line naming the library and the cause.
//! The model services the plug-in calls through `robot` are [`ModelServices`] behind
//! `extern "C"` trampolines that never unwind into C: a NULL argument or a panic is a non-zero
//! status, and its reason is the message of a call the plug-in then fails without one.

use super::services::ModelServices;
use super::{
    ControlError, Controller, ControllerContext, Desired, LastStep, LoadEstimate, Measurement,
};
use crate::spatial::Wrench;
use nalgebra::{Quaternion, UnitQuaternion, Vector3};
use std::ffi::{c_char, c_int, c_void, CStr, CString};
use std::panic::{catch_unwind, AssertUnwindSafe};
use std::path::Path;

/// `MILLSIM_CONTROLLER_ABI_VERSION` of the header this module mirrors.
pub const PLUGIN_ABI_VERSION: u32 = 1;

/// Bytes of the message buffer handed to every plug-in call (`error_len`, NUL included).
const MESSAGE_BYTES: usize = 1024;

/// The five functions a plug-in must export.
const REQUIRED_SYMBOLS: [&str; 5] = [
    "millsim_controller_abi_version",
    "millsim_controller_create",
    "millsim_controller_reset",
    "millsim_controller_update",
    "millsim_controller_destroy",
];

/// `millsim_controller_load_estimate`: optional.
const LOAD_ESTIMATE_SYMBOL: &str = "millsim_controller_load_estimate";

type AbiVersionFn = unsafe extern "C" fn() -> u32;
type CreateFn = unsafe extern "C" fn(*const RawRobot, *mut c_char, usize) -> *mut c_void;
type ResetFn = unsafe extern "C" fn(*mut c_void, *const RawRobot, *mut c_char, usize) -> c_int;
type UpdateFn = unsafe extern "C" fn(
    *mut c_void,
    *const RawRobot,
    *const RawMeasurement,
    *mut f64,
    *mut c_char,
    usize,
) -> c_int;
type DestroyFn = unsafe extern "C" fn(*mut c_void);
type LoadEstimateFn = unsafe extern "C" fn(*mut c_void, *mut f64) -> c_int;

type RneaService =
    unsafe extern "C" fn(*mut c_void, *const f64, *const f64, *const f64, *mut f64) -> c_int;
type ConfigurationService = unsafe extern "C" fn(*mut c_void, *const f64, *mut f64) -> c_int;
type StateService = unsafe extern "C" fn(*mut c_void, *const f64, *const f64, *mut f64) -> c_int;
type EmpiricalLoadService =
    unsafe extern "C" fn(*mut c_void, *const RawMeasurement, *mut f64) -> c_int;

/// `millsim_robot` of the header, field for field.
#[repr(C)]
struct RawRobot {
    abi_version: u32,
    n: u32,
    dt: f64,
    kp: *const f64,
    kd: *const f64,
    services: *mut c_void,
    rnea: RneaService,
    mass_matrix: ConfigurationService,
    bias: StateService,
    gravity: ConfigurationService,
    tool_jacobian: ConfigurationService,
    tool_pose: ConfigurationService,
    empirical_load: EmpiricalLoadService,
}

/// `millsim_measurement` of the header, field for field.
#[repr(C)]
struct RawMeasurement {
    time: f64,
    q: *const f64,
    qd: *const f64,
    has_last: i32,
    last_q: *const f64,
    last_qd: *const f64,
    last_qdd: *const f64,
    last_torque: *const f64,
    desired_q: *const f64,
    desired_qd: *const f64,
    desired_qdd: *const f64,
    cutting: i32,
    feed_in_tool: [f64; 4],
}

// The C layouts on an LP64 target (x86-64 and aarch64 Linux): 4 + 4 + 8 bytes, then ten
// pointers; and 8, two pointers, an int32 padded to 8, seven pointers, an int32 padded to 8,
// four doubles. A field added to one side only fails the build here.
#[cfg(target_pointer_width = "64")]
const _: () = {
    assert!(std::mem::size_of::<RawRobot>() == 96);
    assert!(std::mem::size_of::<RawMeasurement>() == 128);
};

/// A loaded library; closed when dropped.
struct Library {
    handle: *mut c_void,
}

impl Library {
    /// `dlopen(path, RTLD_NOW | RTLD_LOCAL)`: every symbol resolved now, so a library with an
    /// undefined one is refused here rather than in the middle of a run. A path without a
    /// `/` is taken from the current directory (as every other file of the command line),
    /// not searched for on the linker's path.
    fn open(path: &Path) -> Result<Self, String> {
        let mut text = path.as_os_str().as_encoded_bytes().to_vec();
        if !text.contains(&b'/') {
            text.splice(0..0, *b"./");
        }
        let c_path = CString::new(text)
            .map_err(|_| "the path holds a NUL byte: give a plain file path".to_string())?;
        // SAFETY: a NUL-terminated path; dlerror is read right after the failing call, from
        // this thread.
        let handle = unsafe { libc::dlopen(c_path.as_ptr(), libc::RTLD_NOW | libc::RTLD_LOCAL) };
        if handle.is_null() {
            return Err(format!("cannot load it: {}", last_dl_error()));
        }
        Ok(Self { handle })
    }

    /// The address of `name`, or `None` when the library does not export it.
    fn symbol(&self, name: &str) -> Option<*mut c_void> {
        let c_name = CString::new(name).ok()?;
        // SAFETY: a live handle and a NUL-terminated name.
        let address = unsafe { libc::dlsym(self.handle, c_name.as_ptr()) };
        (!address.is_null()).then_some(address)
    }
}

impl Drop for Library {
    fn drop(&mut self) {
        // SAFETY: the handle came from dlopen and is closed once; nothing of the library is
        // called after this (the controller drops it last).
        unsafe {
            libc::dlclose(self.handle);
        }
    }
}

/// dlerror's text, or a placeholder when it has none.
fn last_dl_error() -> String {
    // SAFETY: dlerror returns NULL or a NUL-terminated string valid until the next dl call.
    let text = unsafe { libc::dlerror() };
    if text.is_null() {
        "no reason given by dlerror".into()
    } else {
        // SAFETY: non-NULL and NUL-terminated (above).
        unsafe { CStr::from_ptr(text) }
            .to_string_lossy()
            .into_owned()
    }
}

/// What the services' `context` points to: the services and their scratch arrays. The
/// trampolines copy every input into the scratch arrays and every output out of them, so a
/// plug-in may pass the same array as an input and the output (`rnea(s, q, qd, u, u)`).
struct ServiceState {
    services: ModelServices,
    n: usize,
    inputs: [Vec<f64>; 3],
    /// Output scratch: 6 n values, the largest output but the mass matrix's n x n.
    output: Vec<f64>,
    mass_matrix: Vec<f64>,
    /// The first service failure since the last plug-in call began, for the message of a
    /// call the plug-in then fails without saying why.
    failure: Option<String>,
}

impl ServiceState {
    fn new(services: ModelServices) -> Self {
        let n = services.dof();
        Self {
            services,
            n,
            inputs: [vec![0.0; n], vec![0.0; n], vec![0.0; n]],
            output: vec![0.0; 6 * n.max(2)],
            mass_matrix: vec![0.0; n * n],
            failure: None,
        }
    }
}

/// Copies `count` values from the plug-in's `source` into `target`.
///
/// # Safety
/// `source` is NULL or points to `count` readable doubles.
unsafe fn read_input(source: *const f64, target: &mut [f64], argument: &str) -> Result<(), String> {
    if source.is_null() {
        return Err(format!("{argument} is NULL"));
    }
    // SAFETY: the caller's promise; `target` is ours, so the two cannot overlap.
    unsafe { std::ptr::copy_nonoverlapping(source, target.as_mut_ptr(), target.len()) };
    Ok(())
}

/// Copies `values` into the plug-in's `target`.
///
/// # Safety
/// `target` is NULL or points to `values.len()` writable doubles.
unsafe fn write_output(values: &[f64], target: *mut f64, argument: &str) -> Result<(), String> {
    if target.is_null() {
        return Err(format!("{argument} is NULL"));
    }
    // SAFETY: the caller's promise; `values` is ours.
    unsafe { std::ptr::copy_nonoverlapping(values.as_ptr(), target, values.len()) };
    Ok(())
}

/// Runs a service on the state behind `context`: 0 on success; 1 when it fails (a NULL
/// argument), 2 when it panics, the reason kept for the message of the plug-in call. Never
/// unwinds into C.
///
/// # Safety
/// `context` is NULL or the `services` of a live plug-in controller's robot, not otherwise
/// borrowed during the call (services are called from within the plug-in's calls only).
unsafe fn serve(
    context: *mut c_void,
    service: &str,
    body: impl FnOnce(&mut ServiceState) -> Result<(), String>,
) -> c_int {
    if context.is_null() {
        return 1;
    }
    // SAFETY: the caller's promise.
    let state = unsafe { &mut *context.cast::<ServiceState>() };
    let (status, reason) = match catch_unwind(AssertUnwindSafe(|| body(state))) {
        Ok(Ok(())) => return 0,
        Ok(Err(reason)) => (1, reason),
        Err(_) => (
            2,
            "panicked (a bug in millsim: please report it)".to_string(),
        ),
    };
    if state.failure.is_none() {
        state.failure = Some(format!("service {service}: {reason}"));
    }
    status
}

unsafe extern "C" fn rnea_service(
    context: *mut c_void,
    q: *const f64,
    qd: *const f64,
    qdd: *const f64,
    tau: *mut f64,
) -> c_int {
    // SAFETY (here and in the services below): the header's contract, arrays of n doubles.
    unsafe {
        serve(context, "rnea", |s| {
            let [q_in, qd_in, qdd_in] = &mut s.inputs;
            read_input(q, q_in, "q")?;
            read_input(qd, qd_in, "qd")?;
            read_input(qdd, qdd_in, "qdd")?;
            let out = &mut s.output[..s.n];
            s.services
                .rnea(q_in, qd_in, qdd_in, out)
                .map_err(|e| e.to_string())?;
            write_output(out, tau, "tau")
        })
    }
}

unsafe extern "C" fn bias_service(
    context: *mut c_void,
    q: *const f64,
    qd: *const f64,
    bias: *mut f64,
) -> c_int {
    unsafe {
        serve(context, "bias", |s| {
            let [q_in, qd_in, _] = &mut s.inputs;
            read_input(q, q_in, "q")?;
            read_input(qd, qd_in, "qd")?;
            let out = &mut s.output[..s.n];
            s.services
                .bias(q_in, qd_in, out)
                .map_err(|e| e.to_string())?;
            write_output(out, bias, "bias")
        })
    }
}

unsafe extern "C" fn gravity_service(context: *mut c_void, q: *const f64, g: *mut f64) -> c_int {
    unsafe {
        serve(context, "gravity", |s| {
            let q_in = &mut s.inputs[0];
            read_input(q, q_in, "q")?;
            let out = &mut s.output[..s.n];
            s.services.gravity(q_in, out).map_err(|e| e.to_string())?;
            write_output(out, g, "gravity")
        })
    }
}

unsafe extern "C" fn mass_matrix_service(
    context: *mut c_void,
    q: *const f64,
    m: *mut f64,
) -> c_int {
    unsafe {
        serve(context, "mass_matrix", |s| {
            let q_in = &mut s.inputs[0];
            read_input(q, q_in, "q")?;
            s.services
                .mass_matrix(q_in, &mut s.mass_matrix)
                .map_err(|e| e.to_string())?;
            write_output(&s.mass_matrix, m, "mass_matrix")
        })
    }
}

unsafe extern "C" fn tool_jacobian_service(
    context: *mut c_void,
    q: *const f64,
    jacobian: *mut f64,
) -> c_int {
    unsafe {
        serve(context, "tool_jacobian", |s| {
            let q_in = &mut s.inputs[0];
            read_input(q, q_in, "q")?;
            let out = &mut s.output[..6 * s.n];
            s.services
                .tool_jacobian(q_in, out)
                .map_err(|e| e.to_string())?;
            write_output(out, jacobian, "jacobian")
        })
    }
}

unsafe extern "C" fn tool_pose_service(
    context: *mut c_void,
    q: *const f64,
    pose7: *mut f64,
) -> c_int {
    unsafe {
        serve(context, "tool_pose", |s| {
            let q_in = &mut s.inputs[0];
            read_input(q, q_in, "q")?;
            let (position, rotation) = s.services.tool_pose(q_in).map_err(|e| e.to_string())?;
            let r = rotation.quaternion();
            let pose = [position.x, position.y, position.z, r.w, r.i, r.j, r.k];
            write_output(&pose, pose7, "pose7")
        })
    }
}

unsafe extern "C" fn empirical_load_service(
    context: *mut c_void,
    m: *const RawMeasurement,
    q_hat: *mut f64,
) -> c_int {
    unsafe {
        serve(context, "empirical_load", |s| {
            if m.is_null() {
                return Err("m is NULL".into());
            }
            // SAFETY: non-NULL, a measurement as the header describes.
            let m = &*m;
            let q_in = &mut s.inputs[0];
            read_input(m.q, q_in, "m->q")?;
            let feed_in_tool = feed_frame(m.feed_in_tool)?;
            let out = &mut s.output[..s.n];
            s.services
                .empirical_load(m.time, q_in, feed_in_tool, m.cutting != 0, out)
                .map_err(|e| e.to_string())?;
            write_output(out, q_hat, "q_hat")
        })
    }
}

/// R_EF from `feed_in_tool` (w, x, y, z), taken as given (bit for bit what millsim passed)
/// when it is a unit quaternion to 1e-9: a rotation millsim did not write is refused rather
/// than silently normalized.
fn feed_frame(wxyz: [f64; 4]) -> Result<UnitQuaternion<f64>, String> {
    let quaternion = Quaternion::new(wxyz[0], wxyz[1], wxyz[2], wxyz[3]);
    let norm = quaternion.norm();
    let unit = (norm - 1.0).abs() <= 1e-9;
    if !unit {
        return Err(format!(
            "m->feed_in_tool = {wxyz:?} has norm {norm}: it must be a unit quaternion w, x, y, z"
        ));
    }
    Ok(UnitQuaternion::new_unchecked(quaternion))
}

/// The text a plug-in wrote into `buffer` (up to the first NUL, or all of it if it wrote
/// none), or `None` if it wrote nothing.
fn plugin_message(buffer: &[u8]) -> Option<String> {
    let end = buffer.iter().position(|&b| b == 0).unwrap_or(buffer.len());
    let text = String::from_utf8_lossy(&buffer[..end]).trim().to_string();
    (!text.is_empty()).then_some(text)
}

/// A controller in a shared library.
pub struct PluginController {
    /// `plugin:<path as given>`.
    name: String,
    n: usize,
    /// The plug-in's controller; NULL until `create` returned one.
    instance: *mut c_void,
    update_fn: UpdateFn,
    destroy_fn: DestroyFn,
    load_estimate_fn: Option<LoadEstimateFn>,
    /// Boxed so that its address, handed to every call, stays put; its `kp`, `kd` point into
    /// `_gains` and its `services` to `services`.
    robot: Box<RawRobot>,
    _gains: [Vec<f64>; 2],
    /// From `Box::into_raw`, freed in `drop` after `destroy`: a raw pointer (not a `Box`)
    /// because the plug-in's service calls reach it through `robot.services` while
    /// `update` runs.
    services: *mut ServiceState,
    message: Vec<u8>,
    torque: Vec<f64>,
    /// The estimate of the last update; NaN until the plug-in reports one, and whenever it
    /// declines to (a non-zero status).
    estimate: LoadEstimate,
    /// Closed last (fields drop in order, after `drop`).
    _library: Library,
}

/// Loads the plug-in at `path` and builds its controller for the run `context` describes
/// (`create`, then `reset`).
pub fn load_plugin(
    path: &Path,
    context: ControllerContext,
) -> Result<Box<dyn Controller>, ControlError> {
    Ok(Box::new(PluginController::load(path, &context)?))
}

/// Whether the library at `path` loads and implements this interface (its version and its
/// functions), without creating a controller: the run checks every plug-in it names before
/// it writes anything.
pub fn check_plugin(path: &Path) -> Result<(), ControlError> {
    let failed = |message: String| ControlError::Failed {
        controller: format!("plugin:{}", path.display()),
        message,
    };
    if !path.exists() {
        return Err(failed(missing_file(path)));
    }
    let library = Library::open(path).map_err(&failed)?;
    EntryPoints::resolve(&library, path, &failed).map(|_| ())
}

/// The plug-in's functions, resolved and typed.
struct EntryPoints {
    create: CreateFn,
    reset: ResetFn,
    update: UpdateFn,
    destroy: DestroyFn,
    load_estimate: Option<LoadEstimateFn>,
}

impl EntryPoints {
    /// The interface version first (a library of another version may lack or change the
    /// other functions), then the required functions, then the optional one. `failed` makes
    /// the error of the controller; `path` names the library.
    fn resolve(
        library: &Library,
        path: &Path,
        failed: &dyn Fn(String) -> ControlError,
    ) -> Result<Self, ControlError> {
        let require = |symbol: &str| {
            library.symbol(symbol).ok_or_else(|| {
                failed(format!(
                    "the library does not export {symbol}, which include/millsim_controller.h \
                     (version {PLUGIN_ABI_VERSION}) requires"
                ))
            })
        };
        let abi_version = require(REQUIRED_SYMBOLS[0])?;
        // SAFETY: the header's signature of this symbol.
        let version = unsafe { std::mem::transmute::<*mut c_void, AbiVersionFn>(abi_version)() };
        if version != PLUGIN_ABI_VERSION {
            return Err(ControlError::PluginVersion {
                path: path.display().to_string(),
                got: version,
                expected: PLUGIN_ABI_VERSION,
            });
        }
        let [create, reset, update, destroy] = [1, 2, 3, 4].map(|k| require(REQUIRED_SYMBOLS[k]));
        let (create, reset, update, destroy) = (create?, reset?, update?, destroy?);
        // SAFETY: the header's signatures of these symbols (the version says it is that
        // header).
        unsafe {
            Ok(Self {
                create: std::mem::transmute::<*mut c_void, CreateFn>(create),
                reset: std::mem::transmute::<*mut c_void, ResetFn>(reset),
                update: std::mem::transmute::<*mut c_void, UpdateFn>(update),
                destroy: std::mem::transmute::<*mut c_void, DestroyFn>(destroy),
                load_estimate: library
                    .symbol(LOAD_ESTIMATE_SYMBOL)
                    .map(|a| std::mem::transmute::<*mut c_void, LoadEstimateFn>(a)),
            })
        }
    }
}

/// Why `path` cannot be loaded when it does not exist: the path, and for a relative one the
/// directory it was taken from.
fn missing_file(path: &Path) -> String {
    let from = match std::env::current_dir() {
        Ok(here) if path.is_relative() => format!(
            " (a relative path is taken from the current directory, {})",
            here.display()
        ),
        _ => String::new(),
    };
    format!("no such file: {}{from}", path.display())
}

impl PluginController {
    /// Loads the library, builds the plug-in's robot and services, then calls `create` and
    /// `reset` (the contract's reset before the first step: here, so that a plug-in that
    /// cannot start is refused before the run does).
    pub fn load(path: &Path, context: &ControllerContext) -> Result<Self, ControlError> {
        let name = format!("plugin:{}", path.display());
        let failed = |message: String| ControlError::Failed {
            controller: name.clone(),
            message,
        };
        if !path.exists() {
            return Err(failed(missing_file(path)));
        }
        let library = Library::open(path).map_err(&failed)?;
        let entry = EntryPoints::resolve(&library, path, &failed)?;
        let n = context.model.dof_count();
        let n_u32 = u32::try_from(n)
            .map_err(|_| failed(format!("{n} joints do not fit the interface's uint32_t n")))?;
        let gains = [context.gains.kp.clone(), context.gains.kd.clone()];
        let state = ServiceState::new(ModelServices::new(context)?);
        // Freed by the controller's `drop`, which from the next statement on is the only way out.
        let services = Box::into_raw(Box::new(state));
        let robot = Box::new(RawRobot {
            abi_version: PLUGIN_ABI_VERSION,
            n: n_u32,
            dt: context.control_period_s(),
            kp: gains[0].as_ptr(),
            kd: gains[1].as_ptr(),
            services: services.cast(),
            rnea: rnea_service,
            mass_matrix: mass_matrix_service,
            bias: bias_service,
            gravity: gravity_service,
            tool_jacobian: tool_jacobian_service,
            tool_pose: tool_pose_service,
            empirical_load: empirical_load_service,
        });
        // Assembled before `create`, so that from here on every way out drops it: `drop`
        // destroys what `create` made, frees the services and closes the library.
        let mut controller = Self {
            name: name.clone(),
            n,
            instance: std::ptr::null_mut(),
            update_fn: entry.update,
            destroy_fn: entry.destroy,
            load_estimate_fn: entry.load_estimate,
            robot,
            _gains: gains,
            services,
            message: vec![0; MESSAGE_BYTES],
            torque: vec![f64::NAN; n],
            estimate: LoadEstimate::not_reported(n),
            _library: library,
        };
        controller.begin_call();
        // SAFETY: a robot valid for the controller's life and a message buffer of its length.
        controller.instance = unsafe {
            (entry.create)(
                controller.robot_ptr(),
                controller.message.as_mut_ptr().cast(),
                MESSAGE_BYTES,
            )
        };
        if controller.instance.is_null() {
            return Err(failed(controller.call_failure("create returned NULL")));
        }
        controller.begin_call();
        // SAFETY: as for create, and the instance create returned.
        let status = unsafe {
            (entry.reset)(
                controller.instance,
                controller.robot_ptr(),
                controller.message.as_mut_ptr().cast(),
                MESSAGE_BYTES,
            )
        };
        if status != 0 {
            return Err(failed(
                controller.call_failure(&format!("reset returned status {status}")),
            ));
        }
        Ok(controller)
    }

    fn robot_ptr(&self) -> *const RawRobot {
        &*self.robot
    }

    /// Clears the message buffer and the services' failure before a plug-in call.
    fn begin_call(&mut self) {
        self.message.fill(0);
        // SAFETY: ours, and not borrowed elsewhere outside a plug-in call.
        unsafe { (*self.services).failure = None };
    }

    /// The message of a failed plug-in call, `outcome` what it returned ("update returned
    /// status 1"): then its own words, or when it gave none, the first failure of a service
    /// it called during the call (a plug-in may call a service that fails on purpose, so its
    /// own words come first).
    fn call_failure(&self, outcome: &str) -> String {
        // SAFETY: as in `begin_call`.
        let failure = unsafe { (*self.services).failure.as_ref() };
        match (plugin_message(&self.message), failure) {
            (Some(said), _) => format!("{outcome}: {said}"),
            (None, Some(failure)) => format!("{outcome} without a message, after {failure}"),
            (None, None) => format!("{outcome} without a message"),
        }
    }

    fn failed(&self, message: String) -> ControlError {
        ControlError::Failed {
            controller: self.name.clone(),
            message,
        }
    }

    /// Every array of the measurement and the reference has n values.
    fn check_lengths(
        &self,
        measurement: &Measurement,
        desired: &Desired,
        torque: &[f64],
    ) -> Result<(), ControlError> {
        let last = measurement.last_step;
        let last_len = |array: fn(&LastStep) -> &Vec<f64>| last.map_or(self.n, |l| array(l).len());
        let lengths = [
            measurement.q.len(),
            measurement.qd.len(),
            desired.q.len(),
            desired.qd.len(),
            desired.qdd.len(),
            torque.len(),
            last_len(|l| &l.q),
            last_len(|l| &l.qd),
            last_len(|l| &l.qdd),
            last_len(|l| &l.torque),
        ];
        match lengths.into_iter().find(|&len| len != self.n) {
            Some(got) => Err(ControlError::Dimension {
                controller: self.name.clone(),
                expected: self.n,
                got,
            }),
            None => Ok(()),
        }
    }

    /// After an update: the plug-in's Q_hat and the wrench it stands for (6-DOF arms; NaN
    /// otherwise), or NaN when it declines to give one.
    fn fetch_load_estimate(
        &mut self,
        load_estimate: LoadEstimateFn,
        measurement: &Measurement,
    ) -> Result<(), ControlError> {
        let q_hat = &mut self.estimate.generalized;
        // SAFETY: the instance create returned and n writable doubles.
        let status = unsafe { load_estimate(self.instance, q_hat.as_mut_ptr()) };
        if status != 0 {
            self.estimate = LoadEstimate::not_reported(self.n);
            return Ok(());
        }
        self.estimate.wrench = if self.n == 6 {
            // SAFETY: ours, and no plug-in call is running.
            let services = unsafe { &mut (*self.services).services };
            services.wrench_of_load(measurement.q, q_hat, measurement.time, &self.name)?
        } else {
            // A wrench has six components: from n != 6 joint loads it is not determined.
            let nan = Vector3::repeat(f64::NAN);
            Wrench {
                force: nan,
                moment: nan,
            }
        };
        Ok(())
    }
}

impl Controller for PluginController {
    fn name(&self) -> &str {
        &self.name
    }

    fn update(
        &mut self,
        measurement: &Measurement,
        desired: &Desired,
        torque: &mut [f64],
    ) -> Result<(), ControlError> {
        self.check_lengths(measurement, desired, torque)?;
        let null = std::ptr::null::<f64>();
        let last = measurement.last_step;
        let feed = desired.feed_in_tool.quaternion();
        let m = RawMeasurement {
            time: measurement.time,
            q: measurement.q.as_ptr(),
            qd: measurement.qd.as_ptr(),
            has_last: i32::from(last.is_some()),
            last_q: last.map_or(null, |l| l.q.as_ptr()),
            last_qd: last.map_or(null, |l| l.qd.as_ptr()),
            last_qdd: last.map_or(null, |l| l.qdd.as_ptr()),
            last_torque: last.map_or(null, |l| l.torque.as_ptr()),
            desired_q: desired.q.as_ptr(),
            desired_qd: desired.qd.as_ptr(),
            desired_qdd: desired.qdd.as_ptr(),
            cutting: i32::from(desired.cutting),
            feed_in_tool: [feed.w, feed.i, feed.j, feed.k],
        };
        self.begin_call();
        // NaN first, so that a torque the plug-in does not write is caught below.
        self.torque.fill(f64::NAN);
        // SAFETY: the instance, the robot, a measurement whose arrays (checked to hold n
        // values) outlive the call, n writable doubles and the message buffer.
        let status = unsafe {
            (self.update_fn)(
                self.instance,
                self.robot_ptr(),
                &m,
                self.torque.as_mut_ptr(),
                self.message.as_mut_ptr().cast(),
                MESSAGE_BYTES,
            )
        };
        if status != 0 {
            return Err(self.failed(self.call_failure(&format!("update returned status {status}"))));
        }
        if let Some((i, u)) = self.torque.iter().enumerate().find(|(_, u)| !u.is_finite()) {
            return Err(self.failed(format!(
                "update returned U[{i}] = {u} (joint {}): every torque must be finite (U is NaN \
                 before the call, so an entry it does not write reads NaN)",
                i + 1
            )));
        }
        torque.copy_from_slice(&self.torque);
        if let Some(load_estimate) = self.load_estimate_fn {
            self.fetch_load_estimate(load_estimate, measurement)?;
        }
        Ok(())
    }

    /// `Some` from the start when the library exports `millsim_controller_load_estimate`
    /// (the run asks before the first update whether the log will hold an estimate), NaN
    /// until and whenever the plug-in gives none; `None` without the symbol.
    fn load_estimate(&self) -> Option<&LoadEstimate> {
        self.load_estimate_fn.map(|_| &self.estimate)
    }
}

impl Drop for PluginController {
    fn drop(&mut self) {
        if !self.instance.is_null() {
            // SAFETY: the instance create returned, destroyed once.
            unsafe { (self.destroy_fn)(self.instance) };
        }
        // SAFETY: from Box::into_raw in `load`, freed once, after the plug-in's last call.
        drop(unsafe { Box::from_raw(self.services) });
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn a_message_is_read_to_its_nul_and_an_empty_one_is_none() {
        assert_eq!(
            plugin_message(b"gain table empty\0junk"),
            Some("gain table empty".into())
        );
        assert_eq!(
            plugin_message(b"no nul at all"),
            Some("no nul at all".into())
        );
        assert_eq!(plugin_message(&[0; 8]), None);
    }

    #[test]
    fn the_feed_frame_is_kept_bit_for_bit_and_a_non_unit_one_refused() {
        let feed = UnitQuaternion::from_euler_angles(0.0, 0.0, 0.7);
        let q = feed.quaternion();
        let back = feed_frame([q.w, q.i, q.j, q.k]).unwrap();
        assert_eq!(back.quaternion().coords, q.coords);
        let refused = feed_frame([2.0, 0.0, 0.0, 0.0]).unwrap_err();
        assert!(refused.contains("norm 2"), "{refused}");
        assert!(feed_frame([f64::NAN, 0.0, 0.0, 0.0]).is_err());
    }
}
