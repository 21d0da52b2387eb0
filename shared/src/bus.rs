//! The bus: a small, typed layer over Zenoh.
//!
//! Entry points:
//! - [`BusConfig`] + [`Bus::open`]: a session (peer, client or router mode,
//!   multicast scouting always off, explicit endpoints);
//! - [`Bus::put`] / [`Bus::subscribe`]: typed JSON publish / subscribe;
//! - [`Bus::serve`] / [`Bus::request`]: typed request / reply with timeout;
//!   a malformed request gets an [`ErrorReply`] and the service keeps serving;
//! - [`Bus::declare_alive`] / [`Bus::wait_for`]: liveliness tokens, and waiting
//!   for the services a job needs with an error naming the missing ones.
//!
//! Results and state are published with `CongestionControl::Block`: zenoh's
//! default drops messages under load, and a dropped trial result is a lost
//! measurement.

use crate::ids::{CellId, ServiceName};
use crate::keys;
use crate::msg::{decode, ErrorReply};
use serde::{de::DeserializeOwned, Serialize};
use std::collections::BTreeSet;
use std::future::Future;
use std::path::{Path, PathBuf};
use std::sync::Arc;
use std::time::{Duration, Instant};
use tokio::sync::watch;
use zenoh::bytes::Encoding;
use zenoh::qos::CongestionControl;
use zenoh::sample::SampleKind;
use zenoh::Session;

#[derive(Debug, Clone, Copy, PartialEq, Eq, Default)]
pub enum Mode {
    #[default]
    Peer,
    Client,
    Router,
}

impl Mode {
    /// The name zenoh's configuration gives the mode.
    pub fn as_str(self) -> &'static str {
        match self {
            Mode::Peer => "peer",
            Mode::Client => "client",
            Mode::Router => "router",
        }
    }
}

/// A query answered by nobody faster than this found no queryable ...
const NO_ROUTE_QUICK: Duration = Duration::from_millis(200);
/// ... and is asked again, every `NO_ROUTE_RETRY`, for this long at most.
const NO_ROUTE_GRACE: Duration = Duration::from_secs(5);
const NO_ROUTE_RETRY: Duration = Duration::from_millis(50);
/// A query that ends this long or more before its timeout without an
/// answer is [`BusError::Gone`], not a timeout.
const GONE_MARGIN: Duration = Duration::from_secs(1);

/// How to open a session. Endpoints are zenoh locators such as
/// `tcp/127.0.0.1:7447` or `tls/router.plant:7447`.
#[derive(Debug, Clone, Default)]
pub struct BusConfig {
    /// The mode when no [`BusConfig::files`] are given; a file's own `mode`
    /// wins over it (a service may run as a router's client).
    pub mode: Mode,
    /// Endpoints to listen on; when given, they replace the file's.
    pub listen: Vec<String>,
    /// Endpoints to connect to; when given, they replace the file's.
    pub connect: Vec<String>,
    /// How long opening waits for a first link to a `connect` endpoint
    /// before it fails with [`BusError::NotConnected`]; `None`: forever,
    /// retrying (a service of a compose deployment waits for its router).
    pub connect_timeout: Option<Duration>,
    /// Zenoh configuration files (such as those of `cell-config/zenoh/`)
    /// the session starts from: its mode, credentials
    /// (`transport/auth/usrpwd`), TLS (`transport/link/tls`) and access
    /// control. The first is a whole configuration (JSON5 or YAML); each
    /// further one (JSON5) overlays the settings it names, so that TLS can
    /// be added to any role's file (`cell-config/zenoh/tls/`). Relative
    /// paths in a file are taken from that file's directory.
    pub files: Vec<PathBuf>,
}

/// The settings of a zenoh configuration that name files: relative ones
/// are resolved against the configuration file's directory, so that a
/// config directory can be copied or mounted anywhere.
const FILE_SETTINGS: [&str; 6] = [
    "transport/auth/usrpwd/dictionary_file",
    "transport/link/tls/root_ca_certificate",
    "transport/link/tls/listen_private_key",
    "transport/link/tls/listen_certificate",
    "transport/link/tls/connect_private_key",
    "transport/link/tls/connect_certificate",
];

