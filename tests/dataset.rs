//! `tpdg sample` and `tpdg dataset merge`: determinism across thread counts and shards,
//! resumption after an interruption, refusal of shards that do not belong together, and
//! labels that reproduce their full solves.

use std::path::{Path, PathBuf};
use std::sync::atomic::{AtomicBool, Ordering};

use tpdg::dataset::store::{Samples, load};
use tpdg::dataset::{SampleOptions, Shard, ThetaSampler, merge, sample};
use tpdg::solve::{SearchOutcome, solve_free_tf};
use tpdg::{Config, Problem};

fn tmp(name: &str) -> PathBuf {
    let d = std::env::temp_dir().join(format!("tpdg-test-{}-{name}", std::process::id()));
    let _ = std::fs::remove_dir_all(&d);
    d
}

fn opts(seed: u64, count: u64, threads: usize, shard: Shard) -> SampleOptions {
    SampleOptions {
        count,
        sampler: ThetaSampler::paper(seed),
        distribution: None,
        chunk_size: 6,
        shard,
        threads,
        progress: false,
        command: "test".into(),
    }
}

/// Everything but the wall-clock column must agree bit for bit.
fn assert_same_samples(a: &Samples, b: &Samples) {
    assert_eq!(a.index, b.index);
    assert_eq!(a.theta, b.theta);
    assert_eq!(a.strategy, b.strategy);
    assert_eq!(a.tf_s, b.tf_s);
    assert_eq!(a.fuel_kg, b.fuel_kg);
    assert_eq!(a.fuel_bound_kg, b.fuel_bound_kg);
    assert_eq!(a.solves, b.solves);
}

fn run(dir: &Path, o: &SampleOptions) -> tpdg::dataset::Manifest {
    sample(&Config::default(), o, dir, &AtomicBool::new(false)).expect("sample run")
}

