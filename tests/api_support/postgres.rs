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

fn start() -> Postgres {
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
    let dir = std::env::temp_dir().join(format!("raceline-pg-{}", std::process::id()));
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
    let out = as_postgres(&pg_ctl, root)
        .arg("-D")
        .arg(&data)
        .args(["-o", &options, "-l"])
        .arg(&log)
        .args(["-w", "-t", "60", "start"])
        .stdout(Stdio::null())
        .output()
        .expect("run pg_ctl start");
    assert!(
        out.status.success(),
        "pg_ctl start failed: {} {}",
        String::from_utf8_lossy(&out.stderr),
        std::fs::read_to_string(&log).unwrap_or_default()
    );
    // Stops the server and removes its files once this process is gone.
    let stop = format!(
        "while [ -d /proc/{pid} ]; do sleep 0.5; done; {runuser} {pg_ctl} -D {data} -m immediate stop >/dev/null 2>&1; rm -rf {dir}",
        pid = std::process::id(),
        runuser = if root { "runuser -u postgres --" } else { "" },
        pg_ctl = pg_ctl.display(),
        data = data.display(),
        dir = dir.display(),
    );
    let watchdog = Command::new("sh")
        .args(["-c", &stop])
        .stdin(Stdio::null())
        .stdout(Stdio::null())
        .stderr(Stdio::null())
        .spawn()
        .expect("start the postgres watchdog");
    Postgres {
        port,
        _watchdog: watchdog,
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