impl BusConfig {
    /// The zenoh configuration [`Bus::open`] opens its session with.
    ///
    /// Behavior: starts from [`BusConfig::files`] when given (else zenoh's
    /// defaults in [`BusConfig::mode`]); multicast scouting is always off,
    /// so nothing outside the given endpoints is contacted. A peer or router
    /// without `listen` endpoints listens on `tcp/127.0.0.1:0` (loopback,
    /// any free port), never on all interfaces. With `connect` endpoints the
    /// session keeps retrying them instead of failing at start.
    ///
    /// Returns the configuration, for tools that need a bare zenoh session
    /// set up as the cell's are (the bus benchmark's baseline), or
    /// [`BusError::Endpoint`] for an endpoint that is not a locator, or
    /// [`BusError::ConfigFile`] for a file zenoh cannot read.
    pub fn zenoh_config(&self) -> Result<zenoh::Config, BusError> {
        let (mut c, mode) = match self.files.split_first() {
            Some((path, overlays)) => {
                let mut c = load_config_file(path)?;
                for overlay in overlays {
                    apply_overlay(&mut c, overlay)?;
                }
                let mode = mode_of(&c).unwrap_or(Mode::Peer);
                (c, mode)
            }
            None => {
                let mut c = zenoh::Config::default();
                c.insert_json5("mode", &format!("\"{}\"", self.mode.as_str())).map_err(zerr)?;
                (c, self.mode)
            }
        };
        let set = |c: &mut zenoh::Config, k: &str, v: String| c.insert_json5(k, &v).map_err(zerr);
        set(&mut c, "scouting/multicast/enabled", "false".into())?;
        for ep in self.listen.iter().chain(self.connect.iter()) {
            check_endpoint(ep)?;
        }
        let file_listen = endpoints_of(&c, "listen/endpoints", mode);
        let listen = if !self.listen.is_empty() {
            self.listen.clone()
        } else if file_listen.is_empty() && mode != Mode::Client {
            vec!["tcp/127.0.0.1:0".to_string()]
        } else {
            file_listen
        };
        set(&mut c, "listen/endpoints", serde_json::to_string(&listen).unwrap())?;
        let connect =
            if self.connect.is_empty() { endpoints_of(&c, "connect/endpoints", mode) } else { self.connect.clone() };
        set(&mut c, "connect/endpoints", serde_json::to_string(&connect).unwrap())?;
        if !connect.is_empty() {
            // Without a bound, keep retrying the router instead of failing at
            // start: services of a compose deployment come up in any order.
            // The bound is for the first link only: zenoh reconnects a
            // session that lost its router without one.
            let timeout_ms = self.connect_timeout.map(|t| t.as_millis() as i64).unwrap_or(-1);
            set(&mut c, "connect/timeout_ms", timeout_ms.to_string())?;
            set(&mut c, "connect/exit_on_failure", self.connect_timeout.is_some().to_string())?;
        }
        Ok(c)
    }
}

/// Reads a zenoh configuration file and resolves its relative file paths.
fn load_config_file(path: &Path) -> Result<zenoh::Config, BusError> {
    let bad = |message: String| BusError::ConfigFile { path: path.to_path_buf(), message };
    if !path.is_file() {
        return Err(bad("no such file".into()));
    }
    let mut c = zenoh::Config::from_file(path).map_err(|e| bad(e.to_string()))?;
    for key in FILE_SETTINGS {
        let Ok(value) = c.get_json(key) else { continue };
        let Ok(serde_json::Value::String(file)) = serde_json::from_str::<serde_json::Value>(&value) else { continue };
        let resolved = resolve_file_setting(path, key, &file)?;
        c.insert_json5(key, &serde_json::to_string(&resolved).unwrap()).map_err(|e| bad(format!("{key}: {e}")))?;
    }
    Ok(c)
}

