//! The `seachange` command-line tool. Exit codes: 0 ok, 1 processing failure, 2 usage or
//! config error.

use anyhow::Context;
use clap::{Parser, Subcommand};
use seachange_pipeline::engine::{Outcome, RunOptions, RunReport};
use seachange_pipeline::progress::ProgressMode;
use seachange_pipeline::{PipelineError, engine, init, plan, registry};
use std::io::IsTerminal;
use std::path::{Path, PathBuf};
use std::process::ExitCode;

mod cli_evaluate;
use cli_evaluate::cmd_evaluate;

#[derive(Parser)]
#[command(
    name = "seachange",
    version,
    about = "Repeated ROV multibeam surveys to trustworthy change maps"
)]
struct Cli {
    /// Only print errors.
    #[arg(short, long, global = true)]
    quiet: bool,
    /// More logging (repeat for more).
    #[arg(short, long, global = true, action = clap::ArgAction::Count)]
    verbose: u8,
    #[command(subcommand)]
    command: Command,
}

#[derive(Subcommand)]
enum Command {
    /// Run the pipeline of a config (only what changed since the last run).
    Run {
        /// The config file.
        config: PathBuf,
        /// Concurrent workers (default: number of cores).
        #[arg(long, default_value_t = 0)]
        jobs: usize,
        /// Rerun this stage regardless of the cache (repeatable).
        #[arg(long)]
        force: Vec<String>,
        /// Print what would run and why, without running.
        #[arg(long)]
        dry_run: bool,
    },
    /// Explain, for each stage, whether it would run and why.
    Status {
        /// The config file.
        config: PathBuf,
    },
    /// Check the config and every input it names without processing.
    Validate {
        /// The config file.
        config: PathBuf,
    },
    /// Write a commented config template listing every key with its default and unit.
    Init {
        /// Folder to write `seachange.toml` into.
        dir: PathBuf,
    },
    /// Check a finished output tree: every artifact of the config against its manifest's file
    /// hashes, and every published file against its artifact. Exit code 1 when anything differs.
    Verify {
        /// The config file.
        config: PathBuf,
    },
    /// Remove cache entries that no current stage references.
    Clean {
        /// The config file.
        config: PathBuf,
    },
    /// Write simulated survey bundles (with truth/) for every session of a scenario.
    Simulate {
        /// Built-in scenario name (`demo`, `monterrey`) or a scenario TOML file.
        scenario: String,
        /// Output folder; each session goes to OUT/<session>/.
        #[arg(long)]
        out: PathBuf,
        /// RNG seed.
        #[arg(long, default_value_t = 1)]
        seed: u64,
    },
    /// Navigation and bathymetry errors of the last run against simulated truth.
    Evaluate {
        /// The config file.
        config: PathBuf,
    },
    /// Terrain matchability of a bathymetry GeoTIFF (band 1): writes DIR/matchability.tif with
    /// the predicted registration 1-σ per direction, z-variance, rugosity and ambiguity.
    Matchability {
        /// The GeoTIFF (any bathymetry grid with a projected CRS; elevation or depth).
        grid: PathBuf,
        /// Output folder.
        #[arg(long)]
        out: PathBuf,
        /// Registration residual 1-σ of the survey that will be matched, m.
        #[arg(long, default_value_t = 0.015)]
        residual_sigma_m: f64,
        /// Side of the scored window (a typical submap footprint), m.
        #[arg(long, default_value_t = 4.0)]
        window_m: f64,
        /// Spacing of the window centres (the map's cell), m.
        #[arg(long, default_value_t = 1.0)]
        step_m: f64,
    },
    /// Factor-graph tools.
    Graph {
        #[command(subcommand)]
        command: GraphCommand,
    },
}

