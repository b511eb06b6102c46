//! How the racing line is found: the method a run takes.

use serde::{Deserialize, Serialize};

/// How the racing line is found.
#[derive(Clone, Copy, Debug, Default, PartialEq, Eq, Hash, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Method {
    /// The paper's Algorithm 2: Bayesian optimisation of the node offsets.
    #[default]
    Bo,
    /// The minimum-curvature line on offset lines (a sequence of QPs).
    Mincurv,
    /// The minimum-time line on offset lines by projected L-BFGS with the
    /// exact gradient of the lap time, from the center line.
    Mintime,
    /// Minimum curvature, then minimum time from that line (flying laps);
    /// for a standing start `bo`, then minimum time from the faster of its
    /// line and the minimum-curvature line, keeping the faster result.
    Auto,
}

impl std::str::FromStr for Method {
    type Err = String;

    fn from_str(s: &str) -> Result<Method, String> {
        match s.to_ascii_lowercase().as_str() {
            "bo" => Ok(Method::Bo),
            "mincurv" => Ok(Method::Mincurv),
            "mintime" => Ok(Method::Mintime),
            "auto" => Ok(Method::Auto),
            _ => Err(format!(
                "method must be one of bo, mincurv, mintime, auto; got `{s}`"
            )),
        }
    }
}