/// The file that setting `key` of the configuration file `config_file`
/// names: a relative name taken from that file's directory; it must exist.
fn resolve_file_setting(config_file: &Path, key: &str, file: &str) -> Result<String, BusError> {
    let resolved = config_file.parent().unwrap_or(Path::new(".")).join(file);
    if !resolved.is_file() {
        return Err(BusError::ConfigFile {
            path: config_file.to_path_buf(),
            message: format!("{key} names {}, which does not exist", resolved.display()),
        });
    }
    Ok(resolved.to_string_lossy().into_owned())
}

/// The mode a zenoh configuration sets, if any (`None`: unset or not one
/// of ours).
pub fn mode_of(c: &zenoh::Config) -> Option<Mode> {
    match c.get_json("mode").ok()?.trim_matches('"') {
        "client" => Some(Mode::Client),
        "router" => Some(Mode::Router),
        "peer" => Some(Mode::Peer),
        _ => None,
    }
}

/// Sets every leaf setting of the JSON5 file `path` on `c` (objects are
/// merged, anything else replaces), its relative file names resolved
/// against its directory.
fn apply_overlay(c: &mut zenoh::Config, path: &Path) -> Result<(), BusError> {
    let bad = |message: String| BusError::ConfigFile { path: path.to_path_buf(), message };
    let text = std::fs::read_to_string(path).map_err(|e| bad(e.to_string()))?;
    let value: serde_json::Value = json5::from_str(&text).map_err(|e| bad(format!("not JSON5: {e}")))?;
    let mut leaves = Vec::new();
    fn walk(prefix: &str, v: &serde_json::Value, out: &mut Vec<(String, serde_json::Value)>) {
        match v {
            serde_json::Value::Object(fields) => {
                for (k, v) in fields {
                    let key = if prefix.is_empty() { k.clone() } else { format!("{prefix}/{k}") };
                    walk(&key, v, out);
                }
            }
            other => out.push((prefix.to_string(), other.clone())),
        }
    }
    walk("", &value, &mut leaves);
    for (key, mut v) in leaves {
        if let (true, serde_json::Value::String(file)) = (FILE_SETTINGS.contains(&key.as_str()), &v) {
            v = serde_json::Value::String(resolve_file_setting(path, &key, file)?);
        }
        c.insert_json5(&key, &v.to_string()).map_err(|e| bad(format!("{key}: {e}")))?;
    }
    Ok(())
}

/// The endpoints a configuration lists under `key` for `mode` (zenoh lets
/// a file give one list, or one per mode).
fn endpoints_of(c: &zenoh::Config, key: &str, mode: Mode) -> Vec<String> {
    let Some(value) = c.get_json(key).ok().and_then(|v| serde_json::from_str::<serde_json::Value>(&v).ok()) else {
        return Vec::new();
    };
    let list = match &value {
        serde_json::Value::Object(per_mode) => per_mode.get(mode.as_str()).cloned().unwrap_or_default(),
        other => other.clone(),
    };
    serde_json::from_value(list).unwrap_or_default()
}

