//! End-to-end tests of the `territory` binary: every command run as a process, its
//! output parsed and checked against values that follow from the rules of the game.

use std::path::{Path, PathBuf};
use std::process::Command;

use serde_json::Value;
use tempfile::TempDir;

/// What a finished run of the binary left behind.
#[derive(Debug)]
struct Output {
    code: Option<i32>,
    stdout: String,
    stderr: String,
}

impl Output {
    fn success(&self) -> bool {
        self.code == Some(0)
    }
}

/// Runs `territory ARGS` in `dir`.
fn run_in(dir: &Path, args: &[&str]) -> Output {
    let out = Command::new(env!("CARGO_BIN_EXE_territory"))
        .args(args)
        .current_dir(dir)
        .env_remove("RUST_BACKTRACE")
        .output()
        .expect("the territory binary starts");
    Output {
        code: out.status.code(),
        stdout: String::from_utf8(out.stdout).expect("stdout is UTF-8"),
        stderr: String::from_utf8(out.stderr).expect("stderr is UTF-8"),
    }
}

/// Runs `territory ARGS` in a fresh scratch folder (so nothing lands in the crate).
fn run(args: &[&str]) -> Output {
    let dir = TempDir::new().unwrap();
    run_in(dir.path(), args)
}

/// Runs and insists on success.
fn ok(args: &[&str]) -> Output {
    let out = run(args);
    assert!(out.success(), "territory {args:?} failed: {out:?}");
    out
}

/// Runs, insists on success and parses stdout as one JSON object.
fn json(args: &[&str]) -> Value {
    let out = ok(args);
    serde_json::from_str(out.stdout.trim())
        .unwrap_or_else(|e| panic!("territory {args:?} printed no JSON ({e}): {:?}", out.stdout))
}

/// Runs a command that must fail with one of our own errors: non-zero exit, nothing on
/// stdout, exactly one line on stderr starting with `error:`. Returns that line.
fn our_error(args: &[&str]) -> String {
    let dir = TempDir::new().unwrap();
    our_error_in(dir.path(), args)
}

fn our_error_in(dir: &Path, args: &[&str]) -> String {
    let out = run_in(dir, args);
    assert!(
        !out.success() && out.code.is_some(),
        "territory {args:?} should fail with an exit code: {out:?}"
    );
    assert!(
        !out.stderr.contains("panicked"),
        "territory {args:?} panicked: {out:?}"
    );
    let lines: Vec<&str> = out.stderr.lines().collect();
    assert_eq!(
        lines.len(),
        1,
        "territory {args:?} should print one line on stderr: {out:?}"
    );
    assert!(
        lines[0].starts_with("error: "),
        "territory {args:?}: {:?}",
        lines[0]
    );
    assert!(
        out.stdout.is_empty(),
        "territory {args:?} printed on stdout: {out:?}"
    );
    lines[0].to_string()
}

/// Runs a command that clap must refuse: non-zero exit, first stderr line `error:`.
/// Returns all of stderr.
fn usage_error(args: &[&str]) -> String {
    let out = run(args);
    assert!(
        !out.success() && out.code.is_some(),
        "territory {args:?} should fail: {out:?}"
    );
    let first = out.stderr.lines().next().unwrap_or("");
    assert!(
        first.starts_with("error:"),
        "territory {args:?}: first stderr line {first:?}"
    );
    assert!(out.stdout.is_empty(), "{out:?}");
    out.stderr
}

fn num(v: &Value, key: &str) -> f64 {
    v[key]
        .as_f64()
        .unwrap_or_else(|| panic!("{key} is not a number in {v}"))
}

fn close(actual: f64, expected: f64, tol: f64, what: &str) {
    assert!(
        (actual - expected).abs() <= tol,
        "{what}: {actual} is not within {tol} of {expected}"
    );
}

fn s(p: &Path) -> &str {
    p.to_str().expect("temp paths are UTF-8")
}

/// The value of paper-6x6: captured two cells from the territory after six moves.
fn paper_6x6_value() -> f64 {
    2.0 * 0.9_f64.powi(5)
}

const HEADER_2X2: &str = "iteration,mean_distance,capture_rate,invasion_rate,truncation_rate,defender_up,defender_left,invader_down,invader_right,nash_conv,nash_conv_all_starts";
const HEADER_6X6: &str = "iteration,mean_distance,capture_rate,invasion_rate,truncation_rate,defender_up,defender_down,defender_left,defender_right,invader_up,invader_down,invader_left,invader_right,nash_conv,nash_conv_all_starts";

/// Trains WoLF-PHC against the fixed invader on paper-2x2 into `dir/name`.
fn train_2x2(dir: &Path, name: &str, seed: u64) -> (Output, PathBuf) {
    let out_dir = dir.join(name);
    let seed = seed.to_string();
    let out = run_in(
        dir,
        &[
            "train",
            "--preset",
            "paper-2x2",
            "--defender",
            "wolf-phc",
            "--invader",
            "fixed-0.8-right",
            "--iterations",
            "100000",
            "--seed",
            &seed,
            "--eval-every",
            "10000",
            "--eval-episodes",
            "100",
            "--out",
            s(&out_dir),
        ],
    );
    assert!(out.success(), "train failed: {out:?}");
    (out, out_dir)
}

fn read_json(path: &Path) -> Value {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    serde_json::from_str(&text).unwrap_or_else(|e| panic!("{}: {e}", path.display()))
}

