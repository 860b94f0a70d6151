//! The transport-neutral core of the service: validate a request, solve it on the pool
//! within its deadline, record its metrics. HTTP ([`super::http`]) and gRPC ([`super::grpc`])
//! differ only in how they decode the request and encode the answer.

use std::future::Future;
use std::sync::Arc;
use std::time::{Duration, Instant};

use axum::http::StatusCode;

use super::error::ApiError;
use super::pool::{Lane, Refused};
use super::state::AppState;
use crate::api::Mode;
use crate::problem::{OnInfeasible, PreviousPlan, Problem, Theta};
use crate::solve::{NoPredictor, SolveResponse, Status, StrategyPredictor, solve_full, solve_tpdg};

/// Solves one theta (validated here) on the pool within the deadline. A deadline that passed
/// before a verified answer was ready is an error (504), never a partial answer.
pub async fn solve_one(
    st: &Arc<AppState>,
    theta: &Theta,
    (m0_kg, previous_plan): (Option<f64>, Option<PreviousPlan>),
    (mode, on_infeasible): (Mode, OnInfeasible),
    deadline: Instant,
) -> Result<SolveResponse, ApiError> {
    let si = theta.validate(&st.config.limits).map_err(|e| {
        ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_theta",
            e.to_string(),
        )
        .field(format!("theta.{}", e.field))
    })?;
    let lane = match mode {
        Mode::Tpdg => Lane::Fast,
        Mode::Full => Lane::Full,
    };
    // Refuse before building the problem (its discretisation is the costliest step of a
    // refusal): under a flood most requests end here.
    if let Err(r) = st.pool.admit(lane, deadline) {
        return Err(refuse(st, lane, &r).await);
    }
    let mut problem = match m0_kg {
        None => Problem::new(&st.config, &si),
        Some(m0) => Problem::with_initial_mass(&st.config, &si, m0)
            .map_err(|rule| ApiError::invalid_request("m0_kg", format!("`m0_kg` {rule}")))?,
    };
    if let Some(prev) = previous_plan {
        problem.set_previous_plan(&prev).map_err(|(field, rule)| {
            let field = format!("previous_plan.{field}");
            ApiError::invalid_request(&field, format!("`{field}` {rule}"))
        })?;
    }
    problem.on_infeasible = on_infeasible;
    let predictor = match mode {
        Mode::Tpdg => st.predictor.clone(),
        Mode::Full => None,
    };
    let submitted = st
        .pool
        .submit(lane, deadline, move || match (mode, predictor) {
            (Mode::Full, _) => solve_full(&problem, Some(deadline)),
            (Mode::Tpdg, Some(p)) => solve_tpdg(&problem, p.as_ref(), Some(deadline)),
            // Degraded: no models, the pipeline falls through to the full search.
            (Mode::Tpdg, None) => solve_tpdg(
                &problem,
                &NoPredictor as &dyn StrategyPredictor,
                Some(deadline),
            ),
        });
    let rx = match submitted {
        Ok(rx) => rx,
        Err(r) => return Err(refuse(st, lane, &r).await),
    };
    let out = rx.await.map_err(|_| {
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            "worker vanished",
        )
    })?;
    let resp = out.map_err(|p| {
        tracing::error!(panic = %p.0, "solver job panicked");
        ApiError::new(
            StatusCode::INTERNAL_SERVER_ERROR,
            "internal",
            "the solver failed on this request",
        )
    })?;
    st.metrics.record(&resp, st.config.server.budget_ms);
    if resp.status == Status::DeadlineExceeded {
        return Err(deadline_error(&resp));
    }
    Ok(resp)
}

/// Counts a refusal by lane and reason and makes its 503, after `server.full_refusal_delay_ms`
/// for the full lane (pacing clients that retry at once; no worker waits).
async fn refuse(st: &AppState, lane: Lane, r: &Refused) -> ApiError {
    st.metrics
        .refused
        .with_label_values(&[lane.as_str(), r.reason()])
        .inc();
    let delay = st.config.server.full_refusal_delay_ms;
    if lane == Lane::Full && delay > 0 {
        tokio::time::sleep(Duration::from_millis(delay)).await;
    }
    ApiError::overloaded(r)
}

/// 504 for an answer whose deadline passed.
fn deadline_error(resp: &SolveResponse) -> ApiError {
    ApiError::new(
        StatusCode::GATEWAY_TIMEOUT,
        "deadline_exceeded",
        resp.reason
            .clone()
            .unwrap_or_else(|| "the request deadline passed".into()),
    )
}

/// The deadline of a request that arrives now: `server.deadline_ms`, or the client's own
/// when it is sooner.
pub fn deadline(st: &AppState, client: Option<Duration>) -> Instant {
    let cap = Duration::from_millis(st.config.server.deadline_ms);
    Instant::now() + client.map_or(cap, |c| c.min(cap))
}

/// Refuses a batch of `len` entries outside 1 ..= `server.batch_max` (both transports, through
/// [`solve_batch`]).
fn check_batch_len(st: &AppState, len: usize) -> Result<(), ApiError> {
    let max = st.config.server.batch_max;
    if len == 0 || len > max {
        return Err(ApiError::new(
            StatusCode::UNPROCESSABLE_ENTITY,
            "invalid_request",
            format!("thetas must hold 1 to {max} entries (got {len})"),
        )
        .field("thetas"));
    }
    Ok(())
}

/// Solves every theta of a batch on the pool, in order. Each entry gets the full deadline
/// (`server.deadline_ms`, or the client's when sooner: gRPC) from when it is submitted; entries run in parallel on the pool, so a batch takes about
/// ceil(n / workers) solve times. An entry's error names it (`thetas[1].r0`) and is counted
/// here, once, for both transports; if any entry was refused for overload, the whole batch is
/// (the caller retries it as one).
pub async fn solve_batch(
    st: &Arc<AppState>,
    thetas: Vec<Theta>,
    how: (Mode, OnInfeasible),
    client_deadline: Option<Duration>,
) -> Result<Vec<Result<SolveResponse, ApiError>>, ApiError> {
    check_batch_len(st, thetas.len())?;
    let futs = thetas.into_iter().enumerate().map(|(i, theta)| {
        let st = st.clone();
        async move {
            let deadline = deadline(&st, client_deadline);
            solve_one(&st, &theta, (None, None), how, deadline)
                .await
                .map_err(|mut e| {
                    if let Some(f) = e.detail.field.take() {
                        e.detail.field =
                            Some(format!("thetas[{i}].{}", f.trim_start_matches("theta.")));
                    }
                    e
                })
        }
    });
    let outs = join_all(futs).await;
    if let Some(Err(e)) = outs
        .iter()
        .find(|o| matches!(o, Err(e) if e.detail.code == "overloaded"))
    {
        return Err(e.clone());
    }
    for e in outs.iter().filter_map(|o| o.as_ref().err()) {
        st.count_error(e.detail.code);
    }
    Ok(outs)
}

/// Runs futures concurrently (one task each) and collects their outputs in order.
async fn join_all<F>(futs: impl Iterator<Item = F>) -> Vec<F::Output>
where
    F: Future + Send + 'static,
    F::Output: Send + 'static,
{
    let handles: Vec<_> = futs.map(tokio::spawn).collect();
    let mut out = Vec::with_capacity(handles.len());
    for h in handles {
        out.push(h.await.expect("batch entry task"));
    }
    out
}
