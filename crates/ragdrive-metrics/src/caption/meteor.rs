//! METEOR 1.5 through the official jar, driven over its `-stdio` protocol
//! exactly as pycocoevalcap's `meteor.py` does:
//! `java -jar -Xmx2G meteor-1.5.jar - - -stdio -l en -norm` (run in the jar's
//! folder so it finds `data/paraphrase-en.gz`), one
//! `SCORE ||| ref 1 ||| ... ||| ref n ||| hyp` line per segment (answered by a
//! statistics line), then `EVAL ||| stats 1 ||| ... ||| stats N`, answered by
//! one score per segment and then the corpus score, which is what is reported.
//! As in `meteor.py`, `|||` is removed from the hypothesis and double spaces
//! in it are collapsed once; references are passed as they are.

use std::io::{BufRead, BufReader, Write};
use std::path::{Path, PathBuf};
use std::process::{Child, ChildStdin, ChildStdout, Command, Stdio};

use anyhow::{bail, Context, Result};

/// Environment variable naming the jar when `--meteor-jar` is not given.
pub const JAR_ENV: &str = "RAGDRIVE_METEOR_JAR";

const JAR_NAME: &str = "meteor-1.5.jar";

/// Where the jar was found, and how.
#[derive(Debug, Clone)]
pub struct JarLocation {
    pub path: PathBuf,
    /// `true` when the user named the jar (flag or environment variable):
    /// failures are then errors instead of "METEOR unavailable".
    pub explicit: bool,
}

/// `lib*/python3*/site-packages` (and `dist-packages`) folders below `root`.
fn site_packages_below(root: &Path) -> Vec<PathBuf> {
    let mut found = Vec::new();
    for lib in ["lib", "lib64"] {
        let Ok(entries) = std::fs::read_dir(root.join(lib)) else { continue };
        for entry in entries.flatten() {
            let name = entry.file_name();
            if name.to_string_lossy().starts_with("python3") {
                for kind in ["site-packages", "dist-packages"] {
                    found.push(entry.path().join(kind));
                }
            }
        }
    }
    found
}

/// Python installation roots to scan for an installed pycocoevalcap.
fn python_roots() -> Vec<PathBuf> {
    let mut roots: Vec<PathBuf> = ["/usr", "/usr/local"].iter().map(PathBuf::from).collect();
    for var in ["VIRTUAL_ENV", "CONDA_PREFIX"] {
        if let Some(v) = std::env::var_os(var) {
            roots.push(PathBuf::from(v));
        }
    }
    if let Some(home) = std::env::var_os("HOME") {
        roots.push(PathBuf::from(home).join(".local"));
    }
    // Virtual environments installed under /opt (e.g. /opt/refenv).
    if let Ok(entries) = std::fs::read_dir("/opt") {
        roots.extend(entries.flatten().map(|e| e.path()));
    }
    roots
}

/// Finds the jar: explicit path, then `RAGDRIVE_METEOR_JAR`, then
/// `pycocoevalcap/meteor/meteor-1.5.jar` in a scanned site-packages folder.
pub fn locate_jar(explicit: Option<&Path>) -> Result<Option<JarLocation>> {
    let named = explicit.map(Path::to_path_buf).or_else(|| std::env::var_os(JAR_ENV).map(PathBuf::from));
    if let Some(path) = named {
        if !path.is_file() {
            bail!("METEOR jar {} does not exist (from --meteor-jar or {JAR_ENV})", path.display());
        }
        return Ok(Some(JarLocation { path, explicit: true }));
    }
    let found = python_roots()
        .iter()
        .flat_map(|root| site_packages_below(root))
        .map(|site| site.join("pycocoevalcap").join("meteor").join(JAR_NAME))
        .find(|jar| jar.is_file());
    Ok(found.map(|path| JarLocation { path, explicit: false }))
}

/// A running `meteor-1.5.jar -stdio` process.
struct MeteorProcess {
    child: Child,
    stdin: ChildStdin,
    stdout: BufReader<ChildStdout>,
}

impl MeteorProcess {
    fn start(jar: &Path) -> Result<Self> {
        let dir = jar.parent().filter(|d| !d.as_os_str().is_empty()).unwrap_or(Path::new("."));
        let file = jar.file_name().context("METEOR jar path has no file name")?;
        let mut child = Command::new("java")
            .arg("-jar")
            .arg("-Xmx2G")
            .arg(file)
            .args(["-", "-", "-stdio", "-l", "en", "-norm"])
            .current_dir(dir)
            .stdin(Stdio::piped())
            .stdout(Stdio::piped())
            .stderr(Stdio::null())
            .spawn()
            .with_context(|| format!("starting `java -jar {}` (is java installed?)", jar.display()))?;
        let stdin = child.stdin.take().context("METEOR stdin unavailable")?;
        let stdout = BufReader::new(child.stdout.take().context("METEOR stdout unavailable")?);
        Ok(MeteorProcess { child, stdin, stdout })
    }

    fn ask(&mut self, line: &str) -> Result<()> {
        writeln!(self.stdin, "{line}").and_then(|()| self.stdin.flush()).context("writing to METEOR")
    }

    fn answer(&mut self) -> Result<String> {
        let mut line = String::new();
        let n = self.stdout.read_line(&mut line).context("reading from METEOR")?;
        if n == 0 {
            bail!("METEOR exited early (check java and the jar's data/ folder)");
        }
        Ok(line.trim().to_string())
    }
}

impl Drop for MeteorProcess {
    fn drop(&mut self) {
        // Killing a process that already exited fails harmlessly.
        let _ = self.child.kill();
        let _ = self.child.wait();
    }
}

/// The hypothesis clean-up `meteor.py` applies before sending it.
fn clean_hypothesis(hypothesis: &str) -> String {
    hypothesis.replace("|||", "").replace("  ", " ")
}

/// Corpus METEOR of tokenized hypotheses against tokenized references.
pub fn corpus_meteor(jar: &Path, segments: &[(&str, Vec<&str>)]) -> Result<f64> {
    let mut meteor = MeteorProcess::start(jar)?;
    let mut eval_line = String::from("EVAL");
    for (hypothesis, references) in segments {
        meteor.ask(&format!("SCORE ||| {} ||| {}", references.join(" ||| "), clean_hypothesis(hypothesis)))?;
        eval_line.push_str(" ||| ");
        eval_line.push_str(&meteor.answer()?);
    }
    meteor.ask(&eval_line)?;
    for _ in segments {
        meteor.answer()?;
    }
    let total = meteor.answer()?;
    total.parse::<f64>().with_context(|| format!("METEOR answered {total:?} instead of a score"))
}