#[derive(Debug, thiserror::Error)]
pub enum BusError {
    #[error("zenoh: {0}")]
    Zenoh(String),
    #[error("invalid endpoint {endpoint:?}: {message} (expected e.g. tcp/127.0.0.1:7447)")]
    Endpoint { endpoint: String, message: String },
    #[error("no reply on {key} within {timeout_s:.1} s (is the service that serves it running?)")]
    Timeout { key: String, timeout_s: f64 },
    /// The query ended well before its timeout with no answer: nobody
    /// serves the key now (the service is not running, or it stopped, was
    /// killed or lost its network while working on the query).
    #[error("no reply on {key}: the query ended after {after_s:.1} s unanswered (the service that serves it is not running, or it stopped or was cut off while working on it)")]
    Gone { key: String, after_s: f64 },
    #[error("{key} answered with an error ({}): {}", .reply.kind, .reply.message)]
    Remote { key: String, reply: ErrorReply },
    #[error("reply on {key} could not be read: {message}")]
    BadReply { key: String, message: String },
    #[error("services not alive after {timeout_s:.1} s: {} (start them, or raise cell.service_timeout_s in cell.toml)", .missing.join(", "))]
    MissingServices { missing: Vec<String>, timeout_s: f64 },
    #[error("cannot encode message: {0}")]
    Encode(String),
    /// A session with a [`BusConfig::connect_timeout`] made no link in time.
    #[error("not connected to the cell after {timeout_s:.1} s: its router (or `rfa up`) is not running or not reachable at the --connect endpoint, or it refused this client's credentials (transport/auth/usrpwd, or the TLS certificates, of the --zenoh-config files; the router's log names the refusal)")]
    NotConnected { timeout_s: f64 },
    /// A zenoh configuration file ([`BusConfig::files`]) is missing, not
    /// JSON5/YAML, or names a file that is not there.
    #[error("zenoh configuration {}: {message} (the files of cell-config/zenoh/ are the examples; docs/deployment.md)", .path.display())]
    ConfigFile { path: PathBuf, message: String },
}

/// An error reply's payload: the service's [`ErrorReply`], or zenoh's own
/// text wrapped as `failed`.
fn error_reply(bytes: &[u8]) -> ErrorReply {
    serde_json::from_slice(bytes).unwrap_or_else(|_| ErrorReply::failed(String::from_utf8_lossy(bytes).into_owned()))
}

fn zerr(e: impl std::fmt::Display) -> BusError {
    BusError::Zenoh(e.to_string())
}

/// A shutdown signal shared by every task of a process.
#[derive(Clone)]
pub struct Shutdown(watch::Receiver<bool>);

/// The sending half of [`Shutdown`].
pub struct ShutdownTrigger(watch::Sender<bool>);

impl ShutdownTrigger {
    pub fn new() -> (ShutdownTrigger, Shutdown) {
        let (tx, rx) = watch::channel(false);
        (ShutdownTrigger(tx), Shutdown(rx))
    }
    pub fn trigger(&self) {
        let _ = self.0.send(true);
    }
}

impl Shutdown {
    /// Resolves once shutdown was triggered (or its trigger dropped).
    pub async fn wait(&mut self) {
        while !*self.0.borrow() {
            if self.0.changed().await.is_err() {
                return;
            }
        }
    }
    pub fn is_triggered(&self) -> bool {
        *self.0.borrow()
    }
}

/// A zenoh session bound to one cell.
#[derive(Clone)]
pub struct Bus {
    session: Session,
    cell: CellId,
}

/// A received publication: its key and the decoded payload, or why it could
/// not be decoded (the subscriber keeps running either way).
pub struct Received<T> {
    pub key: String,
    pub value: Result<T, ErrorReply>,
}

/// A typed subscription.
pub struct Subscription<T> {
    inner: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
    _t: std::marker::PhantomData<T>,
}

impl<T: DeserializeOwned> Subscription<T> {
    /// Next publication; `None` when the session closed.
    pub async fn recv(&self) -> Option<Received<T>> {
        let sample = self.inner.recv_async().await.ok()?;
        let key = sample.key_expr().as_str().to_string();
        let value = decode(&sample.payload().to_bytes());
        Some(Received { key, value })
    }
}

/// The raw form of a subscription: key and bytes, for bridges (the monitor).
pub struct RawSubscription {
    inner: zenoh::pubsub::Subscriber<zenoh::handlers::FifoChannelHandler<zenoh::sample::Sample>>,
}

impl RawSubscription {
    pub async fn recv(&self) -> Option<(String, Vec<u8>)> {
        let sample = self.inner.recv_async().await.ok()?;
        Some((sample.key_expr().as_str().to_string(), sample.payload().to_bytes().into_owned()))
    }
}

