//! The `rfa` command line: its arguments, parsed by clap. The commands
//! themselves are in [`crate::commands`].

use clap::{Parser, Subcommand};
use rfa_shared::grasp_settings::{Algorithm, GraspMode, GraspOrder, GripperKinematics, SolutionCriterion};
use rfa_shared::ids::{JobId, ServiceName};
use rfa_shared::msg::RunRequest;
use std::path::PathBuf;

/// Default endpoint of `rfa up` / `rfa run`: outside clients join here.
pub const DEFAULT_LISTEN: &str = "tcp/127.0.0.1:7447";

#[derive(Parser)]
#[command(name = "rfa", version, about = "The virtual robotic fixtureless assembly cell")]
pub struct Cli {
    #[command(subcommand)]
    pub command: Option<Command>,
    #[command(flatten)]
    pub run: RunArgs,
}

#[derive(clap::Args, Clone)]
pub struct CommonArgs {
    /// The cell-config directory.
    #[arg(long, default_value = "cell-config", global = true)]
    pub config: PathBuf,
    /// Rerun output: off | save FILE.rrd | spawn | connect [URL].
    #[arg(long, num_args = 1..=2, value_names = ["MODE", "ARG"], global = true)]
    pub rerun: Vec<String>,
}

#[derive(clap::Args, Clone)]
pub struct RunArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Endpoint this process listens on.
    #[arg(long)]
    pub listen: Option<String>,
    #[command(flatten)]
    pub zenoh: ZenohArgs,
    #[command(flatten)]
    pub job: JobArgs,
}

/// The zenoh configuration files of a command that opens a session.
#[derive(clap::Args, Clone)]
pub struct ZenohArgs {
    /// A zenoh configuration file (cell-config/zenoh/: credentials, access
    /// control, client of a router); repeated, each further file overlays
    /// the settings it names (cell-config/zenoh/tls/). --listen/--connect
    /// replace their endpoints. See docs/deployment.md.
    #[arg(long, value_name = "FILE")]
    pub zenoh_config: Vec<PathBuf>,
}

/// Which job to run and how to report it.
#[derive(clap::Args, Clone)]
pub struct JobArgs {
    /// Job id from cell-config/jobs/ (default: cell.default_job).
    #[arg(long)]
    pub job: Option<String>,
    /// Number of trials (default: the job file's `trials`).
    #[arg(long)]
    pub trials: Option<u64>,
    /// Seed of every random draw (default: the job file's `seed`).
    #[arg(long)]
    pub seed: Option<u64>,
    /// Print exactly one JSON object on stdout.
    #[arg(long)]
    pub json: bool,
    /// Continue the job's results journal (after a kill) instead of starting anew.
    #[arg(long)]
    pub resume: bool,
    /// The results journal (default: cell.journal_dir/<job>.jsonl). `rfa
    /// run`: any path; `rfa job`: a file name in the sequencer's
    /// journal directory, on its host.
    #[arg(long)]
    pub journal: Option<PathBuf>,
    /// Run even when the chosen grasp is predicted not to locate the part
    /// within the job's tolerance (otherwise the job fails before its first
    /// trial, saying why and what would work).
    #[arg(long)]
    pub force: bool,
}

impl JobArgs {
    pub fn request(&self) -> anyhow::Result<RunRequest> {
        Ok(RunRequest {
            job: self.job.clone().map(JobId::new).transpose()?,
            trials: self.trials,
            seed: self.seed,
            resume: self.resume,
            journal: self.journal.clone(),
            force: self.force,
            request_id: Some(unique_request_id()),
        })
    }
}

/// A name for one `rfa job` request, unique across the cell's clients: the
/// host, the process and the time it was made (ns).
fn unique_request_id() -> String {
    let host = std::env::var("HOSTNAME").unwrap_or_default();
    let nanos = std::time::SystemTime::now().duration_since(std::time::UNIX_EPOCH).map_or(0, |d| d.as_nanos());
    format!("{host}/{}/{nanos}", std::process::id())
}

#[derive(Subcommand)]
pub enum PartsAction {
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
pub enum Command {
    /// Run every service in one process, then the default job; print a summary.
    Run(RunArgs),
    /// Run every service in one process until Ctrl-C.
    Up {
        #[command(flatten)]
        common: CommonArgs,
        /// Endpoint outside clients join (default: the --zenoh-config
        /// file's, else tcp/127.0.0.1:7447).
        #[arg(long)]
        listen: Option<String>,
        #[command(flatten)]
        zenoh: ZenohArgs,
    },
    /// Run one service as its own process.
    Serve {
        #[arg(value_parser = service_name())]
        service: ServiceName,
        #[command(flatten)]
        common: CommonArgs,
        #[arg(long)]
        connect: Vec<String>,
        #[arg(long)]
        listen: Vec<String>,
        #[command(flatten)]
        zenoh: ZenohArgs,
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
        /// Endpoints (default: the file's, else tcp/127.0.0.1:7447).
        #[arg(long)]
        listen: Vec<String>,
        #[command(flatten)]
        zenoh: ZenohArgs,
    },
    /// The seed paper's experiment (Tables 1-4) in the simulator, offline:
    /// the cases of cell-config/campaign.toml, trials on every core.
    Campaign(CampaignArgs),
    /// Solve grasps for a part, offline (no cell needed). The fingers'
    /// radius and grooves (angle, height) are cell.toml's gripper's.
    Solve(SolveArgs),
    /// Check part descriptors or DXF files: import, validate, summarise.
    Parts {
        #[command(subcommand)]
        action: PartsAction,
    },
    /// The grasp prediction against the simulator (docs/prediction.md):
    /// every shipped job's parts and unseen cut-outs, several seeds.
    Calibrate(CalibrateArgs),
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
        /// The router or cell to reach (default: the --zenoh-config file's).
        #[arg(long)]
        connect: Vec<String>,
        #[command(flatten)]
        zenoh: ZenohArgs,
        #[command(flatten)]
        job: JobArgs,
    },
}

