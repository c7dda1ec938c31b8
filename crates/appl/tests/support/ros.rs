//! What the tests against real ROS 1 share (`tests/ros.rs`, `tests/ros_dashboard.rs`): whether
//! this machine can run them, a roscore of the test's own on a free loopback port, and child
//! processes whose output lines are gathered as they come.

use std::io::{BufRead, BufReader};
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::{Arc, Mutex};
use std::time::{Duration, Instant};

/// Debian's Python, where its rospy lives (a python3 earlier on PATH, e.g. pyenv's, lacks it).
pub fn python3() -> &'static str {
    if Path::new("/usr/bin/python3").is_file() { "/usr/bin/python3" } else { "python3" }
}

/// Why this machine cannot run the tests, if it cannot.
pub fn missing() -> Option<String> {
    if Command::new("roscore").arg("--help").stdout(Stdio::null()).stderr(Stdio::null()).status().is_err() {
        return Some("roscore is not installed (Debian: apt-get install ros-core)".into());
    }
    let import = Command::new(python3())
        .args(["-c", "import rospy, dynamic_reconfigure.client, sensor_msgs.msg, nav_msgs.msg"])
        .output();
    match import {
        Ok(o) if o.status.success() => None,
        _ => Some(
            "Debian's python3 cannot import rospy, dynamic_reconfigure, sensor_msgs and nav_msgs (Debian: apt-get install python3-rospy python3-dynamic-reconfigure python3-sensor-msgs python3-nav-msgs)".into(),
        ),
    }
}

/// A roscore of the test's own, on a free loopback port, stopped (with its process group) when
/// dropped.
pub struct Master {
    pub dir: PathBuf,
    pub uri: String,
    core: Child,
}

fn free_port() -> u16 {
    std::net::TcpListener::bind("127.0.0.1:0").unwrap().local_addr().unwrap().port()
}

impl Master {
    /// Starts it with its ROS_HOME in a fresh temporary directory named after `tag`.
    pub fn start(tag: &str) -> Master {
        use std::os::unix::process::CommandExt;
        let port = free_port();
        let dir = std::env::temp_dir().join(format!("appl-{tag}-{}-{port}", std::process::id()));
        let _ = std::fs::remove_dir_all(&dir);
        std::fs::create_dir_all(&dir).unwrap();
        let uri = format!("http://127.0.0.1:{port}");
        let log = std::fs::File::create(dir.join("roscore.log")).unwrap();
        let core = Command::new("roscore")
            .args(["-p", &port.to_string()])
            .env("ROS_MASTER_URI", &uri)
            .env("ROS_IP", "127.0.0.1")
            .env_remove("ROS_HOSTNAME")
            .env("ROS_HOME", &dir)
            .stdout(log.try_clone().unwrap())
            .stderr(log)
            // Its own process group, so that stopping it stops rosmaster and rosout too.
            .process_group(0)
            .spawn()
            .unwrap();
        let master = Master { dir, uri, core };
        let start = Instant::now();
        // Up once rosout has registered (the master answers before that).
        while !master
            .python("import rosgraph; import sys; sys.exit(0 if rosgraph.Master('/t').lookupNode('/rosout') else 1)")
        {
            assert!(start.elapsed() < Duration::from_secs(60), "roscore did not come up:\n{}", master.log());
            std::thread::sleep(Duration::from_millis(300));
        }
        master
    }

    pub fn log(&self) -> String {
        std::fs::read_to_string(self.dir.join("roscore.log")).unwrap_or_default()
    }

    pub fn env(&self, c: &mut Command) {
        c.env("ROS_MASTER_URI", &self.uri)
            .env("ROS_IP", "127.0.0.1")
            .env_remove("ROS_HOSTNAME")
            .env("ROS_HOME", &self.dir);
    }

    /// Whether a short python3 snippet exits 0 against this master.
    pub fn python(&self, code: &str) -> bool {
        let mut c = Command::new(python3());
        c.args(["-c", code]).stdout(Stdio::null()).stderr(Stdio::null());
        self.env(&mut c);
        c.status().is_ok_and(|s| s.success())
    }

