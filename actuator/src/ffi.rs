//! The C ABI: `nbeam_actuator_run(argc, argv, hw, ctx)` runs the loop
//! around a table of C callbacks. The declarations a C program sees are
//! generated into `nbeam_actuator.h` (`supervisor abi --c-header`); the
//! structs here are laid out as that header says (a test compiles it
//! against their sizes and offsets).

use std::ffi::{c_char, c_int, c_void, CStr};

use clap::Parser;

use nbeam_shared::exit::Exit;
use nbeam_shared::node::NodeCli;
use nbeam_shared::samples::{RunInfo, ABI_VERSION};

use crate::hardware::{Hardware, HardwareError, Reading};

/// `struct nbeam_reading`.
#[repr(C)]
#[derive(Debug, Clone, Copy, Default)]
pub struct NbeamReading {
    pub y: f64,
    pub x_measured: [f64; 2],
}

pub type StartFn = unsafe extern "C" fn(*mut c_void, *const RunInfo) -> c_int;
pub type ReadFn = unsafe extern "C" fn(*mut c_void, u64, f64, *mut NbeamReading) -> c_int;
pub type WriteFn = unsafe extern "C" fn(*mut c_void, f64, *mut f64) -> c_int;
pub type StopFn = unsafe extern "C" fn(*mut c_void);

/// `struct nbeam_hardware`: a driver's callbacks; `read` and `write` are
/// required, the others may be NULL.
#[repr(C)]
#[derive(Debug, Clone, Copy)]
pub struct NbeamHardware {
    pub abi_version: u32,
    pub _reserved: u32,
    pub name: *const c_char,
    pub start: Option<StartFn>,
    pub read: Option<ReadFn>,
    pub write: Option<WriteFn>,
    pub safe: Option<WriteFn>,
    pub stop: Option<StopFn>,
}

/// Why a table of callbacks cannot be run.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
pub enum HardwareTableError {
    #[error("the hardware table is NULL")]
    Null,
    #[error("the hardware table says ABI version {found}, this library is version {ABI_VERSION}: rebuild the driver against this nbeam_actuator.h")]
    Version { found: u32 },
    #[error("hardware {name}: the `{callback}` callback is NULL; it is required")]
    Missing {
        name: String,
        callback: &'static str,
    },
}

/// A C driver as a [`Hardware`].
pub struct CHardware {
    table: NbeamHardware,
    ctx: *mut c_void,
    name: String,
    read: ReadFn,
    write: WriteFn,
}

impl CHardware {
    /// Check a driver's table.
    ///
    /// # Safety
    /// `table` is NULL or points to a valid `struct nbeam_hardware` whose
    /// `name` is NULL or a NUL-terminated string, and whose callbacks accept
    /// `ctx` for the whole run.
    pub unsafe fn new(
        table: *const NbeamHardware,
        ctx: *mut c_void,
    ) -> Result<CHardware, HardwareTableError> {
        let table = unsafe { table.as_ref() }.ok_or(HardwareTableError::Null)?;
        if table.abi_version != ABI_VERSION {
            return Err(HardwareTableError::Version {
                found: table.abi_version,
            });
        }
        let name = if table.name.is_null() {
            "unnamed C hardware".to_string()
        } else {
            unsafe { CStr::from_ptr(table.name) }
                .to_string_lossy()
                .into_owned()
        };
        let missing = |callback| HardwareTableError::Missing {
            name: name.clone(),
            callback,
        };
        let read = table.read.ok_or_else(|| missing("read"))?;
        let write = table.write.ok_or_else(|| missing("write"))?;
        Ok(CHardware {
            table: *table,
            ctx,
            name,
            read,
            write,
        })
    }
}

fn status(callback: &str, rc: c_int) -> Result<(), HardwareError> {
    match rc {
        0 => Ok(()),
        rc => Err(HardwareError::new(format!("{callback} returned {rc}"))),
    }
}

fn applied_by(callback: &str, f: WriteFn, ctx: *mut c_void, u: f64) -> Result<f64, HardwareError> {
    let mut applied = f64::NAN;
    // SAFETY: the driver promised (CHardware::new) that its callbacks take ctx.
    status(callback, unsafe { f(ctx, u, &mut applied) })?;
    Ok(applied)
}

impl Hardware for CHardware {
    fn name(&self) -> &str {
        &self.name
    }

    fn start(&mut self, run: &RunInfo) -> Result<(), HardwareError> {
        match self.table.start {
            // SAFETY: as in `applied_by`; `run` outlives the call.
            Some(f) => status("start", unsafe { f(self.ctx, run) }),
            None => Ok(()),
        }
    }

    fn read(&mut self, k: u64, t: f64) -> Result<Reading, HardwareError> {
        let mut out = NbeamReading {
            y: f64::NAN,
            x_measured: [f64::NAN; 2],
        };
        // SAFETY: as in `applied_by`; `out` outlives the call.
        status("read", unsafe { (self.read)(self.ctx, k, t, &mut out) })?;
        Ok(Reading {
            y: out.y,
            x_measured: out.x_measured,
        })
    }

