//! The cell as a network engineer would deploy it: every service a client of
//! one router that authenticates each by user and password and lets each do
//! only what its role needs (`cell-config/zenoh/`, docs/deployment.md).
//!
//! - On loopback: a job runs through the router's access control; a client
//!   without credentials is refused; clients with credentials outside the
//!   robots' policy (the monitor's, the operator's) cannot command a robot,
//!   where the sequencer's credentials reach it; the cell keeps working.
//! - Across network namespaces (hosts of their own, joined by veth pairs;
//!   needs root, skipped with a message otherwise): the router on one host,
//!   the services on a second, the operator on a third that can reach the
//!   router only, and a job completes.

use rfa_shared::bus::{Bus, BusConfig, BusError, Mode, ShutdownTrigger};
use rfa_shared::ids::RobotId;
use rfa_shared::msg::ErrorReply;
use rfa_shared::{keys, CellId};
use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

#[path = "support/mod.rs"]
mod support;
use support::{config_copy, json_stdout, rfa, spawn_reporting_endpoint, OutputWithin, Procs, COMMAND_LIMIT};

const SERVICES: [&str; 5] = ["geometry", "grasp-solver", "cell-sim", "sequencer", "monitor"];

fn zenoh_file(cfg: &Path, role: &str) -> PathBuf {
    cfg.join("zenoh").join(format!("{role}.json5"))
}

/// The `--zenoh-config` arguments of `role`: its file, then the TLS
/// overlay (`tls/router.json5` or `tls/client.json5`) when `tls`.
fn zenoh_args(cfg: &Path, role: &str, tls: bool) -> Vec<std::ffi::OsString> {
    let mut args = vec!["--zenoh-config".into(), zenoh_file(cfg, role).into_os_string()];
    if tls {
        let overlay = if role == "router" { "router" } else { "client" };
        args.extend(["--zenoh-config".into(), cfg.join(format!("zenoh/tls/{overlay}.json5")).into_os_string()]);
    }
    args
}

/// `rfa serve SERVICE` with its own credentials, a client of the router at `ep`.
fn serve(prefix: &[&str], cfg: &Path, service: &str, ep: &str, tls: bool) -> std::process::Child {
    let log = cfg.parent().unwrap();
    let mut c = command(prefix);
    c.args(["serve", service, "--connect", ep, "--config"])
        .arg(cfg)
        .args(zenoh_args(cfg, service, tls))
        .stdout(Stdio::null())
        .stderr(std::fs::File::create(log.join(format!("{service}.err"))).unwrap());
    c.spawn().unwrap()
}

/// The `rfa` binary, run through `prefix` (say `ip netns exec HOST`).
fn command(prefix: &[&str]) -> Command {
    match prefix.split_first() {
        None => rfa(),
        Some((program, args)) => {
            let mut c = Command::new(program);
            c.args(args).arg(env!("CARGO_BIN_EXE_rfa"));
            c
        }
    }
}

/// The router (on `listen`, else as its file says) and the five services,
/// each with its own credentials, on the hosts that the prefixes name; their
/// logs beside `cfg`. The services connect to `connect`, else to the
/// endpoint the router says it listens on (`listen` on port 0: the system
/// chooses). Returns the processes and that endpoint.
fn start_cell(
    cfg: &Path,
    router_host: &[&str],
    listen: Option<&str>,
    services_host: &[&str],
    connect: Option<&str>,
    tls: bool,
) -> (Procs, String) {
    let log = cfg.parent().unwrap();
    let mut router = command(router_host);
    router.arg("router").args(listen.map(|l| vec!["--listen", l]).unwrap_or_default());
    router.args(zenoh_args(cfg, "router", tls)).stdout(Stdio::null());
    let (router, reported) = spawn_reporting_endpoint(&mut router, Some(log.join("router.err")));
    let endpoint = connect.map(str::to_string).unwrap_or(reported);
    let mut procs = Procs(vec![router]);
    for s in SERVICES {
        procs.0.push(serve(services_host, cfg, s, &endpoint, tls));
    }
    (procs, endpoint)
}