/// `rfa solve`: see [`Command::Solve`].
#[derive(clap::Args, Clone)]
pub struct SolveArgs {
    /// A part id of cell-config/parts/, a descriptor file, or a DXF, STL
    /// or OBJ file on its own (the descriptor's defaults, listed).
    pub part: String,
    #[command(flatten)]
    pub common: CommonArgs,
    #[arg(long, value_enum, default_value_t = ModeArg::InsideOut)]
    pub mode: ModeArg,
    #[arg(long, value_enum, default_value_t = AlgorithmArg::Exact)]
    pub algorithm: AlgorithmArg,
    #[arg(long, default_value_t = 1.0)]
    pub spacing: f64,
    /// Default: gripper.finger_radius_mm of cell.toml.
    #[arg(long)]
    pub finger_radius: Option<f64>,
    /// The gripper (default: independent fingers, as Algorithm 1 has no gripper).
    #[arg(long, value_enum, default_value_t = KinematicsArg::Independent)]
    pub gripper: KinematicsArg,
    #[arg(long, default_value_t = 3)]
    pub fingers: usize,
    #[arg(long, value_enum, default_value_t = CriterionArg::MaximalLengths)]
    pub criterion: CriterionArg,
    #[arg(long, value_enum, default_value_t = OrderArg::Prediction)]
    pub order: OrderArg,
    /// The tolerance (mm) the diagnosis judges the best grasp against.
    #[arg(long, default_value_t = 0.1)]
    pub tolerance: f64,
    #[arg(long)]
    pub json: bool,
}

/// `rfa campaign`: see [`Command::Campaign`].
#[derive(clap::Args, Clone)]
pub struct CampaignArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Case numbers to run (repeatable); default: every case.
    #[arg(long = "case")]
    pub cases: Vec<u32>,
    /// Every case (the default; for symmetry with --case).
    #[arg(long, conflicts_with = "cases")]
    pub all: bool,
    /// Trials per case (default: campaign.toml's).
    #[arg(long)]
    pub trials: Option<u64>,
    #[arg(long)]
    pub seed: Option<u64>,
    /// Print one JSON object instead of the tables.
    #[arg(long)]
    pub json: bool,
    /// Write trials.csv and summary.json here.
    #[arg(long)]
    pub out: Option<PathBuf>,
    /// The bench's gripper, over campaign.toml's `kinematics` (and, where
    /// that is absent, cell.toml's gripper.kinematics).
    #[arg(long, value_enum)]
    pub kinematics: Option<KinematicsArg>,
}

/// `rfa calibrate`: see [`Command::Calibrate`].
#[derive(clap::Args, Clone)]
pub struct CalibrateArgs {
    #[command(flatten)]
    pub common: CommonArgs,
    /// Trials per case and seed.
    #[arg(long, default_value_t = 50)]
    pub trials: u64,
    /// Seeds (repeatable).
    #[arg(long = "seed", default_values_t = [1u64, 2, 3])]
    pub seeds: Vec<u64>,
    /// Only the cases whose name contains this.
    #[arg(long)]
    pub only: Option<String>,
    #[arg(long)]
    pub json: bool,
}

/// The command line's names for the grasp settings of
/// [`rfa_shared::grasp_settings`] (the same kebab-case words as the wire and
/// the config files), so clap lists them and refuses others.
macro_rules! value_enum {
    ($(#[$doc:meta])* $arg:ident => $target:ty { $($(#[$vdoc:meta])* $variant:ident),+ $(,)? }) => {
        $(#[$doc])*
        #[derive(clap::ValueEnum, Clone, Copy, Debug, PartialEq, Eq)]
        pub enum $arg {
            $($(#[$vdoc])* $variant),+
        }

        impl From<$arg> for $target {
            fn from(a: $arg) -> $target {
                match a {
                    $($arg::$variant => <$target>::$variant),+
                }
            }
        }
    };
}

value_enum!(
    /// `--mode`.
    ModeArg => GraspMode {
        /// Fingers inside holes, moving apart.
        InsideOut,
        /// Fingers outside the outline, moving together.
        OutsideIn,
    }
);
value_enum!(
    /// `--algorithm`.
    AlgorithmArg => Algorithm {
        /// On the exact curves of finger centres (the default).
        Exact,
        /// Algorithm 1 by brute force on samples.
        Brute,
    }
);
value_enum!(
    /// `--gripper`, `--kinematics`.
    KinematicsArg => GripperKinematics {
        /// Each finger its own force-limited servo.
        Independent,
        /// The seed's gripper: two fingers on one jaw, one on the other.
        ParallelJaw,
    }
);
value_enum!(
    /// `--criterion`.
    CriterionArg => SolutionCriterion {
        /// Every side as long as it can be (Algorithm 1, inside-out).
        MaximalLengths,
        /// The perimeter as long as it can be.
        Perimeter,
    }
);
value_enum!(
    /// `--order`.
    OrderArg => GraspOrder {
        /// Most likely to locate first, as jobs order them (the default).
        Prediction,
        /// By score (perimeter: Algorithm 1's order).
        Score,
    }
);

/// The value parser of a service's name: clap lists the names in the help
/// and in its error for an unknown one.
fn service_name() -> impl clap::builder::TypedValueParser<Value = ServiceName> {
    use clap::builder::TypedValueParser;
    clap::builder::PossibleValuesParser::new(ServiceName::ALL.map(|s| s.as_str()))
        .map(|name| ServiceName::parse(&name).expect("one of the possible values"))
}
