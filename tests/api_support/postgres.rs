//! A private PostgreSQL server for the tests of one binary: the system's
//! server binaries (`RACELINE_PG_BIN`, else `/usr/lib/postgresql/15/bin`,
//! else `pg_config --bindir`) on a free loopback port with a temporary data
//! directory, started at the first use and stopped when the test binary
//! exits (a watchdog shell waits for the binary's process to end).
//! PostgreSQL refuses to run as root: as root the server runs as the
//! `postgres` user. `scripts/setup-tests.sh` installs Debian's postgresql
//! where the binaries are missing; still missing, they fail the test, with a
//! message saying so.

// Here rather than in mod.rs, which re-exports it: benches/load.rs includes
// this file alone.
#[path = "prerequisites.rs"]
pub mod prerequisites;

use std::path::{Path, PathBuf};
use std::process::{Command, Stdio};
use std::sync::atomic::{AtomicUsize, Ordering};
use std::sync::OnceLock;

/// The running server.
pub struct Postgres {
    /// Its port on 127.0.0.1.
    pub port: u16,
    /// The shell that stops the server once this process is gone (it
    /// outlives the process by design: nobody waits for it).
    _watchdog: std::process::Child,
}

static DATABASES: AtomicUsize = AtomicUsize::new(0);

fn bin_dir() -> PathBuf {
    if let Some(d) = std::env::var_os("RACELINE_PG_BIN") {
        return PathBuf::from(d);
    }
    let debian = PathBuf::from("/usr/lib/postgresql/15/bin");
    if debian.join("initdb").exists() {
        return debian;
    }
    Command::new("pg_config")
        .arg("--bindir")
        .output()
        .ok()
        .filter(|o| o.status.success())
        .map(|o| PathBuf::from(String::from_utf8_lossy(&o.stdout).trim()))
        .unwrap_or(debian)
}

fn is_root() -> bool {
    Command::new("id")
        .arg("-u")
        .output()
        .map(|o| String::from_utf8_lossy(&o.stdout).trim() == "0")
        .unwrap_or(false)
}

/// `program args...`, as the `postgres` user when we are root.
fn as_postgres(program: &Path, root: bool) -> Command {
    if root {
        let mut c = Command::new("runuser");
        c.args(["-u", "postgres", "--"]).arg(program);
        c
    } else {
        Command::new(program)
    }
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0")
        .and_then(|l| l.local_addr())
        .map(|a| a.port())
        .expect("a free port")
}

/// The server of this test binary, started on first use.
pub fn postgres() -> &'static Postgres {
    static PG: OnceLock<Postgres> = OnceLock::new();
    PG.get_or_init(start)
}

/// A server's files and how to drive it.
struct Launched {
    port: u16,
    dir: PathBuf,
    data: PathBuf,
    log: PathBuf,
    pg_ctl: PathBuf,
    root: bool,
    options: String,
}

impl Launched {
    /// `pg_ctl <args...>` on this server's data directory; its success.
    fn pg_ctl(&self, args: &[&str]) -> bool {
        as_postgres(&self.pg_ctl, self.root)
            .arg("-D")
            .arg(&self.data)
            .args(args)
            .stdout(Stdio::null())
            .stderr(Stdio::null())
            .status()
            .map(|s| s.success())
            .unwrap_or(false)
    }

    fn start(&self) {
        let log = self.log.to_string_lossy().to_string();
        let ok = self.pg_ctl(&["-o", &self.options, "-l", &log, "-w", "-t", "60", "start"]);
        assert!(
            ok,
            "pg_ctl start failed: {}",
            std::fs::read_to_string(&self.log).unwrap_or_default()
        );
    }
}