#[test]
fn same_samples_whatever_the_thread_count_or_sharding() {
    let (one, two) = (tmp("t1"), tmp("t2"));
    let m1 = run(&one, &opts(5, 18, 1, Shard::WHOLE));
    let m2 = run(&two, &opts(5, 18, 2, Shard::WHOLE));
    assert!(m1.complete && m2.complete);
    assert_eq!(m1.counts, m2.counts);
    assert_eq!(m1.counts.drawn, 18);
    let (_, s1) = load(&one).unwrap();
    let (_, s2) = load(&two).unwrap();
    assert_same_samples(&s1, &s2);
    assert!(!s1.is_empty());

    // Two shards merged = the unsharded run.
    let (a, b, merged) = (tmp("s0"), tmp("s1"), tmp("merged"));
    run(&a, &opts(5, 18, 1, "0/2".parse().unwrap()));
    run(&b, &opts(5, 18, 2, "1/2".parse().unwrap()));
    let m = merge(&[&b, &a], &merged, "merge").unwrap();
    assert!(m.complete);
    assert_eq!(m.counts, m1.counts);
    let (_, sm) = load(&merged).unwrap();
    assert_same_samples(&sm, &s1);
    for d in [one, two, a, b, merged] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn interrupted_run_resumes_to_the_same_dataset() {
    let (full, resumed) = (tmp("full"), tmp("resumed"));
    run(&full, &opts(9, 18, 2, Shard::WHOLE));
    // Interrupt: the stop flag is raised while the second chunk is being solved.
    let stop = AtomicBool::new(false);
    let o = opts(9, 18, 2, Shard::WHOLE);
    std::thread::scope(|s| {
        s.spawn(|| {
            while !resumed.join("chunks/chunk-000000.npz").exists() {
                std::thread::sleep(std::time::Duration::from_millis(2));
            }
            stop.store(true, Ordering::SeqCst);
        });
        let m = sample(&Config::default(), &o, &resumed, &stop).unwrap();
        assert!(!m.complete, "the run was interrupted");
        assert!(m.chunks_done >= 1 && m.chunks_done < 3);
        // The interrupted dataset is valid: it loads and holds the finished chunks.
        let (_, part) = load(&resumed).unwrap();
        assert!(part.index.iter().all(|&i| i < 6 * m.chunks_done));
    });
    let m = run(&resumed, &o);
    assert!(m.complete);
    let (_, a) = load(&full).unwrap();
    let (_, b) = load(&resumed).unwrap();
    assert_same_samples(&a, &b);
    for d in [full, resumed] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn killed_cli_run_resumes_to_the_same_dataset() {
    let (full, killed) = (tmp("cli-full"), tmp("cli-killed"));
    let bin = env!("CARGO_BIN_EXE_tpdg");
    let args = |out: &Path| {
        vec![
            "sample",
            "--n",
            "18",
            "--seed",
            "4",
            "--chunk-size",
            "6",
            "--threads",
            "1",
            "--out",
        ]
        .into_iter()
        .map(String::from)
        .chain([out.display().to_string()])
        .collect::<Vec<_>>()
    };
    let st = std::process::Command::new(bin)
        .args(args(&full))
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let mut child = std::process::Command::new(bin)
        .args(args(&killed))
        .stdout(std::process::Stdio::null())
        .stderr(std::process::Stdio::null())
        .spawn()
        .unwrap();
    while !killed.join("chunks/chunk-000000.npz").exists() {
        std::thread::sleep(std::time::Duration::from_millis(2));
    }
    child.kill().unwrap(); // SIGKILL: no chance to clean up
    child.wait().unwrap();
    let st = std::process::Command::new(bin)
        .args(args(&killed))
        .output()
        .unwrap();
    assert!(
        st.status.success(),
        "{}",
        String::from_utf8_lossy(&st.stderr)
    );
    let (_, a) = load(&full).unwrap();
    let (_, b) = load(&killed).unwrap();
    assert_same_samples(&a, &b);
    for d in [full, killed] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn merge_refuses_shards_of_other_runs() {
    let (a, b, c, out) = (tmp("m-a"), tmp("m-b"), tmp("m-c"), tmp("m-out"));
    run(&a, &opts(1, 12, 2, "0/2".parse().unwrap()));
    run(&b, &opts(2, 12, 2, "1/2".parse().unwrap())); // another seed
    let e = merge(&[&a, &b], &out, "merge").unwrap_err().to_string();
    assert!(e.contains("seed"), "{e}");
    // Another layout: N = 40 nodes.
    let mut cfg40 = Config::default();
    cfg40.discretisation.nodes = 40;
    sample(
        &cfg40,
        &opts(1, 12, 2, "1/2".parse().unwrap()),
        &c,
        &AtomicBool::new(false),
    )
    .unwrap();
    let e = merge(&[&a, &c], &out, "merge").unwrap_err().to_string();
    assert!(e.contains("layout fingerprint"), "{e}");
    // A missing shard.
    let e = merge(&[&a], &out, "merge").unwrap_err().to_string();
    assert!(e.contains("missing"), "{e}");
    // Resuming into a directory of another run is refused too.
    let e = sample(
        &Config::default(),
        &opts(3, 12, 2, "0/2".parse().unwrap()),
        &a,
        &AtomicBool::new(false),
    )
    .unwrap_err()
    .to_string();
    assert!(e.contains("different run"), "{e}");
    for d in [a, b, c, out] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn fixture_labels_reproduce_their_full_solves() {
    let dir = Path::new(env!("CARGO_MANIFEST_DIR")).join("tests/data/fixture-dataset");
    let (m, s) = load(&dir).expect("committed fixture dataset");
    let cfg = Config::default();
    assert_eq!(
        m.layout_fingerprint,
        Problem::new(&cfg, &s.theta_of(0).validate(&cfg.limits).unwrap())
            .catalogue()
            .fingerprint(&cfg)
    );
    assert_eq!(
        m.config_hash,
        tpdg::dataset::config_hash(&cfg),
        "fixture made with another config"
    );
    assert!(
        m.complete && s.len() >= 200,
        "fixture holds {} samples",
        s.len()
    );
    for i in 0..s.len() {
        let p = Problem::new(&cfg, &s.theta_of(i).validate(&cfg.limits).unwrap());
        let res = solve_free_tf(&p, None);
        let SearchOutcome::Optimal { solution, .. } = res.outcome else {
            panic!("sample {i} no longer optimal")
        };
        assert_eq!(solution.tf_s, s.tf_s[i], "sample {i} tf");
        assert_eq!(solution.fuel_kg, s.fuel_kg[i], "sample {i} fuel");
        let bits: Vec<u8> = solution.tight_bits().into_iter().map(u8::from).collect();
        assert_eq!(bits.as_slice(), s.strategy_row(i), "sample {i} strategy");
        assert_eq!(res.solves as u32, s.solves[i]);
    }
}

#[test]
fn a_finished_run_grows_with_a_larger_count() {
    let (grown, direct) = (tmp("grown"), tmp("direct"));
    run(&grown, &opts(8, 12, 2, Shard::WHOLE));
    let m = run(&grown, &opts(8, 18, 2, Shard::WHOLE));
    assert!(m.complete);
    assert_eq!(m.counts.drawn, 18);
    run(&direct, &opts(8, 18, 2, Shard::WHOLE));
    assert_same_samples(&load(&grown).unwrap().1, &load(&direct).unwrap().1);
    for d in [grown, direct] {
        let _ = std::fs::remove_dir_all(d);
    }
}

#[test]
fn relabel_resolves_exactly_the_affected_draws_to_what_a_fresh_run_gives() {
    let dir = tmp("relabel");
    let o = opts(5, 18, 2, Shard::WHOLE);
    run(&dir, &o);
    let (_, fresh) = load(&dir).unwrap();
    assert!(fresh.len() >= 2, "need feasible draws");
    // Nothing to do on a dataset made by this version when no label came from a lossy
    // relaxation optimum (draws of this seed are all lossless at tf*).
    assert!(
        (0..fresh.len()).all(|i| fresh.fuel_bound_kg[i] == fresh.fuel_kg[i]),
        "pick a seed without lossy optima"
    );
    let r = tpdg::dataset::run::relabel(&Config::default(), &dir, 2, false).unwrap();
    assert_eq!(r.draws_resolved, 0);
    // Forge one label as the old search wrote it for a lossy optimum: a worse tf and fuel,
    // and a bound below the fuel. Relabelling must solve that draw again and restore it.
    let id = fresh.index[1];
    let chunk = tpdg::dataset::store::chunk_path(&dir, id / 6);
    let (mut s, c) = tpdg::dataset::store::read_npz(&chunk).unwrap();
    let row = s.index.iter().position(|&i| i == id).unwrap();
    s.tf_s[row] += 20.0;
    s.fuel_kg[row] += 40.0;
    tpdg::dataset::store::write_npz(&chunk, &s, &c).unwrap();
    let r = tpdg::dataset::run::relabel(&Config::default(), &dir, 2, false).unwrap();
    assert_eq!(
        (r.draws_resolved, r.tf_changed, r.chunks_rewritten),
        (1, 1, 1)
    );
    assert!((r.fuel_saved_kg - 40.0).abs() < 1e-9, "{}", r.fuel_saved_kg);
    let (_, relabelled) = load(&dir).unwrap();
    assert_same_samples(&relabelled, &fresh);

    // Another configuration's dataset is refused.
    let mut other = Config::default();
    other.search.max_scan_solves += 1;
    let e = tpdg::dataset::run::relabel(&other, &dir, 2, false).unwrap_err();
    assert!(e.to_string().contains("config"), "{e}");
    std::fs::remove_dir_all(&dir).ok();
}

/// `tpdg sample --distribution flight`: the run names its distribution, stores each draw's
/// initial mass (re-plans below the wet mass, first plans NaN), and stays deterministic and
/// shardable: two shards merged equal the one-shard run in every column but wall time.
#[test]
fn flight_runs_store_the_current_mass_and_merge_to_the_single_run() {
    use tpdg::dataset::Distribution;
    let cfg = Config::default();
    let base = std::env::temp_dir().join(format!("tpdg-flight-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&base);
    let stop = std::sync::atomic::AtomicBool::new(false);
    let flight = |shard: Shard| SampleOptions {
        distribution: Some(Distribution::Flight),
        ..opts(4, 12, 2, shard)
    };
    let whole = base.join("whole");
    let m =
        tpdg::dataset::sample(&cfg, &flight(Shard { index: 0, count: 1 }), &whole, &stop).unwrap();
    assert!(m.complete);
    assert_eq!(m.distribution, Some(Distribution::Flight));
    let (_, s) = tpdg::dataset::store::load(&whole).unwrap();
    assert_eq!(s.m0_kg.len(), s.len());
    let replans = s.m0_kg.iter().filter(|m| !m.is_nan()).count();
    assert!(replans >= s.len() / 2, "{replans} re-plans of {}", s.len());
    for &m0 in s.m0_kg.iter().filter(|m| !m.is_nan()) {
        assert!(m0 < cfg.vehicle.wet_mass_kg && m0 > cfg.vehicle.dry_mass_kg);
    }
    let shards: Vec<_> = (0..2)
        .map(|i| {
            let d = base.join(format!("shard-{i}"));
            tpdg::dataset::sample(&cfg, &flight(Shard { index: i, count: 2 }), &d, &stop).unwrap();
            d
        })
        .collect();
    let merged = base.join("merged");
    let refs: Vec<&std::path::Path> = shards.iter().map(|p| p.as_path()).collect();
    tpdg::dataset::merge(&refs, &merged, "test").unwrap();
    let (mm, t) = tpdg::dataset::store::load(&merged).unwrap();
    assert_eq!(mm.distribution, Some(Distribution::Flight));
    assert_eq!(t.index, s.index);
    assert_eq!(t.theta, s.theta);
    assert_eq!(t.strategy, s.strategy);
    assert_eq!(t.tf_s, s.tf_s);
    let same_mass = t
        .m0_kg
        .iter()
        .zip(&s.m0_kg)
        .all(|(a, b)| a == b || (a.is_nan() && b.is_nan()));
    assert!(same_mass);
    // Relabelling cannot keep a flight run's requests (they are made with the search): refused.
    let e = tpdg::dataset::run::relabel(&cfg, &whole, 2, false).unwrap_err();
    assert!(e.to_string().contains("flight distribution"), "{e}");
    // A paper run of the same seed is another run: resuming it into the flight directory is
    // refused, naming the distribution.
    let e = tpdg::dataset::sample(
        &cfg,
        &opts(4, 12, 2, Shard { index: 0, count: 1 }),
        &whole,
        &stop,
    )
    .unwrap_err();
    assert!(e.to_string().contains("distribution"), "{e}");
    let _ = std::fs::remove_dir_all(&base);
}