#[derive(Subcommand)]
enum GraphCommand {
    /// Optimise a 3-D pose graph in g2o format (VERTEX_SE3:QUAT, EDGE_SE3:QUAT).
    Solve {
        /// Input g2o file.
        input: PathBuf,
        /// Output g2o file with the optimised vertices.
        #[arg(long)]
        output: PathBuf,
        /// Initial values: the file's (odometry) or chordal rotation averaging.
        #[arg(long, value_enum, default_value_t = InitArg::Odometry)]
        init: InitArg,
        /// Levenberg–Marquardt or Gauss–Newton.
        #[arg(long, value_enum, default_value_t = SolverArg::Lm)]
        solver: SolverArg,
    },
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum InitArg {
    Odometry,
    Chordal,
}

#[derive(Clone, Copy, clap::ValueEnum)]
enum SolverArg {
    Lm,
    Gn,
}

fn progress_mode(quiet: bool) -> ProgressMode {
    if quiet {
        ProgressMode::Quiet
    } else if std::io::stderr().is_terminal() {
        ProgressMode::Bars
    } else {
        ProgressMode::Lines
    }
}

fn print_decisions(report: &RunReport) {
    for n in &report.nodes {
        let what = match n.outcome {
            Outcome::Cached => "cached".to_string(),
            Outcome::WouldRun => format!("would run: {}", n.status.why),
            Outcome::Ran => format!(
                "ran ({}) in {:.2} s{}",
                n.status.why,
                n.wall_s,
                match (n.cpu_s, n.peak_rss_bytes) {
                    (Some(c), Some(m)) => {
                        format!(", CPU {c:.2} s, peak {:.0} MiB", m as f64 / 1048576.0)
                    }
                    _ => String::new(),
                }
            ),
            Outcome::Failed => format!("FAILED: {}", n.error.as_deref().unwrap_or("")),
            Outcome::Skipped => "skipped (an upstream stage failed)".to_string(),
        };
        println!("{:<32} {what}", n.status.id.to_string());
    }
}

fn cmd_run(config: &Path, opts: RunOptions, quiet: bool) -> Result<(), PipelineError> {
    let stages = registry::default_stages();
    let plan = plan::load(config, &stages)?;
    let dry = opts.dry_run;
    let report = engine::run(&plan, &opts)?;
    if !quiet || dry {
        print_decisions(&report);
    }
    if !dry && !quiet {
        let ran = report.with_outcome(Outcome::Ran).len();
        let cached = report.with_outcome(Outcome::Cached).len();
        println!(
            "{ran} ran, {cached} cached in {:.1} s; outputs in {}",
            report.wall_s,
            plan.site.output_dir.display()
        );
        let html = plan.site.output_dir.join("report.html");
        if html.is_file() {
            println!("report: {}", html.display());
        }
    }
    Ok(())
}

fn cmd_validate(config: &Path) -> Result<bool, PipelineError> {
    let stages = registry::default_stages();
    let plan = plan::load(config, &stages)?;
    for s in &plan.site.sessions {
        if let Some(p) = &s.path
            && !p.get_ref().is_dir()
        {
            return Err(plan
                .site
                .doc
                .error_at(
                    p.span().start,
                    format!(
                        "session `{}`: bundle folder {} does not exist",
                        s.name(),
                        p.get_ref().display()
                    ),
                )
                .into());
        }
    }
    let mut ok = true;
    for node in &plan.nodes {
        let st = plan.stage(node);
        match st.validate(&plan.site, &node.instance, &plan.params[node.stage_index]) {
            Ok(ws) if ws.is_empty() => println!("{:<32} ok", node.id.to_string()),
            Ok(ws) => {
                println!("{:<32} ok, {} warning(s)", node.id.to_string(), ws.len());
                for w in ws {
                    let file = w.file.map(|f| format!("{f}: ")).unwrap_or_default();
                    let lines = if w.first_lines.is_empty() {
                        String::new()
                    } else {
                        format!(" (lines {:?})", w.first_lines)
                    };
                    println!("    warning [{}] {file}{}{lines}", w.code, w.message);
                }
            }
            Err(e) => {
                ok = false;
                println!("{:<32} ERROR: {e}", node.id.to_string());
            }
        }
    }
    Ok(ok)
}

fn cmd_clean(config: &Path) -> Result<usize, PipelineError> {
    let stages = registry::default_stages();
    let plan = plan::load(config, &stages)?;
    let stat = seachange_pipeline::cache::StatCache::load(&plan.site.output_dir);
    let statuses = engine::decide(&plan, &stat, &[])?;
    let keep: std::collections::BTreeSet<PathBuf> =
        statuses.into_iter().map(|s| s.artifact).collect();
    let root = seachange_pipeline::cache::cache_dir(&plan.site.output_dir).join("artifacts");
    let mut removed = 0;
    let Ok(stage_dirs) = std::fs::read_dir(&root) else {
        return Ok(0);
    };
    for st in stage_dirs.flatten() {
        for scope in std::fs::read_dir(st.path()).into_iter().flatten().flatten() {
            for key in std::fs::read_dir(scope.path())
                .into_iter()
                .flatten()
                .flatten()
            {
                let p = key.path();
                if !keep.contains(&p) && std::fs::remove_dir_all(&p).is_ok() {
                    removed += 1;
                }
            }
        }
    }
    Ok(removed)
}

/// `seachange verify`: one line per node; true when everything matches.
fn cmd_verify(config: &Path) -> Result<bool, PipelineError> {
    let stages = registry::default_stages();
    let plan = plan::load(config, &stages)?;
    let results = seachange_pipeline::verify::verify_outputs(&plan)?;
    let mut ok = true;
    for r in &results {
        if r.problems.is_empty() {
            println!("{:<32} ok ({} files)", r.node, r.files);
        } else {
            ok = false;
            println!("{:<32} {} problem(s)", r.node, r.problems.len());
            for p in &r.problems {
                println!("    {p}");
            }
        }
    }
    Ok(ok)
}

/// SIGINT / SIGTERM: finish the commit in flight, delete the running nodes' temporary folders
/// and exit with 130; finished artifacts stay valid, the output lock goes with the process.
fn install_signal_handler() {
    let r = ctrlc::set_handler(|| {
        eprintln!("seachange: interrupted; stopping (finished stages are kept)");
        let n = seachange_pipeline::interrupt::abandon();
        eprintln!("seachange: stopped; removed {n} unfinished stage folder(s)");
        std::process::exit(130);
    });
    if let Err(e) = r {
        eprintln!("warning: cannot install the interrupt handler: {e}");
    }
}

/// `seachange init DIR`.
fn cmd_init(dir: &Path) -> anyhow::Result<ExitCode> {
    std::fs::create_dir_all(dir).with_context(|| format!("creating {}", dir.display()))?;
    let path = dir.join("seachange.toml");
    if path.exists() {
        eprintln!("error: {} exists; not overwriting it", path.display());
        return Ok(ExitCode::from(2));
    }
    let text = init::template(&registry::default_stages());
    seachange_core::atomic::write_atomic(&path, text.as_bytes())?;
    println!("wrote {}", path.display());
    Ok(ExitCode::SUCCESS)
}

/// `seachange simulate`.
fn cmd_simulate(scenario: &str, out: &Path, seed: u64) -> anyhow::Result<ExitCode> {
    let summaries = seachange_sim::simulate_cli(scenario, out, seed)?;
    for s in summaries {
        println!(
            "{:<12} epoch {:<6} {:>8} pings {:>10} soundings {:>8.0} s  → {}",
            s.session,
            s.epoch,
            s.pings,
            s.soundings,
            s.duration_s,
            out.join(&s.session).display()
        );
    }
    Ok(ExitCode::SUCCESS)
}

/// `seachange matchability`.
fn cmd_matchability(
    grid: &Path,
    out: &Path,
    residual_sigma_m: f64,
    window_m: f64,
    step_m: f64,
) -> anyhow::Result<ExitCode> {
    let params = seachange_matchability::MatchabilityParams {
        window_m,
        step_m,
        ..Default::default()
    };
    let q = seachange_matchability::cli::quick_look(grid, out, &params, residual_sigma_m)
        .with_context(|| format!("matchability of {}", grid.display()))?;
    let s = &q.summary;
    let mm = |v: Option<f64>| v.map_or("—".to_string(), |v| format!("{:.1} mm", 1e3 * v));
    println!(
        "{} windows scored of {}: {} unconstrained, {} constrained in one direction, {} ambiguous; weak 1-σ where both are constrained: median {}, p90 {}",
        s.scored,
        s.windows,
        s.unconstrained,
        s.one_direction,
        s.ambiguous,
        mm(s.median_sigma_weak_m),
        mm(s.p90_sigma_weak_m)
    );
    println!("wrote {}", q.path.display());
    Ok(ExitCode::SUCCESS)
}

/// `seachange graph solve`.
fn cmd_graph_solve(
    input: &Path,
    output: &Path,
    init: InitArg,
    solver: SolverArg,
) -> anyhow::Result<ExitCode> {
    let init = match init {
        InitArg::Odometry => seachange_graph::cli::Init::Odometry,
        InitArg::Chordal => seachange_graph::cli::Init::Chordal,
    };
    let method = match solver {
        SolverArg::Lm => seachange_graph::solve::Method::Lm,
        SolverArg::Gn => seachange_graph::solve::Method::Gn,
    };
    let report = seachange_graph::cli::solve_g2o_cli(input, output, init, method)?;
    print!("{report}");
    Ok(ExitCode::SUCCESS)
}

/// Log to stderr at the level of `-q` / `-v` (or `RUST_LOG`).
fn init_logging(quiet: bool, verbose: u8) {
    let level = if quiet {
        "error"
    } else {
        match verbose {
            0 => "warn",
            1 => "info",
            2 => "debug",
            _ => "trace",
        }
    };
    let _ = tracing_subscriber::fmt()
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_default_env()
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new(level)),
        )
        .with_writer(std::io::stderr)
        .try_init();
}

