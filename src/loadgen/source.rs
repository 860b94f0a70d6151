//! What a load run sends: the nominal theta, the sampler's draws in order, or a feasible mix
//! (`--feasible N`: the first N draws the service answers `optimal`, found by an untimed first
//! pass), and the request body around a theta.

use crate::api::{Mode, OnInfeasible, SolveRequest};
use crate::client::Client;
use crate::dataset::ThetaSampler;
use crate::problem::Theta;

/// The first pass of a `feasible` run gives up after this many draws per theta wanted: a
/// sampler's mix is mostly feasible (86 % of the paper's draws), so running out means the
/// service is not answering as it should.
pub const FEASIBLE_DRAWS_PER_KEPT: u64 = 20;

/// The most theta a feasible mix may hold.
pub const FEASIBLE_MAX: usize = 10_000;

/// The theta a run sends: the nominal one, a feasible mix, or the sampler's draws in order.
pub(super) enum Source {
    Nominal,
    Mix(Vec<Theta>),
    Draws(ThetaSampler),
}

impl Source {
    pub(super) fn theta(&self, i: u64) -> Theta {
        match self {
            Source::Nominal => Theta::nominal(),
            Source::Mix(mix) => mix[(i % mix.len() as u64) as usize].clone(),
            Source::Draws(sampler) => sampler.draw(i),
        }
    }
}

/// The first `want` sampler draws the service answers `optimal`, one request at a time (see
/// `LoadSettings::feasible`); the refusal's rule when too few are.
pub(super) async fn feasible_mix(
    client: &Client,
    sampler: &ThetaSampler,
    mode: Mode,
    include_trajectory: bool,
    want: usize,
) -> Result<Vec<Theta>, String> {
    let mut mix = Vec::with_capacity(want);
    let tries = FEASIBLE_DRAWS_PER_KEPT * want as u64;
    for i in 0..tries {
        let theta = sampler.draw(i);
        let body = request(theta.clone(), mode, include_trajectory);
        let optimal = match client.solve(&body).await {
            Ok(a) => a.status == 200 && a.body.pointer("/status") == Some(&"optimal".into()),
            Err(_) => false,
        };
        if optimal {
            mix.push(theta);
            if mix.len() == want {
                return Ok(mix);
            }
        }
    }
    Err(format!(
        "only {} of the first {tries} sampler draws (seed {}) were answered optimal; a \
         feasible mix of {want} needs that many",
        mix.len(),
        sampler.seed
    ))
}

/// The body of one load request: `theta` with the run's mode and trajectory setting, diverting
/// when the target is out of reach (the API's default).
pub(super) fn request(theta: Theta, mode: Mode, include_trajectory: bool) -> SolveRequest {
    SolveRequest {
        theta,
        mode,
        include_trajectory,
        m0_kg: None,
        previous_plan: None,
        on_infeasible: OnInfeasible::Divert,
    }
}
