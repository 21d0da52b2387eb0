//! End-to-end tests of the cell: the compose topology as separate OS
//! processes, the one-process `rfa run`, and the bus contract's error paths.
//! Everything runs on 127.0.0.1, on ports the system chooses; randomness is seeded.

use rfa_shared::bus::{Bus, BusConfig, BusError, Mode, ShutdownTrigger};
use rfa_shared::config::ConfigDir;
use rfa_shared::ids::{JobId, PartId, ServiceName};
use rfa_shared::keys;
use rfa_shared::msg::{PartList, RunRequest, SolveReply, SolveRequest};
use rfa_shared::part::PartModel;
use serde_json::Value;
use std::process::Stdio;
use std::time::Duration;

#[path = "support/mod.rs"]
mod support;
use support::{config_dir, json_stdout, rfa, rfa_run, OutputWithin, Procs, COMMAND_LIMIT};

fn check_summary(v: &Value, trials: u64) {
    assert_eq!(v["trials"].as_u64(), Some(trials), "{v}");
    assert_eq!(v["successes"].as_u64(), Some(trials), "every inside-out grasp within tolerance: {v}");
    // 0.45 mm per axis, plus the 1 mrad rotation's share at the part
    // frame's origin; 25 draws spread about ±28% around that.
    for axis in ["x", "y"] {
        let s = v["before_std_mm"][axis].as_f64().unwrap();
        assert!((0.3..=0.7).contains(&s), "injected error std {axis} = {s} mm not in [0.3, 0.7]");
    }
    // Each part's grasps within tolerance, as many as its prediction
    // expects (inside the binomial band); a grasp that re-grasps is
    // counted, and the job still delivers every assembly (above).
    for p in v["predicted"].as_array().unwrap() {
        let (n, expected) = (p["simulated_trials"].as_f64().unwrap(), p["expected_successes"].as_f64().unwrap());
        let simulated = p["simulated_successes"].as_f64().unwrap();
        let q = (expected / n).clamp(0.0, 1.0);
        let band = 3.0 * (n * q * (1.0 - q)).sqrt() + 1.0;
        assert!(
            (simulated - expected).abs() <= band,
            "{simulated} of {n} grasps within tolerance, predicted {expected:.1} ± {band:.1}: {p}"
        );
    }
    // No grasp ends in a state the prediction does not know (one that
    // lands a finger off its corner ends millimetres away).
    let max = v["max_final_error_mm"].as_f64().unwrap();
    assert!(max < 0.15, "max final error {max} mm");
    for k in ["after_std_mm", "before_std_mrad", "after_std_mrad"] {
        assert!(v[k].is_object(), "{k} missing: {v}");
    }
}

#[test]
fn compose_topology_as_separate_processes_holds_every_grasp() {
    let (router, ep) = support::router_on_port_0();
    let cfg = config_dir();
    let mut procs = Procs(vec![router]);
    for s in ["geometry", "grasp-solver", "cell-sim", "sequencer", "monitor"] {
        let c = rfa().args(["serve", s, "--connect", &ep, "--config"]).arg(&cfg).stdout(Stdio::null()).spawn().unwrap();
        procs.0.push(c);
    }
    let out = rfa()
        .args(["job", "--connect", &ep, "--trials", "25", "--json", "--config"])
        .arg(&cfg)
        // A remote sequencer writes only inside its journal directory.
        .arg("--journal")
        .arg(format!("compose-{}.jsonl", std::process::id()))
        .output_within(COMMAND_LIMIT);
    for c in &mut procs.0 {
        assert!(c.try_wait().unwrap().is_none(), "a service process (pid {}) exited during the job", c.id());
    }
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(out.status.success(), "rfa job failed: {}\n{stdout}", String::from_utf8_lossy(&out.stderr));
    let v: Value =
        serde_json::from_str(stdout.trim()).unwrap_or_else(|e| panic!("not one JSON object ({e}): {stdout}"));
    check_summary(&v, 25);
}