    /// A process with its output collected line by line, named after its first argument.
    pub fn spawn(&self, program: &str, args: &[&str]) -> Proc {
        self.spawn_named(args.first().copied().unwrap_or(program), program, args)
    }

    /// A process with its output collected line by line, called `name` in failure messages.
    pub fn spawn_named(&self, name: &str, program: &str, args: &[&str]) -> Proc {
        let mut c = Command::new(program);
        c.args(args).stdout(Stdio::piped()).stderr(Stdio::piped());
        self.env(&mut c);
        Proc::start(c, name)
    }
}

impl Drop for Master {
    fn drop(&mut self) {
        let group = format!("-{}", self.core.id());
        let _ = Command::new("kill").args(["-INT", "--", &group]).stderr(Stdio::null()).status();
        let start = Instant::now();
        while self.core.try_wait().ok().flatten().is_none() && start.elapsed() < Duration::from_secs(10) {
            std::thread::sleep(Duration::from_millis(100));
        }
        let _ = Command::new("kill").args(["-KILL", "--", &group]).stderr(Stdio::null()).status();
        let _ = self.core.wait();
        let _ = std::fs::remove_dir_all(&self.dir);
    }
}

/// A child whose stdout and stderr lines are gathered as they come; stopped when dropped.
pub struct Proc {
    pub name: String,
    pub child: Child,
    lines: Arc<Mutex<Vec<String>>>,
}

impl Proc {
    fn start(mut c: Command, name: &str) -> Proc {
        let mut child = c.spawn().unwrap();
        let lines = Arc::new(Mutex::new(Vec::new()));
        for stream in [
            Box::new(child.stdout.take().unwrap()) as Box<dyn std::io::Read + Send>,
            Box::new(child.stderr.take().unwrap()),
        ] {
            let lines = lines.clone();
            std::thread::spawn(move || {
                for line in BufReader::new(stream).lines().map_while(Result::ok) {
                    lines.lock().unwrap().push(line);
                }
            });
        }
        Proc { name: name.into(), child, lines }
    }

    pub fn lines(&self) -> Vec<String> {
        self.lines.lock().unwrap().clone()
    }

    pub fn text(&self) -> String {
        format!("--- {}:\n{}", self.name, self.lines().join("\n"))
    }

    pub fn find(&self, pred: impl Fn(&str) -> bool) -> Option<String> {
        self.lines().into_iter().find(|l| pred(l))
    }

    /// Waits until a line satisfies `pred`, failing after `limit` or when the process exits.
    pub fn wait_for(&mut self, what: &str, limit: Duration, pred: impl Fn(&str) -> bool) -> String {
        let start = Instant::now();
        loop {
            if let Some(l) = self.find(&pred) {
                return l;
            }
            if let Ok(Some(status)) = self.child.try_wait() {
                std::thread::sleep(Duration::from_millis(200)); // let the readers drain
                if let Some(l) = self.find(&pred) {
                    return l;
                }
                panic!("{} exited ({status}) before {what}\n{}", self.name, self.text());
            }
            assert!(start.elapsed() < limit, "no {what} within {limit:?}\n{}", self.text());
            std::thread::sleep(Duration::from_millis(100));
        }
    }

    pub fn alive(&mut self) -> bool {
        self.child.try_wait().ok().flatten().is_none()
    }

    /// SIGINT, as Ctrl-C.
    pub fn interrupt(&self) {
        let _ = Command::new("kill").args(["-INT", &self.child.id().to_string()]).stderr(Stdio::null()).status();
    }

    /// SIGINT, then SIGKILL after 5 s.
    pub fn stop(&mut self) {
        self.interrupt();
        let start = Instant::now();
        while self.alive() && start.elapsed() < Duration::from_secs(5) {
            std::thread::sleep(Duration::from_millis(100));
        }
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

impl Drop for Proc {
    fn drop(&mut self) {
        self.stop();
    }
}