/// initdb and start in a new directory named by `tag`.
fn launch(tag: &str) -> Launched {
    prerequisites::ensure();
    let bin = bin_dir();
    let (initdb, pg_ctl) = (bin.join("initdb"), bin.join("pg_ctl"));
    assert!(
        initdb.exists() && pg_ctl.exists(),
        "PostgreSQL server binaries not found in {} (install postgresql, or set RACELINE_PG_BIN \
         to the directory of initdb and pg_ctl): the PostgreSQL tests cannot run",
        bin.display()
    );
    let root = is_root();
    let dir = std::env::temp_dir().join(format!("raceline-pg-{}-{tag}", std::process::id()));
    let _ = std::fs::remove_dir_all(&dir);
    std::fs::create_dir_all(&dir).expect("postgres temp dir");
    if root {
        let ok = Command::new("chown")
            .args(["-R", "postgres:postgres"])
            .arg(&dir)
            .status()
            .map(|s| s.success())
            .unwrap_or(false);
        assert!(ok, "cannot give {} to the postgres user", dir.display());
    }
    let data = dir.join("data");
    let log = dir.join("postgres.log");
    let out = as_postgres(&initdb, root)
        .arg("-D")
        .arg(&data)
        .args(["-A", "trust", "-U", "postgres", "-E", "UTF8", "--no-sync"])
        .stdout(Stdio::null())
        .output()
        .expect("run initdb");
    assert!(
        out.status.success(),
        "initdb failed: {}",
        String::from_utf8_lossy(&out.stderr)
    );
    let port = free_port();
    // fsync off: a test database need not survive a machine crash.
    let options = format!(
        "-p {port} -k {} -h 127.0.0.1 -F -c max_connections=400",
        dir.display()
    );
    let launched = Launched {
        port,
        dir,
        data,
        log,
        pg_ctl,
        root,
        options,
    };
    launched.start();
    launched
}

fn start() -> Postgres {
    let l = launch("shared");
    // Stops the server and removes its files once this process is gone.
    let stop = format!(
        "while [ -d /proc/{pid} ]; do sleep 0.5; done; {runuser} {pg_ctl} -D {data} -m immediate stop >/dev/null 2>&1; rm -rf {dir}",
        pid = std::process::id(),
        runuser = if l.root { "runuser -u postgres --" } else { "" },
        pg_ctl = l.pg_ctl.display(),
        data = l.data.display(),
        dir = l.dir.display(),
    );
    let watchdog = Command::new("sh")
        .args(["-c", &stop])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start the postgres watchdog");
    Postgres {
        port: l.port,
        _watchdog: watchdog,
    }
}

/// A PostgreSQL server of one test, which it may stop, start and restart
/// while jobs run (the shared server of the binary must stay up for the
/// others); stopped and removed when dropped.
pub struct OwnPostgres {
    launched: Launched,
}

static OWN: AtomicUsize = AtomicUsize::new(0);

impl OwnPostgres {
    /// A new server on a free port.
    pub fn start() -> OwnPostgres {
        OwnPostgres {
            launched: launch(&format!("own{}", OWN.fetch_add(1, Ordering::SeqCst))),
        }
    }

    /// The URL of its `postgres` database.
    pub fn url(&self) -> String {
        format!(
            "postgres://postgres@127.0.0.1:{}/postgres",
            self.launched.port
        )
    }

    /// `pg_ctl stop -m fast`: running sessions are terminated (SQL state
    /// 57P01), new ones refused while it stops (57P03), then no server.
    pub fn stop_fast(&self) {
        assert!(
            self.launched.pg_ctl(&["-m", "fast", "-w", "stop"]),
            "pg_ctl stop failed"
        );
    }

    /// `pg_ctl start`, waiting until it takes connections.
    pub fn start_again(&self) {
        self.launched.start();
    }

    /// `pg_ctl restart -m fast`.
    pub fn restart_fast(&self) {
        let log = self.launched.log.to_string_lossy().to_string();
        let ok = self.launched.pg_ctl(&[
            "-m",
            "fast",
            "-o",
            &self.launched.options,
            "-l",
            &log,
            "-w",
            "-t",
            "60",
            "restart",
        ]);
        assert!(ok, "pg_ctl restart failed");
    }
}

impl Drop for OwnPostgres {
    fn drop(&mut self) {
        let _ = self.launched.pg_ctl(&["-m", "immediate", "stop"]);
        let _ = std::fs::remove_dir_all(&self.launched.dir);
    }
}

impl Postgres {
    /// The URL of database `db`.
    pub fn url(&self, db: &str) -> String {
        format!("postgres://postgres@127.0.0.1:{}/{db}", self.port)
    }

    /// A new empty database; its URL.
    pub fn fresh_database(&self) -> String {
        let name = format!("raceline_{}", DATABASES.fetch_add(1, Ordering::SeqCst));
        let mut c = postgres::Client::connect(&self.url("postgres"), postgres::NoTls)
            .expect("connect to the test postgres");
        c.batch_execute(&format!("CREATE DATABASE {name}"))
            .expect("create a test database");
        self.url(&name)
    }
}
