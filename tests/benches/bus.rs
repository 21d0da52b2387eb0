//! Bus benchmark: round trip of a small request/reply between two processes
//! over loopback, through the contract's typed layer and through a bare
//! zenoh get of the same payload (a session of its own, set up as the bus's),
//! side by side. Run with `cargo bench`;
//! results go in docs/performance.md.

use rfa_cell::bench::{Echo, BARE_KEY, TYPED_KEY};
use rfa_shared::bus::{Bus, BusConfig, Mode};
use rfa_shared::CellId;
use std::io::{BufRead, BufReader};
use std::process::{Command, Stdio};
use std::time::{Duration, Instant};

fn percentile(sorted: &[f64], p: f64) -> f64 {
    sorted[((sorted.len() - 1) as f64 * p).round() as usize]
}

fn main() {
    // `cargo bench` passes --bench; `cargo test --benches` would pass nothing
    // useful: either way run the measurement once.
    let free_endpoint = || {
        let port = std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port();
        format!("tcp/127.0.0.1:{port}")
    };
    let (ep, ep_bare) = (free_endpoint(), free_endpoint());
    let mut server = Command::new(env!("CARGO_BIN_EXE_rfa"))
        .args(["bench-echo", "--listen", &ep, "--listen-bare", &ep_bare])
        .stdin(Stdio::piped())
        .stdout(Stdio::piped())
        .spawn()
        .expect("start rfa bench-echo");
    let mut line = String::new();
    BufReader::new(server.stdout.take().unwrap()).read_line(&mut line).unwrap();
    assert_eq!(line.trim(), "ready");
    let rt = tokio::runtime::Builder::new_multi_thread().enable_all().build().unwrap();
    rt.block_on(async {
        let bus = Bus::open(
            CellId::new("bench").unwrap(),
            &BusConfig { mode: Mode::Peer, listen: vec![], connect: vec![ep], ..Default::default() },
        )
        .await
        .unwrap();
        let bare_config = BusConfig { mode: Mode::Peer, listen: vec![], connect: vec![ep_bare], ..Default::default() }
            .zenoh_config()
            .unwrap();
        let bare_session = zenoh::open(bare_config).await.unwrap();
        let req = Echo { data: "x".repeat(64) };
        let payload = serde_json::to_vec(&req).unwrap();
        let t = Duration::from_secs(5);
        // Wait for the route, then warm up.
        for _ in 0..200 {
            let bare_routed = match bare_session.get(BARE_KEY).payload(payload.clone()).timeout(t).await {
                Ok(replies) => replies.recv_async().await.is_ok_and(|r| r.result().is_ok()),
                Err(_) => false,
            };
            if bare_routed && bus.request::<_, Echo>(TYPED_KEY, &req, t).await.is_ok() {
                break;
            }
            tokio::time::sleep(Duration::from_millis(20)).await;
        }
        let n = 2000;
        let mut typed = Vec::with_capacity(n);
        let mut bare = Vec::with_capacity(n);
        for i in 0..(2 * n + 200) {
            // Interleave the two so that drift affects both alike.
            let warm = i < 200;
            if i % 2 == 0 {
                let s = Instant::now();
                let r: Echo = bus.request(TYPED_KEY, &req, t).await.unwrap();
                assert_eq!(r.data.len(), 64);
                if !warm {
                    typed.push(s.elapsed().as_secs_f64() * 1e6);
                }
            } else {
                let s = Instant::now();
                let replies = bare_session.get(BARE_KEY).payload(payload.clone()).timeout(t).await.unwrap();
                let reply = replies.recv_async().await.unwrap();
                assert_eq!(reply.result().unwrap().payload().len(), payload.len());
                if !warm {
                    bare.push(s.elapsed().as_secs_f64() * 1e6);
                }
            }
        }
        typed.sort_by(f64::total_cmp);
        bare.sort_by(f64::total_cmp);
        println!(
            "bus round trip, {}-byte JSON payload, two processes over loopback, {} samples each",
            payload.len(),
            typed.len()
        );
        println!("{:<28} {:>10} {:>10} {:>10}", "", "p50 (us)", "p90 (us)", "p99 (us)");
        for (name, v) in [("bare zenoh get", &bare), ("typed Bus::request", &typed)] {
            println!(
                "{:<28} {:>10.1} {:>10.1} {:>10.1}",
                name,
                percentile(v, 0.5),
                percentile(v, 0.9),
                percentile(v, 0.99)
            );
        }
        println!("ratio typed / bare (p50): {:.3}", percentile(&typed, 0.5) / percentile(&bare, 0.5));
        bus.close().await;
        let _ = bare_session.close().await;
    });
    drop(server.stdin.take());
    let _ = server.wait();
}
