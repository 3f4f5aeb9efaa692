//! Whether an agent takes a run a leader asks for: a pure decision, so it
//! can be checked case by case.

use nbeam_link::keys::valid_run_name;
use nbeam_link::proto::RunRequest;
use nbeam_shared::{Role, Scenario};

use super::agent_config::AgentConfig;

/// The scenario to run, or why the request is refused (sent back to the
/// leader as is).
pub fn admit(
    config: &AgentConfig,
    busy: Option<&str>,
    req: &RunRequest,
) -> Result<Scenario, String> {
    if let Some(run) = busy {
        return Err(format!(
            "the agent on host `{}` is running {run}; it runs one at a time: try again when it ends",
            config.host
        ));
    }
    if req.host != config.host {
        return Err(format!(
            "this agent serves host `{}`, not `{}`: check hosts.{} in the scenario",
            config.host, req.host, req.host
        ));
    }
    if !valid_run_name(&req.run) {
        return Err(format!("`{}` is not a run name", req.run));
    }
    let origin = format!("the scenario of run {} from host `{}`", req.run, req.leader);
    let scenario = Scenario::from_toml_str(&req.scenario, &origin).map_err(|e| e.to_string())?;
    if scenario.host_of(Role::Plant) != Some(config.host.as_str()) {
        return Err(format!(
            "the scenario does not place the plant on host `{}` (processes.plant.host)",
            config.host
        ));
    }
    for role in Role::ALL {
        let here = scenario.host_of(role) == Some(config.host.as_str());
        if here && config.role(role).is_none() {
            return Err(format!(
                "this agent does not run the {role} (its file has no [roles.{role}])"
            ));
        }
    }
    Ok(scenario)
}

#[cfg(test)]
mod tests {
    use super::*;

    fn config() -> AgentConfig {
        AgentConfig::from_toml_str(
            "host = \"rig\"\nlisten = [\"tcp/10.77.0.1:7447\"]\n[roles.plant]\n",
            "agent.toml",
        )
        .expect("valid agent file")
    }

    fn scenario(plant_host: &str) -> String {
        let base = include_str!("../../../configs/paper-7.2-tsmc-saturated.toml");
        let mut s = Scenario::from_toml_str(base, "7.2").expect("7.2 parses");
        s.pipeline.host = Some("operator".into());
        for (name, listen) in [("operator", ""), (plant_host, "tcp/10.77.0.1:7447")] {
            let h = s.hosts.entry(name.to_string()).or_default();
            if listen.is_empty() {
                h.connect = vec!["tcp/10.77.0.1:7447".into()];
            } else {
                h.listen = vec![listen.into()];
            }
        }
        let plant = s.processes.plant.get_or_insert_with(Default::default);
        plant.host = Some(plant_host.into());
        s.to_toml_string()
    }

    fn request(host: &str, run: &str, scenario: String) -> RunRequest {
        RunRequest {
            run: run.into(),
            host: host.into(),
            leader: "operator".into(),
            scenario,
        }
    }

    #[test]
    fn each_reason_to_refuse_is_given_and_a_good_request_passes() {
        let c = config();
        let good = request("rig", "nbeam-7.2-1", scenario("rig"));
        assert!(admit(&c, None, &good).is_ok());
        let cases: Vec<(Option<&str>, RunRequest, &str)> = vec![
            (Some("nbeam-7.1-9"), good.clone(), "running nbeam-7.1-9"),
            (None, request("lab", "r", scenario("rig")), "not `lab`"),
            (
                None,
                request("rig", "a/b", scenario("rig")),
                "not a run name",
            ),
            (
                None,
                request("rig", "r", "name = 1".into()),
                "the scenario of run r",
            ),
            (
                None,
                request("rig", "r", scenario("lab")),
                "does not place the plant",
            ),
        ];
        for (busy, req, says) in cases {
            let why = admit(&c, busy, &req).expect_err("refused");
            assert!(why.contains(says), "{why:?} should say {says:?}");
        }
    }
}
