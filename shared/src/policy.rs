//! Which cooperative-driving policy a run uses: the one choice the plant, the RSU and
//! every vehicle must agree on, so it crosses the process boundary as this type (on
//! the command line by its name) and never as a free string.

use std::fmt;
use std::str::FromStr;

use serde::{Deserialize, Serialize};

/// The paper's two policies (Section III).
#[derive(Debug, Clone, Copy, PartialEq, Eq, Hash, PartialOrd, Ord, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Policy {
    /// Ego-EAD, the baseline: every car plans alone from SPaT.
    Ego,
    /// Coop-EAD: the RSU plans clusters, the cars form them over V2V.
    Coop,
}

impl Policy {
    pub const ALL: [Policy; 2] = [Policy::Ego, Policy::Coop];

    /// The name on the command line, in file names and in the recording.
    pub fn name(self) -> &'static str {
        match self {
            Policy::Ego => "ego",
            Policy::Coop => "coop",
        }
    }

    /// The paper's name for it.
    pub fn title(self) -> &'static str {
        match self {
            Policy::Ego => "Ego-EAD",
            Policy::Coop => "Coop-EAD",
        }
    }
}

impl fmt::Display for Policy {
    fn fmt(&self, f: &mut fmt::Formatter<'_>) -> fmt::Result {
        f.write_str(self.name())
    }
}

/// A policy name that is neither `ego` nor `coop`.
#[derive(Debug, Clone, PartialEq, Eq, thiserror::Error)]
#[error("unknown policy `{0}` (ego or coop)")]
pub struct UnknownPolicy(pub String);

impl FromStr for Policy {
    type Err = UnknownPolicy;

    fn from_str(s: &str) -> Result<Self, Self::Err> {
        Policy::ALL
            .into_iter()
            .find(|p| p.name() == s)
            .ok_or_else(|| UnknownPolicy(s.to_string()))
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn names_round_trip_and_others_are_refused() {
        for p in Policy::ALL {
            assert_eq!(p.name().parse::<Policy>(), Ok(p));
            assert_eq!(p.to_string(), p.name());
        }
        let e = "Coop".parse::<Policy>().unwrap_err();
        assert_eq!(e.to_string(), "unknown policy `Coop` (ego or coop)");
    }
}
