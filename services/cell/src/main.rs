//! `rfa`: run the virtual RFA cell. See `rfa --help` and the README.

use anyhow::{bail, Context};
use clap::{Parser, Subcommand};
use rfa_cell::start::{join_all, spawn_service};
use rfa_monitor::RerunMode;
use rfa_shared::bus::{Bus, BusConfig, Mode, ShutdownTrigger};
use rfa_shared::config::ConfigDir;
use rfa_shared::ids::{JobId, ServiceName};
use rfa_shared::keys;
use rfa_shared::msg::{GraspMode, RunRequest, RunSummary};
use std::path::PathBuf;
use std::process::ExitCode;
use std::time::Duration;

/// Standard output that a closed pipe (`rfa solve plate | head`) silences
/// instead of panicking: the command still finishes its work (its journal
/// and recording intact) and exits as it would have.
struct Stdout;

impl std::io::Write for Stdout {
    fn write(&mut self, buf: &[u8]) -> std::io::Result<usize> {
        match std::io::stdout().write(buf) {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(buf.len()),
            other => other,
        }
    }
    fn flush(&mut self) -> std::io::Result<()> {
        match std::io::stdout().flush() {
            Err(e) if e.kind() == std::io::ErrorKind::BrokenPipe => Ok(()),
            other => other,
        }
    }
}

// Every print of this file goes through `Stdout` (std's panic on a closed pipe).
macro_rules! println {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = writeln!(Stdout, $($t)*);
    }};
}
macro_rules! print {
    ($($t:tt)*) => {{
        use std::io::Write as _;
        let _ = write!(Stdout, $($t)*);
    }};
}

/// Default endpoint of `rfa up` / `rfa run`: outside clients join here.
const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

#[derive(Parser)]
#[command(name = "rfa", version, about = "The virtual robotic fixtureless assembly cell")]
struct Cli {
    #[command(subcommand)]
    command: Option<Command>,
    #[command(flatten)]
    run: RunArgs,
}

#[derive(clap::Args, Clone)]
struct CommonArgs {
    /// The cell-config directory.
    #[arg(long, default_value = "cell-config", global = true)]
    config: PathBuf,
    /// Rerun output: off | save FILE.rrd | spawn | connect [URL].
    #[arg(long, num_args = 1..=2, value_names = ["MODE", "ARG"], global = true)]
    rerun: Vec<String>,
}

#[derive(clap::Args, Clone)]
struct RunArgs {
    #[command(flatten)]
    common: CommonArgs,
    /// Endpoint this process listens on.
    #[arg(long)]
    listen: Option<String>,
    #[command(flatten)]
    job: JobArgs,
}

/// Which job to run and how to report it.
#[derive(clap::Args, Clone)]
struct JobArgs {
    /// Job id from cell-config/jobs/ (default: cell.default_job).
    #[arg(long)]
    job: Option<String>,
    /// Number of trials (default: the job file's `trials`).
    #[arg(long)]
    trials: Option<u64>,
    /// Seed of every random draw (default: the job file's `seed`).
    #[arg(long)]
    seed: Option<u64>,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    json: bool,
    /// Continue the job's results journal (after a kill) instead of starting anew.
    #[arg(long)]
    resume: bool,
    /// The results journal (default: cell.journal_dir/<job>.jsonl). `rfa
    /// run`: any path; `rfa job`: a file name in the sequencer's
    /// journal directory, on its host.
    #[arg(long)]
    journal: Option<PathBuf>,
    /// Run even when the chosen grasp is predicted not to locate the part
    /// within the job's tolerance (otherwise the job fails before its first
    /// trial, saying why and what would work).
    #[arg(long)]
    force: bool,
}

impl JobArgs {
    fn request(&self) -> anyhow::Result<RunRequest> {
        Ok(RunRequest {
            job: self.job.clone().map(JobId::new).transpose()?,
            trials: self.trials,
            seed: self.seed,
            resume: self.resume,
            journal: self.journal.clone(),
            force: self.force,
        })
    }
}

#[derive(Subcommand)]
enum PartsAction {
    /// Import a descriptor (.toml) or a DXF file; exit 0 with a summary, or 1 with the error.
    Check {
        file: PathBuf,
        /// Units of a DXF without $INSUNITS.
        #[arg(long, default_value = "mm")]
        units: String,
        #[arg(long)]
        json: bool,
    },
}