#[tokio::test(flavor = "multi_thread")]
async fn one_of_two_instances_of_a_service_leaving_leaves_the_other_alive_and_serving() {
    let (router, ep) = support::router_on_port_0();
    let cfg = config_dir();
    let serve = |s: &str| {
        rfa()
            .args(["serve", s, "--connect", &ep, "--config"])
            .arg(&cfg)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .spawn()
            .unwrap()
    };
    let mut procs = Procs(vec![router]);
    let mut first = Procs(vec![serve("geometry")]);
    procs.0.push(serve("geometry"));
    let config = ConfigDir::load(&cfg).unwrap();
    let bus = Bus::open(
        config.cell.cell.id.clone(),
        &BusConfig { mode: Mode::Client, listen: vec![], connect: vec![ep.clone()], ..Default::default() },
    )
    .await
    .unwrap();
    let t = Duration::from_secs(30);
    // Both instances up: two tokens, one per process.
    let tokens = |bus: &Bus| {
        let bus = bus.clone();
        async move {
            let mut n = 0;
            for _ in 0..100 {
                n = bus.alive_instances(ServiceName::Geometry).await.unwrap().len();
                if n == 2 {
                    break;
                }
                tokio::time::sleep(Duration::from_millis(100)).await;
            }
            n
        }
    };
    assert_eq!(tokens(&bus).await, 2, "two geometry instances expected");
    first.0[0].kill().unwrap();
    first.0[0].wait().unwrap();
    // The survivor's token stays, and it answers.
    let deadline = std::time::Instant::now() + Duration::from_secs(20);
    loop {
        let left = bus.alive_instances(ServiceName::Geometry).await.unwrap();
        if left.len() == 1 {
            break;
        }
        assert!(std::time::Instant::now() < deadline, "the killed instance's token did not go: {left:?}");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    tokio::time::sleep(Duration::from_secs(1)).await;
    assert!(bus.alive_services().await.unwrap().contains(&ServiceName::Geometry));
    bus.wait_for(&[ServiceName::Geometry], Duration::from_secs(5)).await.unwrap();
    let parts: PartList = bus.request(&keys::geometry_parts(bus.cell()), &serde_json::json!({}), t).await.unwrap();
    assert!(parts.parts.iter().any(|p| p.id.as_str() == "plate"));
    bus.close().await;
}

#[test]
fn one_process_run_json_prints_one_summary_and_saves_a_recording() {
    let dir = std::env::temp_dir().join(format!("rfa-e2e-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rrd = dir.join("run.rrd");
    let out = rfa_run(&config_dir(), &["--json", "--trials", "25", "--rerun", "save"])
        .arg(&rrd)
        .arg("--journal")
        .arg(dir.join("journal.jsonl"))
        .output_within(COMMAND_LIMIT);
    let stdout = String::from_utf8(out.stdout).unwrap();
    assert!(out.status.success(), "rfa run failed: {}\n{stdout}", String::from_utf8_lossy(&out.stderr));
    assert_eq!(stdout.trim().lines().count(), 1, "stdout must hold exactly one JSON object: {stdout}");
    let v: Value = serde_json::from_str(stdout.trim()).unwrap();
    check_summary(&v, 25);
    // Every trial's contacts and final pose are in the recording, on the
    // trial timeline.
    let all: std::collections::BTreeSet<i64> = (0..25).collect();
    let contacts = rfa_monitor::readback::trials_with(&rrd, "Points3D:positions").unwrap();
    assert_eq!(contacts.get("/trials/robot-a/final_contacts"), Some(&all), "{contacts:?}");
    let poses = rfa_monitor::readback::trials_with(&rrd, "Transform3D:translation").unwrap();
    assert_eq!(poses.get("/trials/robot-a/final_part_pose"), Some(&all));
    // Live grasp data too: the gripper and the part in it.
    assert!(
        poses.contains_key("/cell/robot-a/gripper") && poses.contains_key("/cell/robot-a/gripper/part"),
        "{poses:?}"
    );
    check_layout(&rrd);
    // The journal of the same run, replayed into a recording after the
    // fact, holds every trial's end state of both robots and its assembly error.
    let replayed = dir.join("replay.rrd");
    let out = rfa()
        .arg("replay")
        .arg(dir.join("journal.jsonl"))
        .args(["--rerun", "save"])
        .arg(&replayed)
        .arg("--config")
        .arg(config_dir())
        .output_within(COMMAND_LIMIT);
    assert!(out.status.success(), "rfa replay failed: {}", String::from_utf8_lossy(&out.stderr));
    let contacts = rfa_monitor::readback::trials_with(&replayed, "Points3D:positions").unwrap();
    let poses = rfa_monitor::readback::trials_with(&replayed, "Transform3D:translation").unwrap();
    let scalars = rfa_monitor::readback::trials_with(&replayed, "Scalars:scalars").unwrap();
    for robot in ["robot-a", "robot-b"] {
        assert_eq!(contacts.get(&format!("/trials/{robot}/final_contacts")), Some(&all), "{contacts:?}");
        assert_eq!(poses.get(&format!("/trials/{robot}/final_part_pose")), Some(&all), "{poses:?}");
    }
    assert_eq!(scalars.get("/errors/assembly_mm"), Some(&all), "{:?}", scalars.keys());
    // ... and draws every trial's end state in the close-ups: the part where
    // it ended, where the plan put it, and the contact forces.
    for robot in ["robot-a", "robot-b"] {
        for e in ["nominal", "magnified", "part"] {
            assert_eq!(poses.get(&format!("/cell/{robot}/gripper/{e}")), Some(&all), "{e}: {:?}", poses.keys());
        }
        assert_eq!(contacts.get(&format!("/cell/{robot}/gripper/contacts/points")), Some(&all));
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The layout a saved job recording carries (docs/monitoring.md): the cell
/// and a close-up per robot with their own cameras, the error per grasp and
/// the job's state in view; every view shows entities that hold data, and
/// the rejected grasps are hidden until switched on.
fn check_layout(rrd: &std::path::Path) {
    let views = rfa_monitor::readback::views(rrd).unwrap();
    let data = rfa_monitor::readback::entities_with_data(rrd).unwrap();
    let named = |prefix: &str| {
        views.iter().find(|v| v.name.starts_with(prefix)).unwrap_or_else(|| {
            panic!("no view named {prefix:?}: {:?}", views.iter().map(|v| &v.name).collect::<Vec<_>>())
        })
    };
    let shown = |v: &rfa_monitor::readback::ViewRecord, e: &str| {
        assert!(v.shows(e), "view {:?} does not show {e} ({:?})", v.name, v.contents);
        assert!(data.contains(e), "{e} holds no data");
    };
    let cell = named("Cell");
    assert!(cell.class == "3D" && cell.has_eye, "{cell:?}");
    shown(cell, "/cell/scene/robot-a/base");
    shown(cell, "/cell/robot-b/arm");
    for robot in ["robot-a", "robot-b"] {
        let close = named(&format!("{robot}: the grasp"));
        assert!(close.class == "3D" && close.has_eye, "{close:?}");
        for e in ["fingers", "contacts/normals", "part/edges", "nominal/edges", "magnified/edges"] {
            shown(close, &format!("/cell/{robot}/gripper/{e}"));
        }
        assert!(!cell.shows(&format!("/cell/{robot}/gripper/magnified/edges")), "{cell:?}");
        shown(named("Outline error after each grasp"), &format!("/errors/{robot}/final_mm"));
    }
    shown(named("Job status"), "/status/job");
    shown(named("Assembly error"), "/errors/assembly_mm");
    let plans = named("Grasp plans: plate");
    assert!(plans.hidden.contains(&"/plans/plate/rejected".to_string()), "{plans:?}");
    shown(plans, "/plans/plate/chosen");
    for v in &views {
        assert!(data.iter().any(|e| v.shows(e)), "view {:?} shows no entity with data ({:?})", v.name, v.contents);
    }
}

#[test]
fn a_job_with_an_unknown_robot_is_refused_naming_it() {
    let dir = std::env::temp_dir().join(format!("rfa-badjob-{}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(dir.join("jobs")).unwrap();
    std::fs::copy(config_dir().join("cell.toml"), dir.join("cell.toml")).unwrap();
    std::fs::write(
        dir.join("jobs/plate-inside-out.toml"),
        "id = \"plate-inside-out\"\npart = \"plate\"\nrobot = \"robot-z\"\n",
    )
    .unwrap();
    let out = rfa_run(&dir, &["--job", "plate-inside-out"]).output_within(COMMAND_LIMIT);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success());
    assert!(stderr.contains("robot-z") && stderr.contains("plate-inside-out.toml"), "{stderr}");
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_router_given_a_clients_configuration_is_refused_naming_the_file_and_its_mode() {
    let file = config_dir().join("zenoh/operator.json5");
    let out = rfa().arg("router").arg("--zenoh-config").arg(&file).output_within(COMMAND_LIMIT);
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!out.status.success(), "{stderr}");
    assert!(
        stderr.contains("operator.json5") && stderr.contains("its mode is client") && stderr.contains("router.json5"),
        "{stderr}"
    );
}

async fn in_process_cell(
    services: &[ServiceName],
    tweak: impl FnOnce(&mut ConfigDir),
) -> (Bus, ShutdownTrigger, Vec<tokio::task::JoinHandle<Result<(), BusError>>>) {
    let mut config = ConfigDir::load(config_dir()).unwrap();
    tweak(&mut config);
    let bus = Bus::open(
        config.cell.cell.id.clone(),
        &BusConfig {
            mode: Mode::Peer,
            // Port 0: the system chooses; the services share this session.
            listen: vec!["tcp/127.0.0.1:0".to_string()],
            connect: vec![],
            ..Default::default()
        },
    )
    .await
    .unwrap();
    let (trigger, shutdown) = ShutdownTrigger::new();
    let handles = services
        .iter()
        .map(|s| {
            rfa_cell::start::spawn_service(*s, bus.clone(), &config, &rfa_monitor::RerunMode::Off, shutdown.clone())
        })
        .collect();
    bus.wait_for(services, Duration::from_secs(10)).await.unwrap();
    (bus, trigger, handles)
}

#[tokio::test(flavor = "multi_thread")]
async fn the_cell_describes_itself_to_a_wildcard_query() {
    let (bus, trigger, handles) = in_process_cell(&[ServiceName::Geometry, ServiceName::Sequencer], |_| {}).await;
    let found = bus
        .request_all::<_, rfa_shared::msg::CellDescription>(
            "rfa/v1/*/sequencer/cell",
            &serde_json::json!({}),
            Duration::from_secs(5),
        )
        .await
        .unwrap();
    let [(key, Ok(d))] = found.as_slice() else { panic!("one description expected: {found:?}") };
    assert_eq!(key, &keys::cell_description(bus.cell()));
    assert_eq!(&d.cell, bus.cell());
    let robots: Vec<&str> = d.robots.iter().map(|r| r.id.as_str()).collect();
    assert_eq!(robots, ["robot-a", "robot-b"]);
    assert!(d.jobs.iter().any(|j| j.as_str() == "bracket-on-plate") && d.jobs.contains(&d.default_job), "{:?}", d.jobs);
    for s in [ServiceName::Geometry, ServiceName::Sequencer] {
        assert!(d.services_alive.contains(&s), "{:?}", d.services_alive);
    }
    assert!(!d.services_alive.contains(&ServiceName::CellSim), "{:?}", d.services_alive);
    trigger.trigger();
    for h in handles {
        h.await.unwrap().unwrap();
    }
    bus.close().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn malformed_requests_get_an_error_and_the_services_keep_serving() {
    let (bus, trigger, handles) = in_process_cell(&[ServiceName::Geometry, ServiceName::GraspSolver], |_| {}).await;
    let cell = bus.cell().clone();
    let t = Duration::from_secs(30);
    for garbage in
        [&b"{not json"[..], b"[1,2,3]", b"{\"part\": \"plate\", \"fingers\": \"three\"}", b"{\"part\": \"no/such\"}"]
    {
        let e = bus.request_bytes::<SolveReply>(&keys::grasp_solve(&cell), garbage.to_vec(), t).await.unwrap_err();
        match e {
            BusError::Remote { reply, .. } => {
                assert_eq!(reply.kind, rfa_shared::msg::ErrorKind::BadRequest, "{reply:?}");
                assert!(reply.message.contains("SolveRequest"), "{}", reply.message);
            }
            other => panic!("expected an error reply, got {other}"),
        }
    }
    // An unknown part is named in the answer.
    let e = bus
        .request::<_, SolveReply>(&keys::grasp_solve(&cell), &SolveRequest::new(PartId::new("nope").unwrap()), t)
        .await
        .unwrap_err();
    assert!(e.to_string().contains("nope") && e.to_string().contains("plate"), "{e}");
    // Read-only keys answer a wildcard query (discovery), one reply per
    // part under its own key; a solve, which costs a core, is never run by
    // one: it is refused.
    let found = bus
        .request_all::<_, PartModel>("rfa/v1/*/geometry/part/*", &serde_json::json!({}), Duration::from_secs(5))
        .await
        .unwrap();
    let parts: PartList = bus.request(&keys::geometry_parts(&cell), &serde_json::json!({}), t).await.unwrap();
    assert_eq!(found.len(), parts.parts.len(), "{:?}", found.iter().map(|f| &f.0).collect::<Vec<_>>());
    for (key, part) in &found {
        let part = part.as_ref().unwrap_or_else(|e| panic!("{key}: {e:?}"));
        assert_eq!(key, &keys::geometry_part(&cell, &part.id));
    }
    let listed = bus
        .request_all::<_, PartList>("rfa/v1/*/geometry/parts", &serde_json::json!({}), Duration::from_secs(5))
        .await
        .unwrap();
    assert!(matches!(listed.as_slice(), [(k, Ok(_))] if k == &keys::geometry_parts(&cell)), "{listed:?}");
    let e = bus
        .request::<_, SolveReply>(
            &format!("rfa/v1/{cell}/grasp/*"),
            &SolveRequest::new(PartId::new("plate").unwrap()),
            t,
        )
        .await
        .unwrap_err();
    assert!(e.to_string().contains("wildcards"), "{e}");
    // Still serving.
    let parts: PartList = bus.request(&keys::geometry_parts(&cell), &serde_json::json!({}), t).await.unwrap();
    assert!(parts.parts.iter().any(|p| p.id.as_str() == "plate"));
    let solved: SolveReply =
        bus.request(&keys::grasp_solve(&cell), &SolveRequest::new(PartId::new("plate").unwrap()), t).await.unwrap();
    assert!(!solved.grasps.is_empty());
    assert_eq!(solved.grasps[0].rank, 1);
    trigger.trigger();
    for h in handles {
        h.await.unwrap().unwrap();
    }
    bus.close().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn every_queryable_refuses_garbage_and_hostile_values_and_keeps_serving() {
    use rfa_shared::msg::{ErrorKind, ExecuteOutcome, ExecuteRequest, GraspStatus};
    let services = [ServiceName::Geometry, ServiceName::GraspSolver, ServiceName::CellSim, ServiceName::Sequencer];
    let (bus, trigger, handles) = in_process_cell(&services, |_| {}).await;
    let cell = bus.cell().clone();
    let t = Duration::from_secs(30);
    let robot = rfa_shared::ids::RobotId::new("robot-a").unwrap();
    let plate = PartId::new("plate").unwrap();
    let queryables = [
        keys::geometry_parts(&cell),
        keys::geometry_part(&cell, &plate),
        keys::grasp_solve(&cell),
        keys::robot_execute(&cell, &robot),
        keys::robot_move(&cell, &robot),
        keys::robot_release(&cell, &robot),
        keys::sequencer_run(&cell),
        keys::cell_description(&cell),
    ];
    // The read-only keys take an empty request and ignore fields they do not
    // know; every key that acts refuses them.
    let read_only = [&queryables[0], &queryables[1], &queryables[7]];
    for key in &queryables {
        let mut garbage = vec![&b"{not json"[..], b"[1,2,3]", b"\xff\xfe"];
        if !read_only.contains(&key) {
            garbage.push(b"{\"trial\": -1}");
        }
        for bytes in garbage {
            match bus.request_bytes::<Value>(key, bytes.to_vec(), t).await {
                Err(BusError::Remote { reply, .. }) => {
                    assert_eq!(reply.kind, ErrorKind::BadRequest, "{key}: {reply:?}")
                }
                other => panic!(
                    "{key} given {:?}: expected a bad-request reply, got {other:?}",
                    String::from_utf8_lossy(bytes)
                ),
            }
        }
    }
    // Well-formed but hostile: refused before any simulation, naming the field.
    let fixture = std::fs::read_to_string(
        std::path::Path::new(env!("CARGO_MANIFEST_DIR")).join("../../tests/fixtures/messages/execute-plate.json"),
    )
    .unwrap();
    let good: ExecuteRequest = serde_json::from_str(&fixture).unwrap();
    let mut hostile = good.clone();
    hostile.grasp.finger_radius_mm = 1e300;
    let e = bus.request::<_, ExecuteOutcome>(&keys::robot_execute(&cell, &robot), &hostile, t).await.unwrap_err();
    assert!(e.to_string().contains("finger_radius_mm"), "{e}");
    // Every service still serves.
    let parts: PartList = bus.request(&keys::geometry_parts(&cell), &serde_json::json!({}), t).await.unwrap();
    assert!(parts.parts.iter().any(|p| p.id == plate));
    let solved: SolveReply =
        bus.request(&keys::grasp_solve(&cell), &SolveRequest::new(plate.clone()), t).await.unwrap();
    assert!(!solved.grasps.is_empty());
    let held: ExecuteOutcome = bus.request(&keys::robot_execute(&cell, &robot), &good, t).await.unwrap();
    assert_eq!(held.status, GraspStatus::Held, "{:?}", held.status);
    let d: rfa_shared::msg::CellDescription =
        bus.request(&keys::cell_description(&cell), &serde_json::json!({}), t).await.unwrap();
    assert_eq!(d.cell, cell);
    trigger.trigger();
    for h in handles {
        h.await.unwrap().unwrap();
    }
    bus.close().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn a_part_edited_while_a_job_runs_leaves_that_job_on_its_version_and_the_next_job_gets_the_new_one() {
    use rfa_shared::msg::StatusMsg;
    let cfg = support::config_copy("part-edit", &[]);
    let journals = cfg.parent().unwrap().join("journals");
    let (root, dir) = (cfg.clone(), journals.clone());
    let (bus, trigger, handles) = in_process_cell(
        &[ServiceName::Geometry, ServiceName::GraspSolver, ServiceName::CellSim, ServiceName::Sequencer],
        move |c| {
            c.root = root;
            c.cell.cell.journal_dir = dir;
        },
    )
    .await;
    let statuses = bus.subscribe::<StatusMsg>(&keys::sequencer_status(bus.cell())).await.unwrap();
    let key = keys::sequencer_run(bus.cell());
    let run = |journal: &str, trials: u64| RunRequest {
        job: Some(JobId::new("plate-inside-out").unwrap()),
        trials: Some(trials),
        seed: Some(5),
        resume: false,
        journal: Some(journal.into()),
        force: false,
        request_id: None,
    };
    let t = Duration::from_secs(900);
    let first = {
        let (bus, key, req) = (bus.clone(), key.clone(), run("first.jsonl", 40));
        tokio::spawn(async move { bus.request::<_, Value>(&key, &req, t).await })
    };
    let part = |bus: Bus| async move {
        bus.request::<_, PartModel>(
            &keys::geometry_part(bus.cell(), &PartId::new("plate").unwrap()),
            &serde_json::json!({}),
            Duration::from_secs(30),
        )
        .await
        .unwrap()
        .version
    };
    let started = std::time::Instant::now();
    while !journals.join("first.jsonl").exists() {
        assert!(started.elapsed() < Duration::from_secs(120), "the first job never started");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    // Edited mid-job (a comment: the store re-imports on any change).
    let descriptor = cfg.join("parts/plate.toml");
    let text = std::fs::read_to_string(&descriptor).unwrap();
    std::fs::write(&descriptor, format!("{text}\n# edited while a job runs\n")).unwrap();
    let edited_at = std::time::Instant::now();
    while part(bus.clone()).await < 2 {
        assert!(edited_at.elapsed() < Duration::from_secs(30), "geometry never re-imported the edited part");
        tokio::time::sleep(Duration::from_millis(100)).await;
    }
    assert!(!first.is_finished(), "the first job ended before the part was re-imported: make it longer");
    let summary = first.await.unwrap().expect("the first job completes");
    assert_eq!(summary["trials"], 40, "{summary}");
    let second: Value = bus.request(&key, &run("second.jsonl", 3), t).await.unwrap();
    assert_eq!(second["trials"], 3, "{second}");
    // What each job solved, as its status said.
    let mut solved = Vec::new();
    while let Ok(Some(m)) = tokio::time::timeout(Duration::from_millis(200), statuses.recv()).await {
        if let Ok(m) = m.value {
            if m.state == rfa_shared::msg::JobState::Solving {
                solved.push(m.detail);
            }
        }
    }
    assert_eq!(solved, ["plate v1", "plate v2"], "one solve per job, each on the version it started with");
    trigger.trigger();
    for h in handles {
        h.await.unwrap().unwrap();
    }
    bus.close().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn the_sequencer_names_the_services_it_is_missing() {
    let (bus, trigger, handles) =
        in_process_cell(&[ServiceName::Sequencer, ServiceName::Geometry], |c| c.cell.cell.service_timeout_s = 1.0)
            .await;
    let e = bus
        .request::<_, Value>(
            &keys::sequencer_run(bus.cell()),
            &RunRequest {
                job: None,
                trials: Some(1),
                seed: None,
                resume: false,
                journal: None,
                force: false,
                request_id: None,
            },
            Duration::from_secs(30),
        )
        .await
        .unwrap_err()
        .to_string();
    assert!(e.contains("grasp-solver") && e.contains("cell-sim") && !e.contains("geometry,"), "{e}");
    trigger.trigger();
    for h in handles {
        h.await.unwrap().unwrap();
    }
    bus.close().await;
}

#[tokio::test(flavor = "multi_thread")]
async fn a_second_job_sent_while_one_runs_is_refused_at_once_naming_the_running_one() {
    let journals = std::env::temp_dir().join(format!("rfa-two-jobs-{}", std::process::id()));
    let dir = journals.clone();
    let (bus, trigger, handles) = in_process_cell(
        &[ServiceName::Geometry, ServiceName::GraspSolver, ServiceName::CellSim, ServiceName::Sequencer],
        move |c| c.cell.cell.journal_dir = dir,
    )
    .await;
    let key = keys::sequencer_run(bus.cell());
    let run = |job: &str, trials: u64, journal: &str| RunRequest {
        job: Some(JobId::new(job).unwrap()),
        trials: Some(trials),
        seed: Some(3),
        resume: false,
        journal: Some(journal.into()),
        force: false,
        request_id: None,
    };
    let first = {
        let (bus, key, req) = (bus.clone(), key.clone(), run("plate-inside-out", 30, "first.jsonl"));
        tokio::spawn(async move { bus.request::<_, Value>(&key, &req, Duration::from_secs(900)).await })
    };
    // The journal appears once the job has its grasp, before its first trial.
    let started = std::time::Instant::now();
    while !journals.join("first.jsonl").exists() {
        assert!(started.elapsed() < Duration::from_secs(120), "the first job never started");
        tokio::time::sleep(Duration::from_millis(20)).await;
    }
    let e = bus
        .request::<_, Value>(&key, &run("bracket-inside-out", 1, "second.jsonl"), Duration::from_secs(900))
        .await
        .unwrap_err();
    // Refused while the first still runs, not queued behind it.
    assert!(!first.is_finished(), "the second job's answer came only after the first job ended: {e}");
    match &e {
        BusError::Remote { reply, .. } => {
            assert_eq!(reply.kind, rfa_shared::msg::ErrorKind::Unavailable, "{reply:?}");
            for named in ["plate-inside-out", "first.jsonl", "bracket-inside-out"] {
                assert!(reply.message.contains(named), "{named} not in: {}", reply.message);
            }
        }
        other => panic!("expected an error reply, got {other}"),
    }
    assert!(!journals.join("second.jsonl").exists(), "the refused job wrote a journal");
    let summary = first.await.unwrap().expect("the first job completes");
    assert_eq!(summary["trials"], 30, "{summary}");
    trigger.trigger();
    for h in handles {
        h.await.unwrap().unwrap();
    }
    bus.close().await;
    std::fs::remove_dir_all(&journals).ok();
}

#[test]
fn a_part_from_a_dxf_flat_pattern_is_solved_and_simulated_end_to_end() {
    let dir = std::env::temp_dir().join(format!("rfa-dxf-e2e-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let journal = dir.join("j.jsonl");
    let out = rfa_run(&config_dir(), &["--job", "cover-inside-out", "--trials", "10", "--json"])
        .arg("--journal")
        .arg(&journal)
        .output_within(COMMAND_LIMIT);
    let v = json_stdout(&out);
    assert_eq!((v["part"].as_str(), v["trials"].as_u64()), (Some("cover"), Some(10)), "{v}");
    // The cover's grasp wedges every finger in a corner of the cut-out (its
    // 1 mm fillets are smaller than the 3 mm fingers): the prediction says
    // it locates, and the simulation agrees on every trial.
    let predicted = &v["predicted"][0];
    assert!(predicted["predicted_error_p99_mm"].as_f64().unwrap() <= 0.1, "{v}");
    assert_eq!(v["successes"].as_u64(), Some(10), "{v}");
    assert!(out.status.success(), "{v}");
    assert!(v["max_final_error_mm"].as_f64().unwrap() <= v["tolerance_mm"].as_f64().unwrap(), "{v}");
    std::fs::remove_dir_all(&dir).ok();
}

/// A copy of the shipped configuration with `job`'s file edited.
fn config_with_job_edit(name: &str, job: &str, from: &str, to: &str) -> std::path::PathBuf {
    let dir = std::env::temp_dir().join(format!("rfa-{name}-{}", std::process::id())).join("cell-config");
    for sub in ["parts", "jobs"] {
        std::fs::create_dir_all(dir.join(sub)).unwrap();
        for e in std::fs::read_dir(config_dir().join(sub)).unwrap() {
            let p = e.unwrap().path();
            std::fs::copy(&p, dir.join(sub).join(p.file_name().unwrap())).unwrap();
        }
    }
    std::fs::copy(config_dir().join("cell.toml"), dir.join("cell.toml")).unwrap();
    let path = dir.join("jobs").join(format!("{job}.toml"));
    let text = std::fs::read_to_string(&path).unwrap();
    assert!(text.contains(from), "{job}.toml has no {from:?}");
    std::fs::write(&path, text.replace(from, to)).unwrap();
    dir
}

#[test]
fn a_job_the_cell_cannot_locate_is_refused_before_its_first_trial() {
    // The cover's grasp is predicted to 0.07 mm at 99 %: a 0.01 mm
    // tolerance cannot be met, and the job must say so before any robot
    // moves, with the changes it checked.
    let cfg = config_with_job_edit("refuse", "cover-inside-out", "tolerance_mm = 0.1", "tolerance_mm = 0.01");
    let journal = cfg.parent().unwrap().join("j.jsonl");
    let out = rfa_run(&cfg, &["--job", "cover-inside-out", "--trials", "3", "--json"])
        .arg("--journal")
        .arg(&journal)
        .output_within(COMMAND_LIMIT);
    let v = json_stdout(&out);
    assert!(!out.status.success(), "{v}");
    assert_eq!(v["status"].as_str(), Some("failed"), "{v}");
    let error = v["error"].as_str().unwrap();
    for words in [
        "cannot locate cover within 0.01 mm",
        "no trial was run",
        "predicted 99 % error",
        "--force",
        "gripper.finger_radius_mm",
    ] {
        assert!(error.contains(words), "{words:?} missing from: {error}");
    }
    let trials =
        std::fs::read_to_string(&journal).unwrap_or_default().lines().filter(|l| l.contains("\"trial\"")).count();
    assert_eq!(trials, 0, "a refused job ran trials");
    // --force runs it anyway, and reports what happened.
    let out = rfa_run(&cfg, &["--job", "cover-inside-out", "--trials", "3", "--json", "--force"])
        .arg("--journal")
        .arg(&journal)
        .output_within(COMMAND_LIMIT);
    let v = json_stdout(&out);
    assert_eq!(v["trials"].as_u64(), Some(3), "{v}");
    std::fs::remove_dir_all(cfg.parent().unwrap()).ok();
}

#[test]
fn a_table_printed_into_a_closed_pipe_ends_quietly() {
    // `rfa solve plate | head -1`, with the reader gone before the first
    // line: every write meets a closed pipe.
    let (reader, writer) = std::io::pipe().unwrap();
    drop(reader);
    let out = rfa()
        .args(["solve", "plate", "--config"])
        .arg(config_dir())
        .stdout(writer)
        .stderr(Stdio::piped())
        .output()
        .unwrap();
    let stderr = String::from_utf8_lossy(&out.stderr);
    assert!(!stderr.contains("panicked"), "{stderr}");
    assert!(out.status.success(), "exit {:?}: {stderr}", out.status);
}

#[test]
fn an_offline_solve_streamed_to_rerun_shows_the_part_its_centre_curves_and_the_grasps() {
    let dir = std::env::temp_dir().join(format!("rfa-solve-rrd-{}", std::process::id()));
    std::fs::create_dir_all(&dir).unwrap();
    let rrd = dir.join("solve.rrd");
    let out = rfa()
        .args(["solve", "plate", "--rerun", "save"])
        .arg(&rrd)
        .arg("--config")
        .arg(config_dir())
        .output_within(COMMAND_LIMIT);
    assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
    let strips = rfa_monitor::readback::entities_with(&rrd, "LineStrips3D:strips").unwrap();
    for e in ["part", "centre_curves", "candidates", "chosen"] {
        assert!(strips.contains(&format!("/plans/plate/{e}")), "no {e} in {strips:?}");
    }
    std::fs::remove_dir_all(&dir).ok();
}

/// The trials of a journal's `grasp` lines, in file order; panics on a
/// line that is not JSON (a torn line left in the file).
fn grasp_trials(journal: &std::path::Path) -> Vec<u64> {
    std::fs::read_to_string(journal)
        .unwrap()
        .lines()
        .map(|l| serde_json::from_str::<Value>(l).unwrap_or_else(|e| panic!("unreadable journal line ({e}): {l}")))
        .filter_map(|v| v.get("grasp").and_then(|g| g["trial"].as_u64()))
        .collect()
}

#[test]
fn a_journal_write_that_fails_stops_the_job_with_a_clear_error_and_loses_no_recorded_trial() {
    // The journal on a 24 KiB tmpfs in a mount namespace of the test's own:
    // the disk fills after a few trials. The tmpfs goes with the namespace,
    // so the script copies out what the job left.
    let dir = support::temp_dir("journal-full");
    let (mnt, out) = (dir.join("full"), dir.join("out"));
    std::fs::create_dir_all(&mnt).unwrap();
    std::fs::create_dir_all(&out).unwrap();
    let script = r#"mount -t tmpfs -o size=24k tmpfs "$1" || exit 90
"$2" run --listen tcp/127.0.0.1:0 --config "$3" --job plate-inside-out --trials 200 --journal "$1/j.jsonl" --json >"$4/stdout" 2>"$4/stderr"
echo $? >"$4/rc"
cp "$1/j.jsonl" "$4/j.jsonl""#;
    let ran = std::process::Command::new("unshare")
        .args(["-m", "sh", "-c", script, "sh"])
        .arg(&mnt)
        .arg(env!("CARGO_BIN_EXE_rfa"))
        .arg(config_dir())
        .arg(&out)
        .output_within(COMMAND_LIMIT);
    assert!(ran.status.success(), "the mount namespace could not be set up: {}", String::from_utf8_lossy(&ran.stderr));
    let rc: i32 = std::fs::read_to_string(out.join("rc")).unwrap().trim().parse().unwrap();
    let said =
        std::fs::read_to_string(out.join("stderr")).unwrap() + &std::fs::read_to_string(out.join("stdout")).unwrap();
    assert_ne!(rc, 0, "the job went on with a full disk: {said}");
    for named in ["j.jsonl", "No space left on device", "--resume"] {
        assert!(said.contains(named), "{named} not in: {said}");
    }
    // Every whole line is a record; at most the last, cut short by the full
    // disk, is not.
    let text = std::fs::read_to_string(out.join("j.jsonl")).unwrap();
    let recorded: Vec<u64> = text
        .split_inclusive('\n')
        .filter(|l| l.ends_with('\n'))
        .map(|l| serde_json::from_str::<Value>(l).unwrap_or_else(|e| panic!("a whole line does not parse ({e}): {l}")))
        .filter_map(|v| v.get("grasp").and_then(|g| g["trial"].as_u64()))
        .collect();
    assert!(recorded.len() >= 2 && recorded.len() < 200, "{recorded:?}");
    assert_eq!(recorded, (0..recorded.len() as u64).collect::<Vec<_>>());
    // Resumed on a disk with room: the recorded trials are kept, not run again.
    let journal = dir.join("j.jsonl");
    std::fs::copy(out.join("j.jsonl"), &journal).unwrap();
    let more = (recorded.len() + 2).to_string();
    let resumed = rfa_run(&config_dir(), &["--job", "plate-inside-out", "--trials", &more, "--json", "--resume"])
        .arg("--journal")
        .arg(&journal)
        .output_within(COMMAND_LIMIT);
    assert!(resumed.status.success(), "{}", String::from_utf8_lossy(&resumed.stderr));
    assert_eq!(grasp_trials(&journal), (0..recorded.len() as u64 + 2).collect::<Vec<_>>());
    std::fs::remove_dir_all(&dir).ok();
}

#[test]
fn a_torn_last_journal_line_is_cut_off_on_resume_and_no_trial_is_lost_or_repeated() {
    let dir = support::temp_dir("torn");
    let journal = dir.join("plate.jsonl");
    let run = |trials: &str, resume: bool| {
        let mut c = rfa_run(&config_dir(), &["--job", "plate-inside-out", "--trials", trials, "--json"]);
        c.arg("--journal").arg(&journal);
        if resume {
            c.arg("--resume");
        }
        let out = c.output_within(COMMAND_LIMIT);
        assert!(out.status.success(), "{}", String::from_utf8_lossy(&out.stderr));
        json_stdout(&out)
    };
    run("3", false);
    assert_eq!(grasp_trials(&journal), [0, 1, 2]);
    // A kill in the middle of writing trial 2's line leaves its first half,
    // without a newline.
    let text = std::fs::read_to_string(&journal).unwrap();
    let last_start = text.trim_end().rfind('\n').unwrap() + 1;
    let torn = &text[..last_start + (text.len() - last_start) / 2];
    assert!(!torn.ends_with('\n'));
    std::fs::write(&journal, torn).unwrap();
    let summary = run("5", true);
    assert_eq!(summary["trials"], 5, "{summary}");
    // Trial 2 run again (its line was lost), then 3 and 4; each once, and
    // every line whole.
    assert_eq!(grasp_trials(&journal), [0, 1, 2, 3, 4]);
    std::fs::remove_dir_all(&dir).ok();
}