impl Bus {
    /// Opens a session configured by [`BusConfig::zenoh_config`] (which
    /// says what is listened on and contacted).
    pub async fn open(cell: CellId, cfg: &BusConfig) -> Result<Bus, BusError> {
        let c = cfg.zenoh_config()?;
        let session = zenoh::open(c).await.map_err(|e| match cfg.connect_timeout {
            // With a bound, a failed open is a first link that did not come up.
            Some(t) if !cfg.connect.is_empty() || !cfg.files.is_empty() => {
                tracing::debug!("zenoh open: {e}");
                BusError::NotConnected { timeout_s: t.as_secs_f64() }
            }
            _ => zerr(e),
        })?;
        Ok(Bus { session, cell })
    }

    pub fn cell(&self) -> &CellId {
        &self.cell
    }

    pub async fn close(self) {
        let _ = self.session.close().await;
    }

    /// Publishes `value` as JSON, blocking rather than dropping under load.
    pub async fn put<T: Serialize>(&self, key: &str, value: &T) -> Result<(), BusError> {
        let bytes = serde_json::to_vec(value).map_err(|e| BusError::Encode(e.to_string()))?;
        self.session
            .put(key, bytes)
            .encoding(Encoding::APPLICATION_JSON)
            .congestion_control(CongestionControl::Block)
            .await
            .map_err(zerr)
    }

    pub async fn subscribe<T: DeserializeOwned>(&self, key: &str) -> Result<Subscription<T>, BusError> {
        let inner = self.session.declare_subscriber(key.to_string()).await.map_err(zerr)?;
        Ok(Subscription { inner, _t: std::marker::PhantomData })
    }

    pub async fn subscribe_raw(&self, key: &str) -> Result<RawSubscription, BusError> {
        let inner = self.session.declare_subscriber(key.to_string()).await.map_err(zerr)?;
        Ok(RawSubscription { inner })
    }

    /// Sends `request` to the queryable on `key` and decodes its reply.
    ///
    /// Returns: the reply, [`BusError::Remote`] when the service answered
    /// with an error, [`BusError::Timeout`] when nobody answered in time.
    pub async fn request<Req: Serialize, Rep: DeserializeOwned>(
        &self,
        key: &str,
        request: &Req,
        timeout: Duration,
    ) -> Result<Rep, BusError> {
        let bytes = serde_json::to_vec(request).map_err(|e| BusError::Encode(e.to_string()))?;
        self.request_bytes(key, bytes, timeout).await
    }

    /// [`Bus::request`] with a raw payload (tests send malformed ones).
    pub async fn request_bytes<Rep: DeserializeOwned>(
        &self,
        key: &str,
        payload: Vec<u8>,
        timeout: Duration,
    ) -> Result<Rep, BusError> {
        // A query that finds no queryable ends at once. Right after a peer
        // joins, its declarations may still be on their way: such a quick
        // "nobody answered" is retried for a short grace period.
        let started = std::time::Instant::now();
        // A query that ends well before its timeout without an answer lost
        // its queryable on the way: say so, not "no reply within <timeout>".
        let ended = |started: std::time::Instant| {
            if started.elapsed() + GONE_MARGIN < timeout {
                BusError::Gone { key: key.to_string(), after_s: started.elapsed().as_secs_f64() }
            } else {
                BusError::Timeout { key: key.to_string(), timeout_s: timeout.as_secs_f64() }
            }
        };
        let reply = loop {
            let left = timeout.saturating_sub(started.elapsed());
            let replies = self
                .session
                .get(key.to_string())
                .payload(payload.clone())
                .encoding(Encoding::APPLICATION_JSON)
                .timeout(left)
                .await
                .map_err(zerr)?;
            let asked = std::time::Instant::now();
            match replies.recv_async().await {
                Ok(reply) => break reply,
                Err(_) if asked.elapsed() < NO_ROUTE_QUICK && started.elapsed() < NO_ROUTE_GRACE.min(timeout) => {
                    tokio::time::sleep(NO_ROUTE_RETRY).await;
                }
                Err(_) => return Err(ended(started)),
            }
        };
        match reply.result() {
            Ok(sample) => serde_json::from_slice(&sample.payload().to_bytes())
                .map_err(|e| BusError::BadReply { key: key.to_string(), message: e.to_string() }),
            Err(err) => {
                let bytes = err.payload().to_bytes();
                // zenoh itself answers "Timeout" when the query's time runs
                // out with the queryable still working (or gone meanwhile).
                if &bytes[..] == b"Timeout" {
                    Err(ended(started))
                } else {
                    Err(BusError::Remote { key: key.to_string(), reply: error_reply(&bytes) })
                }
            }
        }
    }

