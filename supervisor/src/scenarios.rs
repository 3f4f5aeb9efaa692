//! The paper's four scenarios, embedded so that the binary runs without the
//! source tree. The files in `configs/` are the same text.

use nbeam_shared::{ConfigError, Scenario};

pub struct Embedded {
    pub name: &'static str,
    pub file: &'static str,
    pub text: &'static str,
}

/// A scenario file of `configs/`, embedded under its name.
macro_rules! embedded {
    ($name:literal, $file:literal) => {
        Embedded {
            name: $name,
            file: concat!("configs/", $file),
            text: include_str!(concat!("../../configs/", $file)),
        }
    };
}

pub const PAPER: [Embedded; 4] = [
    embedded!("tsmc", "paper-7.1-tsmc.toml"),
    embedded!("tsmc_saturated", "paper-7.2-tsmc-saturated.toml"),
    embedded!("adaptive", "paper-7.3-adaptive.toml"),
    embedded!("smc", "paper-7.4-smc.toml"),
];

/// The default scenario: section 7.3, the adaptive loop.
pub const DEFAULT: &Embedded = &PAPER[2];

impl Embedded {
    pub fn load(&self) -> Result<Scenario, ConfigError> {
        Scenario::from_toml_str(self.text, &format!("embedded {}", self.file))
    }
}

/// One of Table 2's rows, as printed in the paper.
#[derive(Clone, Copy, Debug)]
pub struct PaperRow {
    pub scenario: &'static str,
    pub label: &'static str,
    pub u_l2: f64,
    pub u_inf: f64,
    pub ey_l2: f64,
    pub ey_inf: f64,
    pub ex_l2: Option<f64>,
    pub ex_inf: Option<f64>,
    pub settling_time: Option<f64>,
}

pub const TABLE2: [PaperRow; 4] = [
    PaperRow {
        scenario: "tsmc",
        label: "TSMC without input saturation",
        u_l2: 1316.9,
        u_inf: 999.3451,
        ey_l2: 6.6577,
        ey_inf: 1.0117,
        ex_l2: None,
        ex_inf: None,
        settling_time: Some(1.9),
    },
    PaperRow {
        scenario: "tsmc_saturated",
        label: "TSMC with input saturation",
        u_l2: 399.9741,
        u_inf: 43.1235,
        ey_l2: 17.0777,
        ey_inf: 1.1759,
        ex_l2: None,
        ex_inf: None,
        settling_time: Some(2.6),
    },
    PaperRow {
        scenario: "adaptive",
        label: "ATSMC with input saturation",
        u_l2: 229.5822,
        u_inf: 100.0,
        ey_l2: 17.1464,
        ey_inf: 1.1837,
        ex_l2: Some(0.0083),
        ex_inf: Some(0.0083),
        settling_time: None,
    },
    PaperRow {
        scenario: "smc",
        label: "SMC",
        u_l2: 894.6961,
        u_inf: 73.1680,
        ey_l2: 25.8225,
        ey_inf: 2.4259,
        ex_l2: None,
        ex_inf: None,
        settling_time: Some(6.7),
    },
];

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn every_embedded_scenario_is_valid_and_named_as_listed() {
        for e in &PAPER {
            let s = e.load().unwrap_or_else(|err| panic!("{err}"));
            assert_eq!(s.name, e.name);
        }
        for (row, e) in TABLE2.iter().zip(&PAPER) {
            assert_eq!(row.scenario, e.name);
        }
    }
}