#[derive(Subcommand)]
enum Command {
    /// Run every service in one process, then the default job; print a summary.
    Run(RunArgs),
    /// Run every service in one process until Ctrl-C.
    Up {
        #[command(flatten)]
        common: CommonArgs,
        #[arg(long, default_value = DEFAULT_LISTEN)]
        listen: String,
    },
    /// Run one service as its own process.
    Serve {
        /// geometry | grasp-solver | cell-sim | sequencer | monitor
        service: String,
        #[command(flatten)]
        common: CommonArgs,
        #[arg(long)]
        connect: Vec<String>,
        #[arg(long)]
        listen: Vec<String>,
    },
    /// A results journal (out/journal/JOB.jsonl) turned into a Rerun
    /// recording after the fact: every trial's end state (final part pose,
    /// contacts, errors), the spreads and the assembly errors, as the live
    /// monitor draws them. Needs --rerun (save FILE.rrd, spawn, connect, serve).
    Replay {
        journal: PathBuf,
        #[command(flatten)]
        common: CommonArgs,
    },
    /// A Zenoh router for multi-process and multi-host setups.
    Router {
        #[arg(long, default_value = DEFAULT_LISTEN)]
        listen: Vec<String>,
    },
    /// The seed paper's experiment (Tables 1-4) in the simulator, offline:
    /// the cases of cell-config/campaign.toml, trials on every core.
    Campaign {
        #[command(flatten)]
        common: CommonArgs,
        /// Case numbers to run (repeatable); default: every case.
        #[arg(long = "case")]
        cases: Vec<u32>,
        /// Every case (the default; for symmetry with --case).
        #[arg(long, conflicts_with = "cases")]
        all: bool,
        /// Trials per case (default: campaign.toml's).
        #[arg(long)]
        trials: Option<u64>,
        #[arg(long)]
        seed: Option<u64>,
        /// Print one JSON object instead of the tables.
        #[arg(long)]
        json: bool,
        /// Write trials.csv and summary.json here.
        #[arg(long)]
        out: Option<PathBuf>,
        /// Override gripper.kinematics: independent | parallel-jaw.
        #[arg(long)]
        kinematics: Option<String>,
    },
    /// Solve grasps for a part, offline (no cell needed). The fingers'
    /// radius and grooves (angle, height) are cell.toml's gripper's.
    Solve {
        /// A part id of cell-config/parts/, a descriptor file, or a DXF, STL
        /// or OBJ file on its own (the descriptor's defaults, listed).
        part: String,
        #[command(flatten)]
        common: CommonArgs,
        /// inside-out | outside-in
        #[arg(long, default_value = "inside-out")]
        mode: String,
        /// exact (default: on the exact curves of finger centres) | brute (Algorithm 1 on samples)
        #[arg(long, default_value = "exact")]
        algorithm: String,
        #[arg(long, default_value_t = 1.0)]
        spacing: f64,
        /// Default: gripper.finger_radius_mm of cell.toml.
        #[arg(long)]
        finger_radius: Option<f64>,
        /// independent (default: Algorithm 1 has no gripper) | parallel-jaw
        #[arg(long, default_value = "independent")]
        gripper: String,
        #[arg(long, default_value_t = 3)]
        fingers: usize,
        /// maximal-lengths | perimeter
        #[arg(long, default_value = "maximal-lengths")]
        criterion: String,
        /// prediction (the default: most likely to locate first, as jobs
        /// order them) | score (perimeter, Algorithm 1's order)
        #[arg(long, default_value = "prediction")]
        order: String,
        /// The tolerance (mm) the diagnosis judges the best grasp against.
        #[arg(long, default_value_t = 0.1)]
        tolerance: f64,
        #[arg(long)]
        json: bool,
    },
    /// Check part descriptors or DXF files: import, validate, summarise.
    Parts {
        #[command(subcommand)]
        action: PartsAction,
    },
    /// The grasp prediction against the simulator (docs/prediction.md):
    /// every shipped job's parts and unseen cut-outs, several seeds.
    Calibrate {
        #[command(flatten)]
        common: CommonArgs,
        /// Trials per case and seed.
        #[arg(long, default_value_t = 50)]
        trials: u64,
        /// Seeds (repeatable).
        #[arg(long = "seed", default_values_t = [1u64, 2, 3])]
        seeds: Vec<u64>,
        /// Only the cases whose name contains this.
        #[arg(long)]
        only: Option<String>,
        #[arg(long)]
        json: bool,
    },
    /// Echo server for the bus benchmark (tests/benches/bus.rs).
    #[command(hide = true)]
    BenchEcho {
        /// Endpoint of the typed layer's session.
        #[arg(long)]
        listen: String,
        /// Endpoint of the bare zenoh session.
        #[arg(long)]
        listen_bare: String,
    },
    /// Ask a running cell's sequencer to run a job; print its summary.
    Job {
        #[command(flatten)]
        common: CommonArgs,
        #[arg(long, required = true)]
        connect: Vec<String>,
        #[command(flatten)]
        job: JobArgs,
    },
}

fn rerun_mode(args: &[String]) -> anyhow::Result<RerunMode> {
    match args {
        [] => Ok(RerunMode::Off),
        [m] => RerunMode::parse(m, None).map_err(anyhow::Error::msg),
        [m, a, ..] => RerunMode::parse(m, Some(a)).map_err(anyhow::Error::msg),
    }
}

fn load_config(path: &PathBuf) -> anyhow::Result<ConfigDir> {
    ConfigDir::load(path)
        .with_context(|| format!("loading the cell configuration from {} (set --config DIR)", path.display()))
}

fn main() -> ExitCode {
    tracing_subscriber::fmt()
        .with_writer(std::io::stderr)
        .with_env_filter(
            tracing_subscriber::EnvFilter::try_from_env("RFA_LOG")
                .unwrap_or_else(|_| tracing_subscriber::EnvFilter::new("info,zenoh=warn,zenoh_transport=warn")),
        )
        .init();
    let cli = Cli::parse();
    let runtime = tokio::runtime::Builder::new_multi_thread().enable_all().build().expect("tokio runtime");
    let result = runtime.block_on(async move {
        match cli.command {
            None => run(cli.run).await,
            Some(Command::Run(args)) => run(args).await,
            Some(Command::Up { common, listen }) => up(common, listen).await,
            Some(Command::Serve { service, common, connect, listen }) => serve(service, common, connect, listen).await,
            Some(Command::Router { listen }) => router(listen).await,
            Some(Command::Solve {
                part,
                common,
                mode,
                algorithm,
                spacing,
                finger_radius,
                gripper,
                fingers,
                criterion,
                order,
                tolerance,
                json,
            }) => solve_offline(
                part,
                common,
                mode,
                algorithm,
                spacing,
                finger_radius,
                gripper,
                fingers,
                criterion,
                order,
                tolerance,
                json,
            ),
            Some(Command::Parts { action: PartsAction::Check { file, units, json } }) => parts_check(file, units, json),
            Some(Command::Replay { journal, common }) => replay(journal, common),
            Some(Command::Campaign { common, cases, all: _, trials, seed, json, out, kinematics }) => {
                campaign(common, cases, trials, seed, json, out, kinematics)
            }
            Some(Command::Calibrate { common, trials, seeds, only, json }) => {
                calibrate(common, trials, seeds, only, json)
            }
            Some(Command::BenchEcho { listen, listen_bare }) => {
                rfa_cell::bench::echo_server(listen, listen_bare).await.map(|_| ExitCode::SUCCESS)
            }
            Some(Command::Job { common, connect, job }) => job_client(common, connect, job).await,
        }
    });
    match result {
        Ok(code) => code,
        Err(e) => {
            eprintln!("error: {e:#}");
            ExitCode::from(2)
        }
    }
}

