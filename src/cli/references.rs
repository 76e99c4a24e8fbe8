//! `territory references build`: trains every learned reference policy the server serves
//! (self-play from random starts, the budgets of `learn::references::plans`, seed 1) and
//! writes them as policy documents with a manifest. The server embeds the committed
//! `references/` folder and loads it at start; the same command on any machine gives the
//! same content hashes (`territory references check` compares a folder with a rebuild).

use std::path::{Path, PathBuf};
use std::sync::Mutex;
use std::time::Instant;

use clap::{Args, Subcommand};

use super::common::{CliError, write};
use crate::learn::references::{
    BuiltReference, Manifest, ManifestEntry, REFERENCE_VERSION, ReferencePlan, annotate, build,
    file_of, plans, read_set, solve_preset,
};

/// Arguments of `territory references`.
#[derive(Debug, Args)]
pub struct ReferencesArgs {
    /// What to do.
    #[command(subcommand)]
    pub command: ReferencesCommand,
}

/// The subcommands.
#[derive(Debug, Subcommand)]
pub enum ReferencesCommand {
    /// Train every reference and write the documents and `manifest.json` into a folder.
    Build {
        /// The folder (created; existing documents of the same names are replaced).
        #[arg(long, value_name = "DIR", default_value = "references")]
        out: PathBuf,
        /// Training runs at once (default: the machine's cores).
        #[arg(long, value_name = "N")]
        jobs: Option<usize>,
    },
    /// Rebuild every reference in memory and check that a folder holds exactly those
    /// documents (same names, same content hashes); exit 1 with the differences if not.
    Check {
        /// The folder to check.
        #[arg(long, value_name = "DIR", default_value = "references")]
        dir: PathBuf,
        /// Training runs at once (default: the machine's cores).
        #[arg(long, value_name = "N")]
        jobs: Option<usize>,
    },
}

/// One plan's outcome: both roles' references, or why it failed.
type Outcome = Result<[BuiltReference; 2], String>;

/// Builds every plan, `jobs` at a time; the results come back in plan order.
fn build_all(jobs: Option<usize>) -> Result<Vec<(ReferencePlan, [BuiltReference; 2])>, CliError> {
    let plans = plans();
    let jobs = jobs
        .unwrap_or_else(|| std::thread::available_parallelism().map_or(1, |n| n.get()))
        .clamp(1, plans.len().max(1));
    let next = Mutex::new(0usize);
    let results: Mutex<Vec<Option<Outcome>>> = Mutex::new(plans.iter().map(|_| None).collect());
    std::thread::scope(|scope| {
        for _ in 0..jobs {
            scope.spawn(|| {
                loop {
                    let k = {
                        let mut n = next.lock().expect("lock");
                        let k = *n;
                        *n += 1;
                        k
                    };
                    let Some(plan) = plans.get(k) else { break };
                    let started = Instant::now();
                    let built = solve_preset(plan.preset)
                        .ok_or_else(|| format!("no preset {}", plan.preset))
                        .and_then(|(_, nash)| build(plan, &nash));
                    if let Ok([d, i]) = &built {
                        eprintln!(
                            "{}/{}: {} iterations in {:.1} s; exploitability defender {:.4} ({:.4} over all starts), invader {:.4} ({:.4})",
                            plan.preset,
                            plan.label,
                            plan.iterations,
                            started.elapsed().as_secs_f64(),
                            d.figures.exploitability,
                            d.figures.exploitability_all_starts,
                            i.figures.exploitability,
                            i.figures.exploitability_all_starts,
                        );
                    }
                    results.lock().expect("lock")[k] = Some(built);
                }
            });
        }
    });
    let results = results.into_inner().expect("lock");
    plans
        .into_iter()
        .zip(results)
        .map(|(plan, r)| {
            let mut built = r.expect("every plan ran").map_err(CliError::new)?;
            for b in &mut built {
                annotate(b, plan.preset);
            }
            Ok((plan, built))
        })
        .collect()
}

/// The manifest of a built set.
fn manifest_of(built: &[(ReferencePlan, [BuiltReference; 2])]) -> Manifest {
    Manifest {
        version: REFERENCE_VERSION,
        built_by: "territory references build".into(),
        policies: built
            .iter()
            .flat_map(|(plan, pair)| {
                pair.iter().map(move |b| ManifestEntry {
                    name: b.name.clone(),
                    file: file_of(&b.name),
                    hash: b.policy.content_hash(),
                    iterations: plan.iterations,
                    exploitability: b.figures.exploitability,
                    exploitability_all_starts: b.figures.exploitability_all_starts,
                    note: b.figures.note.clone(),
                })
            })
            .collect(),
    }
}

/// Reads a reference folder: its manifest and every document it lists, each checked
/// against its hash.
pub fn read_dir_set(dir: &Path) -> Result<Manifest, CliError> {
    let (manifest, _) = read_set(|path| {
        let file = dir.join(path);
        std::fs::read_to_string(&file).map_err(|e| format!("cannot read {}: {e}", file.display()))
    })
    .map_err(|e| CliError::new(format!("{}: {e}", dir.display())))?;
    Ok(manifest)
}

pub fn run(args: ReferencesArgs) -> Result<(), CliError> {
    match args.command {
        ReferencesCommand::Build { out, jobs } => {
            let started = Instant::now();
            let built = build_all(jobs)?;
            for (_, pair) in &built {
                for b in pair {
                    let path = out.join(file_of(&b.name));
                    if let Some(parent) = path.parent() {
                        std::fs::create_dir_all(parent).map_err(|e| {
                            CliError::new(format!("cannot create {}: {e}", parent.display()))
                        })?;
                    }
                    write(&path, b.policy.to_json().to_string() + "\n")?;
                }
            }
            let manifest = manifest_of(&built);
            let text = serde_json::to_string_pretty(&manifest).expect("JSON") + "\n";
            std::fs::create_dir_all(&out)
                .map_err(|e| CliError::new(format!("cannot create {}: {e}", out.display())))?;
            write(&out.join("manifest.json"), text)?;
            let missed = manifest
                .policies
                .iter()
                .filter(|p| p.note.is_some())
                .count();
            println!(
                "built {} reference policies (version {REFERENCE_VERSION}) in {:.1} s, {missed} short of their targets (see their notes); wrote {}",
                manifest.policies.len(),
                started.elapsed().as_secs_f64(),
                out.display()
            );
            Ok(())
        }
        ReferencesCommand::Check { dir, jobs } => {
            let stored = read_dir_set(&dir)?;
            let rebuilt = manifest_of(&build_all(jobs)?);
            let key = |m: &Manifest| {
                m.policies
                    .iter()
                    .map(|p| (p.name.clone(), p.hash.clone()))
                    .collect::<Vec<_>>()
            };
            let (a, b) = (key(&stored), key(&rebuilt));
            if a == b && stored.version == rebuilt.version {
                println!(
                    "{}: the {} reference policies match a rebuild (version {})",
                    dir.display(),
                    a.len(),
                    stored.version
                );
                return Ok(());
            }
            let differ: Vec<String> = b
                .iter()
                .filter(|x| !a.contains(x))
                .map(|(n, h)| format!("{n} (rebuilt {h})"))
                .collect();
            Err(CliError::new(format!(
                "{} does not match a rebuild (version {} vs {}): {}; run `territory references build --out {}`",
                dir.display(),
                stored.version,
                rebuilt.version,
                if differ.is_empty() {
                    "the lists differ".into()
                } else {
                    differ.join(", ")
                },
                dir.display()
            )))
        }
    }
}