pub(crate) fn exit_for(e: &PipelineError) -> ExitCode {
    eprintln!("error: {e}");
    ExitCode::from(e.exit_code() as u8)
}

/// Run one command.
fn dispatch(command: Command, quiet: bool) -> anyhow::Result<ExitCode> {
    match command {
        Command::Run {
            config,
            jobs,
            force,
            dry_run,
        } => {
            let opts = RunOptions {
                jobs,
                force,
                dry_run,
                progress: progress_mode(quiet),
            };
            Ok(match cmd_run(&config, opts, quiet) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => exit_for(&e),
            })
        }
        Command::Status { config } => {
            let opts = RunOptions {
                dry_run: true,
                ..RunOptions::default()
            };
            Ok(match cmd_run(&config, opts, quiet) {
                Ok(()) => ExitCode::SUCCESS,
                Err(e) => exit_for(&e),
            })
        }
        Command::Validate { config } => Ok(match cmd_validate(&config) {
            Ok(true) => {
                println!("valid");
                ExitCode::SUCCESS
            }
            Ok(false) => ExitCode::from(1),
            Err(e) => exit_for(&e),
        }),
        Command::Init { dir } => cmd_init(&dir),
        Command::Verify { config } => Ok(match cmd_verify(&config) {
            Ok(true) => {
                println!("verified: every artifact and published file matches");
                ExitCode::SUCCESS
            }
            Ok(false) => ExitCode::from(1),
            Err(e) => exit_for(&e),
        }),
        Command::Clean { config } => Ok(match cmd_clean(&config) {
            Ok(n) => {
                println!(
                    "removed {n} unreferenced cache entr{}",
                    if n == 1 { "y" } else { "ies" }
                );
                ExitCode::SUCCESS
            }
            Err(e) => exit_for(&e),
        }),
        Command::Simulate {
            scenario,
            out,
            seed,
        } => cmd_simulate(&scenario, &out, seed),
        Command::Evaluate { config } => cmd_evaluate(&config),
        Command::Matchability {
            grid,
            out,
            residual_sigma_m,
            window_m,
            step_m,
        } => cmd_matchability(&grid, &out, residual_sigma_m, window_m, step_m),
        Command::Graph {
            command:
                GraphCommand::Solve {
                    input,
                    output,
                    init,
                    solver,
                },
        } => cmd_graph_solve(&input, &output, init, solver),
    }
}

fn main() -> ExitCode {
    let cli = Cli::parse();
    init_logging(cli.quiet, cli.verbose);
    install_signal_handler();
    let result = dispatch(cli.command, cli.quiet);
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(1)
        }
    }
}