fn ctrl_c(trigger: ShutdownTrigger) -> std::sync::Arc<ShutdownTrigger> {
    let trigger = std::sync::Arc::new(trigger);
    let t = trigger.clone();
    tokio::spawn(async move {
        if tokio::signal::ctrl_c().await.is_ok() {
            tracing::info!("Ctrl-C: shutting down");
            t.trigger();
        }
    });
    trigger
}

async fn up(common: CommonArgs, listen: String) -> anyhow::Result<ExitCode> {
    let config = load_config(&common.config)?;
    let rerun = rerun_mode(&common.rerun)?;
    let bus = open_listening(&config, listen.clone()).await?;
    let (seq_trigger, seq_shutdown) = ShutdownTrigger::new();
    let seq_trigger = ctrl_c(seq_trigger);
    let cell = CellServices::start(&bus, &config, &rerun, seq_shutdown);
    eprintln!("cell {} up on {listen}; Ctrl-C to stop", config.cell.cell.id);
    let mut wait = cell.sequencer_stopping.clone();
    wait.wait().await;
    let r = cell.stop(&seq_trigger).await;
    bus.close().await;
    r.map_err(anyhow::Error::msg)?;
    Ok(ExitCode::SUCCESS)
}

/// Every service of the cell in this process. The sequencer stops first
/// (it finishes its step and releases its parts, which needs the other
/// services), then the rest.
struct CellServices {
    sequencer: Vec<(ServiceName, tokio::task::JoinHandle<Result<(), rfa_shared::bus::BusError>>)>,
    others: Vec<(ServiceName, tokio::task::JoinHandle<Result<(), rfa_shared::bus::BusError>>)>,
    others_trigger: ShutdownTrigger,
    sequencer_stopping: rfa_shared::bus::Shutdown,
}

impl CellServices {
    fn start(
        bus: &Bus,
        config: &ConfigDir,
        rerun: &RerunMode,
        sequencer_shutdown: rfa_shared::bus::Shutdown,
    ) -> CellServices {
        let (others_trigger, others_shutdown) = ShutdownTrigger::new();
        let mut sequencer = Vec::new();
        let mut others = Vec::new();
        for s in ServiceName::ALL {
            if s == ServiceName::Sequencer {
                sequencer.push((s, spawn_service(s, bus.clone(), config, rerun, sequencer_shutdown.clone())));
            } else {
                others.push((s, spawn_service(s, bus.clone(), config, rerun, others_shutdown.clone())));
            }
        }
        CellServices { sequencer, others, others_trigger, sequencer_stopping: sequencer_shutdown }
    }

    async fn stop(self, sequencer_trigger: &ShutdownTrigger) -> Result<(), String> {
        sequencer_trigger.trigger();
        let a = join_all(self.sequencer).await;
        self.others_trigger.trigger();
        let b = join_all(self.others).await;
        a.and(b)
    }
}

async fn run(args: RunArgs) -> anyhow::Result<ExitCode> {
    let mut config = load_config(&args.common.config)?;
    let rerun = rerun_mode(&args.common.rerun)?;
    let mut request = args.job.request()?;
    // This process runs the sequencer itself, so the operator's --journal
    // PATH is where the journal goes: its directory becomes the journal
    // directory (a request over the network may only name a file in it).
    if let Some(path) = request.journal.take() {
        if let Some(dir) = path.parent().filter(|d| !d.as_os_str().is_empty()) {
            config.cell.cell.journal_dir =
                std::path::absolute(dir).with_context(|| format!("--journal {}", path.display()))?;
        }
        request.journal = path.file_name().map(PathBuf::from);
    }
    let job = request.job.clone().unwrap_or_else(|| config.cell.cell.default_job.clone());
    // Refuse a bad job file before anything starts.
    config.job(&job)?;
    request.job = Some(job);
    let listen = args.listen.clone().unwrap_or_else(|| DEFAULT_LISTEN.to_string());
    let bus = open_listening(&config, listen).await?;
    let (seq_trigger, seq_shutdown) = ShutdownTrigger::new();
    // Ctrl-C asks the sequencer to finish its step and release the parts;
    // its reply then ends the run.
    let seq_trigger = ctrl_c(seq_trigger);
    let interrupted = seq_shutdown.clone();
    let cell = CellServices::start(&bus, &config, &rerun, seq_shutdown);
    let timeout = Duration::from_secs(24 * 3600);
    bus.wait_for(&[ServiceName::Sequencer], Duration::from_secs_f64(config.cell.cell.service_timeout_s)).await?;
    let outcome = bus.request::<_, RunSummary>(&keys::sequencer_run(bus.cell()), &request, timeout).await;
    let was_interrupted = interrupted.is_triggered();
    let joined = cell.stop(&seq_trigger).await;
    bus.close().await;
    if was_interrupted {
        eprintln!("interrupted: {}", outcome.err().map(|e| e.to_string()).unwrap_or_default());
        return Ok(ExitCode::from(130));
    }
    joined.map_err(anyhow::Error::msg)?;
    finish_job(outcome, request.job.as_ref(), args.job.json)
}

