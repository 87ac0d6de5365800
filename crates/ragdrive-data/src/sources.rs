//! Whether a clip's frames or video can be read, without loading the clip: the check
//! behind `data check`. The quick check finds every file and directory; the deep one also
//! reads every frame's header (format, size within the limits, file complete; see
//! [`crate::frames::decode`]) and checks that a clip's frames share one size, and probes
//! a video's container.

use crate::frames::decode::probe_frame;
use crate::frames::listing::list_frame_dir;
use crate::manifest::ClipSource;
use crate::video::probe_video;
use anyhow::{bail, Result};
use std::path::{Path, PathBuf};

/// Checks that `source` is there (and, `deep`, readable); the error names the path.
pub fn check_source(source: &ClipSource, deep: bool) -> Result<()> {
    match source {
        ClipSource::Video { path, .. } => {
            require_file(path, "video")?;
            if deep {
                probe_video(path)?;
            }
        }
        ClipSource::FrameDir(dir) => {
            if !dir.is_dir() {
                bail!("frame directory {} {}", dir.display(), missing(dir));
            }
            let frames = list_frame_dir(dir)?;
            if deep {
                check_frame_headers(&frames)?;
            }
        }
        ClipSource::FrameFiles(files) => {
            for file in files {
                require_file(file, "frame file")?;
            }
            if deep {
                check_frame_headers(files)?;
            }
        }
    }
    Ok(())
}

fn require_file(path: &Path, what: &str) -> Result<()> {
    if !path.is_file() {
        bail!("{what} {} {}", path.display(), missing(path));
    }
    Ok(())
}

fn missing(path: &Path) -> &'static str {
    if path.exists() {
        "is not what the manifest says it is (a file where a directory is expected or the reverse)"
    } else {
        "does not exist"
    }
}

/// Reads every frame's header; all frames must have the first one's size.
fn check_frame_headers(frames: &[PathBuf]) -> Result<()> {
    let mut first: Option<(&PathBuf, u32, u32)> = None;
    for frame in frames {
        let info = probe_frame(frame)?;
        match first {
            None => first = Some((frame, info.width, info.height)),
            Some((path, w, h)) if (w, h) != (info.width, info.height) => bail!(
                "frames differ in size: {} is {}x{} but {} is {w}x{h} (width x height)",
                frame.display(),
                info.width,
                info.height,
                path.display()
            ),
            Some(_) => {}
        }
    }
    Ok(())
}