/// The probabilities of `policy` in the state (invader, defender), by action name.
fn probs_at(policy: &Value, invader: [u64; 2], defender: [u64; 2]) -> Vec<(String, f64)> {
    let actions: Vec<String> = policy["actions"]
        .as_array()
        .expect("actions")
        .iter()
        .map(|a| a.as_str().unwrap().to_string())
        .collect();
    let want = |c: &Value, cell: [u64; 2]| {
        c.as_array()
            .map(|a| a.iter().map(|x| x.as_u64().unwrap()).collect::<Vec<_>>())
            == Some(cell.to_vec())
    };
    let states = policy["states"].as_array().expect("states");
    let matching: Vec<&Value> = states
        .iter()
        .filter(|e| want(&e["invader"], invader) && want(&e["defender"], defender))
        .collect();
    assert_eq!(
        matching.len(),
        1,
        "state {invader:?}/{defender:?} in {policy}"
    );
    let probs = matching[0]["probs"].as_array().expect("probs");
    assert_eq!(probs.len(), actions.len());
    actions
        .into_iter()
        .zip(probs.iter().map(|p| p.as_f64().unwrap()))
        .collect()
}

fn prob(list: &[(String, f64)], action: &str) -> f64 {
    list.iter()
        .find(|(a, _)| a == action)
        .unwrap_or_else(|| panic!("no action {action} in {list:?}"))
        .1
}

/// Parses a curve: the header and the rows as numbers.
fn read_curve(path: &Path) -> (String, Vec<Vec<f64>>) {
    let text = std::fs::read_to_string(path).unwrap_or_else(|e| panic!("{}: {e}", path.display()));
    let mut lines = text.lines();
    let header = lines.next().expect("a header").to_string();
    let width = header.split(',').count();
    let rows: Vec<Vec<f64>> = lines
        .map(|l| {
            let row: Vec<f64> = l
                .split(',')
                .map(|x| {
                    x.parse()
                        .unwrap_or_else(|_| panic!("{}: bad number {x:?}", path.display()))
                })
                .collect();
            assert_eq!(row.len(), width, "{}: row {l:?}", path.display());
            row
        })
        .collect();
    (header, rows)
}

/// Every row: rates in [0, 1] summing to 1, start probabilities summing to 1 per role.
fn check_curve_rows(path: &Path, rows: &[Vec<f64>], actions_per_role: usize) {
    for r in rows {
        for &x in &r[1..] {
            assert!(x >= 0.0 && x.is_finite(), "{}: {r:?}", path.display());
        }
        close(
            r[2] + r[3] + r[4],
            1.0,
            1e-5,
            &format!("{} rates of {r:?}", path.display()),
        );
        let d: f64 = r[5..5 + actions_per_role].iter().sum();
        let i: f64 = r[5 + actions_per_role..5 + 2 * actions_per_role]
            .iter()
            .sum();
        close(
            d,
            1.0,
            1e-5,
            &format!("{} defender start policy {r:?}", path.display()),
        );
        close(
            i,
            1.0,
            1e-5,
            &format!("{} invader start policy {r:?}", path.display()),
        );
    }
}

// ---------------------------------------------------------------------------------------
// solve

#[test]
fn solve_paper_2x2_json() {
    let v = json(&["solve", "--preset", "paper-2x2", "--json"]);
    close(num(&v, "value"), -4.0, 1e-9, "value");
    close(num(&v, "invader_value"), 4.0, 1e-9, "invader_value");
    let d = v["defender_policy"].as_object().expect("defender_policy");
    assert_eq!(d.len(), 2, "{v}");
    close(num(&v["defender_policy"], "up"), 0.5, 1e-9, "defender up");
    close(
        num(&v["defender_policy"], "left"),
        0.5,
        1e-9,
        "defender left",
    );
    let i = v["invader_policy"].as_object().expect("invader_policy");
    assert_eq!(i.len(), 2, "{v}");
    close(num(&v["invader_policy"], "down"), 0.5, 1e-9, "invader down");
    close(
        num(&v["invader_policy"], "right"),
        0.5,
        1e-9,
        "invader right",
    );
    assert!(v["states"].as_u64().is_some_and(|n| n > 0), "states: {v}");
    assert!(v["sweeps"].as_u64().is_some_and(|n| n > 0), "sweeps: {v}");
    assert_eq!(v["game"]["width"], 2);
    assert_eq!(v["game"]["capture"], "same_cell");
}

#[test]
fn solve_paper_6x6_json() {
    let v = json(&["solve", "--preset", "paper-6x6", "--json"]);
    close(num(&v, "value"), paper_6x6_value(), 1e-9, "value");
    assert!(v["states"].as_u64().is_some_and(|n| n > 0), "states: {v}");
    assert!(v["sweeps"].as_u64().is_some_and(|n| n > 0), "sweeps: {v}");
    assert!(num(&v, "residual") <= num(&v, "tolerance"), "{v}");
    // The start policies are distributions over the four moves.
    for key in ["defender_policy", "invader_policy"] {
        let p = v[key].as_object().expect(key);
        assert_eq!(p.len(), 4, "{key}: {v}");
        let sum: f64 = p.values().map(|x| x.as_f64().unwrap()).sum();
        close(sum, 1.0, 1e-9, key);
    }
}

#[test]
fn solve_text_mode_prints_the_value_line() {
    let out = ok(&["solve", "--preset", "paper-6x6"]);
    assert!(
        out.stdout
            .lines()
            .any(|l| l == "value at the start (defender, discounted): 1.180980"),
        "{}",
        out.stdout
    );
    assert!(out.stdout.starts_with("game paper-6x6: "), "{}", out.stdout);
    let out = ok(&["solve", "--preset", "paper-2x2"]);
    assert!(
        out.stdout
            .contains("value at the start (defender, discounted): -4.000000"),
        "{}",
        out.stdout
    );
    assert!(
        out.stdout
            .contains("defender at the start: up 0.5000, left 0.5000"),
        "{}",
        out.stdout
    );
}