/// The job's summary, or its failure: with `--json` as one JSON object
/// `{"job", "status": "failed", "error"}` on stdout (exit 1), else as an
/// error (exit 2).
fn finish_job(
    outcome: Result<RunSummary, rfa_shared::bus::BusError>,
    job: Option<&JobId>,
    json: bool,
) -> anyhow::Result<ExitCode> {
    match outcome {
        Ok(summary) => Ok(report(&summary, json)),
        Err(e) if json => {
            println!("{}", serde_json::json!({ "job": job, "status": "failed", "error": e.to_string() }));
            Ok(ExitCode::FAILURE)
        }
        Err(e) => Err(e.into()),
    }
}

/// Opens the one-process cell's session, explaining a busy port.
async fn open_listening(config: &ConfigDir, listen: String) -> anyhow::Result<Bus> {
    Bus::open(config.cell.cell.id.clone(), &BusConfig { mode: Mode::Peer, listen: vec![listen.clone()], connect: vec![] })
        .await
        .with_context(|| format!("cannot listen on {listen} (is another cell running there? choose another with --listen tcp/127.0.0.1:PORT)"))
}

fn report(summary: &RunSummary, json: bool) -> ExitCode {
    if json {
        println!("{}", serde_json::to_string(summary).expect("summary serializes"));
    } else {
        print_human(summary);
    }
    let all_good = summary.successes == summary.trials;
    if summary.mode == GraspMode::InsideOut && !all_good {
        ExitCode::FAILURE
    } else {
        ExitCode::SUCCESS
    }
}

fn print_human(s: &RunSummary) {
    println!(
        "job {} — part {} — {:?} grasp, perimeter {:.1} mm ({} mechanics)",
        s.job, s.part, s.mode, s.grasp_perimeter_mm, s.mechanics
    );
    if s.assembly.is_some() {
        println!("{} of {} assemblies within {} mm", s.successes, s.trials, s.tolerance_mm);
    } else {
        println!("{} of {} trials held within {} mm", s.successes, s.trials, s.tolerance_mm);
    }
    println!();
    println!("std dev      X (mm)   Y (mm)  Rot Z (mrad)   Z (mm)  Rot X (mrad)  Rot Y (mrad)");
    for (name, m, r) in [("before", s.before_std_mm, s.before_std_mrad), ("after", s.after_std_mm, s.after_std_mrad)] {
        println!("{name:<9} {:>8.4} {:>8.4} {:>13.4} {:>8.4} {:>13.4} {:>13.4}", m.x, m.y, r.rz, m.z, r.rx, r.ry);
    }
    println!();
    println!(
        "final error: max {:.4} mm, mean {:.4} mm (largest outline-vertex displacement)",
        s.max_final_error_mm, s.mean_final_error_mm
    );
    println!("time: {:.2} s compute, {:.2} s simulated motion", s.compute_time_s, s.simulated_motion_s);
    for p in &s.predicted {
        println!();
        println!(
            "{} by {}: predicted {:.1} of {} grasps within tolerance, simulated {}; 99 % error predicted {:.4} mm, largest simulated {:.4} mm",
            p.part,
            p.robot,
            p.expected_successes,
            p.simulated_trials,
            p.simulated_successes,
            p.predicted_error_p99_mm,
            p.simulated_max_error_mm
        );
        let (pm, pr, sm, sr) = (
            p.predicted_after_std_mm,
            p.predicted_after_std_mrad,
            p.simulated_after_std_mm,
            p.simulated_after_std_mrad,
        );
        println!(
            "  after, predicted {:>8.4} {:>8.4} {:>13.4} {:>8.4} {:>13.4} {:>13.4}",
            pm.x, pm.y, pr.rz, pm.z, pr.rx, pr.ry
        );
        println!(
            "  after, simulated {:>8.4} {:>8.4} {:>13.4} {:>8.4} {:>13.4} {:>13.4}",
            sm.x, sm.y, sr.rz, sm.z, sr.rx, sr.ry
        );
    }
    if let Some(a) = &s.assembly {
        println!();
        println!(
            "assembly error: mean {:.4} mm, max {:.4} mm ({}); without compensation: mean {:.4} mm, max {:.4} mm",
            a.assembly_error_mm.mean,
            a.assembly_error_mm.max,
            if a.compensate { "compensated with the grasp estimates" } else { "compensation off" },
            a.uncompensated_error_mm.mean,
            a.uncompensated_error_mm.max
        );
        println!(
            "{} re-grasps, {} trials rejected, {} joins per assembly",
            a.retries, a.rejected, a.joins_per_assembly
        );
    }
}

async fn serve(
    service: String,
    common: CommonArgs,
    connect: Vec<String>,
    listen: Vec<String>,
) -> anyhow::Result<ExitCode> {
    let Some(name) = ServiceName::parse(&service) else {
        bail!("unknown service {service:?}: use one of geometry, grasp-solver, cell-sim, sequencer, monitor");
    };
    let config = load_config(&common.config)?;
    let rerun = rerun_mode(&common.rerun)?;
    let bus = Bus::open(config.cell.cell.id.clone(), &BusConfig { mode: Mode::Peer, listen, connect }).await?;
    let (trigger, shutdown) = ShutdownTrigger::new();
    let _trigger = ctrl_c(trigger);
    let handle = spawn_service(name, bus.clone(), &config, &rerun, shutdown);
    let r = join_all(vec![(name, handle)]).await;
    bus.close().await;
    r.map_err(anyhow::Error::msg)?;
    Ok(ExitCode::SUCCESS)
}

