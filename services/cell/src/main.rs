//! `rfa`: run the virtual RFA cell. See `rfa --help` and the README.
//!
//! Thin: logging, the command line ([`rfa_cell::cli`]), a tokio runtime,
//! and the command ([`rfa_cell::commands`]).

use clap::Parser;
use rfa_cell::cli::{Cli, Command, PartsAction};
use rfa_cell::commands::{calibrate, campaign, cell, parts, replay, solve};
use rfa_shared::bus::{BusConfig, Mode};
use std::process::ExitCode;

fn main() -> ExitCode {
    keep_large_allocations_returnable();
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
            None => cell::run(cli.run).await,
            Some(Command::Run(args)) => cell::run(args).await,
            Some(Command::Up { common, listen, zenoh }) => cell::up(common, listen, zenoh.zenoh_config).await,
            Some(Command::Serve { service, common, connect, listen, zenoh }) => {
                cell::serve(
                    service,
                    common,
                    BusConfig { mode: Mode::Peer, listen, connect, files: zenoh.zenoh_config, ..Default::default() },
                )
                .await
            }
            Some(Command::Router { listen, zenoh }) => cell::router(listen, zenoh.zenoh_config).await,
            Some(Command::Job { common, connect, zenoh, job }) => {
                cell::job_client(
                    common,
                    BusConfig {
                        mode: Mode::Client,
                        listen: vec![],
                        connect,
                        files: zenoh.zenoh_config,
                        ..Default::default()
                    },
                    job,
                )
                .await
            }
            Some(Command::Solve(args)) => solve::solve_offline(args),
            Some(Command::Parts { action: PartsAction::Check { file, units, json } }) => {
                parts::parts_check(file, units, json)
            }
            Some(Command::Replay { journal, common }) => replay::replay(journal, common),
            Some(Command::Campaign(args)) => campaign::campaign(args),
            Some(Command::Calibrate(args)) => calibrate::calibrate(args),
            Some(Command::BenchEcho { listen, listen_bare }) => {
                rfa_cell::bench::echo_server(listen, listen_bare).await.map(|_| ExitCode::SUCCESS)
            }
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

/// A cell runs for weeks. glibc raises its mmap threshold each time a large
/// block is freed, after which large blocks (a recording's index, the
/// simulator's step matrices) come from the per-thread arenas, and the
/// holes they leave stay resident: a recorded run grew by about 45 KiB a
/// trial with 10 MiB live. A fixed threshold (glibc's default, 128 KiB)
/// keeps large blocks in their own mappings, given back when freed
/// (`scripts/monitor-soak.sh` checks it).
fn keep_large_allocations_returnable() {
    #[cfg(all(target_os = "linux", target_env = "gnu"))]
    // SAFETY: mallopt only changes the allocator's policy; called before
    // any thread starts.
    unsafe {
        libc::mallopt(libc::M_MMAP_THRESHOLD, 128 * 1024);
    }
}