#[test]
fn solve_game_file_written_in_full_matches_the_preset() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("six.json");
    std::fs::write(
        &path,
        r#"{
  "width": 6,
  "height": 6,
  "territory": [4, 4],
  "invader_start": [0, 0],
  "defender_start": [0, 5],
  "capture": "neighbourhood",
  "invader_actions": ["up", "down", "left", "right"],
  "defender_actions": ["up", "down", "left", "right"],
  "invasion_reward": 10.0,
  "discount": 0.9,
  "max_steps": 200
}"#,
    )
    .unwrap();
    let from_file = json(&["solve", "--game", s(&path), "--json"]);
    let preset = json(&["solve", "--preset", "paper-6x6", "--json"]);
    close(
        num(&from_file, "value"),
        num(&preset, "value"),
        1e-12,
        "file vs preset",
    );
    close(num(&from_file, "value"), paper_6x6_value(), 1e-9, "value");
    assert_eq!(from_file["states"], preset["states"]);
    assert_eq!(from_file["game"], preset["game"]);

    // The game the preset prints is itself a valid spec file.
    let echoed = dir.path().join("echo.json");
    std::fs::write(&echoed, preset["game"].to_string()).unwrap();
    let again = json(&["solve", "--game", s(&echoed), "--json"]);
    close(num(&again, "value"), paper_6x6_value(), 1e-9, "echoed spec");

    // Text mode names the game after the file.
    let out = ok(&["solve", "--game", s(&path)]);
    assert!(out.stdout.starts_with("game six: "), "{}", out.stdout);
}

#[test]
fn solve_game_file_3x3_values_follow_the_rules() {
    let dir = TempDir::new().unwrap();
    // The invader can only go right, the defender only stays: two moves, then the
    // invader walks onto the defender two cells from the territory. Value 0.9 * 2.
    let walk_in = dir.path().join("walk-in.json");
    std::fs::write(
        &walk_in,
        r#"{"width": 3, "height": 3, "territory": [2, 2],
            "invader_start": [0, 0], "defender_start": [2, 0],
            "capture": "same_cell",
            "invader_actions": ["right"], "defender_actions": ["stay"]}"#,
    )
    .unwrap();
    let v = json(&["solve", "--game", s(&walk_in), "--json"]);
    close(num(&v, "value"), 0.9 * 2.0, 1e-9, "walk-in value");
    close(
        num(&v["invader_policy"], "right"),
        1.0,
        1e-12,
        "only action",
    );
    close(
        num(&v["defender_policy"], "stay"),
        1.0,
        1e-12,
        "only action",
    );

    // A defender that cannot move, in the far corner: the invader goes round it and
    // invades after four moves. Value -10 * 0.9^3; the first move must be right.
    let open = dir.path().join("open.json");
    std::fs::write(
        &open,
        r#"{"width": 3, "height": 3, "territory": [2, 2],
            "invader_start": [0, 0], "defender_start": [0, 2],
            "invader_actions": ["down", "right"], "defender_actions": ["stay"]}"#,
    )
    .unwrap();
    let v = json(&["solve", "--game", s(&open), "--json"]);
    close(
        num(&v, "value"),
        -10.0 * 0.9_f64.powi(3),
        1e-9,
        "open value",
    );
    close(
        num(&v["invader_policy"], "right"),
        1.0,
        1e-9,
        "invader avoids the defender",
    );
    assert_eq!(
        v["game"]["capture"], "neighbourhood",
        "default capture: {v}"
    );
    assert_eq!(v["game"]["max_steps"], 200, "default max_steps: {v}");
}

// ---------------------------------------------------------------------------------------
// train

#[test]
fn train_paper_2x2_writes_policies_and_curve() {
    let dir = TempDir::new().unwrap();
    let (out, run_dir) = train_2x2(dir.path(), "run", 1);
    let lines: Vec<&str> = out.stdout.lines().collect();
    assert_eq!(lines.len(), 1, "one summary line: {:?}", out.stdout);
    assert!(lines[0].contains("iterations/s"), "{}", lines[0]);
    assert!(lines[0].contains("100000 iterations"), "{}", lines[0]);
    assert!(
        out.stderr.is_empty(),
        "no progress bar off a terminal: {:?}",
        out.stderr
    );

    let (header, rows) = read_curve(&run_dir.join("curve.csv"));
    assert_eq!(header, HEADER_2X2);
    assert_eq!(rows.len(), 11, "{rows:?}");
    for (k, r) in rows.iter().enumerate() {
        assert_eq!(r[0], (k * 10_000) as f64, "iteration of row {k}");
    }
    check_curve_rows(&run_dir.join("curve.csv"), &rows, 2);
    // The fixed invader never changes: right 0.8, down 0.2 in every test.
    for r in &rows {
        close(r[7], 0.2, 1e-6, "invader down");
        close(r[8], 0.8, 1e-6, "invader right");
    }
    // At iteration 0 the defender is uniform.
    close(rows[0][5], 0.5, 1e-6, "defender up at the start");

    let d = read_json(&run_dir.join("defender.json"));
    assert_eq!(d["format"], "territory-policy/v1");
    assert_eq!(d["role"], "defender");
    assert_eq!(d["algorithm"], "wolf-phc");
    assert_eq!(d["iterations"], 100000);
    assert_eq!(d["seed"], 1);
    assert!(
        d["hash"].as_str().is_some_and(|h| h.starts_with("sha256:")),
        "{}",
        d["hash"]
    );
    let s1 = probs_at(&d, [0, 0], [1, 1]);
    assert!(
        prob(&s1, "up") > 0.95,
        "WoLF-PHC learns the best response up: {s1:?}"
    );

    let i = read_json(&run_dir.join("invader.json"));
    assert_eq!(i["format"], "territory-policy/v1");
    assert_eq!(i["role"], "invader");
    assert_eq!(i["algorithm"], "fixed-0.8-right");
    let s1 = probs_at(&i, [0, 0], [1, 1]);
    close(prob(&s1, "right"), 0.8, 1e-12, "fixed invader right");
    close(prob(&s1, "down"), 0.2, 1e-12, "fixed invader down");
}