async fn router(listen: Vec<String>) -> anyhow::Result<ExitCode> {
    // The router is cell-agnostic; the cell id only scopes our key helpers.
    let bus = Bus::open(
        rfa_shared::CellId::new("router")?,
        &BusConfig { mode: Mode::Router, listen: listen.clone(), connect: vec![] },
    )
    .await?;
    eprintln!("zenoh router listening on {}", listen.join(", "));
    tokio::signal::ctrl_c().await.ok();
    bus.close().await;
    Ok(ExitCode::SUCCESS)
}

async fn job_client(common: CommonArgs, connect: Vec<String>, job: JobArgs) -> anyhow::Result<ExitCode> {
    let config = load_config(&common.config)?;
    let bus =
        Bus::open(config.cell.cell.id.clone(), &BusConfig { mode: Mode::Client, listen: vec![], connect }).await?;
    let timeout = Duration::from_secs_f64(config.cell.cell.service_timeout_s);
    bus.wait_for(&[ServiceName::Sequencer], timeout).await?;
    let mut request = job.request()?;
    // The sequencer journals every trial before it publishes it: when it
    // goes away mid-job (killed, restarted, its host rebooted), wait for it
    // to come back and ask it to resume that journal, so no trial is lost or
    // repeated; say how to do it by hand when it does not return in time.
    let back_within = Duration::from_secs_f64(config.cell.cell.pause_timeout_s);
    const MAX_RESUMES: u32 = 5;
    let mut resumes = 0;
    let outcome: Result<RunSummary, _> = loop {
        match bus.request(&keys::sequencer_run(bus.cell()), &request, Duration::from_secs(24 * 3600)).await {
            Err(rfa_shared::bus::BusError::Gone { after_s, .. }) => {
                eprintln!(
                    "the sequencer went away {after_s:.1} s into the job (it stopped, or the network to it did); waiting up to {:.0} s (cell.pause_timeout_s) for it to answer again, then resuming its journal",
                    back_within.as_secs_f64()
                );
                // Its old liveliness token may linger a moment: wait until it
                // is gone, then for a new one.
                let deadline = std::time::Instant::now() + back_within;
                tokio::time::sleep(Duration::from_millis(500)).await;
                let left = deadline.saturating_duration_since(std::time::Instant::now());
                if let Err(e) = bus.wait_for(&[ServiceName::Sequencer], left).await {
                    let job_arg = request.job.as_ref().map(|j| format!(" --job {j}")).unwrap_or_default();
                    let journal_arg =
                        request.journal.as_ref().map(|j| format!(" --journal {}", j.display())).unwrap_or_default();
                    bus.close().await;
                    bail!(
                        "{e}; the sequencer did not return: start it again (rfa serve sequencer ...) and run `rfa job --resume{job_arg}{journal_arg}` to finish the job; every trial it finished is in its journal"
                    );
                }
                resumes += 1;
                if resumes > MAX_RESUMES {
                    bus.close().await;
                    bail!("the sequencer went away {resumes} times; run `rfa job --resume` once it runs steadily");
                }
                eprintln!(
                    "the sequencer is back: resuming the job from its journal (a job it still runs finishes first)"
                );
                request.resume = true;
            }
            other => break other,
        }
    };
    bus.close().await;
    finish_job(outcome, request.job.as_ref(), job.json)
}

