//! Helpers for aloft's cross-crate tests: finding (or building) the board binary and QEMU, and
//! deciding whether a test that needs them skips or fails.

use std::path::{Path, PathBuf};
use std::process::Command;

/// Whether `ALOFT_REQUIRE_QEMU=1`: tests that need QEMU or the thumb target fail instead of skipping.
pub fn qemu_required() -> bool {
    std::env::var("ALOFT_REQUIRE_QEMU").is_ok_and(|v| v == "1")
}

/// Skips (returns `None`, with a note on stderr) or fails (panics) when a prerequisite is missing.
fn missing(what: &str) -> Option<PathBuf> {
    if qemu_required() {
        panic!("ALOFT_REQUIRE_QEMU=1 but {what}");
    }
    eprintln!("skipping: {what} (set ALOFT_REQUIRE_QEMU=1 to make this a failure)");
    None
}

/// The workspace root.
pub fn workspace_root() -> PathBuf {
    Path::new(env!("CARGO_MANIFEST_DIR")).join("..")
}

/// The release board binary, built if needed with cargo; `None` (skipped) when QEMU or the
/// thumb target is not installed.
pub fn board_elf() -> Option<PathBuf> {
    let qemu = Command::new("qemu-system-arm").arg("--version").output();
    if !qemu.is_ok_and(|o| o.status.success()) {
        return missing("qemu-system-arm is not installed (apt-get install -y qemu-system-arm)");
    }
    let cargo = std::env::var("CARGO").unwrap_or_else(|_| "cargo".into());
    let out = Command::new(&cargo)
        .current_dir(workspace_root())
        .args([
            "build",
            "--release",
            "-p",
            "aloft-firmware",
            "--features",
            "board",
        ])
        .args(["--target", "thumbv7em-none-eabihf"])
        .output();
    match out {
        Ok(o) if o.status.success() => {}
        Ok(o) => {
            let err = String::from_utf8_lossy(&o.stderr);
            return missing(&format!(
                "the board binary did not build (is the target installed? rustup target add thumbv7em-none-eabihf):\n{err}"
            ));
        }
        Err(e) => return missing(&format!("cargo could not be run: {e}")),
    }
    let elf = sim_host::link::default_firmware_elf();
    if elf.exists() {
        Some(elf)
    } else {
        missing(&format!("the board binary is not at {}", elf.display()))
    }
}

/// QEMU running `elf` with USART1 on a new pseudo-terminal, and the terminal's path (what a real
/// board on a USB serial adapter looks like to the host). The child is killed on drop.
pub struct QemuOnPty {
    child: std::process::Child,
    /// The pseudo-terminal, e.g. `/dev/pts/3`.
    pub path: String,
}

impl QemuOnPty {
    /// Starts QEMU and reads the terminal's path from its first line.
    pub fn spawn(elf: &Path) -> Self {
        use std::io::BufRead;
        let mut child = Command::new("qemu-system-arm")
            .args([
                "-M",
                "netduinoplus2",
                "-display",
                "none",
                "-monitor",
                "none",
            ])
            // The board's log (semihosting console) to nothing: by default QEMU writes it to
            // stderr.
            .args([
                "-serial",
                "pty",
                "-chardev",
                "null,id=semilog",
                "-semihosting-config",
                "enable=on,target=native,chardev=semilog",
            ])
            .arg("-kernel")
            .arg(elf)
            .stdin(std::process::Stdio::null())
            .stdout(std::process::Stdio::piped())
            .stderr(std::process::Stdio::inherit())
            .spawn()
            .expect("qemu-system-arm starts");
        let stdout = child.stdout.take().expect("piped stdout");
        let mut line = String::new();
        std::io::BufReader::new(stdout)
            .read_line(&mut line)
            .expect("QEMU names its pty");
        // "char device redirected to /dev/pts/3 (label serial0)"
        let path = line
            .split_whitespace()
            .find(|w| w.starts_with("/dev/"))
            .unwrap_or_else(|| panic!("no pty in QEMU's line: {line}"))
            .to_string();
        Self { child, path }
    }
}

impl Drop for QemuOnPty {
    fn drop(&mut self) {
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}