#[test]
fn train_is_deterministic_per_seed() {
    let dir = TempDir::new().unwrap();
    let (_, a) = train_2x2(dir.path(), "a", 1);
    let (_, b) = train_2x2(dir.path(), "b", 1);
    let (_, c) = train_2x2(dir.path(), "c", 2);
    let read = |p: &Path| std::fs::read_to_string(p.join("curve.csv")).unwrap();
    assert_eq!(read(&a), read(&b), "same seed, same curve");
    assert_ne!(read(&a), read(&c), "another seed, another curve");
    let policy = |p: &Path| std::fs::read_to_string(p.join("defender.json")).unwrap();
    assert_eq!(policy(&a), policy(&b), "same seed, same policy file");
}

#[test]
fn train_default_out_is_under_runs() {
    let dir = TempDir::new().unwrap();
    let out = run_in(
        dir.path(),
        &[
            "train",
            "--preset",
            "paper-2x2",
            "--defender",
            "minimax-q",
            "--invader",
            "random",
            "--iterations",
            "1000",
            "--eval-episodes",
            "10",
            "--seed",
            "7",
        ],
    );
    assert!(out.success(), "{out:?}");
    let run_dir = dir.path().join("runs/paper-2x2-minimax-q-random-seed7");
    for f in ["defender.json", "invader.json", "curve.csv"] {
        assert!(
            run_dir.join(f).is_file(),
            "{} missing: {out:?}",
            run_dir.join(f).display()
        );
    }
    // --eval-every 0: a test at the start and one at the end.
    let (header, rows) = read_curve(&run_dir.join("curve.csv"));
    assert_eq!(header, HEADER_2X2);
    assert_eq!(
        rows.iter().map(|r| r[0]).collect::<Vec<_>>(),
        vec![0.0, 1000.0]
    );
}

#[test]
fn train_random_starts_on_6x6() {
    let dir = TempDir::new().unwrap();
    let run_dir = dir.path().join("rs");
    let out = run_in(
        dir.path(),
        &[
            "train",
            "--preset",
            "paper-6x6",
            "--defender",
            "wolf-phc:exploration=0.05",
            "--invader",
            "random",
            "--iterations",
            "20000",
            "--eval-every",
            "5000",
            "--eval-episodes",
            "50",
            "--random-starts",
            "--out",
            s(&run_dir),
        ],
    );
    assert!(out.success(), "{out:?}");
    let (header, rows) = read_curve(&run_dir.join("curve.csv"));
    assert_eq!(header, HEADER_6X6);
    assert_eq!(rows.len(), 5);
    check_curve_rows(&run_dir.join("curve.csv"), &rows, 4);
    let d = read_json(&run_dir.join("defender.json"));
    assert_eq!(d["parameters"]["exploration"], 0.05, "{}", d["parameters"]);
    // Every live state of the 6x6 game is in the file.
    let states = json(&["solve", "--preset", "paper-6x6", "--json"])["states"]
        .as_u64()
        .unwrap();
    assert_eq!(d["states"].as_array().unwrap().len() as u64, states);
}

// ---------------------------------------------------------------------------------------
// evaluate

#[test]
fn evaluate_trained_defender_against_the_fixed_invader() {
    let dir = TempDir::new().unwrap();
    let (_, run_dir) = train_2x2(dir.path(), "run", 1);
    let defender = run_dir.join("defender.json");
    let v = json(&[
        "evaluate",
        "--preset",
        "paper-2x2",
        "--defender",
        s(&defender),
        "--invader",
        "fixed-0.8-right",
        "--json",
    ]);
    let e = &v["exact"];
    let (capture, invasion, truncation) = (
        num(e, "capture_rate"),
        num(e, "invasion_rate"),
        num(e, "truncation_rate"),
    );
    for x in [capture, invasion, truncation] {
        assert!((0.0..=1.0).contains(&x), "{v}");
    }
    close(capture + invasion + truncation, 1.0, 1e-9, "rates");
    // Going up meets the invader's right (0.8) one cell from the territory.
    close(capture, 0.8, 0.05, "capture rate");
    // In the 2x2 game every capture is one cell from the territory, every invasion zero.
    close(num(e, "mean_distance"), capture, 1e-9, "mean distance");
    close(num(&v, "value"), -4.0, 1e-9, "game value");
    assert!(v["simulated"].is_null(), "{v}");
    assert!(
        num(&v, "defender_exploitability") > 1.0,
        "a pure best response to a fixed invader is exploitable: {v}"
    );
    // fixed-0.8-right is not the invader's Nash policy (0.5 / 0.5) either.
    assert!(num(&v, "invader_exploitability") > 0.1, "{v}");
}

#[test]
fn evaluate_nash_against_nash_on_6x6() {
    let v = json(&[
        "evaluate",
        "--preset",
        "paper-6x6",
        "--defender",
        "nash",
        "--invader",
        "nash",
        "--json",
    ]);
    assert!(num(&v, "defender_exploitability").abs() < 1e-6, "{v}");
    assert!(num(&v, "invader_exploitability").abs() < 1e-6, "{v}");
    close(
        num(&v["exact"], "mean_distance"),
        2.0,
        1e-6,
        "mean distance",
    );
    close(num(&v["exact"], "capture_rate"), 1.0, 1e-6, "capture rate");
    close(
        num(&v["exact"], "defender_return"),
        paper_6x6_value(),
        1e-6,
        "return",
    );
    close(num(&v, "value"), paper_6x6_value(), 1e-9, "value");
    assert_eq!(v["game"], "paper-6x6");
}

