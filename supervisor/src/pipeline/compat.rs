//! The sample-type check of a plant process (the project's or a foreign
//! actuator) before the rest of the pipeline starts: it is started first and
//! creates its services with its own layouts, and the supervisor compares them
//! with the ABI. A mismatch is reported with both layouts instead of a hang or
//! a raw iceoryx2 error.

use std::fmt::Debug;
use std::time::{Duration, Instant};

use iceoryx2::prelude::*;
use iceoryx2::service::messaging_pattern::MessagingPattern;

use nbeam_shared::ipc::{self, topic, Ipc};
use nbeam_shared::samples::{Command, Measurement};

use super::launch::Process;

/// Name, size and alignment of a sample type.
#[derive(Debug, Clone, PartialEq, Eq)]
pub struct Layout {
    pub type_name: String,
    pub size: usize,
    pub alignment: usize,
}

impl std::fmt::Display for Layout {
    fn fmt(&self, f: &mut std::fmt::Formatter<'_>) -> std::fmt::Result {
        write!(
            f,
            "{} ({} bytes, alignment {})",
            self.type_name, self.size, self.alignment
        )
    }
}

fn expected<T: ZeroCopySend>() -> Layout {
    Layout {
        // SAFETY: type_name() is a plain accessor of the derived constant.
        type_name: unsafe { <T as ZeroCopySend>::type_name() }.to_string(),
        size: std::mem::size_of::<T>(),
        alignment: std::mem::align_of::<T>(),
    }
}

#[derive(Debug, thiserror::Error)]
pub enum CompatError {
    #[error("service {service}: the {role} process offers {offered}, the pipeline expects {expected}; make its sample type match the README's ABI table")]
    Mismatch {
        service: String,
        role: &'static str,
        expected: Layout,
        offered: Layout,
    },
    #[error("the {role} process exited before it opened its services ({status}); its log {log} ends with: {last_line}")]
    Exited {
        role: &'static str,
        status: String,
        log: String,
        last_line: String,
    },
    #[error("the {role} process did not open {service} within {timeout:.1} s (pipeline.startup_timeout); see {log}")]
    Timeout {
        role: &'static str,
        service: String,
        timeout: f64,
        log: String,
    },
}

/// The payload layout of an existing publish-subscribe service, if it exists.
fn offered(name: &str) -> Option<Layout> {
    let service_name = ServiceName::new(name).ok()?;
    let details = Ipc::details(
        &service_name,
        Config::global_config(),
        MessagingPattern::PublishSubscribe,
    )
    .ok()??;
    let p = &details
        .static_details
        .publish_subscribe()
        .message_type_details()
        .payload;
    Some(Layout {
        type_name: p.type_name().to_string(),
        size: p.size(),
        alignment: p.alignment(),
    })
}

/// The last non-empty line of a process log, the usual place of its reason.
pub(crate) fn last_line(log: &std::path::Path) -> Option<String> {
    let text = std::fs::read_to_string(log).ok()?;
    text.lines()
        .rev()
        .find(|l| !l.trim().is_empty())
        .map(str::to_string)
}

fn check<T: ZeroCopySend + Debug>(name: &str, role: &'static str) -> Result<bool, CompatError> {
    match offered(name) {
        None => Ok(false),
        Some(layout) if layout == expected::<T>() => Ok(true),
        Some(layout) => Err(CompatError::Mismatch {
            service: name.to_string(),
            role,
            expected: expected::<T>(),
            offered: layout,
        }),
    }
}

/// Wait until `plant` has created `<prefix>/measurement` and `<prefix>/command`,
/// and check their payload layouts against the ABI.
pub fn check_plant(
    prefix: &str,
    plant: &mut Process,
    timeout: Duration,
) -> Result<(), CompatError> {
    let role = plant.role.as_str();
    let measurement = ipc::service_name_of(prefix, topic::MEASUREMENT);
    let command = ipc::service_name_of(prefix, topic::COMMAND);
    let started = Instant::now();
    loop {
        let m = check::<Measurement>(&measurement, role)?;
        let c = check::<Command>(&command, role)?;
        if m && c {
            return Ok(());
        }
        if let Ok(Some(status)) = plant.child.try_wait() {
            return Err(CompatError::Exited {
                role,
                status: status.to_string(),
                log: plant.log.display().to_string(),
                last_line: last_line(&plant.log).unwrap_or_else(|| "(nothing)".to_string()),
            });
        }
        if started.elapsed() >= timeout {
            return Err(CompatError::Timeout {
                role,
                service: if m { command } else { measurement },
                timeout: timeout.as_secs_f64(),
                log: plant.log.display().to_string(),
            });
        }
        std::thread::sleep(Duration::from_millis(2));
    }
}
