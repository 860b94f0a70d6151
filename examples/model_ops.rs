//! Where a model's inference time goes in tract, op by op, at batch 1 (the online path):
//! `taskset -c 0 cargo run --release --example model_ops -- models/constraints.onnx`. Prints the
//! optimised graph's node count, the plain run's time, and each op kind's summed time over 2,000
//! runs (`BY_NODE=1`: each node, with its output shape). The per-op timer adds its own cost, so
//! the sum exceeds the plain run; compare ops within one listing. This is how the graph forms in
//! `scripts/train.py` were chosen (BENCHMARKS.md, "Cheaper graphs for the same models").
use std::collections::HashMap;
use std::time::Instant;
use tract_onnx::prelude::*;

fn main() -> TractResult<()> {
    let path = std::env::args().nth(1).expect("onnx path");
    let typed = tract_onnx::onnx().model_for_path(&path)?.into_typed()?;
    let sym = typed.sym("batch");
    let m = typed
        .set_symbols(&HashMap::from([(sym, TDim::from(1))]))?
        .into_optimized()?;
    println!("{} nodes after optimisation", m.nodes().len());
    let plan = m.into_runnable()?;
    let mut state = plan.spawn()?;
    let input = tract_ndarray::Array2::<f32>::from_shape_vec(
        (1, 10),
        vec![
            10.0, 80.0, 60.0, 1500.0, 400.0, 2000.0, -20.0, 10.0, -40.0, 1800.0,
        ],
    )
    .unwrap();
    let mut acc: HashMap<String, (f64, usize)> = HashMap::new();
    let reps = 2000;
    let t0 = Instant::now();
    for _ in 0..reps {
        state.run(tvec!(Tensor::from(input.clone()).into()))?;
    }
    println!(
        "plain run {:.1} us",
        t0.elapsed().as_secs_f64() * 1e6 / reps as f64
    );
    for _ in 0..reps {
        state.run_plan_with_eval(
            tvec!(Tensor::from(input.clone()).into()),
            |ctx, st, node, inp| {
                let t = Instant::now();
                let r = tract_onnx::tract_core::plan::eval(ctx, st, node, inp);
                let key = if std::env::var_os("BY_NODE").is_some() {
                    format!(
                        "{} {} {:?}",
                        node.op().name(),
                        node.name,
                        node.outputs[0].fact.shape
                    )
                } else {
                    format!("{}", node.op().name())
                };
                let e = acc.entry(key).or_default();
                e.0 += t.elapsed().as_secs_f64();
                e.1 += 1;
                r
            },
        )?;
    }
    let mut v: Vec<_> = acc.into_iter().collect();
    v.sort_by(|a, b| b.1.0.partial_cmp(&a.1.0).unwrap());
    let total: f64 = v.iter().map(|x| x.1.0).sum();
    println!("sum of ops {:.1} us", total * 1e6 / reps as f64);
    for (k, (t, n)) in v {
        println!("{:>8.2} us {:>4} x {}", t * 1e6 / reps as f64, n / reps, k);
    }
    Ok(())
}