#[test]
fn evaluate_episodes_adds_a_simulated_block() {
    let dir = TempDir::new().unwrap();
    let (_, run_dir) = train_2x2(dir.path(), "run", 1);
    let defender = run_dir.join("defender.json");
    let args = [
        "evaluate",
        "--preset",
        "paper-2x2",
        "--defender",
        s(&defender),
        "--invader",
        "fixed-0.8-right",
        "--episodes",
        "2000",
        "--json",
    ];
    let v = json(&args);
    let sim = &v["simulated"];
    assert_eq!(sim["episodes"], 2000, "{v}");
    assert_eq!(sim["seed"], 1, "{v}");
    let r = &sim["result"];
    close(
        num(r, "mean_distance"),
        num(&v["exact"], "mean_distance"),
        0.1,
        "simulated vs exact mean distance",
    );
    close(
        num(r, "capture_rate") + num(r, "invasion_rate") + num(r, "truncation_rate"),
        1.0,
        1e-9,
        "simulated rates",
    );
    // Same seed, same numbers.
    assert_eq!(json(&args)["simulated"], v["simulated"]);

    // Text mode shows both blocks.
    let out = ok(&[
        "evaluate",
        "--preset",
        "paper-2x2",
        "--defender",
        s(&defender),
        "--invader",
        "fixed-0.8-right",
        "--episodes",
        "2000",
    ]);
    assert!(
        out.stdout.contains("exact: mean terminal distance "),
        "{}",
        out.stdout
    );
    assert!(
        out.stdout
            .contains("simulated (2000 episodes, seed 1): mean terminal distance "),
        "{}",
        out.stdout
    );
    assert!(
        out.stdout.contains("game value -4.000000"),
        "{}",
        out.stdout
    );
}

#[test]
fn evaluate_accepts_the_files_train_wrote_for_both_seats() {
    let dir = TempDir::new().unwrap();
    let (_, run_dir) = train_2x2(dir.path(), "run", 1);
    let with_file = json(&[
        "evaluate",
        "--preset",
        "paper-2x2",
        "--defender",
        s(&run_dir.join("defender.json")),
        "--invader",
        s(&run_dir.join("invader.json")),
        "--json",
    ]);
    let with_name = json(&[
        "evaluate",
        "--preset",
        "paper-2x2",
        "--defender",
        s(&run_dir.join("defender.json")),
        "--invader",
        "fixed-0.8-right",
        "--json",
    ]);
    assert_eq!(
        with_file["exact"], with_name["exact"],
        "the saved fixed invader is the fixed invader"
    );
}

// ---------------------------------------------------------------------------------------
// reproduce

#[test]
fn reproduce_quick_writes_report_figures_and_curves() {
    let dir = TempDir::new().unwrap();
    let out_dir = dir.path().join("repro");
    let out = run_in(dir.path(), &["reproduce", "--quick", "--out", s(&out_dir)]);
    assert!(out.success(), "{out:?}");
    assert!(out.stdout.contains("every claim holds"), "{}", out.stdout);

    let report = std::fs::read_to_string(out_dir.join("report.md")).expect("report.md");
    for row in ["| A1 |", "| A2 |", "| A3 |", "| B1 |", "| B2 |", "| B3 |"] {
        assert!(report.contains(row), "report.md lacks {row}:\n{report}");
    }
    assert!(!report.contains("FAIL"), "{report}");
    assert!(report.contains("--quick"), "{report}");

    const PNG: &[u8] = b"\x89PNG\r\n\x1a\n";
    let figures = [
        "A1-policy",
        "A2-policy",
        "A3-minimax-q-policy",
        "A3-wolf-phc-policy",
        "B1-distance",
        "B2-distance",
        "B3-minimax-q-distance",
        "B3-wolf-phc-distance",
    ];
    for f in figures {
        let png = std::fs::read(out_dir.join(format!("{f}.png")))
            .unwrap_or_else(|e| panic!("{f}.png: {e}"));
        assert!(
            png.starts_with(PNG) && png.len() > 100,
            "{f}.png is not a PNG"
        );
        let svg = std::fs::read_to_string(out_dir.join(format!("{f}.svg")))
            .unwrap_or_else(|e| panic!("{f}.svg: {e}"));
        assert!(
            svg.starts_with("<svg") || svg.starts_with("<?xml"),
            "{f}.svg: {:?}",
            &svg[..svg.len().min(80)]
        );
        assert!(svg.trim_end().ends_with("</svg>"), "{f}.svg is cut short");
    }

    let experiments = [
        ("A1", HEADER_2X2),
        ("A2", HEADER_2X2),
        ("A3-minimax-q", HEADER_2X2),
        ("A3-wolf-phc", HEADER_2X2),
        ("B1", HEADER_6X6),
        ("B2", HEADER_6X6),
        ("B3-minimax-q", HEADER_6X6),
        ("B3-wolf-phc", HEADER_6X6),
    ];
    for (id, want) in experiments {
        for seed in 1..=3 {
            let path = out_dir.join(format!("{id}-seed{seed}.csv"));
            let (header, rows) = read_curve(&path);
            assert_eq!(header, want, "{}", path.display());
            assert!(rows.len() >= 11, "{}: {} rows", path.display(), rows.len());
            assert_eq!(rows[0][0], 0.0, "{}", path.display());
            assert!(
                rows.windows(2).all(|w| w[0][0] < w[1][0]),
                "{}: iterations increase",
                path.display()
            );
            check_curve_rows(&path, &rows, if want == HEADER_2X2 { 2 } else { 4 });
        }
    }
    // B1 (Minimax-Q self-play on 6x6) ends at the worst case, distance 2.
    let (_, rows) = read_curve(&out_dir.join("B1-seed1.csv"));
    close(rows.last().unwrap()[1], 2.0, 0.3, "B1 last test distance");

    // The learning-efficiency experiment: a table row per learner, a figure, and curves
    // whose last column (NashConv over every start) starts high and ends near 0 for the
    // learners that converge.
    assert!(report.contains("## Learning efficiency"), "{report}");
    for learner in [
        "minimax-q",
        "wolf-phc",
        "nash-q",
        "smooth-fp",
        "model-based",
    ] {
        assert!(report.contains(&format!("| {learner} |")), "{report}");
    }
    let png = std::fs::read(out_dir.join("efficiency.png")).expect("efficiency.png");
    assert!(png.starts_with(PNG), "efficiency.png is not a PNG");
    for learner in ["minimax-q", "nash-q", "model-based"] {
        let (header, rows) = read_curve(&out_dir.join(format!("efficiency-{learner}-seed1.csv")));
        assert!(
            header.ends_with(",nash_conv,nash_conv_all_starts"),
            "{header}"
        );
        let last = |r: &Vec<f64>| *r.last().unwrap();
        assert!(last(&rows[0]) > 1.0, "{learner}: {:?}", rows[0]);
        assert!(
            last(rows.last().unwrap()) < 0.05,
            "{learner}: {:?}",
            rows.last()
        );
    }
}