#[allow(clippy::too_many_arguments)]
fn solve_offline(
    part: String,
    common: CommonArgs,
    mode: String,
    algorithm: String,
    spacing: f64,
    finger_radius: Option<f64>,
    gripper: String,
    fingers: usize,
    criterion: String,
    order: String,
    tolerance: f64,
    json: bool,
) -> anyhow::Result<ExitCode> {
    use rfa_shared::msg::{GraspMode, SolutionCriterion, SolveRequest};
    let algorithm_kind = match algorithm.as_str() {
        "brute" => rfa_shared::msg::Algorithm::Brute,
        "exact" => rfa_shared::msg::Algorithm::Exact,
        other => bail!("--algorithm {other:?}: use brute (Algorithm 1) or exact"),
    };
    let file = PathBuf::from(&part);
    let ext = file.extension().and_then(|e| e.to_str()).unwrap_or_default().to_ascii_lowercase();
    let model = if matches!(ext.as_str(), "dxf" | "stl" | "obj") {
        // A bare CAD file: the descriptor's defaults, said out loud.
        let (model, warnings) = rfa_geometry::inspect::load_any(&file, "mm")
            .map_err(|e| anyhow::anyhow!("loading {}: {e}", file.display()))?;
        for w in warnings {
            eprintln!("warning: {w}");
        }
        let assumed = if ext == "dxf" {
            format!("thickness_mm = {} and units = \"mm\" where the DXF has no $INSUNITS", model.thickness_mm)
        } else {
            format!("thickness_mm = {:.3} as measured, the projection chosen automatically", model.thickness_mm)
        };
        eprintln!(
            "{}: no descriptor, so part {:?} assumes {assumed}, and the graspable loops of the descriptor defaults; write cell-config/parts/{}.toml (docs/parts.md) to change them",
            file.display(),
            model.id.as_str(),
            model.id.as_str()
        );
        model
    } else {
        let path = if part.ends_with(".toml") {
            file.clone()
        } else {
            common.config.join("parts").join(format!("{part}.toml"))
        };
        rfa_geometry::load_descriptor(&path).with_context(|| format!("loading part {part:?} ({})", path.display()))?
    };
    // The cell's fingers (radius, groove angle and height) as jobs use them,
    // when its configuration loads; the kinematics come from --gripper alone.
    let mut req = match load_config(&common.config) {
        Ok(c) => {
            let mut req = c.cell.gripper.solve_request(model.id.clone());
            // The first robot's positioning error, no station error.
            if let Some(robot) = c.cell.robots.first() {
                req.errors = c.cell.error_sources(&robot.id, None);
            }
            req
        }
        Err(_) => SolveRequest { finger_radius_mm: 3.0, ..SolveRequest::new(model.id.clone()) },
    };
    if let Some(r) = finger_radius {
        req.finger_radius_mm = r;
    }
    let radius = req.finger_radius_mm;
    req.mode = match mode.as_str() {
        "inside-out" => GraspMode::InsideOut,
        "outside-in" => GraspMode::OutsideIn,
        other => bail!("--mode {other:?}: use inside-out or outside-in"),
    };
    req.criterion = match criterion.as_str() {
        "maximal-lengths" => SolutionCriterion::MaximalLengths,
        "perimeter" => SolutionCriterion::Perimeter,
        other => bail!("--criterion {other:?}: use maximal-lengths or perimeter"),
    };
    req.order = match order.as_str() {
        "prediction" => rfa_shared::msg::GraspOrder::Prediction,
        "score" => rfa_shared::msg::GraspOrder::Score,
        other => bail!("--order {other:?}: use prediction or score"),
    };
    req.spacing_mm = spacing;
    req.fingers = fingers;
    req.algorithm = algorithm_kind;
    req.gripper = parse_kinematics("--gripper", &gripper)?;
    // Opened first, so a bad --rerun fails before the solve.
    let mut recorder =
        rfa_monitor::Recorder::for_solve(&rerun_mode(&common.rerun)?, model.id.as_str()).map_err(anyhow::Error::msg)?;
    let started = std::time::Instant::now();
    let (grasps, stats) = rfa_grasp_solver::solve_with(&model, &req)?;
    let solve_ms = started.elapsed().as_secs_f64() * 1e3;
    if recorder.is_on() {
        let curves: Vec<Vec<nalgebra::Point2<f64>>> = rfa_grasp_solver::pipeline::grasped_curves(&model, &req)?
            .iter()
            .map(|c| rfa_grasp_solver::curve::sample(c, 0.25))
            .collect();
        let reply = stats.clone().into_reply(&model, grasps.clone());
        recorder.log_solve(&model, &reply, &curves);
        recorder.close();
    }
    let diagnosis = solve_diagnosis(&model, &req, grasps.first(), tolerance);
    if json {
        let out = serde_json::json!({
            "algorithm": algorithm,
            "part": model.id,
            "spacing_mm": spacing,
            "finger_radius_mm": radius,
            "samples": stats.samples,
            "solutions_found": stats.solutions_found,
            "max_perimeter_mm": grasps.iter().map(|g| g.perimeter_mm).reduce(f64::max),
            "solve_ms": solve_ms,
            "grasps": grasps.iter().map(|g| serde_json::json!({
                "rank": g.rank,
                "perimeter_mm": g.perimeter_mm,
                "centres_mm": g.fingers.iter().map(|f| [f.centre_mm.x, f.centre_mm.y]).collect::<Vec<_>>(),
                "contacts_mm": g.fingers.iter().flat_map(|f| f.contacts_mm.iter().map(|c| [c.x, c.y])).collect::<Vec<_>>(),
                "closure": g.closure,
                "quality": g.quality,
                "prediction": g.prediction,
            })).collect::<Vec<_>>(),
            "rejected": stats.rejected,
            "diagnosis": diagnosis,
        });
        println!("{out}");
    } else {
        match req.algorithm {
            rfa_shared::msg::Algorithm::Brute => println!(
                "part {} — Algorithm 1: {} samples at {spacing} mm, {} solutions, {:.1} ms",
                model.id, stats.samples, stats.solutions_found, solve_ms
            ),
            rfa_shared::msg::Algorithm::Exact => println!(
                "part {} — exact: {} corners and curve elements, {} solutions, {:.1} ms",
                model.id, stats.samples, stats.solutions_found, solve_ms
            ),
        }
        println!(
            "rank  perimeter (mm)  held by  wedged  P(planned)  99 % error (mm)  convergent (mm)  finger centres (mm)"
        );
        for g in &grasps {
            let c: Vec<String> =
                g.fingers.iter().map(|f| format!("({:.2}, {:.2})", f.centre_mm.x, f.centre_mm.y)).collect();
            let (wedged, p, e99) = match &g.prediction {
                Some(p) => (
                    p.wedged_fingers.to_string(),
                    format!("{:.2}", p.planned_probability),
                    if p.is_unbalanced() { "no balance".into() } else { format!("{:.4}", p.error_p99_mm) },
                ),
                None => ("-".into(), "-".into(), "-".into()),
            };
            println!(
                "{:>4}  {:>14.3}  {:>7}  {:>6}  {:>10}  {:>15}  {:>15.2}  {}",
                g.rank,
                g.perimeter_mm,
                if g.closure.first_order { "1st" } else { "2nd" },
                wedged,
                p,
                e99,
                g.quality.convergent_region_mm,
                c.join(" ")
            );
        }
        match &diagnosis {
            Some(d) => println!("\n{d}"),
            None => println!("\nthe best grasp locates the part within {tolerance} mm (predicted 99 % error)"),
        }
        for r in &stats.rejected {
            println!("rejected {:.3} mm: {}", r.perimeter_mm, r.reason);
        }
    }
    Ok(ExitCode::SUCCESS)
}

