//! The librealsense C API, loaded at run time.
//!
//! Why at run time: Debian has no librealsense package, and building it is long; the pinned
//! `pyrealsense2` wheel carries the whole SDK inside its extension module and exports the C
//! API from it (`scripts/bootstrap.sh` puts it in `.cache/`). That module refers to CPython's
//! data symbols, so the Python runtime library is loaded first with `RTLD_GLOBAL` (no
//! interpreter is started). Every function used is declared once in [`Api`]; every call goes
//! through [`Api::check`], which turns an `rs2_error` into a [`RealSenseError`] carrying the
//! SDK's message and the failing function.

use std::ffi::{c_char, c_int, c_void, CStr};
use std::path::PathBuf;
use std::sync::OnceLock;

use super::RealSenseError;

/// `RS2_API_VERSION` of the SDK this crate is written against (2.57.7).
pub const API_VERSION: c_int = 25707;
/// Environment variable naming the library that exports the C API.
pub const LIB_ENV: &str = "MANIPULENS_REALSENSE_LIB";
/// Environment variable naming the Python runtime library to load first.
pub const PYTHON_LIB_ENV: &str = "MANIPULENS_PYTHON_LIB";
/// The Python runtime library the pinned wheel was built for.
pub const PYTHON_LIB_DEFAULT: &str = "libpython3.11.so.1.0";
/// What to do when the library is missing.
pub const INSTALL_HINT: &str = "run `source scripts/bootstrap.sh` (it installs the pinned \
     pyrealsense2==2.57.7.10387 wheel's SDK into .cache/realsense and sets \
     MANIPULENS_REALSENSE_LIB), and install the Python runtime library (Debian: \
     `apt-get install libpython3.11`)";

/// Opaque SDK handles (`rs2_context*`, `rs2_device*` …): only passed back to the SDK.
pub type Handle = *mut c_void;
/// A `const rs2_stream_profile*`, owned by the SDK.
pub type Profile = *const c_void;
/// `rs2_frame_callback_ptr`: the callee owns the frame and releases it.
pub type FrameCallback = unsafe extern "C" fn(frame: Handle, user: *mut c_void);
/// A deleter of injected pixels.
pub type Deleter = unsafe extern "C" fn(*mut c_void);
type ErrorOut = *mut Handle;

/// `rs2_intrinsics`.
#[repr(C)]
#[allow(missing_docs)] // the fields of librealsense's C header
#[derive(Debug, Clone, Copy, Default)]
pub struct Rs2Intrinsics {
    pub width: c_int,
    pub height: c_int,
    pub ppx: f32,
    pub ppy: f32,
    pub fx: f32,
    pub fy: f32,
    pub model: c_int,
    pub coeffs: [f32; 5],
}

/// `rs2_extrinsics`: rotation column-major, translation in metres.
#[repr(C)]
#[allow(missing_docs)] // the fields of librealsense's C header
#[derive(Debug, Clone, Copy, Default)]
pub struct Rs2Extrinsics {
    pub rotation: [f32; 9],
    pub translation: [f32; 3],
}

/// `rs2_video_stream`.
#[repr(C)]
#[allow(missing_docs)] // the fields of librealsense's C header
#[derive(Debug, Clone, Copy)]
pub struct Rs2VideoStream {
    pub stream: c_int,
    pub index: c_int,
    pub uid: c_int,
    pub width: c_int,
    pub height: c_int,
    pub fps: c_int,
    pub bpp: c_int,
    pub format: c_int,
    pub intrinsics: Rs2Intrinsics,
}

/// `rs2_motion_device_intrinsic`.
#[repr(C)]
#[allow(missing_docs)] // the fields of librealsense's C header
#[derive(Debug, Clone, Copy, Default)]
pub struct Rs2MotionIntrinsics {
    pub data: [[f32; 4]; 3],
    pub noise_variances: [f32; 3],
    pub bias_variances: [f32; 3],
}