// ---------------------------------------------------------------------------------------
// errors

#[test]
fn error_unknown_preset_lists_the_known_ones() {
    let e = our_error(&["solve", "--preset", "paper-9x9"]);
    assert!(e.contains("paper-9x9"), "{e}");
    assert!(e.contains("paper-2x2") && e.contains("paper-6x6"), "{e}");
}

#[test]
fn error_malformed_game_file_names_the_file() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("broken.json");
    std::fs::write(&path, r#"{"width": 3, "height": "#).unwrap();
    let e = our_error(&["solve", "--game", s(&path)]);
    assert!(e.contains("malformed"), "{e}");
    assert!(e.contains(s(&path)), "{e}");
}

#[test]
fn error_zero_width_names_the_field() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("flat.json");
    std::fs::write(
        &path,
        r#"{"width": 0, "height": 3, "territory": [1, 1], "invader_start": [0, 0], "defender_start": [2, 2]}"#,
    )
    .unwrap();
    let e = our_error(&["solve", "--game", s(&path)]);
    assert!(e.contains("`width`"), "{e}");
    assert!(e.contains(s(&path)), "{e}");
}

#[test]
fn error_unknown_field_in_game_file() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("typo.json");
    std::fs::write(
        &path,
        r#"{"width": 3, "height": 3, "territory": [2, 2], "invader_start": [0, 0], "defender_start": [0, 2], "discont": 0.5}"#,
    )
    .unwrap();
    let e = our_error(&["solve", "--game", s(&path)]);
    assert!(e.contains("discont"), "{e}");
}

#[test]
fn error_missing_game_file() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("nowhere.json");
    let e = our_error(&["solve", "--game", s(&path)]);
    assert!(e.contains("cannot read") && e.contains(s(&path)), "{e}");
}

#[test]
fn error_bad_tolerance() {
    let e = our_error(&["solve", "--preset", "paper-2x2", "--tolerance", "0"]);
    assert!(e.contains("--tolerance"), "{e}");
}

/// `train` arguments on paper-2x2 with this defender and iterations, into `out`.
fn train_args<'a>(defender: &'a str, iterations: &'a str, out: &'a str) -> Vec<&'a str> {
    vec![
        "train",
        "--preset",
        "paper-2x2",
        "--defender",
        defender,
        "--invader",
        "random",
        "--iterations",
        iterations,
        "--out",
        out,
    ]
}

#[test]
fn error_train_unknown_algorithm() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("never");
    let e = our_error_in(dir.path(), &train_args("sarsa", "1000", s(&out)));
    assert!(e.contains("--defender") && e.contains("sarsa"), "{e}");
    assert!(e.contains("unknown algorithm"), "{e}");
    assert!(
        e.contains("wolf-phc") && e.contains("minimax-q"),
        "lists the known ones: {e}"
    );
    assert!(!out.exists(), "nothing is written on error");
}

#[test]
fn error_train_zero_iterations() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("never");
    let e = our_error_in(dir.path(), &train_args("wolf-phc", "0", s(&out)));
    assert!(e.contains("--iterations") && e.contains("got 0"), "{e}");
    assert!(!out.exists(), "nothing is written on error");
}

#[test]
fn error_train_unknown_parameter() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("never");
    let e = our_error_in(
        dir.path(),
        &train_args("minimax-q:speed=2", "1000", s(&out)),
    );
    assert!(e.contains("minimax-q") && e.contains("speed"), "{e}");
    assert!(e.contains("unknown field"), "{e}");
    assert!(!out.exists(), "nothing is written on error");
}

#[test]
fn error_train_parameter_out_of_range() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("never");
    let e = our_error_in(
        dir.path(),
        &train_args("wolf-phc:exploration=2", "1000", s(&out)),
    );
    assert!(e.contains("exploration") && e.contains('2'), "{e}");
}

#[test]
fn error_train_invader_algorithm_as_defender() {
    let dir = TempDir::new().unwrap();
    let out = dir.path().join("never");
    let e = our_error_in(dir.path(), &train_args("fixed-0.8-right", "1000", s(&out)));
    assert!(
        e.contains("--defender") && e.contains("fixed-0.8-right"),
        "{e}"
    );
}

#[test]
fn error_evaluate_policy_for_another_game() {
    let dir = TempDir::new().unwrap();
    let (_, run_dir) = train_2x2(dir.path(), "run", 1);
    let defender = run_dir.join("defender.json");
    let e = our_error(&[
        "evaluate",
        "--preset",
        "paper-6x6",
        "--defender",
        s(&defender),
        "--invader",
        "nash",
    ]);
    assert!(e.contains("policy is for another game"), "{e}");
    assert!(e.contains(s(&defender)), "{e}");
    assert!(e.contains("2x2") && e.contains("6x6"), "{e}");
}

