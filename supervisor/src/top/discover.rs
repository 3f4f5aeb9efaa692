//! Finding the pipelines on this host: every publish-subscribe service
//! named `<prefix>/health/<role>` in the iceoryx2 domain, grouped by prefix.

use std::collections::{BTreeMap, BTreeSet};

use iceoryx2::prelude::*;
use iceoryx2::service::static_config::messaging_pattern::MessagingPattern as StaticPattern;

use nbeam_shared::health::parse_service_name;
use nbeam_shared::ipc::{Ipc, IpcError};
use nbeam_shared::Role;

/// The roles with a health service, by run prefix.
pub type Found = BTreeMap<String, BTreeSet<Role>>;

/// Group health service names by prefix, keeping the prefixes that start
/// with `filter` (all without one); other names are ignored.
pub fn group<'a>(names: impl IntoIterator<Item = &'a str>, filter: Option<&str>) -> Found {
    let mut found = Found::new();
    for name in names {
        let Some((prefix, role)) = parse_service_name(name) else {
            continue;
        };
        if filter.is_some_and(|f| !prefix.starts_with(f)) {
            continue;
        }
        found.entry(prefix.to_string()).or_default().insert(role);
    }
    found
}

/// The health services of the domain this process uses.
pub fn health_services(filter: Option<&str>) -> Result<Found, IpcError> {
    let mut names = Vec::new();
    Ipc::list(Config::global_config(), |service| {
        let details = &service.static_details;
        if matches!(
            details.messaging_pattern(),
            StaticPattern::PublishSubscribe(_)
        ) {
            names.push(details.name().as_str().to_string());
        }
        CallbackProgression::Continue
    })
    .map_err(|e| IpcError::new("iceoryx2 services", "list", e))?;
    Ok(group(names.iter().map(String::as_str), filter))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn health_services_are_grouped_by_prefix_and_filtered() {
        let names = [
            "nbeam/adaptive/1-0-a/health/plant",
            "nbeam/adaptive/1-0-a/health/logger",
            "nbeam/adaptive/1-0-a/measurement",
            "nbeam/tsmc/2-0-b/health/estimator",
            "nbeam/tsmc/2-0-b/health/actuator",
            "elsewhere/topic",
        ];
        let all = group(names, None);
        assert_eq!(
            all.keys().collect::<Vec<_>>(),
            ["nbeam/adaptive/1-0-a", "nbeam/tsmc/2-0-b"]
        );
        assert_eq!(
            all["nbeam/adaptive/1-0-a"],
            BTreeSet::from([Role::Plant, Role::Logger])
        );
        assert_eq!(all["nbeam/tsmc/2-0-b"], BTreeSet::from([Role::Estimator]));
        let some = group(names, Some("nbeam/tsmc"));
        assert_eq!(some.keys().collect::<Vec<_>>(), ["nbeam/tsmc/2-0-b"]);
        assert!(group(names, Some("nbeam/smc")).is_empty());
    }
}