/// `rs2_motion_stream`.
#[repr(C)]
#[allow(missing_docs)] // the fields of librealsense's C header
#[derive(Debug, Clone, Copy)]
pub struct Rs2MotionStream {
    pub stream: c_int,
    pub index: c_int,
    pub uid: c_int,
    pub fps: c_int,
    pub format: c_int,
    pub intrinsics: Rs2MotionIntrinsics,
}

/// `rs2_software_video_frame`.
#[repr(C)]
#[allow(missing_docs)] // the fields of librealsense's C header
pub struct Rs2SoftwareVideoFrame {
    pub pixels: *mut c_void,
    pub deleter: Option<Deleter>,
    pub stride: c_int,
    pub bpp: c_int,
    pub timestamp: f64,
    pub domain: c_int,
    pub frame_number: c_int,
    pub profile: Profile,
    pub depth_units: f32,
}

/// `rs2_software_motion_frame`.
#[repr(C)]
#[allow(missing_docs)] // the fields of librealsense's C header
pub struct Rs2SoftwareMotionFrame {
    pub data: *mut c_void,
    pub deleter: Option<Deleter>,
    pub timestamp: f64,
    pub domain: c_int,
    pub frame_number: c_int,
    pub profile: Profile,
}

/// The SDK's enum values used here (API 25707), each checked against the library's own
/// `*_to_string` at load, so a different SDK fails loudly instead of misreading streams.
#[allow(missing_docs)] // named as in the C headers (RS2_STREAM_DEPTH …)
pub mod consts {
    use std::ffi::c_int;
    pub const STREAM_ANY: c_int = 0;
    pub const STREAM_DEPTH: c_int = 1;
    pub const STREAM_COLOR: c_int = 2;
    pub const STREAM_GYRO: c_int = 5;
    pub const STREAM_ACCEL: c_int = 6;
    pub const FORMAT_ANY: c_int = 0;
    pub const FORMAT_Z16: c_int = 1;
    pub const FORMAT_RGB8: c_int = 5;
    pub const FORMAT_MOTION_XYZ32F: c_int = 16;
    pub const OPTION_DEPTH_UNITS: c_int = 28;
    pub const INFO_NAME: c_int = 0;
    pub const INFO_SERIAL: c_int = 1;
    pub const INFO_FIRMWARE: c_int = 2;
    pub const INFO_USB_TYPE: c_int = 9;
    pub const INFO_PRODUCT_LINE: c_int = 10;
    pub const EXT_MOTION_FRAME: c_int = 9;
    pub const EXT_COMPOSITE_FRAME: c_int = 10;
    pub const EXT_DEPTH_FRAME: c_int = 12;
    pub const EXT_PLAYBACK: c_int = 16;
    pub const EXT_MOTION_SENSOR: c_int = 43;
    pub const MATCHER_DEFAULT: c_int = 6;
    pub const PLAYBACK_STOPPED: c_int = 3;
    pub const DOMAIN_HARDWARE_CLOCK: c_int = 0;
}

macro_rules! api {
    ($($name:ident: fn($($arg:ty),*) $(-> $ret:ty)?;)*) => {
        /// The C functions used, resolved once from the loaded library.
        #[allow(non_snake_case, missing_docs)]
        pub struct Api {
            $(pub $name: unsafe extern "C" fn($($arg),*) $(-> $ret)?,)*
            _lib: libloading::os::unix::Library,
            _python: libloading::os::unix::Library,
            /// The library's path.
            pub path: PathBuf,
        }

        impl Api {
            /// Resolves every symbol; fails on the first one missing.
            ///
            /// # Safety
            /// `lib` must be librealsense 2.x, whose exports have the declared signatures.
            unsafe fn resolve(
                lib: libloading::os::unix::Library,
                python: libloading::os::unix::Library,
                path: PathBuf,
            ) -> Result<Api, RealSenseError> {
                Ok(Api {
                    $($name: *lib
                        .get::<unsafe extern "C" fn($($arg),*) $(-> $ret)?>(
                            concat!(stringify!($name), "\0").as_bytes(),
                        )
                        .map_err(|e| RealSenseError::Load {
                            what: format!("{}: {}", path.display(), e),
                        })?,)*
                    _lib: lib,
                    _python: python,
                    path,
                })
            }
        }
    };
}