/// `rfa solve`'s diagnosis: `None` when the best grasp locates within
/// `tolerance_mm`, else why not and which changes would (each solved).
fn solve_diagnosis(
    model: &rfa_shared::part::PartModel,
    req: &rfa_shared::msg::SolveRequest,
    best: Option<&rfa_shared::msg::Grasp>,
    tolerance_mm: f64,
) -> Option<String> {
    use rfa_shared::diagnosis::{alternatives, explain, summarize_checks, verdict, Verdict};
    let best = best?;
    if !matches!(verdict(best, tolerance_mm), Verdict::DoesNotLocate { .. }) {
        return None;
    }
    let checked: Vec<_> = alternatives(model, req, Some(best))
        .into_iter()
        .map(|alt| {
            let r = rfa_grasp_solver::solve_with(model, &alt.request).map_err(|e| e.to_string()).and_then(|(g, _)| {
                g.first().and_then(|g| g.prediction.as_ref()).map(|p| p.error_p99_mm).ok_or_else(|| "no grasp".into())
            });
            (alt, r)
        })
        .collect();
    Some(format!(
        "does not locate within {tolerance_mm} mm: {}. {}",
        explain(model, best, req, tolerance_mm),
        summarize_checks(&checked, tolerance_mm)
    ))
}

fn calibrate(
    common: CommonArgs,
    trials: u64,
    seeds: Vec<u64>,
    only: Option<String>,
    json: bool,
) -> anyhow::Result<ExitCode> {
    use rfa_cell::calibrate::{run_case, study_cases};
    let config = load_config(&common.config)?;
    let threads = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let mut results = Vec::new();
    let mut failures = Vec::new();
    for case in study_cases(&config)? {
        if only.as_ref().is_some_and(|o| !case.name.contains(o.as_str())) {
            continue;
        }
        for &seed in &seeds {
            let r = run_case(&config, &case, trials, seed, threads)?;
            if !json {
                println!(
                    "{:<34} seed {seed}: planned {:>3}/{} (predicted {:>5.1}), within 0.1 mm {:>3} (predicted {:>5.1}), held {:>3}; after x/y/rz predicted {:.4} {:.4} {:.3}, simulated {:.4} {:.4} {:.3}; p99 predicted {:.3}, simulated {:.3}",
                    r.name,
                    r.simulated_planned,
                    r.trials,
                    r.predicted_planned_probability * r.trials as f64,
                    r.simulated_within_0_1,
                    r.predicted_within_0_1 * r.trials as f64,
                    r.simulated_held,
                    r.predicted_after_std_mm.x,
                    r.predicted_after_std_mm.y,
                    r.predicted_after_std_mrad.rz,
                    r.simulated_after_std_mm.x,
                    r.simulated_after_std_mm.y,
                    r.simulated_after_std_mrad.rz,
                    r.predicted_error_p99_mm,
                    r.simulated_error_p99_mm.min(999.0)
                );
            }
            failures.extend(r.check());
            results.push(r);
        }
    }
    if json {
        println!("{}", serde_json::json!({ "cases": results, "failures": failures }));
    } else {
        for f in &failures {
            println!("outside the criteria: {f}");
        }
    }
    Ok(if failures.is_empty() { ExitCode::SUCCESS } else { ExitCode::FAILURE })
}

fn parse_kinematics(flag: &str, value: &str) -> anyhow::Result<rfa_shared::config::GripperKinematics> {
    match value {
        "independent" => Ok(rfa_shared::config::GripperKinematics::Independent),
        "parallel-jaw" => Ok(rfa_shared::config::GripperKinematics::ParallelJaw),
        other => bail!("{flag} {other:?}: use independent or parallel-jaw"),
    }
}

fn campaign(
    common: CommonArgs,
    cases: Vec<u32>,
    trials: Option<u64>,
    seed: Option<u64>,
    json: bool,
    out: Option<PathBuf>,
    kinematics: Option<String>,
) -> anyhow::Result<ExitCode> {
    use rfa_cell::campaign::{print_table, run_case, write_outputs, CampaignFile};
    use std::io::Write;
    let mut config = load_config(&common.config)?;
    if let Some(k) = kinematics {
        config.cell.gripper.kinematics = parse_kinematics("--kinematics", &k)?;
    }
    let file = CampaignFile::load(&common.config)?;
    // Opened before the first case, so a bad --rerun fails before any work.
    let recording =
        rfa_monitor::campaign::CampaignRecording::new(&rerun_mode(&common.rerun)?).map_err(anyhow::Error::msg)?;
    let mut table = Vec::new();
    for c in &cases {
        if !file.cases.iter().any(|k| k.case == *c) {
            let known: Vec<u32> = file.cases.iter().map(|k| k.case).collect();
            bail!("--case {c}: campaign.toml has cases {known:?}");
        }
    }
    let trials = trials.unwrap_or(file.trials);
    let seed = seed.unwrap_or(file.seed);
    let threads = std::thread::available_parallelism().map(|n| n.get()).unwrap_or(1);
    let (mut results, mut rows) = (Vec::new(), Vec::new());
    for case in file.cases.iter().filter(|k| cases.is_empty() || cases.contains(&k.case)) {
        let bar = |done: u64| {
            let width = 30;
            let filled = (done * width / trials.max(1)) as usize;
            eprint!(
                "\rcase {} [{}{}] {done}/{trials}",
                case.case,
                "=".repeat(filled),
                " ".repeat(width as usize - filled)
            );
            let _ = std::io::stderr().flush();
        };
        let (r, mut t) = run_case(&config, &file, case, trials, seed, threads, &bar)?;
        eprintln!();
        if !json {
            print_table(&r, &mut Stdout)?;
        }
        if recording.is_on() {
            print_table(&r, &mut table)?;
            let trials: Vec<rfa_monitor::campaign::CampaignTrial> = t
                .iter()
                .map(|row| rfa_monitor::campaign::CampaignTrial {
                    trial: row.trial,
                    located: row.located,
                    reason: row.reason.clone(),
                    after: row.after,
                    final_error_mm: row.final_error_mm,
                })
                .collect();
            // A prediction that found no balance has no error to draw.
            let predicted =
                Some(r.predicted_error_p99_mm).filter(|e| *e < rfa_shared::msg::GraspPrediction::UNKNOWN_ERROR_MM);
            recording.log_case(r.case, &trials, predicted, file.located_within_mm, &String::from_utf8_lossy(&table));
        }
        results.push(r);
        rows.append(&mut t);
    }
    if let Some(dir) = &out {
        write_outputs(dir, &results, &rows)?;
        eprintln!("wrote {} and {}", dir.join("trials.csv").display(), dir.join("summary.json").display());
    }
    if json {
        println!("{}", serde_json::json!({ "seed": seed, "cases": results }));
    }
    Ok(ExitCode::SUCCESS)
}

