//! Which acquisition function an iteration maximises: the built-in names
//! of the CLI and HTTP options, and the trait a user implements for their own.

use super::{
    AcquisitionFunction, Constrained, Feasibility, LogExpectedImprovement, MaximizeSettings,
    NoisyEi, ProbabilityOfFeasibility,
};
use crate::optimize::bayesopt::gp::Gp;
use serde::{Deserialize, Serialize};

/// What an iteration's acquisition is built from.
pub struct Models<'a> {
    /// GP of the lap time (s) over the unit box.
    pub objective: &'a Gp,
    /// GP of the containment constraint and which training points are
    /// feasible, where lines are kept on the track.
    pub feasibility: Option<&'a Feasibility<'a>>,
    /// Best feasible lap time so far (s); +∞ while there is none.
    pub best: f64,
    /// The maximiser's settings (NEI's samples and seed among them).
    pub settings: &'a MaximizeSettings,
}

impl<'a> Models<'a> {
    /// `log_acquisition` (a function whose `forward` is a logarithm) times
    /// the probability of feasibility where there is a constraint; that
    /// probability alone while no line is feasible (an infinite incumbent).
    pub fn constrained(
        &self,
        log_acquisition: Box<dyn AcquisitionFunction + 'a>,
    ) -> Box<dyn AcquisitionFunction + 'a> {
        match self.feasibility {
            None => log_acquisition,
            Some(feasibility) if !self.best.is_finite() => {
                Box::new(ProbabilityOfFeasibility { feasibility })
            }
            Some(feasibility) => Box::new(Constrained {
                inner: log_acquisition,
                feasibility,
            }),
        }
    }

    /// ln EI over the incumbent, with the constraint (what `ei` maximises).
    pub fn constrained_log_ei(&self) -> Box<dyn AcquisitionFunction + 'a> {
        self.constrained(Box::new(LogExpectedImprovement {
            gp: self.objective,
            best: self.best,
        }))
    }
}

/// Chooses the acquisition function of each iteration (the argmin
/// "solver"; BoTorch's acquisition-function classes with their
/// construction from the model). Implement it to search with an
/// acquisition of your own.
pub trait AcquisitionStrategy {
    /// Whether candidates come from the models; `false` (random search)
    /// draws them uniformly and fits no model.
    fn uses_models(&self) -> bool {
        true
    }

    /// The function to maximise over this iteration's models.
    fn build<'a>(&self, models: &Models<'a>) -> Box<dyn AcquisitionFunction + 'a>;

    /// A function to maximise instead where the built one is −∞ at every
    /// raw sample (default: none).
    fn fallback<'a>(&self, _models: &Models<'a>) -> Option<Box<dyn AcquisitionFunction + 'a>> {
        None
    }
}

/// Which acquisition chooses the next candidate.
#[derive(Clone, Copy, Debug, PartialEq, Eq, Serialize, Deserialize)]
#[serde(rename_all = "lowercase")]
pub enum Acquisition {
    /// Expected improvement over the best observed lap time.
    Ei,
    /// Noisy expected improvement (Monte Carlo over the joint posterior).
    Nei,
    /// Uniform random sampling in the box (the paper's baseline).
    Random,
}

impl Acquisition {
    /// Every built-in acquisition, in the order of the paper's figures.
    pub const ALL: [Acquisition; 3] = [Acquisition::Ei, Acquisition::Nei, Acquisition::Random];

    /// Its name in JSON, the CLI and results (`ei`, `nei`, `random`).
    pub fn name(self) -> &'static str {
        match self {
            Acquisition::Ei => "ei",
            Acquisition::Nei => "nei",
            Acquisition::Random => "random",
        }
    }
}

impl std::str::FromStr for Acquisition {
    type Err = String;

    /// The acquisition of a name, in any case.
    fn from_str(s: &str) -> Result<Acquisition, String> {
        let lower = s.trim().to_ascii_lowercase();
        Acquisition::ALL
            .into_iter()
            .find(|a| a.name() == lower)
            .ok_or_else(|| {
                let names: Vec<&str> = Acquisition::ALL.iter().map(|a| a.name()).collect();
                format!("`{s}` is not one of {}", names.join(", "))
            })
    }
}

/// `ei`: ln EI (Ament et al. 2023). `nei`: ln NEI over the feasible
/// observations (Letham et al. 2019, section 4), falling back to ln EI
/// where NEI cannot be set up or is zero at every raw sample. Both times
/// the probability of feasibility. `random`: uniform draws.
impl AcquisitionStrategy for Acquisition {
    fn uses_models(&self) -> bool {
        *self != Acquisition::Random
    }

    fn build<'a>(&self, models: &Models<'a>) -> Box<dyn AcquisitionFunction + 'a> {
        let searching_for_a_feasible_line =
            models.feasibility.is_some() && !models.best.is_finite();
        if *self == Acquisition::Nei && !searching_for_a_feasible_line {
            let baseline = models.feasibility.map(|f| f.feasible.as_slice());
            let s = models.settings;
            if let Ok(nei) =
                NoisyEi::with_baseline(models.objective, s.nei_samples, s.nei_seed, baseline)
            {
                return models.constrained(Box::new(nei));
            }
        }
        models.constrained_log_ei()
    }

    fn fallback<'a>(&self, models: &Models<'a>) -> Option<Box<dyn AcquisitionFunction + 'a>> {
        (*self == Acquisition::Nei).then(|| models.constrained_log_ei())
    }
}

#[cfg(test)]
mod tests {
    use super::*;

    #[test]
    fn acquisition_names_are_lowercase_in_serde() {
        let names = [
            (Acquisition::Ei, "ei"),
            (Acquisition::Nei, "nei"),
            (Acquisition::Random, "random"),
        ];
        for (a, n) in names {
            assert_eq!(serde_json::to_value(a).expect("JSON"), n);
            let de: Acquisition = serde_json::from_value(n.into()).expect("known name");
            assert_eq!(de, a);
            // The CLI's names are serde's.
            assert_eq!(a.name(), n);
            assert_eq!(n.to_uppercase().parse::<Acquisition>(), Ok(a));
        }
        assert!("pi"
            .parse::<Acquisition>()
            .unwrap_err()
            .contains("ei, nei, random"));
    }
}