api! {
    rs2_get_api_version: fn(ErrorOut) -> c_int;
    rs2_get_error_message: fn(Handle) -> *const c_char;
    rs2_get_failed_function: fn(Handle) -> *const c_char;
    rs2_get_failed_args: fn(Handle) -> *const c_char;
    rs2_free_error: fn(Handle);
    rs2_stream_to_string: fn(c_int) -> *const c_char;
    rs2_format_to_string: fn(c_int) -> *const c_char;
    rs2_option_to_string: fn(c_int) -> *const c_char;
    rs2_camera_info_to_string: fn(c_int) -> *const c_char;
    rs2_extension_to_string: fn(c_int) -> *const c_char;
    rs2_matchers_to_string: fn(c_int) -> *const c_char;
    rs2_playback_status_to_string: fn(c_int) -> *const c_char;
    rs2_timestamp_domain_to_string: fn(c_int) -> *const c_char;
    rs2_distortion_to_string: fn(c_int) -> *const c_char;
    rs2_create_context: fn(c_int, ErrorOut) -> Handle;
    rs2_delete_context: fn(Handle);
    rs2_query_devices: fn(Handle, ErrorOut) -> Handle;
    rs2_get_device_count: fn(Handle, ErrorOut) -> c_int;
    rs2_create_device: fn(Handle, c_int, ErrorOut) -> Handle;
    rs2_delete_device_list: fn(Handle);
    rs2_delete_device: fn(Handle);
    rs2_supports_device_info: fn(Handle, c_int, ErrorOut) -> c_int;
    rs2_get_device_info: fn(Handle, c_int, ErrorOut) -> *const c_char;
    rs2_is_device_extendable_to: fn(Handle, c_int, ErrorOut) -> c_int;
    rs2_query_sensors: fn(Handle, ErrorOut) -> Handle;
    rs2_get_sensors_count: fn(Handle, ErrorOut) -> c_int;
    rs2_create_sensor: fn(Handle, c_int, ErrorOut) -> Handle;
    rs2_delete_sensor_list: fn(Handle);
    rs2_delete_sensor: fn(Handle);
    rs2_is_sensor_extendable_to: fn(Handle, c_int, ErrorOut) -> c_int;
    rs2_create_config: fn(ErrorOut) -> Handle;
    rs2_delete_config: fn(Handle);
    rs2_config_enable_stream: fn(Handle, c_int, c_int, c_int, c_int, c_int, c_int, ErrorOut);
    rs2_config_enable_device: fn(Handle, *const c_char, ErrorOut);
    rs2_config_enable_device_from_file_repeat_option: fn(Handle, *const c_char, c_int, ErrorOut);
    rs2_config_enable_record_to_file: fn(Handle, *const c_char, ErrorOut);
    rs2_config_resolve: fn(Handle, Handle, ErrorOut) -> Handle;
    rs2_create_pipeline: fn(Handle, ErrorOut) -> Handle;
    rs2_delete_pipeline: fn(Handle);
    rs2_pipeline_start_with_config_and_callback:
        fn(Handle, Handle, FrameCallback, *mut c_void, ErrorOut) -> Handle;
    rs2_pipeline_start_with_config: fn(Handle, Handle, ErrorOut) -> Handle;
    rs2_pipeline_try_wait_for_frames: fn(Handle, *mut Handle, u32, ErrorOut) -> c_int;
    rs2_pipeline_stop: fn(Handle, ErrorOut);
    rs2_delete_pipeline_profile: fn(Handle);
    rs2_pipeline_profile_get_streams: fn(Handle, ErrorOut) -> Handle;
    rs2_pipeline_profile_get_device: fn(Handle, ErrorOut) -> Handle;
    rs2_get_stream_profiles_count: fn(Handle, ErrorOut) -> c_int;
    rs2_get_stream_profile: fn(Handle, c_int, ErrorOut) -> Profile;
    rs2_delete_stream_profiles_list: fn(Handle);
    rs2_get_stream_profile_data:
        fn(Profile, *mut c_int, *mut c_int, *mut c_int, *mut c_int, *mut c_int, ErrorOut);
    rs2_get_video_stream_intrinsics: fn(Profile, *mut Rs2Intrinsics, ErrorOut);
    rs2_get_extrinsics: fn(Profile, Profile, *mut Rs2Extrinsics, ErrorOut);
    rs2_playback_device_set_real_time: fn(Handle, c_int, ErrorOut);
    rs2_playback_get_duration: fn(Handle, ErrorOut) -> u64;
    rs2_playback_get_position: fn(Handle, ErrorOut) -> u64;
    rs2_playback_device_get_current_status: fn(Handle, ErrorOut) -> c_int;
    rs2_release_frame: fn(Handle);
    rs2_is_frame_extendable_to: fn(Handle, c_int, ErrorOut) -> c_int;
    rs2_embedded_frames_count: fn(Handle, ErrorOut) -> c_int;
    rs2_extract_frame: fn(Handle, c_int, ErrorOut) -> Handle;
    rs2_get_frame_stream_profile: fn(Handle, ErrorOut) -> Profile;
    rs2_get_frame_data: fn(Handle, ErrorOut) -> *const c_void;
    rs2_get_frame_data_size: fn(Handle, ErrorOut) -> c_int;
    rs2_get_frame_width: fn(Handle, ErrorOut) -> c_int;
    rs2_get_frame_height: fn(Handle, ErrorOut) -> c_int;
    rs2_get_frame_stride_in_bytes: fn(Handle, ErrorOut) -> c_int;
    rs2_get_frame_timestamp: fn(Handle, ErrorOut) -> f64;
    rs2_get_frame_number: fn(Handle, ErrorOut) -> u64;
    rs2_depth_frame_get_units: fn(Handle, ErrorOut) -> f32;
    rs2_create_software_device: fn(ErrorOut) -> Handle;
    rs2_software_device_add_sensor: fn(Handle, *const c_char, ErrorOut) -> Handle;
    rs2_software_sensor_add_video_stream_ex: fn(Handle, Rs2VideoStream, c_int, ErrorOut) -> Profile;
    rs2_software_sensor_add_motion_stream_ex: fn(Handle, Rs2MotionStream, c_int, ErrorOut) -> Profile;
    rs2_software_sensor_add_read_only_option: fn(Handle, c_int, f32, ErrorOut);
    rs2_software_sensor_on_video_frame: fn(Handle, Rs2SoftwareVideoFrame, ErrorOut);
    rs2_software_sensor_on_motion_frame: fn(Handle, Rs2SoftwareMotionFrame, ErrorOut);
    rs2_software_device_create_matcher: fn(Handle, c_int, ErrorOut);
    rs2_software_device_register_info: fn(Handle, c_int, *const c_char, ErrorOut);
    rs2_register_extrinsics: fn(Profile, Profile, Rs2Extrinsics, ErrorOut);
    rs2_open: fn(Handle, Profile, ErrorOut);
    rs2_open_multiple: fn(Handle, *const Profile, c_int, ErrorOut);
    rs2_close: fn(Handle, ErrorOut);
    rs2_start: fn(Handle, FrameCallback, *mut c_void, ErrorOut);
    rs2_stop: fn(Handle, ErrorOut);
    rs2_create_sync_processing_block: fn(ErrorOut) -> Handle;
    rs2_start_processing_fptr: fn(Handle, FrameCallback, *mut c_void, ErrorOut);
    rs2_process_frame: fn(Handle, Handle, ErrorOut);
    rs2_delete_processing_block: fn(Handle);
}

