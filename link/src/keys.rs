//! Every key expression on the link, in one place.

/// The agent of `host` answers run requests here.
pub fn agent_runs(host: &str) -> String {
    format!("nbeam/agent/{host}/run")
}

/// The agent of `host` holds this liveliness token while it serves.
pub fn agent_alive(host: &str) -> String {
    format!("nbeam/alive/agent/{host}")
}

/// The leader of run `run` holds this liveliness token while the run lasts.
pub fn leader_alive(run: &str) -> String {
    format!("nbeam/alive/leader/{run}")
}

/// The agent's news about run `run` (ready, finished, failed).
pub fn agent_events(run: &str) -> String {
    format!("nbeam/run/{run}/agent")
}

/// Topic `topic` of run `run` on the link.
pub fn topic(run: &str, topic: &str) -> String {
    format!("nbeam/run/{run}/topic/{topic}")
}

/// A run's name is part of key expressions: only characters Zenoh keeps
/// literal.
/// It also names the rig's run directory, so it starts with a letter or a
/// digit (no `.` or `..`) and is at most 200 characters.
pub fn valid_run_name(run: &str) -> bool {
    run.len() <= 200
        && run.starts_with(|c: char| c.is_ascii_alphanumeric())
        && run
            .chars()
            .all(|c| c.is_ascii_alphanumeric() || matches!(c, '-' | '_' | '.'))
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn run_names_with_key_expression_syntax_are_refused() {
        assert!(valid_run_name("nbeam-7.2-20261221T1200-ab12"));
        for bad in [
            "", ".", "..", ".hidden", "a/b", "a*", "$x", "a b", "a?b", "a#b",
        ] {
            assert!(!valid_run_name(bad), "{bad}");
        }
    }
}
