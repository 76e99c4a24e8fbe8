use super::*;

fn args(json: bool) -> LoadgenArgs {
    LoadgenArgs {
        http: "http://127.0.0.1:8080".into(),
        grpc: "127.0.0.1:50051".into(),
        agents: 2,
        transport: Transport::Rest,
        batch: 64,
        record: None,
        seconds: 1.0,
        preset: "paper-6x6".into(),
        opponent: "paper-6x6/defender/minimax-q".into(),
        idle_matches: None,
        threads: 1,
        json,
    }
}

fn tally(latencies_us: impl IntoIterator<Item = u64>) -> Tally {
    let mut t = Tally::default();
    for us in latencies_us {
        t.latencies.record(us * 1000).unwrap();
    }
    t
}

/// `got` is `want` to three significant digits, rounded up to its bucket's top.
fn close(got: f64, want: f64, what: &str) {
    assert!(
        got >= want && got - want <= want * 1e-3,
        "{what}: {got} us, want {want} us"
    );
}

#[test]
fn the_default_addresses_are_those_serve_listens_on() {
    use clap::Parser as _;
    let parsed = |argv: &[&str]| super::super::Cli::try_parse_from(argv).unwrap().command;
    let super::super::Command::Loadgen(load) = parsed(&["territory", "loadgen"]) else {
        panic!("loadgen")
    };
    let super::super::Command::Serve(serve) = parsed(&["territory", "serve"]) else {
        panic!("serve")
    };
    assert_eq!(
        load.grpc,
        serve.grpc.to_string(),
        "host:port, as serve prints it"
    );
    assert_eq!(load.http, format!("http://{}", serve.http));
}

#[test]
fn percentiles_are_the_steps_at_their_ranks() {
    // 1, 2, ..., 10000 us once each: the q-th quantile is the ceil(q * 10000)-th step.
    let l = Latency::of(&tally(1..=10_000).latencies).unwrap();
    close(l.p50, 5000.0, "p50");
    close(l.p90, 9000.0, "p90");
    close(l.p99, 9900.0, "p99");
    close(l.p999, 9990.0, "p99.9");
    close(l.max, 10_000.0, "max");

    // One slow step in a thousand: below p99.9 nothing shows it, the maximum does.
    let l = Latency::of(&tally((0..999).map(|_| 100).chain([50_000])).latencies).unwrap();
    for (got, what) in [
        (l.p50, "p50"),
        (l.p90, "p90"),
        (l.p99, "p99"),
        (l.p999, "p99.9"),
    ] {
        close(got, 100.0, what);
    }
    close(l.max, 50_000.0, "max");

    assert_eq!(Latency::of(&Tally::default().latencies), None);
}

#[test]
fn a_step_records_its_elapsed_time() {
    let mut t = Tally::default();
    t.step(Instant::now() - Duration::from_millis(5));
    t.step(Instant::now() - Duration::from_secs(2));
    let l = Latency::of(&t.latencies).unwrap();
    assert!(l.p50 >= 5000.0 && l.p50 < 2e6, "{l:?}");
    assert!(l.max >= 2e6 && l.max < 3e6, "{l:?}");
}

#[test]
fn agents_merge_into_one_distribution() {
    let mut all = tally(1..=5000);
    all.latencies.add(&tally(5001..=10_000).latencies).unwrap();
    assert_eq!(all.latencies.len(), 10_000);
    close(Latency::of(&all.latencies).unwrap().p90, 9000.0, "p90");
}

#[test]
fn the_report_names_every_percentile() {
    let t = tally(1..=10_000);
    let line = render(&args(false), &t, 2.0, None);
    for key in [
        "transport=rest",
        "steps=10000",
        "steps/s=5000",
        "p50=5",
        "p90=9",
        "p99=99",
        "p99.9=99",
        "max=10",
    ] {
        assert!(line.contains(key), "{key} missing from {line}");
    }
    let v: Value = serde_json::from_str(&render(&args(true), &t, 2.0, Some("t_1"))).unwrap();
    assert_eq!(v["steps"], 10_000);
    assert_eq!(v["steps_per_second"], 5000.0);
    assert_eq!(v["tournament"], "t_1");
    let keys = ["p50_us", "p90_us", "p99_us", "p999_us", "max_us"];
    let values: Vec<f64> = keys.iter().map(|k| v[k].as_f64().unwrap()).collect();
    for (k, want) in keys.iter().zip([5000.0, 9000.0, 9900.0, 9990.0, 10_000.0]) {
        close(v[k].as_f64().unwrap(), want, k);
    }
    assert!(values.windows(2).all(|w| w[0] <= w[1]), "{values:?}");

    // A run without a step says so instead of printing numbers.
    let empty = Tally::default();
    assert!(render(&args(false), &empty, 1.0, None).contains("p50=- "));
    let v: Value = serde_json::from_str(&render(&args(true), &empty, 1.0, None)).unwrap();
    assert!(keys.iter().all(|k| v[k].is_null()), "{v}");
}
