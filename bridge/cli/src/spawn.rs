//! Process orchestration, in one place: child `handsim` processes (`run`, the benches, the
//! soak and the conformance check) started on a free loopback port, guarded so that nothing is
//! left running on an error, their stderr kept so that a failing child's message is shown; and
//! the command line of an external controller, with the placeholders of the bus it is to join.

use std::io::Read;
use std::path::Path;
use std::process::{Child, Command, ExitStatus, Stdio};
use std::thread::JoinHandle;
use std::time::{Duration, Instant};

use anyhow::Context;
use handsim_bus::WaitStrategy;

/// The `ZENOH_RUNTIME` value for busy-polling: one worker in the RX pool (Zenoh's default is
/// two; every other pool already has one), and the acceptor and application pools handed over
/// to it. A TCP link's socket is registered with the I/O driver of the pool that opened it
/// (acceptor in the plant, application in a controller), which then wakes the RX worker for
/// every message; with one pool for the three, the RX worker polls the socket itself: about
/// one context switch less per message and process (measured ≈ 2.2 instead of ≈ 3.4 per
/// lockstep step in the plant with blocking waits). Never set the variable empty: Zenoh panics.
pub const SINGLE_WORKER_RUNTIME: &str = "(acc: (handover: rx), app: (handover: rx), rx: (worker_threads: 1))";

/// The environment a child process should get for `wait`: `ZENOH_RUNTIME` =
/// [`SINGLE_WORKER_RUNTIME`] for `spin` when the user has not set it, else nothing.
pub fn child_env(wait: WaitStrategy) -> Option<(&'static str, &'static str)> {
    (wait == WaitStrategy::Spin && std::env::var_os("ZENOH_RUNTIME").is_none())
        .then_some(("ZENOH_RUNTIME", SINGLE_WORKER_RUNTIME))
}

/// A free loopback port: bind 127.0.0.1:0, read the port, release it.
pub fn free_port() -> anyhow::Result<u16> {
    let listener = std::net::TcpListener::bind("127.0.0.1:0").context("choosing a free loopback port")?;
    Ok(listener.local_addr()?.port())
}

/// An external controller's command line (`bench lockstep --client`, `handsim conformance`):
/// the program and its arguments, with [`ControllerCommand::PLACEHOLDERS`] in them.
#[derive(Debug, Clone, PartialEq)]
pub struct ControllerCommand {
    pub argv: Vec<String>,
}

/// What the placeholders of a [`ControllerCommand`] stand for, in one run.
#[derive(Debug, Clone)]
pub struct BusPlaceholders {
    /// `{endpoint}`: the plant's (`tcp/127.0.0.1:{port}`, or its Unix socket on `--transport
    /// unix|shm`).
    pub endpoint: String,
    /// `{port}`.
    pub port: u16,
    /// `{transport}`: `tcp`, `unix` or `shm` (what `handsim controller --transport` takes).
    pub transport: handsim_bus::Transport,
    pub session: String,
    pub credentials: std::path::PathBuf,
    pub scenario: std::path::PathBuf,
}

impl ControllerCommand {
    /// What a command line may name, replaced for each run.
    pub const PLACEHOLDERS: [&'static str; 6] = [
        "{endpoint}",
        "{port}",
        "{transport}",
        "{session}",
        "{credentials}",
        "{scenario}",
    ];

    /// A command given as one string, split at white space (use a script for quoting).
    pub fn split(command: &str) -> Option<Self> {
        let argv: Vec<String> = command.split_whitespace().map(String::from).collect();
        (!argv.is_empty()).then_some(Self { argv })
    }

    /// The command line with the placeholders of one run replaced.
    pub fn resolve(&self, values: &BusPlaceholders) -> Vec<String> {
        let values = [
            values.endpoint.clone(),
            values.port.to_string(),
            values.transport.name().to_string(),
            values.session.clone(),
            values.credentials.display().to_string(),
            values.scenario.display().to_string(),
        ];
        self.argv
            .iter()
            .map(|arg| {
                Self::PLACEHOLDERS
                    .iter()
                    .zip(&values)
                    .fold(arg.clone(), |arg, (key, value)| arg.replace(key, value))
            })
            .collect()
    }

    /// Starts it for one run (stdout and stderr captured), as a [`Process`] named `name`.
    pub fn start(&self, name: &str, values: &BusPlaceholders, wait: WaitStrategy) -> anyhow::Result<Process> {
        let argv = self.resolve(values);
        Process::start(name, Path::new(&argv[0]), &argv[1..], wait)
    }
}