    /// Every reply to a query (a wildcard's included), each with its key,
    /// until `timeout` or the last reply.
    pub async fn request_all<Req: Serialize, Rep: DeserializeOwned>(
        &self,
        key: &str,
        request: &Req,
        timeout: Duration,
    ) -> Result<Vec<(String, Result<Rep, ErrorReply>)>, BusError> {
        let bytes = serde_json::to_vec(request).map_err(|e| BusError::Encode(e.to_string()))?;
        let replies = self
            .session
            .get(key.to_string())
            .payload(bytes)
            .encoding(Encoding::APPLICATION_JSON)
            .timeout(timeout)
            .await
            .map_err(zerr)?;
        let mut out = Vec::new();
        while let Ok(reply) = replies.recv_async().await {
            match reply.result() {
                Ok(sample) => {
                    let k = sample.key_expr().as_str().to_string();
                    let parsed = serde_json::from_slice::<Rep>(&sample.payload().to_bytes())
                        .map_err(|e| ErrorReply::failed(format!("undecodable reply: {e}")));
                    out.push((k, parsed));
                }
                Err(err) => out.push((key.to_string(), Err(error_reply(&err.payload().to_bytes())))),
            }
        }
        Ok(out)
    }

    /// Serves `key` until `shutdown`: each query's JSON payload is decoded as
    /// `Req` (an empty payload reads as `{}`), handed to `handler`, and its
    /// result sent back as JSON or as an [`ErrorReply`].
    ///
    /// Behavior: queries are handled concurrently, each in its own task, so
    /// a slow request does not hold up the next. A malformed payload never
    /// reaches the handler; the caller gets a `bad-request` reply naming the
    /// problem. The handler receives the query's key (for `.../part/<id>`).
    ///
    /// A query with wildcards is refused (`bad-request`): the handler acts,
    /// and a wildcard must never act on every key it matches. Read-only keys
    /// use [`Bus::serve_read`].
    pub async fn serve<Req, Rep, F, Fut>(
        &self,
        key: &str,
        handler: F,
        shutdown: Shutdown,
    ) -> Result<tokio::task::JoinHandle<()>, BusError>
    where
        Req: DeserializeOwned + Send + 'static,
        Rep: Serialize + Send + 'static,
        F: Fn(String, Req) -> Fut + Send + Sync + 'static,
        Fut: Future<Output = Result<Rep, ErrorReply>> + Send + 'static,
    {
        self.serve_keys(key, None, handler, shutdown).await
    }

    /// [`Bus::serve`] for a read-only, side-effect-free key, which also
    /// answers wildcard queries, as Zenoh's discovery expects (`get
    /// rfa/v1/*/geometry/parts`, `rfa/v1/<cell>/**`).
    ///
    /// Behavior: a wildcard query gets one reply per concrete key of
    /// `concrete_keys()` (the keys served right now: for `.../part/*`, one
    /// per part) that it matches, each under its own key; keys whose
    /// handler fails are left out, so discovery lists what can be read.
    pub async fn serve_read<Req, Rep, F, Fut, K>(
        &self,
        key: &str,
        concrete_keys: K,
        handler: F,
        shutdown: Shutdown,
    ) -> Result<tokio::task::JoinHandle<()>, BusError>
    where
        Req: DeserializeOwned + Send + 'static,
        Rep: Serialize + Send + 'static,
        F: Fn(String, Req) -> Fut + Send + Sync + 'static,
        Fut: Future<Output = Result<Rep, ErrorReply>> + Send + 'static,
        K: Fn() -> Vec<String> + Send + Sync + 'static,
    {
        self.serve_keys(key, Some(Arc::new(concrete_keys)), handler, shutdown).await
    }