/// `rfa replay`: see [`Command::Replay`].
fn replay(journal: PathBuf, common: CommonArgs) -> anyhow::Result<ExitCode> {
    use rfa_sequencer::journal::Line;
    let mode = rerun_mode(&common.rerun)?;
    if mode == RerunMode::Off {
        bail!("rfa replay draws a journal in Rerun: give --rerun save FILE.rrd, spawn, connect [URL] or serve [PORT]");
    }
    // Read as a resumed run would read it (rfa_sequencer::journal::read).
    let contents = rfa_sequencer::journal::read(&journal).map_err(anyhow::Error::msg)?;
    match &contents.stopped {
        // A run killed mid-write leaves a torn last line: the rest stands.
        Some(s) if s.lines_after == 0 => eprintln!("{}:{}: torn last line skipped", journal.display(), s.line),
        Some(s) => bail!("{}:{}: not a journal line: {}", journal.display(), s.line, s.error),
        None => {}
    }
    let Some(header) = &contents.header else {
        bail!("{}: no header line first; not a results journal (out/journal/JOB.jsonl)", journal.display());
    };
    let job = header.job.clone();
    let config = load_config(&common.config)?;
    let cell = config.cell.cell.id.clone();
    let mut recorder = rfa_monitor::Recorder::new(&mode, cell.as_str()).map_err(anyhow::Error::msg)?;
    let (mut trials, mut drawn) = (0u64, std::collections::HashSet::new());
    for line in &contents.records {
        let (grasps, payload) = match line {
            Line::Header(_) => bail!("{}: a second header line; not one run's journal", journal.display()),
            Line::Grasp(r) => (vec![r.clone()], serde_json::to_vec(r)?),
            Line::Assembly(a) => (a.grasps.clone(), serde_json::to_vec(a)?),
        };
        // Each part's outline once per robot, from this configuration's parts.
        for g in &grasps {
            if drawn.insert((g.robot.clone(), g.part.clone())) {
                let path = config.parts_dir().join(format!("{}.toml", g.part));
                match rfa_geometry::load_descriptor(&path) {
                    Ok(part) => recorder.log_part(g.robot.as_str(), &part),
                    Err(e) => eprintln!("part {} not drawn: {e}", g.part),
                }
            }
        }
        recorder.handle(&keys::result(&cell, &job, line.trial().unwrap_or(0)), &payload);
        trials += 1;
    }
    recorder.close();
    eprintln!("replayed {trials} trials of job {job} from {}", journal.display());
    Ok(ExitCode::SUCCESS)
}

fn parts_check(file: PathBuf, units: String, json: bool) -> anyhow::Result<ExitCode> {
    let (part, warnings) = match rfa_geometry::inspect::load_any(&file, &units) {
        Ok(p) => p,
        Err(e) => {
            eprintln!("error: {e}");
            return Ok(ExitCode::FAILURE);
        }
    };
    let s = rfa_geometry::inspect::summarize(&part, warnings);
    if json {
        println!("{}", serde_json::to_string(&s)?);
        return Ok(ExitCode::SUCCESS);
    }
    for w in &s.warnings {
        eprintln!("warning: {w}");
    }
    let b = s.outer.bbox;
    println!(
        "part {}: {:.3} x {:.3} mm, {} mm thick; outline [{:.3}, {:.3}]-[{:.3}, {:.3}] mm, area {:.3} mm2{}",
        s.part,
        s.size_mm[0],
        s.size_mm[1],
        s.thickness_mm,
        b[0],
        b[1],
        b[2],
        b[3],
        s.outer.area,
        if s.outer.graspable { ", graspable" } else { "" }
    );
    if let Some(p) = &s.projection {
        println!(
            "  projected from 3-D along ({:.4}, {:.4}, {:.4}) ({})",
            p.direction[0],
            p.direction[1],
            p.direction[2],
            if p.automatic { "chosen automatically" } else { "projection_direction" }
        );
    }
    for (i, h) in s.holes.iter().enumerate() {
        print!(
            "  hole {i}: {} {}, centre ({:.3}, {:.3}) mm, size {:.3} x {:.3} mm, area {:.3} mm2, inscribed circle {:.3} mm",
            h.kind,
            if h.graspable { "graspable" } else { "kept free" },
            h.centroid[0],
            h.centroid[1],
            h.size_mm[0],
            h.size_mm[1],
            h.area,
            h.inscribed_diameter
        );
        if let (Some([lo, hi]), Some(a)) = (h.sheet_height_mm, h.sheet_angle_rad) {
            print!(", sheet height {lo:.3}-{hi:.3} mm, sheet angle up to {a:.4} rad");
        }
        println!();
    }
    println!("  net area {:.3} mm2", s.net_area);
    Ok(ExitCode::SUCCESS)
}
