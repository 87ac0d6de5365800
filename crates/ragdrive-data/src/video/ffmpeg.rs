//! The fallback decoder: an `ffmpeg` executable piping the wanted frames as raw RGB
//! (docs/video.md#fallback). No temporary files; the child is killed when anything goes
//! wrong, including no output for the stall timeout.

use crate::frames::RgbFrame;
use anyhow::{bail, Context, Result};
use std::collections::{BTreeMap, BTreeSet};
use std::io::Read;
use std::path::{Path, PathBuf};
use std::process::{Child, Command, Stdio};
use std::sync::mpsc;
use std::time::Duration;

/// The environment variable naming the ffmpeg executable; when set, PATH is not searched.
pub const FFMPEG_ENV: &str = "RAGDRIVE_FFMPEG";
/// How long ffmpeg may go without writing a byte before it is killed.
pub const STALL_TIMEOUT: Duration = Duration::from_secs(120);

/// Where ffmpeg is, or why there is none: `RAGDRIVE_FFMPEG` when set (an empty value or
/// a path that is not a file means none), else the first `ffmpeg` file on PATH.
pub fn find_ffmpeg() -> Result<PathBuf, String> {
    if let Some(value) = std::env::var_os(FFMPEG_ENV) {
        let path = PathBuf::from(&value);
        return if path.is_file() { Ok(path) } else { Err(format!("{FFMPEG_ENV}={} is not a file", path.display())) };
    }
    std::env::var_os("PATH")
        .iter()
        .flat_map(std::env::split_paths)
        .map(|dir| dir.join("ffmpeg"))
        .find(|p| p.is_file())
        .ok_or_else(|| "no ffmpeg on PATH".to_string())
}

/// Kills and reaps the child unless it was waited for.
struct ChildGuard(Option<Child>);

impl Drop for ChildGuard {
    fn drop(&mut self) {
        if let Some(child) = self.0.as_mut() {
            let _ = child.kill();
            let _ = child.wait();
        }
    }
}

/// Decodes the `wanted` frames (presentation order indices of the first video stream,
/// edit lists ignored as ragdrive's demuxer does) of `video`, each `width x height`.
pub fn decode_wanted(
    ffmpeg: &Path,
    video: &Path,
    wanted: &BTreeSet<usize>,
    (width, height): (usize, usize),
    stall: Duration,
) -> Result<BTreeMap<usize, RgbFrame>> {
    let select: Vec<String> = wanted.iter().map(|i| format!("eq(n\\,{i})")).collect();
    let mut command = Command::new(ffmpeg);
    command
        .args(["-nostdin", "-v", "error", "-ignore_editlist", "1", "-i"])
        .arg(video)
        .args(["-map", "0:v:0", "-an", "-sn", "-dn", "-vf"])
        .arg(format!("select={}", select.join("+")))
        .args(["-fps_mode", "passthrough", "-f", "rawvideo", "-pix_fmt", "rgb24", "pipe:1"])
        .stdin(Stdio::null())
        .stdout(Stdio::piped())
        .stderr(Stdio::piped());
    let mut child = ChildGuard(Some(command.spawn().with_context(|| format!("cannot run {}", ffmpeg.display()))?));
    let running = child.0.as_mut().expect("child present");
    let mut stdout = running.stdout.take().expect("piped stdout");
    let mut stderr = running.stderr.take().expect("piped stderr");
    let errors = std::thread::spawn(move || {
        let mut text = Vec::new();
        let _ = stderr.read_to_end(&mut text);
        let text = String::from_utf8_lossy(&text);
        let tail: Vec<char> = text.trim().chars().rev().take(2000).collect();
        tail.into_iter().rev().collect::<String>()
    });
    let frame_bytes = width * height * 3;
    let (sender, frames) = mpsc::channel();
    std::thread::spawn(move || loop {
        let mut frame = vec![0u8; frame_bytes];
        let mut filled = 0;
        while filled < frame_bytes {
            match stdout.read(&mut frame[filled..]) {
                Ok(0) | Err(_) => {
                    let _ = sender.send(Err(filled));
                    return;
                }
                Ok(n) => filled += n,
            }
        }
        if sender.send(Ok(frame)).is_err() {
            return;
        }
    });
    let mut out = BTreeMap::new();
    let mut indices = wanted.iter();
    let stderr_text = |errors: std::thread::JoinHandle<String>| errors.join().unwrap_or_default();
    loop {
        match frames.recv_timeout(stall) {
            Ok(Ok(rgb)) => match indices.next() {
                Some(&index) => {
                    out.insert(index, RgbFrame { height, width, rgb });
                }
                None => bail!("{} wrote more than the {} frames selected", ffmpeg.display(), wanted.len()),
            },
            Ok(Err(0)) => break,
            Ok(Err(partial)) => {
                bail!(
                    "{} wrote a partial frame ({partial} of {frame_bytes} bytes of {width}x{height} RGB)",
                    ffmpeg.display()
                )
            }
            Err(mpsc::RecvTimeoutError::Timeout) => {
                bail!("{} wrote nothing for {} s; killed it", ffmpeg.display(), stall.as_secs_f64())
            }
            Err(mpsc::RecvTimeoutError::Disconnected) => break,
        }
    }
    let status = child.0.take().expect("child present").wait().context("waiting for ffmpeg")?;
    if !status.success() {
        bail!("{} failed ({status}): {}", ffmpeg.display(), stderr_text(errors));
    }
    if out.len() != wanted.len() {
        bail!(
            "{} wrote {} of the {} frames selected (the file holds fewer frames than its sample table says?)",
            ffmpeg.display(),
            out.len(),
            wanted.len()
        );
    }
    Ok(out)
}
