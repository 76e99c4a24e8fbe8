//! The server as a process: `territory serve` on ephemeral ports (REST and gRPC on
//! `127.0.0.1:0`), its log read line by line, for the tests that kill it, pause it or run
//! several on one database.

use std::io::{BufRead, BufReader};
use std::process::{Child, Command, ExitStatus, Stdio};
use std::sync::{Arc, Mutex, mpsc};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

/// `territory serve` on ephemeral ports over the database `db` (a URL), without an admin
/// token, with more `serve` flags.
pub fn serve_command(db: &str, extra: &[&str]) -> Command {
    let mut command = Command::new(env!("CARGO_BIN_EXE_territory"));
    command
        .args([
            "serve",
            "--http",
            "127.0.0.1:0",
            "--grpc",
            "127.0.0.1:0",
            "--db",
            db,
        ])
        .args(extra)
        .env_remove("TERRITORY_ADMIN_TOKEN");
    command
}

/// The `sqlite://` URL of a database file.
pub fn sqlite_url(path: &std::path::Path) -> String {
    format!("sqlite://{}", path.display())
}

/// A running `territory serve`.
pub struct Process {
    pub child: Child,
    /// `http://HOST:PORT` of the REST listener.
    pub http: String,
    /// `HOST:PORT` of the gRPC listener, as the server logs it.
    pub grpc: String,
    /// The replica id it logs (`replica=`), empty when it logs none.
    pub id: String,
    log: Arc<Mutex<Vec<String>>>,
    reader: Option<JoinHandle<()>>,
}

impl Process {
    /// Starts `territory serve` over `db` with `extra` flags and waits (up to 180 s: a
    /// fresh database builds the reference policies) for its `listening` line.
    pub fn start(db: &str, extra: &[&str]) -> Process {
        let mut child = serve_command(db, extra)
            .env("RUST_LOG", "info")
            .stdout(Stdio::null())
            .stderr(Stdio::piped())
            .spawn()
            .expect("the binary starts");
        let (tx, rx) = mpsc::channel();
        let log = Arc::new(Mutex::new(Vec::new()));
        let kept = log.clone();
        let stderr = child.stderr.take().expect("piped");
        let reader = std::thread::spawn(move || {
            for line in BufReader::new(stderr).lines().map_while(Result::ok) {
                kept.lock().unwrap().push(line.clone());
                let _ = tx.send(line);
            }
        });
        let started = Instant::now();
        loop {
            let left = Duration::from_secs(180).saturating_sub(started.elapsed());
            let Ok(line) = rx.recv_timeout(left) else {
                let _ = child.kill();
                let _ = child.wait();
                panic!(
                    "no `listening` line; log:\n{}",
                    log.lock().unwrap().join("\n")
                );
            };
            if line.contains("listening") {
                let field = |name: &str| {
                    line.split_whitespace()
                        .find_map(|w| w.strip_prefix(&format!("{name}=")))
                        .map(|v| v.trim_matches(|c| c == '"' || c == ',').to_string())
                };
                let need =
                    |name: &str| field(name).unwrap_or_else(|| panic!("no {name}= in {line}"));
                return Process {
                    http: format!("http://{}", need("http")),
                    grpc: need("grpc"),
                    id: field("replica").unwrap_or_default(),
                    child,
                    log,
                    reader: Some(reader),
                };
            }
        }
    }

    /// Waits (up to `limit`) until `GET /readyz` answers 200.
    pub fn wait_ready(&self, limit: Duration) {
        let url = format!("{}/readyz", self.http);
        eventually_blocking(limit, "the server never became ready", || {
            (get_status(&url) == Some(200)).then_some(())
        });
    }

    /// SIGKILL, and the process reaped.
    pub fn kill(&mut self) {
        self.child.kill().expect("SIGKILL");
        self.child.wait().expect("reaped");
    }

    /// Sends the process a signal by name (`STOP`, `CONT`, `TERM`).
    pub fn signal(&self, name: &str) {
        let done = Command::new("kill")
            .args([format!("-{name}"), self.child.id().to_string()])
            .status()
            .expect("kill runs");
        assert!(done.success(), "kill -{name}");
    }

    /// SIGTERM; checks that the process stops within 30 s and logs an orderly stop.
    pub fn terminate(mut self) -> ExitStatus {
        self.signal("TERM");
        let child = &mut self.child;
        let status = eventually_blocking(
            Duration::from_secs(30),
            "the server did not stop on SIGTERM",
            || child.try_wait().expect("try_wait"),
        );
        // The log is whole once its reader has read to the end of the closed pipe.
        if let Some(reader) = self.reader.take() {
            reader.join().expect("the log reader");
        }
        assert!(
            self.logged("stopped"),
            "no orderly stop in the log: {:?}",
            self.log()
        );
        status
    }

    /// Every line logged so far.
    pub fn log(&self) -> Vec<String> {
        self.log.lock().unwrap().clone()
    }

    /// Whether a line logged so far holds `what`.
    pub fn logged(&self, what: &str) -> bool {
        self.log.lock().unwrap().iter().any(|l| l.contains(what))
    }

    /// Whether a line logged so far holds every one of `what`.
    pub fn logged_all(&self, what: &[&str]) -> bool {
        self.log
            .lock()
            .unwrap()
            .iter()
            .any(|l| what.iter().all(|w| l.contains(w)))
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The status of `GET url`, or `None` when nothing answers; on a thread and runtime of its
/// own, so that blocking and async tests alike can call it.
fn get_status(url: &str) -> Option<u16> {
    let url = url.to_string();
    std::thread::spawn(move || {
        let rt = tokio::runtime::Builder::new_current_thread()
            .enable_all()
            .build()
            .expect("a runtime");
        rt.block_on(async { reqwest::get(&url).await.ok().map(|r| r.status().as_u16()) })
    })
    .join()
    .expect("the request thread")
}

/// Polls `probe` every 20 ms until it gives a value; panics with `what` after `limit`.
/// For what a test can only see by asking (a state over REST, a row in the store, a
/// process's exit).
pub fn eventually_blocking<T>(
    limit: Duration,
    what: &str,
    mut probe: impl FnMut() -> Option<T>,
) -> T {
    let started = Instant::now();
    loop {
        if let Some(v) = probe() {
            return v;
        }
        assert!(started.elapsed() < limit, "{what}: not within {limit:?}");
        std::thread::sleep(Duration::from_millis(20));
    }
}