// SAFETY: the table holds plain function pointers and the library handles; the SDK's
// functions are thread-safe on distinct objects.
unsafe impl Send for Api {}
unsafe impl Sync for Api {}

static API: OnceLock<Result<Api, RealSenseError>> = OnceLock::new();

/// The library's path: `MANIPULENS_REALSENSE_LIB`, else where the bootstrap puts it.
pub fn library_path() -> PathBuf {
    match std::env::var_os(LIB_ENV) {
        Some(p) if !p.is_empty() => PathBuf::from(p),
        _ => PathBuf::from(".cache/realsense/pyrealsense2.cpython-311-x86_64-linux-gnu.so"),
    }
}

/// The loaded SDK (loaded on first use; a failure is remembered and returned again).
pub fn api() -> Result<&'static Api, RealSenseError> {
    API.get_or_init(load).as_ref().map_err(Clone::clone)
}

fn load() -> Result<Api, RealSenseError> {
    use libloading::os::unix::{Library, RTLD_GLOBAL, RTLD_NOW};
    let path = library_path();
    if !path.is_file() {
        return Err(RealSenseError::Missing {
            what: format!("{} does not exist", path.display()),
        });
    }
    let python_name = std::env::var(PYTHON_LIB_ENV).unwrap_or_else(|_| PYTHON_LIB_DEFAULT.into());
    // SAFETY: loading libraries runs their initialisers; both are the pinned ones (the
    // bootstrap checks the SDK's SHA-256), and libpython's initialisers start no interpreter.
    let python =
        unsafe { Library::open(Some(&python_name), RTLD_NOW | RTLD_GLOBAL) }.map_err(|e| {
            RealSenseError::Missing {
                what: format!(
                    "the Python runtime library {python_name} (the SDK needs its symbols): {e}"
                ),
            }
        })?;
    let lib = unsafe { Library::open(Some(&path), RTLD_NOW | RTLD_GLOBAL) }.map_err(|e| {
        RealSenseError::Load {
            what: format!("{}: {e}", path.display()),
        }
    })?;
    // SAFETY: the library is librealsense (checked next by its version and enum names).
    let api = unsafe { Api::resolve(lib, python, path)? };
    let version = api.check(|e| unsafe { (api.rs2_get_api_version)(e) })?;
    if version / 100 != API_VERSION / 100 {
        return Err(RealSenseError::Load {
            what: format!(
                "{}: librealsense API version {version}, expected 2.57.x ({API_VERSION})",
                api.path.display()
            ),
        });
    }
    api.verify_enums()?;
    Ok(api)
}