    async fn serve_keys<Req, Rep, F, Fut>(
        &self,
        key: &str,
        concrete_keys: Option<Arc<dyn Fn() -> Vec<String> + Send + Sync>>,
        handler: F,
        mut shutdown: Shutdown,
    ) -> Result<tokio::task::JoinHandle<()>, BusError>
    where
        Req: DeserializeOwned + Send + 'static,
        Rep: Serialize + Send + 'static,
        F: Fn(String, Req) -> Fut + Send + Sync + 'static,
        Fut: Future<Output = Result<Rep, ErrorReply>> + Send + 'static,
    {
        let queryable = self.session.declare_queryable(key.to_string()).await.map_err(zerr)?;
        let handler = Arc::new(handler);
        let served = key.to_string();
        Ok(tokio::spawn(async move {
            loop {
                let query = tokio::select! {
                    _ = shutdown.wait() => break,
                    q = queryable.recv_async() => match q { Ok(q) => q, Err(_) => break },
                };
                let handler = handler.clone();
                let served = served.clone();
                let concrete_keys = concrete_keys.clone();
                tokio::spawn(async move {
                    let qkey = query.key_expr().as_str().to_string();
                    let bytes = query.payload().map(|p| p.to_bytes().into_owned()).unwrap_or_default();
                    let bytes = if bytes.iter().all(|b| b.is_ascii_whitespace()) { b"{}".to_vec() } else { bytes };
                    let wildcard = qkey.contains('*') || qkey.contains('$');
                    if let (true, Some(list)) = (wildcard, &concrete_keys) {
                        for k in list() {
                            let matches = zenoh::key_expr::KeyExpr::try_from(k.as_str())
                                .is_ok_and(|ke| ke.intersects(query.key_expr()));
                            if !matches {
                                continue;
                            }
                            // Decoded per key: handlers take the request by value.
                            // A malformed one gets no replies (there is no one key to answer under).
                            let Ok(req) = decode::<Req>(&bytes) else { return };
                            if let Ok(rep) = handler(k.clone(), req).await {
                                if let Ok(b) = serde_json::to_vec(&rep) {
                                    if let Err(e) = query.reply(k.clone(), b).encoding(Encoding::APPLICATION_JSON).await
                                    {
                                        tracing::warn!(key = %k, "could not send reply: {e}");
                                    }
                                }
                            }
                        }
                        return;
                    }
                    let result = if wildcard {
                        Err(ErrorReply::bad_request(format!(
                            "query key {qkey:?} has wildcards; ask for one concrete key of {served}"
                        )))
                    } else {
                        match decode::<Req>(&bytes) {
                            Ok(req) => handler(qkey.clone(), req).await,
                            Err(e) => Err(e),
                        }
                    };
                    let sent = match result {
                        Ok(rep) => match serde_json::to_vec(&rep) {
                            Ok(b) => query.reply(qkey.clone(), b).encoding(Encoding::APPLICATION_JSON).await,
                            Err(e) => {
                                let b = serde_json::to_vec(&ErrorReply::failed(format!("cannot encode reply: {e}")))
                                    .unwrap();
                                query.reply_err(b).encoding(Encoding::APPLICATION_JSON).await
                            }
                        },
                        Err(err) => {
                            tracing::warn!(key = %qkey, kind = %err.kind, "request refused: {}", err.message);
                            let b = serde_json::to_vec(&err).unwrap();
                            query.reply_err(b).encoding(Encoding::APPLICATION_JSON).await
                        }
                    };
                    if let Err(e) = sent {
                        tracing::warn!(key = %qkey, "could not send reply: {e}");
                    }
                });
            }
        }))
    }