#[test]
fn error_evaluate_policy_for_the_wrong_role() {
    let dir = TempDir::new().unwrap();
    let (_, run_dir) = train_2x2(dir.path(), "run", 1);
    let defender = run_dir.join("defender.json");
    // The same file is fine in its own seat.
    ok(&[
        "evaluate",
        "--preset",
        "paper-2x2",
        "--defender",
        s(&defender),
        "--invader",
        "nash",
    ]);
    let e = our_error(&[
        "evaluate",
        "--preset",
        "paper-2x2",
        "--defender",
        "nash",
        "--invader",
        s(&defender),
    ]);
    assert!(e.contains("policy is for the defender"), "{e}");
    assert!(e.contains("invader"), "{e}");
    assert!(e.contains(s(&defender)), "{e}");
}

#[test]
fn error_evaluate_learning_algorithm() {
    for (seat, other) in [("--defender", "--invader"), ("--invader", "--defender")] {
        let e = our_error(&[
            "evaluate",
            "--preset",
            "paper-2x2",
            seat,
            "minimax-q",
            other,
            "nash",
        ]);
        assert!(e.contains(seat) && e.contains("minimax-q"), "{e}");
        assert!(e.contains("evaluate takes a policy"), "{e}");
    }
}

#[test]
fn error_evaluate_tampered_policy() {
    let dir = TempDir::new().unwrap();
    let (_, run_dir) = train_2x2(dir.path(), "run", 1);
    let mut policy = read_json(&run_dir.join("defender.json"));
    // Still a valid distribution: only the hash can tell.
    policy["states"][0]["probs"] = serde_json::json!([0.125, 0.875]);
    let tampered = dir.path().join("tampered.json");
    std::fs::write(&tampered, serde_json::to_string_pretty(&policy).unwrap()).unwrap();
    let e = our_error(&[
        "evaluate",
        "--preset",
        "paper-2x2",
        "--defender",
        s(&tampered),
        "--invader",
        "nash",
    ]);
    assert!(e.contains("hash") && e.contains("does not match"), "{e}");
    assert!(e.contains(s(&tampered)), "{e}");

    // Without the hash the edited table is accepted as it is.
    policy.as_object_mut().unwrap().remove("hash");
    let unhashed = dir.path().join("unhashed.json");
    std::fs::write(&unhashed, policy.to_string()).unwrap();
    ok(&[
        "evaluate",
        "--preset",
        "paper-2x2",
        "--defender",
        s(&unhashed),
        "--invader",
        "nash",
    ]);
}

#[test]
fn error_evaluate_policy_that_does_not_sum_to_one() {
    let dir = TempDir::new().unwrap();
    let (_, run_dir) = train_2x2(dir.path(), "run", 1);
    let mut policy = read_json(&run_dir.join("defender.json"));
    policy["states"][0]["probs"] = serde_json::json!([0.5, 0.75]);
    policy.as_object_mut().unwrap().remove("hash");
    let bad = dir.path().join("bad.json");
    std::fs::write(&bad, policy.to_string()).unwrap();
    let e = our_error(&[
        "evaluate",
        "--preset",
        "paper-2x2",
        "--defender",
        s(&bad),
        "--invader",
        "nash",
    ]);
    assert!(e.contains("sum to 1.25"), "{e}");
}

#[test]
fn error_evaluate_missing_policy_file() {
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("gone.json");
    let e = our_error(&[
        "evaluate",
        "--preset",
        "paper-2x2",
        "--defender",
        s(&path),
        "--invader",
        "nash",
    ]);
    assert!(e.contains("cannot read") && e.contains(s(&path)), "{e}");
}

#[test]
fn error_solve_needs_exactly_one_game() {
    let neither = usage_error(&["solve"]);
    assert!(
        neither.contains("--preset") && neither.contains("--game"),
        "{neither}"
    );
    let dir = TempDir::new().unwrap();
    let path = dir.path().join("g.json");
    std::fs::write(&path, "{}").unwrap();
    let both = usage_error(&["solve", "--preset", "paper-2x2", "--game", s(&path)]);
    assert!(
        both.lines().next().unwrap().contains("cannot be used with"),
        "{both}"
    );
}

#[test]
fn error_clap_usage() {
    let e = usage_error(&[
        "train",
        "--preset",
        "paper-2x2",
        "--defender",
        "wolf-phc",
        "--invader",
        "random",
    ]);
    assert!(e.contains("--iterations"), "{e}");
    let e = usage_error(&["frobnicate"]);
    assert!(e.contains("frobnicate"), "{e}");
    let e = usage_error(&["solve", "--preset", "paper-2x2", "--tolerance", "tiny"]);
    assert!(e.contains("tiny"), "{e}");
}

// ---------------------------------------------------------------------------------------
// help

#[test]
fn help_of_every_subcommand_mentions_each_flag() {
    let cases: [(&str, &[&str]); 4] = [
        ("solve", &["--preset", "--game", "--tolerance", "--json"]),
        (
            "train",
            &[
                "--preset",
                "--game",
                "--defender",
                "--invader",
                "--iterations",
                "--seed",
                "--eval-every",
                "--eval-episodes",
                "--random-starts",
                "--out",
            ],
        ),
        (
            "evaluate",
            &[
                "--preset",
                "--game",
                "--defender",
                "--invader",
                "--episodes",
                "--seed",
                "--json",
            ],
        ),
        ("reproduce", &["--quick", "--out"]),
    ];
    for (cmd, flags) in cases {
        let out = ok(&[cmd, "--help"]);
        assert!(
            out.stdout.contains(&format!("Usage: territory {cmd}")),
            "{}",
            out.stdout
        );
        for flag in flags {
            assert!(
                out.stdout.contains(flag),
                "`{cmd} --help` does not mention {flag}:\n{}",
                out.stdout
            );
        }
    }
    let top = ok(&["--help"]);
    for cmd in ["solve", "train", "evaluate", "reproduce"] {
        assert!(
            top.stdout.contains(cmd),
            "`--help` does not mention {cmd}:\n{}",
            top.stdout
        );
    }
    let version = ok(&["--version"]);
    assert!(
        version.stdout.starts_with("territory "),
        "{}",
        version.stdout
    );
}