/// `rfa job` of `trials` bracket-on-plate trials as the operator.
fn job(prefix: &[&str], cfg: &Path, ep: &str, trials: u32, tls: bool) -> Command {
    let mut c = command(prefix);
    c.args(["job", "--connect", ep, "--job", "bracket-on-plate", "--trials", &trials.to_string(), "--json"])
        .arg("--config")
        .arg(cfg)
        .args(zenoh_args(cfg, "operator", tls));
    c
}

/// A session of our own with `role`'s credentials (None: none at all),
/// given 5 s to be let in.
async fn client(cfg: &Path, role: Option<&str>, ep: &str) -> Result<Bus, BusError> {
    client_with(role.map(|r| vec![zenoh_file(cfg, r)]).unwrap_or_default(), ep).await
}

/// A session of our own from zenoh configuration `files`, given 5 s to be let in.
async fn client_with(files: Vec<PathBuf>, ep: &str) -> Result<Bus, BusError> {
    Bus::open(
        CellId::new("rfa-lab").unwrap(),
        &BusConfig {
            mode: Mode::Client,
            listen: vec![],
            connect: vec![ep.to_string()],
            files,
            connect_timeout: Some(Duration::from_secs(5)),
        },
    )
    .await
}

/// What a query for robot-a's `execute` gets back with a payload that is
/// not a request: the robot's own refusal when the query reaches it.
async fn ask_robot(bus: &Bus) -> Result<serde_json::Value, BusError> {
    let key = keys::robot_execute(bus.cell(), &RobotId::new("robot-a").unwrap());
    bus.request_bytes::<serde_json::Value>(&key, b"{\"not\": \"a request\"}".to_vec(), Duration::from_secs(8)).await
}

