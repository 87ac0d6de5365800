//! In-process H.264 decoding with Cisco's OpenH264 (the `openh264` crate, built from its
//! bundled C sources). OpenH264 decodes Constrained Baseline, Main and High streams
//! without B-frames, 8-bit 4:2:0 progressive: [`unsupported`] says why a stream is not one.

use super::bmff::VideoTrack;
use super::convert::YuvToRgb;
use super::h264::{sample_to_annex_b, AvcConfig, Sps};
use crate::frames::RgbFrame;
use openh264::decoder::{Decoder, DecoderConfig};
use openh264::formats::YUVSource;
use openh264::OpenH264API;
use std::collections::{BTreeMap, BTreeSet};

/// Why OpenH264 cannot decode a stream of this SPS and sample table, if it cannot.
pub fn unsupported(sps: &Sps, reordered: bool) -> Option<String> {
    if sps.chroma_format_idc != 1 {
        let format = ["4:0:0", "4:2:0", "4:2:2", "4:4:4"].get(sps.chroma_format_idc as usize).unwrap_or(&"?");
        return Some(format!("{format} chroma"));
    }
    if sps.bit_depth_luma != 8 || sps.bit_depth_chroma != 8 {
        return Some(format!("{}-bit samples", sps.bit_depth_luma.max(sps.bit_depth_chroma)));
    }
    if !sps.frame_mbs_only {
        return Some("interlaced coding".into());
    }
    if reordered || sps.max_num_reorder_frames.is_some_and(|n| n > 0) {
        return Some("B-frames".into());
    }
    None
}

/// Decodes the samples up to the last wanted frame, from the sync sample at or before
/// the first one, and converts the wanted frames (presentation = decode order, as no
/// frame is reordered) to RGB. `Err` says why OpenH264 failed.
pub fn decode_wanted(
    data: &[u8],
    track: &VideoTrack,
    config: &AvcConfig,
    sps: &Sps,
    wanted: &BTreeSet<usize>,
) -> Result<BTreeMap<usize, RgbFrame>, String> {
    let (Some(&first), Some(&last)) = (wanted.first(), wanted.last()) else {
        return Ok(BTreeMap::new());
    };
    let start = track.samples.sync_at_or_before(first);
    let colour = YuvToRgb::new(sps.full_range, sps.matrix_coefficients);
    let mut decoder = Decoder::with_api_config(OpenH264API::from_source(), DecoderConfig::new())
        .map_err(|e| format!("OpenH264 did not start: {e}"))?;
    let mut out = BTreeMap::new();
    let mut next = start;
    let mut keep = |yuv: &dyn YUVSource, next: &mut usize| -> Result<(), String> {
        let (width, height) = yuv.dimensions();
        if (width as u32, height as u32) != (sps.width, sps.height) {
            return Err(format!(
                "OpenH264 returned a {width}x{height} picture; the SPS declares {}x{}",
                sps.width, sps.height
            ));
        }
        if wanted.contains(next) {
            let (ys, us, vs) = yuv.strides();
            let rgb = colour.convert([yuv.y(), yuv.u(), yuv.v()], [ys, us, vs], width, height);
            out.insert(*next, RgbFrame { height, width, rgb });
        }
        *next += 1;
        Ok(())
    };
    let mut stream = config.annex_b_headers();
    for i in start..=last {
        let (offset, size) = (track.samples.offsets[i] as usize, track.samples.sizes[i] as usize);
        sample_to_annex_b(&data[offset..offset + size], config.length_size, &mut stream)
            .map_err(|e| format!("sample {i}: {e}"))?;
        match decoder.decode(&stream) {
            Ok(Some(yuv)) => keep(&yuv, &mut next)?,
            Ok(None) => {}
            Err(e) => return Err(format!("OpenH264 failed on sample {i}: {e}")),
        }
        stream.clear();
    }
    if next <= last {
        for yuv in decoder.flush_remaining().map_err(|e| format!("OpenH264 failed to flush: {e}"))? {
            keep(&yuv, &mut next)?;
        }
    }
    if next <= last {
        return Err(format!("OpenH264 returned {} pictures for samples {start}..={last}", next - start));
    }
    Ok(out)
}