/// A C string from the SDK (static or owned by an object still alive) as a `String`.
///
/// # Safety
/// `p` is null or points at a NUL-terminated string valid for the call.
pub unsafe fn string(p: *const c_char) -> String {
    if p.is_null() {
        String::new()
    } else {
        CStr::from_ptr(p).to_string_lossy().into_owned()
    }
}

impl Api {
    /// Calls `f` with an error slot; an error the SDK reports becomes a [`RealSenseError`]
    /// with its message (and the slot is freed).
    pub fn check<T>(&self, f: impl FnOnce(ErrorOut) -> T) -> Result<T, RealSenseError> {
        let mut err: Handle = std::ptr::null_mut();
        let out = f(&mut err);
        if err.is_null() {
            return Ok(out);
        }
        // SAFETY: `err` is an rs2_error the SDK just allocated; freed once, here.
        let (function, args, message) = unsafe {
            let r = (
                string((self.rs2_get_failed_function)(err)),
                string((self.rs2_get_failed_args)(err)),
                string((self.rs2_get_error_message)(err)),
            );
            (self.rs2_free_error)(err);
            r
        };
        Err(RealSenseError::Sdk {
            function,
            args,
            message,
        })
    }

    /// Checks that the enum values in [`consts`] mean what this crate assumes.
    fn verify_enums(&self) -> Result<(), RealSenseError> {
        use consts::*;
        type ToString = unsafe extern "C" fn(c_int) -> *const c_char;
        let table: [(ToString, c_int, &str); 22] = [
            (self.rs2_stream_to_string, STREAM_ANY, "Any"),
            (self.rs2_stream_to_string, STREAM_DEPTH, "Depth"),
            (self.rs2_stream_to_string, STREAM_COLOR, "Color"),
            (self.rs2_stream_to_string, STREAM_GYRO, "Gyro"),
            (self.rs2_stream_to_string, STREAM_ACCEL, "Accel"),
            (self.rs2_format_to_string, FORMAT_ANY, "ANY"),
            (self.rs2_format_to_string, FORMAT_Z16, "Z16"),
            (self.rs2_format_to_string, FORMAT_RGB8, "RGB8"),
            (
                self.rs2_format_to_string,
                FORMAT_MOTION_XYZ32F,
                "MOTION_XYZ32F",
            ),
            (self.rs2_option_to_string, OPTION_DEPTH_UNITS, "Depth Units"),
            (self.rs2_camera_info_to_string, INFO_NAME, "Name"),
            (self.rs2_camera_info_to_string, INFO_SERIAL, "Serial Number"),
            (
                self.rs2_camera_info_to_string,
                INFO_FIRMWARE,
                "Firmware Version",
            ),
            (
                self.rs2_camera_info_to_string,
                INFO_USB_TYPE,
                "Usb Type Descriptor",
            ),
            (
                self.rs2_camera_info_to_string,
                INFO_PRODUCT_LINE,
                "Product Line",
            ),
            (
                self.rs2_extension_to_string,
                EXT_MOTION_FRAME,
                "Motion Frame",
            ),
            (
                self.rs2_extension_to_string,
                EXT_COMPOSITE_FRAME,
                "Composite Frame",
            ),
            (self.rs2_extension_to_string, EXT_DEPTH_FRAME, "Depth Frame"),
            (self.rs2_extension_to_string, EXT_PLAYBACK, "Playback"),
            (
                self.rs2_extension_to_string,
                EXT_MOTION_SENSOR,
                "Motion Sensor",
            ),
            (self.rs2_matchers_to_string, MATCHER_DEFAULT, "Default"),
            (
                self.rs2_playback_status_to_string,
                PLAYBACK_STOPPED,
                "Stopped",
            ),
        ];
        for (to_string, value, expected) in table {
            // SAFETY: the *_to_string functions return static strings for any value.
            let got = unsafe { string(to_string(value)) };
            if got != expected {
                return Err(RealSenseError::Load {
                    what: format!(
                        "{}: enum value {value} is {got:?}, expected {expected:?} (another SDK \
                         version?)",
                        self.path.display()
                    ),
                });
            }
        }
        // SAFETY: as above.
        let domain =
            unsafe { string((self.rs2_timestamp_domain_to_string)(DOMAIN_HARDWARE_CLOCK)) };
        if domain != "Hardware Clock" {
            return Err(RealSenseError::Load {
                what: format!("timestamp domain 0 is {domain:?}"),
            });
        }
        Ok(())
    }

    /// The SDK's name of a distortion model value.
    pub fn distortion_name(&self, model: c_int) -> String {
        // SAFETY: static strings for any value.
        unsafe { string((self.rs2_distortion_to_string)(model)) }
    }

    /// The SDK's name of a format value (`"RGB8"`, `"Z16"` …).
    pub fn format_name(&self, format: c_int) -> String {
        // SAFETY: static strings for any value.
        unsafe { string((self.rs2_format_to_string)(format)) }
    }
}