#[tokio::test(flavor = "multi_thread")]
async fn a_job_runs_through_the_routers_access_control_and_outsiders_cannot_move_a_robot() {
    let cfg = config_copy("acl", &[]);
    let (_procs, ep) = start_cell(&cfg, &[], Some("tcp/127.0.0.1:0"), &[], None, false);
    let out = job(&[], &cfg, &ep, 2, false).output_within(COMMAND_LIMIT);
    assert!(out.status.success(), "the job failed through the router:\n{}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(json_stdout(&out)["trials"], 2);

    // The sequencer's credentials reach the robot (which refuses the
    // payload): the route exists, so the refusals below are the ACL's.
    let sequencer = client(&cfg, Some("sequencer"), &ep).await.unwrap();
    match ask_robot(&sequencer).await {
        Err(BusError::Remote { reply, .. }) => assert!(reply.message.contains("malformed"), "{reply:?}"),
        other => panic!("the sequencer's credentials should reach robot-a's execute: {other:?}"),
    }
    for role in ["monitor", "operator"] {
        let outsider = client(&cfg, Some(role), &ep).await.unwrap();
        let started = Instant::now();
        match ask_robot(&outsider).await {
            Err(BusError::Gone { .. } | BusError::Timeout { .. }) => {}
            other => panic!("{role}'s credentials reached robot-a's execute: {other:?}"),
        }
        assert!(started.elapsed() < Duration::from_secs(10));
        // A robot of its own under the real one's key is not routed either.
        let key = keys::robot_execute(outsider.cell(), &RobotId::new("robot-a").unwrap());
        let (stop_fake, shutdown) = ShutdownTrigger::new();
        let _fake = outsider
            .serve(
                &key,
                |_key, _req: serde_json::Value| async move { Ok::<_, ErrorReply>(serde_json::json!("spoofed")) },
                shutdown,
            )
            .await
            .unwrap();
        // Both may read the cell's description.
        let d: rfa_shared::msg::CellDescription = outsider
            .request(&keys::cell_description(outsider.cell()), &serde_json::json!({}), Duration::from_secs(10))
            .await
            .unwrap();
        assert_eq!(d.robots.len(), 2, "{d:?}");
        if role == "monitor" {
            // It may read what monitors read.
            let parts: serde_json::Value = outsider
                .request(&keys::geometry_parts(outsider.cell()), &serde_json::json!({}), Duration::from_secs(10))
                .await
                .unwrap();
            assert!(parts.to_string().contains("bracket"), "{parts}");
        }
        let out = job(&[], &cfg, &ep, 1, false).output_within(COMMAND_LIMIT);
        assert!(
            out.status.success(),
            "the cell stopped working beside {role}'s session:\n{}",
            String::from_utf8_lossy(&out.stderr)
        );
        stop_fake.trigger();
        outsider.close().await;
    }
    sequencer.close().await;

    // No credentials: the router refuses the link, and `rfa job` says so.
    let started = Instant::now();
    let out = rfa().args(["job", "--connect", &ep, "--trials", "1", "--config"]).arg(&cfg).output_within(COMMAND_LIMIT);
    assert!(!out.status.success());
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(err.contains("refused this client's credentials"), "{err}");
    // Refused within cell.service_timeout_s (15 s), not left retrying.
    assert!(started.elapsed() < Duration::from_secs(30), "took {:?}", started.elapsed());
    assert!(matches!(client(&cfg, None, &ep).await, Err(BusError::NotConnected { .. })));
    // A client whose password is wrong is refused alike.
    let wrong = cfg.join("zenoh/intruder.json5");
    let operator = std::fs::read_to_string(zenoh_file(&cfg, "operator")).unwrap();
    let password = operator.split("password: \"").nth(1).unwrap().split('"').next().unwrap().to_string();
    std::fs::write(&wrong, operator.replace(&password, "guessed")).unwrap();
    assert!(matches!(client(&cfg, Some("intruder"), &ep).await, Err(BusError::NotConnected { .. })));
    // And the cell still serves its operator.
    let out = job(&[], &cfg, &ep, 1, false).output_within(COMMAND_LIMIT);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
}

/// Cell `rfa-lab`'s router configuration made to carry a second cell, as
/// docs/deployment.md says to: each rule, subject and policy copied with
/// the cell id and the user names replaced, and the second cell's users
/// (passwords of their own) added to the credentials.
fn add_second_cell(cfg_a: &Path, cfg_b: &Path, cell: &str) {
    let router = cfg_a.join("zenoh/router.json5");
    let mut v: serde_json::Value = json5::from_str(&std::fs::read_to_string(&router).unwrap()).unwrap();
    let acl = &mut v["access_control"];
    let renamed = |x: &serde_json::Value| -> serde_json::Value {
        let text = serde_json::to_string(x).unwrap();
        serde_json::from_str(
            &text.replace("rfa/v1/rfa-lab/", &format!("rfa/v1/{cell}/")).replace("rfa-lab-", &format!("{cell}-")),
        )
        .unwrap()
    };
    for list in ["rules", "subjects", "policies"] {
        let items = acl[list].as_array().unwrap().clone();
        for item in &items {
            let mut copy = renamed(item);
            // Ids name rules and subjects from the policies: keep them apart.
            let prefix = |x: &serde_json::Value| serde_json::json!(format!("{cell}: {}", x.as_str().unwrap()));
            copy["id"] = prefix(&item["id"]);
            for field in ["rules", "subjects"] {
                if let Some(names) = item.get(field).and_then(|n| n.as_array()) {
                    copy[field] = names.iter().map(prefix).collect();
                }
            }
            acl[list].as_array_mut().unwrap().push(copy);
        }
    }
    std::fs::write(&router, serde_json::to_string_pretty(&v).unwrap()).unwrap();
    let mut credentials = std::fs::read_to_string(cfg_a.join("zenoh/credentials.txt")).unwrap();
    for role in SERVICES.iter().chain(["operator"].iter()) {
        let file = zenoh_file(cfg_b, role);
        let text = std::fs::read_to_string(&file).unwrap();
        let password = format!("{cell}-{role}-secret");
        let old = text.split("password: \"").nth(1).unwrap().split('"').next().unwrap().to_string();
        std::fs::write(&file, text.replace("rfa-lab-", &format!("{cell}-")).replace(&old, &password)).unwrap();
        credentials.push_str(&format!("{cell}-{role}:{password}\n"));
    }
    std::fs::write(cfg_a.join("zenoh/credentials.txt"), credentials).unwrap();
}

#[tokio::test(flavor = "multi_thread")]
async fn two_cells_share_one_router_and_neither_reaches_the_others_robots() {
    let cfg_a = config_copy("cell-a", &[]);
    let cfg_b = config_copy("cell-b", &[("id = \"rfa-lab\"", "id = \"lab-b\"")]);
    add_second_cell(&cfg_a, &cfg_b, "lab-b");
    let (_cell_a, ep) = start_cell(&cfg_a, &[], Some("tcp/127.0.0.1:0"), &[], None, false);
    let mut _cell_b = Procs(Vec::new());
    for s in SERVICES {
        _cell_b.0.push(serve(&[], &cfg_b, s, &ep, false));
    }
    for cfg in [&cfg_a, &cfg_b] {
        let out = job(&[], cfg, &ep, 1, false).output_within(COMMAND_LIMIT);
        assert!(out.status.success(), "{}: {}", cfg.display(), String::from_utf8_lossy(&out.stderr));
    }
    // Cell B's sequencer reaches cell B's robot, never cell A's.
    let b = Bus::open(
        CellId::new("lab-b").unwrap(),
        &BusConfig {
            mode: Mode::Client,
            listen: vec![],
            connect: vec![ep.clone()],
            files: vec![zenoh_file(&cfg_b, "sequencer")],
            connect_timeout: Some(Duration::from_secs(5)),
        },
    )
    .await
    .unwrap();
    assert!(
        matches!(ask_robot(&b).await, Err(BusError::Remote { .. })),
        "cell B's sequencer cannot reach its own robot"
    );
    let robot_of_a = keys::robot_execute(&CellId::new("rfa-lab").unwrap(), &RobotId::new("robot-a").unwrap());
    match b.request_bytes::<serde_json::Value>(&robot_of_a, b"{}".to_vec(), Duration::from_secs(8)).await {
        Err(BusError::Gone { .. } | BusError::Timeout { .. }) => {}
        other => panic!("cell B's sequencer reached cell A's robot: {other:?}"),
    }
    b.close().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn over_mutual_tls_a_job_runs_and_hosts_without_the_cells_certificate_are_refused() {
    let cfg = config_copy("tls", &[]);
    let tls_dir = cfg.join("zenoh/tls");
    let made =
        Command::new(concat!(env!("CARGO_MANIFEST_DIR"), "/../../scripts/make-cell-tls.sh")).arg(&tls_dir).output();
    match made {
        Ok(o) if o.status.success() => {}
        other => {
            eprintln!("SKIPPED: no test CA (scripts/make-cell-tls.sh needs openssl): {other:?}");
            return;
        }
    }
    let (_procs, ep) = start_cell(&cfg, &[], Some("tls/127.0.0.1:0"), &[], None, true);
    let out = job(&[], &cfg, &ep, 1, true).output_within(COMMAND_LIMIT);
    assert!(
        out.status.success(),
        "the job failed over TLS:\n{}\nrouter: {}",
        String::from_utf8_lossy(&out.stderr),
        std::fs::read_to_string(cfg.parent().unwrap().join("router.err")).unwrap_or_default()
    );
    let operator = zenoh_file(&cfg, "operator");
    // The right password over plain TCP to the TLS port: no link.
    let plain = ep.replacen("tls/", "tcp/", 1);
    assert!(matches!(client_with(vec![operator.clone()], &plain).await, Err(BusError::NotConnected { .. })));
    // TLS that trusts the router but shows no certificate of the cell's CA: refused.
    let no_cert = cfg.join("zenoh/tls/no-client-cert.json5");
    std::fs::write(&no_cert, r#"{ transport: { link: { tls: { root_ca_certificate: "ca.pem" } } } }"#).unwrap();
    assert!(matches!(client_with(vec![operator.clone(), no_cert], &ep).await, Err(BusError::NotConnected { .. })));
    // With both, the operator is let in and reads the parts.
    let bus = client_with(vec![operator, tls_dir.join("client.json5")], &ep).await.unwrap();
    let parts: serde_json::Value =
        bus.request(&keys::geometry_parts(bus.cell()), &serde_json::json!({}), Duration::from_secs(10)).await.unwrap();
    assert!(parts.to_string().contains("plate"), "{parts}");
    bus.close().await;
}

/// Network namespaces of this test, deleted on drop (their veths with them).
struct Hosts(Vec<String>);

impl Drop for Hosts {
    fn drop(&mut self) {
        for h in &self.0 {
            let _ = Command::new("ip").args(["netns", "del", h]).status();
        }
    }
}

/// The command prefix that runs a program on `host`.
fn on_host(host: &str) -> [&str; 4] {
    ["ip", "netns", "exec", host]
}

fn ip(args: &[&str]) {
    let out = Command::new("ip").args(args).output().unwrap();
    assert!(out.status.success(), "ip {}: {}", args.join(" "), String::from_utf8_lossy(&out.stderr));
}

#[test]
fn a_job_completes_across_network_namespaces_through_the_router() {
    let id = std::process::id() % 100_000;
    let name = |h: &str| format!("rfa{id}{h}");
    // A namespace with a veth pair in it, made and removed: what the test needs.
    let probe_host = name("probe");
    let probe = Command::new("ip").args(["netns", "add", &probe_host]).output().and_then(|added| {
        let veth = Command::new("ip")
            .args(["-n", &probe_host, "link", "add", "rfaprobe0", "type", "veth", "peer", "name", "rfaprobe1"])
            .output();
        let _ = Command::new("ip").args(["netns", "del", &probe_host]).status();
        if added.status.success() {
            veth
        } else {
            Ok(added)
        }
    });
    match probe {
        Ok(o) if o.status.success() => {}
        other => {
            eprintln!(
                "SKIPPED: network namespaces with veth pairs are not available here (`ip netns add`, `ip link add ... type veth` need root and iproute2): {:?}",
                other.map(|o| String::from_utf8_lossy(&o.stderr).into_owned())
            );
            return;
        }
    }
    // router <-> services on 10.77.1.0/30, router <-> operator on 10.77.2.0/30:
    // the operator's host has no route to the services' host.
    let hosts = Hosts(vec![name("r"), name("s"), name("o")]);
    for h in &hosts.0 {
        ip(&["netns", "add", h]);
        ip(&["-n", h, "link", "set", "lo", "up"]);
    }
    let (router, services, operator) = (&hosts.0[0], &hosts.0[1], &hosts.0[2]);
    for (k, other) in [(1, services), (2, operator)] {
        let (a, b) = (format!("rfa{id}a{k}"), format!("rfa{id}b{k}"));
        ip(&["link", "add", &a, "netns", router, "type", "veth", "peer", "name", &b, "netns", other]);
        ip(&["-n", router, "addr", "add", &format!("10.77.{k}.1/30"), "dev", &a]);
        ip(&["-n", other, "addr", "add", &format!("10.77.{k}.2/30"), "dev", &b]);
        ip(&["-n", router, "link", "set", &a, "up"]);
        ip(&["-n", other, "link", "set", &b, "up"]);
    }
    let cfg = config_copy("netns", &[]);
    let log = cfg.parent().unwrap().to_path_buf();
    let (pr, ps, po) = (on_host(router), on_host(services), on_host(operator));
    // The router listens as its file says (all of its host's interfaces).
    let (procs, _) = start_cell(&cfg, &pr, None, &ps, Some("tcp/10.77.1.1:7447"), false);
    let out = job(&po, &cfg, "tcp/10.77.2.1:7447", 2, false).output_within(COMMAND_LIMIT);
    assert!(
        out.status.success(),
        "the job failed across hosts:\n{}\nrouter: {}",
        String::from_utf8_lossy(&out.stderr),
        std::fs::read_to_string(log.join("router.err")).unwrap_or_default()
    );
    assert_eq!(json_stdout(&out)["trials"], 2);
    // From the same host without credentials: refused, and said so.
    let out = command(&po)
        .args(["job", "--connect", "tcp/10.77.2.1:7447", "--trials", "1", "--config"])
        .arg(&cfg)
        .output_within(COMMAND_LIMIT);
    let err = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success() && err.contains("refused this client's credentials"), "{err}");
    // The operator's host reaches the router only.
    let direct = Command::new("ip")
        .args(["netns", "exec", operator, "ping", "-c", "1", "-W", "1", "10.77.1.2"])
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .status();
    if let Ok(status) = direct {
        assert!(!status.success(), "the operator's host reaches the services' host directly");
    }
    drop(procs);
}