#[test]
fn a_tournament_in_process_prints_standings_that_follow_from_the_rules() {
    let t = json(&[
        "tournament",
        "--preset",
        "paper-6x6",
        "--entrant",
        "nash",
        "--entrant",
        "random",
        "--entrant",
        "mq=train:minimax-q@20000",
        "--episodes",
        "300",
        "--seed",
        "4",
        "--json",
    ]);
    assert_eq!(t["pairings"], 6);
    assert_eq!(t["total_episodes"], 1800);
    // Nash play on this board always ends at distance 2 (GAME.md).
    close(num(&t, "nash_distance"), 2.0, 1e-9, "nash distance");
    let pw = &t["standings"]["pairwise"];
    assert_eq!(pw["entrants"], serde_json::json!(["nash", "random", "mq"]));
    close(
        pw["mean_distance"][0][0].as_f64().map_or(-1.0, |v| v),
        -1.0,
        0.0,
        "diagonal empty",
    );
    close(
        pw["mean_distance"][0][1].as_f64().unwrap(),
        6.59,
        0.35,
        "nash defender vs random invader",
    );
    for role in ["defender", "invader"] {
        let rows = t["standings"][role].as_array().unwrap();
        assert_eq!(rows.len(), 3);
        for r in rows {
            assert_eq!(r["episodes"], 600, "{r}");
            let rates =
                num(r, "capture_rate") + num(r, "invasion_rate") + num(r, "truncation_rate");
            close(rates, 1.0, 1e-9, "rates sum to one");
            let ci = r["ci95"].as_array().unwrap();
            assert!(ci[0].as_f64().unwrap() <= num(r, "mean_distance"));
            assert!(num(r, "mean_distance") <= ci[1].as_f64().unwrap());
            let e = num(r, "exploitability");
            if r["name"] == "nash" {
                assert!(e.abs() < 1e-6, "nash is unexploitable: {e}");
            } else if r["name"] == "random" {
                assert!(e > 1.0, "random is exploitable: {e}");
            }
        }
        // The random policy is the worst in both roles here.
        assert_eq!(rows.last().unwrap()["name"], "random", "{role}: {rows:?}");
    }
    // Ratings sum to zero over both roles (their gauge).
    let sum: f64 = ["defender", "invader"]
        .iter()
        .flat_map(|r| {
            t["standings"][*r]
                .as_array()
                .unwrap()
                .iter()
                .map(|x| num(x, "rating"))
        })
        .sum();
    close(sum, 0.0, 1e-6, "ratings sum");

    // The same seed gives the same standings.
    let again = json(&[
        "tournament",
        "--preset",
        "paper-6x6",
        "--entrant",
        "nash",
        "--entrant",
        "random",
        "--entrant",
        "mq=train:minimax-q@20000",
        "--episodes",
        "300",
        "--seed",
        "4",
        "--json",
    ]);
    assert_eq!(again["standings"], t["standings"]);

    // The table form names every entrant in both roles.
    let text = ok(&[
        "tournament",
        "--preset",
        "paper-2x2",
        "--entrant",
        "nash",
        "--entrant",
        "random",
        "--episodes",
        "50",
    ]);
    assert!(
        text.stdout.contains("defender") && text.stdout.contains("invader"),
        "{}",
        text.stdout
    );
    assert!(
        text.stdout.contains("mean distance by pairing"),
        "{}",
        text.stdout
    );
    // Beside the table, why its order (mean distance) and its ratings may disagree.
    assert!(
        text.stdout.contains("rows are ordered by mean distance")
            && text
                .stdout
                .contains("counts wins against that line, not distances"),
        "{}",
        text.stdout
    );
}

#[test]
fn tournament_errors_are_one_line() {
    let e = our_error(&["tournament", "--preset", "paper-2x2", "--entrant", "nash"]);
    assert!(e.contains("at least two"), "{e}");
    let e = our_error(&[
        "tournament",
        "--preset",
        "paper-2x2",
        "--entrant",
        "nash",
        "--entrant",
        "bogus",
    ]);
    assert!(e.contains("bogus"), "{e}");
    let e = our_error(&[
        "tournament",
        "--preset",
        "paper-2x2",
        "--entrant",
        "nash",
        "--entrant",
        "nash",
    ]);
    assert!(e.contains("two entrants are named"), "{e}");
    let e = our_error(&[
        "tournament",
        "--preset",
        "paper-2x2",
        "--entrant",
        "nash",
        "--entrant",
        "random",
        "--episodes",
        "0",
    ]);
    assert!(e.contains("--episodes"), "{e}");
    let e = our_error(&[
        "tournament",
        "--preset",
        "paper-2x2",
        "--entrant",
        "nash",
        "--entrant",
        "x=train:nope",
    ]);
    assert!(e.contains("nope"), "{e}");
    let e = our_error(&[
        "tournament",
        "--preset",
        "paper-2x2",
        "--entrant",
        "nash",
        "--entrant",
        "x=files:missing.json,missing.json",
    ]);
    assert!(e.contains("missing.json"), "{e}");
    let dir = TempDir::new().unwrap();
    std::fs::write(dir.path().join("g.json"), r#"{"width": 3, "height": 3, "territory": [2, 2], "invader_start": [0, 0], "defender_start": [2, 1]}"#).unwrap();
    let e = our_error_in(
        dir.path(),
        &[
            "tournament",
            "--game",
            "g.json",
            "--entrant",
            "nash",
            "--entrant",
            "minimax-q",
        ],
    );
    assert!(e.contains("presets only"), "{e}");
}

#[test]
fn serve_refuses_an_advertised_host_that_is_not_one() {
    for bad in ["http://10.0.0.5", "10.0.0.5:8080", "host/path", ""] {
        let line = our_error(&["serve", "--advertise", bad, "--db", "sqlite::memory:"]);
        assert!(
            line.contains("--advertise must be a host"),
            "{bad:?}: {line}"
        );
    }
}