/// A `handsim` child: its stdout and stderr read by threads of their own (a full pipe would
/// block it), killed and reaped when dropped.
pub struct Process {
    pub name: String,
    child: Child,
    stdout: Option<JoinHandle<String>>,
    stderr: Option<JoinHandle<String>>,
}

/// What a child printed and how it ended.
#[derive(Debug)]
pub struct Ended {
    pub status: ExitStatus,
    pub stdout: String,
    pub stderr: String,
}

impl Ended {
    /// The child's stderr, indented, for a message about it (empty: nothing).
    pub fn stderr_block(&self) -> String {
        self.stderr.lines().map(|l| format!("  | {l}\n")).collect()
    }
}

fn read_all(pipe: Option<impl Read + Send + 'static>) -> Option<JoinHandle<String>> {
    pipe.map(|mut p| {
        std::thread::spawn(move || {
            let mut text = String::new();
            let _ = p.read_to_string(&mut text);
            text
        })
    })
}

impl Process {
    /// Starts `exe` with `args` (and `wait`'s environment), stdout and stderr captured.
    pub fn start(name: impl Into<String>, exe: &Path, args: &[String], wait: WaitStrategy) -> anyhow::Result<Self> {
        let name = name.into();
        let mut command = Command::new(exe);
        if let Some((key, value)) = child_env(wait) {
            command.env(key, value);
        }
        let mut child = command
            .args(args)
            .stdin(Stdio::null())
            .stdout(Stdio::piped())
            .stderr(Stdio::piped())
            .spawn()
            .with_context(|| format!("starting the {name} process"))?;
        Ok(Self {
            stdout: read_all(child.stdout.take()),
            stderr: read_all(child.stderr.take()),
            name,
            child,
        })
    }

    pub fn id(&self) -> u32 {
        self.child.id()
    }

    /// Its exit status if it has ended.
    pub fn try_status(&mut self) -> anyhow::Result<Option<ExitStatus>> {
        Ok(self.child.try_wait()?)
    }

    /// Kills it (SIGKILL) ⇒ how it ended.
    pub fn kill(mut self) -> anyhow::Result<Ended> {
        let _ = self.child.kill();
        let status = self.child.wait()?;
        Ok(self.collect(status))
    }

    /// Waits up to `timeout` (then kills it and says so) ⇒ how it ended.
    pub fn wait(mut self, timeout: Option<Duration>) -> anyhow::Result<Ended> {
        let give_up = timeout.map(|t| Instant::now() + t);
        let status = loop {
            if let Some(status) = self.child.try_wait()? {
                break status;
            }
            if give_up.is_some_and(|t| Instant::now() >= t) {
                let _ = self.child.kill();
                let status = self.child.wait()?;
                let ended = self.collect(status);
                anyhow::bail!(
                    "the {} process took more than {:?} and was killed\n{}",
                    self.name,
                    timeout.unwrap_or_default(),
                    ended.stderr_block()
                );
            }
            std::thread::sleep(Duration::from_millis(5));
        };
        Ok(self.collect(status))
    }

    fn collect(&mut self, status: ExitStatus) -> Ended {
        let join = |h: Option<JoinHandle<String>>| h.and_then(|h| h.join().ok()).unwrap_or_default();
        Ended {
            status,
            stdout: join(self.stdout.take()),
            stderr: join(self.stderr.take()),
        }
    }
}

impl Drop for Process {
    fn drop(&mut self) {
        if let Ok(None) = self.child.try_wait() {
            let _ = self.child.kill();
        }
        let _ = self.child.wait();
    }
}

#[cfg(test)]
mod tests {
    use super::{BusPlaceholders, ControllerCommand};

    #[test]
    fn a_command_line_has_every_placeholder_replaced_and_nothing_else() {
        let command = ControllerCommand::split(
            "./pd {endpoint} --port={port} {transport} {session} {credentials} {scenario} {id} 5.0",
        )
        .unwrap();
        let values = BusPlaceholders {
            endpoint: "tcp/127.0.0.1:7501".into(),
            port: 7501,
            transport: handsim_bus::Transport::Unix,
            session: "s1".into(),
            credentials: "/tmp/c.toml".into(),
            scenario: "/tmp/v.toml".into(),
        };
        assert_eq!(
            command.resolve(&values),
            [
                "./pd",
                "tcp/127.0.0.1:7501",
                "--port=7501",
                "unix",
                "s1",
                "/tmp/c.toml",
                "/tmp/v.toml",
                "{id}",
                "5.0"
            ]
        );
        assert_eq!(ControllerCommand::split("  \t "), None);
    }
}