    fn write(&mut self, u: f64) -> Result<f64, HardwareError> {
        applied_by("write", self.write, self.ctx, u)
    }

    fn safe(&mut self, u_safe: f64) -> Result<f64, HardwareError> {
        match self.table.safe {
            Some(f) => applied_by("safe", f, self.ctx, u_safe),
            None => self.write(u_safe),
        }
    }

    fn stop(&mut self) {
        if let Some(f) = self.table.stop {
            // SAFETY: as in `applied_by`.
            unsafe { f(self.ctx) }
        }
    }
}

/// The process's arguments as Rust strings (lossy: they are paths and a
/// prefix the supervisor wrote).
///
/// # Safety
/// `argv` holds `argc` NUL-terminated strings, or is NULL.
unsafe fn arguments(argc: c_int, argv: *const *const c_char) -> Vec<String> {
    if argv.is_null() {
        return Vec::new();
    }
    (0..usize::try_from(argc).unwrap_or(0))
        .map(|i| unsafe { *argv.add(i) })
        .take_while(|p| !p.is_null())
        .map(|p| unsafe { CStr::from_ptr(p) }.to_string_lossy().into_owned())
        .collect()
}

/// Run the actuator side of one pipeline run around a C driver's callbacks
/// and return the process's exit status.
///
/// # Safety
/// `argv` holds `argc` NUL-terminated strings; `hw` is NULL or a valid
/// `struct nbeam_hardware` (see [`CHardware::new`]); `ctx` is what its
/// callbacks expect.
#[no_mangle]
pub unsafe extern "C" fn nbeam_actuator_run(
    argc: c_int,
    argv: *const *const c_char,
    hw: *const NbeamHardware,
    ctx: *mut c_void,
) -> c_int {
    let args = unsafe { arguments(argc, argv) };
    // A panic must not unwind into the C caller.
    let outcome = std::panic::catch_unwind(std::panic::AssertUnwindSafe(|| {
        let cli = match NodeCli::try_parse_from(&args) {
            Ok(cli) => cli,
            Err(e) => {
                let _ = e.print();
                return Exit::Config;
            }
        };
        match unsafe { CHardware::new(hw, ctx) } {
            Ok(hardware) => {
                crate::exit_status(crate::run_process(&cli.args, move |_| Ok(hardware)))
            }
            Err(e) => {
                eprintln!("{}: {e}", crate::ROLE);
                Exit::Config
            }
        }
    }));
    c_int::from(outcome.unwrap_or(Exit::Failure).code())
}

#[cfg(test)]
mod tests {
    use super::*;
    use core::mem::{offset_of, size_of};
    use nbeam_shared::abi::c::{HARDWARE_LAYOUT, READING_LAYOUT};

    #[test]
    fn the_callback_structs_are_laid_out_as_the_header_says() {
        let reading = [
            ("y", offset_of!(NbeamReading, y)),
            ("x_measured", offset_of!(NbeamReading, x_measured)),
        ];
        assert_eq!(size_of::<NbeamReading>(), READING_LAYOUT.size);
        assert_eq!(&reading[..], READING_LAYOUT.fields);
        let hardware = [
            ("abi_version", offset_of!(NbeamHardware, abi_version)),
            ("_reserved", offset_of!(NbeamHardware, _reserved)),
            ("name", offset_of!(NbeamHardware, name)),
            ("start", offset_of!(NbeamHardware, start)),
            ("read", offset_of!(NbeamHardware, read)),
            ("write", offset_of!(NbeamHardware, write)),
            ("safe", offset_of!(NbeamHardware, safe)),
            ("stop", offset_of!(NbeamHardware, stop)),
        ];
        assert_eq!(size_of::<NbeamHardware>(), HARDWARE_LAYOUT.size);
        assert_eq!(&hardware[..], HARDWARE_LAYOUT.fields);
    }

    unsafe extern "C" fn read_nothing(
        _: *mut c_void,
        _: u64,
        _: f64,
        _: *mut NbeamReading,
    ) -> c_int {
        0
    }

    fn table() -> NbeamHardware {
        NbeamHardware {
            abi_version: ABI_VERSION,
            _reserved: 0,
            name: c"test rig".as_ptr(),
            start: None,
            read: Some(read_nothing),
            write: None,
            safe: None,
            stop: None,
        }
    }

    #[test]
    fn a_table_without_a_required_callback_or_of_another_version_is_refused() {
        let err = |t: *const NbeamHardware| {
            // SAFETY: `t` is NULL or a table on this stack frame.
            unsafe { CHardware::new(t, core::ptr::null_mut()) }.err()
        };
        assert_eq!(err(core::ptr::null()), Some(HardwareTableError::Null));
        let no_write = table();
        assert_eq!(
            err(&no_write),
            Some(HardwareTableError::Missing {
                name: "test rig".into(),
                callback: "write"
            })
        );
        let old = NbeamHardware {
            abi_version: 1,
            ..table()
        };
        assert_eq!(err(&old), Some(HardwareTableError::Version { found: 1 }));
        let message = HardwareTableError::Version { found: 1 }.to_string();
        assert!(message.contains("rebuild the driver"), "{message}");
    }
}
