//! Echo server of the bus benchmark: the same small request answered once
//! through the contract's typed layer ([`rfa_shared::bus::Bus::serve`]) and
//! once by a bare zenoh queryable on a session of its own, configured as the
//! bus's are ([`BusConfig::zenoh_config`]), so the layer's own cost is visible.

use rfa_shared::bus::{Bus, BusConfig, Mode, ShutdownTrigger};
use rfa_shared::CellId;
use serde::{Deserialize, Serialize};
use tokio::io::AsyncReadExt;

pub const TYPED_KEY: &str = "rfa/v1/bench/echo/typed";
pub const BARE_KEY: &str = "rfa/v1/bench/echo/bare";

#[derive(Debug, Clone, Serialize, Deserialize)]
pub struct Echo {
    pub data: String,
}

/// Serves the typed echo key on `listen` and the bare one on `listen_bare`
/// until stdin closes.
pub async fn echo_server(listen: String, listen_bare: String) -> anyhow::Result<()> {
    let bus = Bus::open(
        CellId::new("bench")?,
        &BusConfig { mode: Mode::Peer, listen: vec![listen], connect: vec![], ..Default::default() },
    )
    .await?;
    let bare_config = BusConfig { mode: Mode::Peer, listen: vec![listen_bare], connect: vec![], ..Default::default() }
        .zenoh_config()?;
    let bare_session = zenoh::open(bare_config).await.map_err(|e| anyhow::anyhow!("{e}"))?;
    let (trigger, shutdown) = ShutdownTrigger::new();
    let typed = bus.serve(TYPED_KEY, |_k, req: Echo| async move { Ok(req) }, shutdown.clone()).await?;
    let bare = bare_session.declare_queryable(BARE_KEY).await.map_err(|e| anyhow::anyhow!("{e}"))?;
    let bare_task = tokio::spawn(async move {
        while let Ok(q) = bare.recv_async().await {
            let payload = q.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
            let _ = q.reply(BARE_KEY, payload).await;
        }
    });
    println!("ready");
    let mut buf = [0u8; 64];
    let mut stdin = tokio::io::stdin();
    while stdin.read(&mut buf).await.map(|n| n > 0).unwrap_or(false) {}
    trigger.trigger();
    let _ = typed.await;
    bare_task.abort();
    bus.close().await;
    let _ = bare_session.close().await;
    Ok(())
}
