//! A validated tuning file: what the swarm searches, how, and on which
//! cases, made from the parsed [`TuningFile`] by [`TuningFile::plan`].

use std::fmt;

use crate::config::{Constraints, LoadError, TuningConfig, TuningFile};
use crate::pso::Settings;
use crate::robust::CaseSet;
use crate::space::{Dimension, Exponent, Gain, Space};

/// A validated tuning: what the swarm searches and how.
#[derive(Clone, Debug, PartialEq)]
pub struct Plan {
    pub settings: Settings,
    pub space: Space,
    pub constraints: Constraints,
    pub include_scenario: bool,
    /// The cases every candidate runs: one, the scenario itself, unless
    /// `[tuning.robust]` asks for more.
    pub cases: CaseSet,
}

impl TuningFile {
    /// Validate the tuning against the scenario, reporting every problem.
    pub fn plan(&self) -> Result<Plan, LoadError> {
        let problems = self.problems();
        if !problems.is_empty() {
            return Err(LoadError::Invalid {
                origin: self.origin.clone(),
                problems,
            });
        }
        let t = &self.tuning;
        Ok(Plan {
            settings: t.settings(),
            space: t.space(),
            constraints: t.constraints,
            include_scenario: t.include_scenario,
            cases: CaseSet::of(&self.scenario, t.robust.as_ref()),
        })
    }
}

impl TuningConfig {
    pub(crate) fn settings(&self) -> Settings {
        Settings {
            particles: self.particles as usize,
            generations: self.generations,
            inertia: self.inertia.to_inertia(),
            c1: self.c1,
            c2: self.c2,
            vmax_fraction: self.vmax_fraction,
            stall_generations: self.stall_generations,
            seed: self.seed,
        }
    }

    /// The gains, then the exponent pairs, each in the order of their names.
    pub(crate) fn space(&self) -> Space {
        let gains = self
            .parameters
            .iter()
            .filter_map(|(name, &[lower, upper])| {
                Gain::from_name(name).map(|gain| Dimension::Continuous { gain, lower, upper })
            });
        let exponents = self.discrete.iter().filter_map(|(name, choices)| {
            Exponent::from_name(name).map(|exponent| Dimension::Discrete {
                exponent,
                choices: choices.iter().map(|&[p, q]| (p, q)).collect(),
            })
        });
        Space {
            dimensions: gains.chain(exponents).collect(),
        }
    }
}

impl fmt::Display for Plan {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        let s = &self.settings;
        write!(
            f,
            "{} particles x {} generations, seed {}, inertia {:?}, c1 {}, c2 {}, vmax {} of each range",
            s.particles, s.generations, s.seed, s.inertia, s.c1, s.c2, s.vmax_fraction
        )?;
        for d in &self.space.dimensions {
            match d {
                Dimension::Continuous { gain, lower, upper } => {
                    write!(f, "; {} in [{lower}, {upper}]", gain.name())?
                }
                Dimension::Discrete { exponent, choices } => write!(
                    f,
                    "; {} in {{{}}}",
                    exponent.name(),
                    choices
                        .iter()
                        .map(|(p, q)| format!("{p}/{q}"))
                        .collect::<Vec<_>>()
                        .join(", ")
                )?,
            }
        }
        if let Some(robust) = self.cases.robust() {
            write!(f, "; {robust}")?;
        }
        Ok(())
    }
}