    /// Declares this service instance alive; the token lives as long as the
    /// returned value.
    pub async fn declare_alive(
        &self,
        service: ServiceName,
        instance: &str,
    ) -> Result<zenoh::liveliness::LivelinessToken, BusError> {
        self.session.liveliness().declare_token(keys::alive(&self.cell, service, instance)).await.map_err(zerr)
    }

    /// The services alive right now.
    pub async fn alive_services(&self) -> Result<BTreeSet<ServiceName>, BusError> {
        Ok(self.alive_tokens().await?.into_iter().map(|(s, _)| s).collect())
    }

    /// The instances of `service` with a liveliness token now (their
    /// instance ids, e.g. `pid1234`): two copies of a service on one router
    /// are two entries, and one leaving removes only its own.
    pub async fn alive_instances(&self, service: ServiceName) -> Result<BTreeSet<String>, BusError> {
        Ok(self.alive_tokens().await?.into_iter().filter(|(s, _)| *s == service).map(|(_, i)| i).collect())
    }

    /// Every (service, instance) liveliness token of the cell now.
    async fn alive_tokens(&self) -> Result<BTreeSet<(ServiceName, String)>, BusError> {
        let replies = self
            .session
            .liveliness()
            .get(keys::alive_all(&self.cell))
            .timeout(Duration::from_secs(2))
            .await
            .map_err(zerr)?;
        let mut alive = BTreeSet::new();
        while let Ok(reply) = replies.recv_async().await {
            if let Ok(sample) = reply.result() {
                alive.extend(keys::parse_alive(sample.key_expr().as_str()));
            }
        }
        Ok(alive)
    }

    /// Waits until every service of `needed` has a liveliness token.
    ///
    /// Behavior: subscribes to the cell's liveliness keys with history, so a
    /// token declared before the call counts; returns as soon as all are
    /// seen. Errors: [`BusError::MissingServices`] naming those still
    /// missing after `timeout`.
    pub async fn wait_for(&self, needed: &[ServiceName], timeout: Duration) -> Result<(), BusError> {
        let sub = self
            .session
            .liveliness()
            .declare_subscriber(keys::alive_all(&self.cell))
            .history(true)
            .await
            .map_err(zerr)?;
        let mut seen: BTreeSet<ServiceName> = BTreeSet::new();
        let deadline = Instant::now() + timeout;
        loop {
            if needed.iter().all(|s| seen.contains(s)) {
                return Ok(());
            }
            let left = deadline.saturating_duration_since(Instant::now());
            match tokio::time::timeout(left, sub.recv_async()).await {
                Ok(Ok(sample)) => {
                    if let Some((s, _)) = keys::parse_alive(sample.key_expr().as_str()) {
                        match sample.kind() {
                            SampleKind::Put => {
                                seen.insert(s);
                            }
                            SampleKind::Delete => {
                                seen.remove(&s);
                            }
                        }
                    }
                }
                Ok(Err(_)) | Err(_) => {
                    let missing = needed.iter().filter(|s| !seen.contains(s)).map(|s| s.to_string()).collect();
                    return Err(BusError::MissingServices { missing, timeout_s: timeout.as_secs_f64() });
                }
            }
        }
    }
}

/// Checks the shape `<proto>/<host>:<port>` of a locator, so that a typo in
/// `--connect` is reported as such and not as a zenoh internal error.
pub fn check_endpoint(ep: &str) -> Result<(), BusError> {
    let bad = |m: &str| BusError::Endpoint { endpoint: ep.to_string(), message: m.to_string() };
    let (proto, addr) = ep.split_once('/').ok_or_else(|| bad("missing protocol prefix"))?;
    if proto != "tcp" && proto != "tls" {
        return Err(bad("only tcp and tls endpoints are built into this binary"));
    }
    let (_, port) = addr.rsplit_once(':').ok_or_else(|| bad("missing :port"))?;
    port.parse::<u16>().map_err(|_| bad("port is not a number"))?;
    Ok(())
}
