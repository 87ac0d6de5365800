//! GPU time of recorded work from timestamp queries, where the adapter offers them.
//!
//! With timestamps enabled, every compute pass of a [`super::Recorder`] writes a timestamp
//! at its beginning and its end; at submit the pairs are resolved into a small read-back
//! buffer that is kept pending here. [`GpuContext::take_gpu_seconds`] waits for the GPU,
//! reads every pending buffer and returns the summed pass durations since the last call:
//! the compute time of the stage that just ran, without host-side recording, copies between
//! passes or read-back latency.

use std::sync::atomic::{AtomicBool, Ordering};
use std::sync::Mutex;

use anyhow::{anyhow, Result};

use super::context::GpuContext;

/// Passes per recorder that are timed (later passes run untimed; recorders in this engine
/// open a handful).
pub(crate) const MAX_TIMED_PASSES: u32 = 128;

/// The timestamp query set of one recorder.
pub(crate) struct PassQueries {
    pub(crate) set: wgpu::QuerySet,
    pub(crate) used: u32,
}

impl PassQueries {
    pub(crate) fn new(ctx: &GpuContext) -> Self {
        let set = ctx.device.create_query_set(&wgpu::QuerySetDescriptor {
            label: Some("pass timestamps"),
            ty: wgpu::QueryType::Timestamp,
            count: 2 * MAX_TIMED_PASSES,
        });
        Self { set, used: 0 }
    }

    /// Timestamp writes for the next pass, while there is room.
    pub(crate) fn next(&mut self) -> Option<wgpu::ComputePassTimestampWrites<'_>> {
        if self.used == MAX_TIMED_PASSES {
            return None;
        }
        let i = self.used;
        self.used += 1;
        Some(wgpu::ComputePassTimestampWrites {
            query_set: &self.set,
            beginning_of_pass_write_index: Some(2 * i),
            end_of_pass_write_index: Some(2 * i + 1),
        })
    }

    /// Resolves the used pairs into a read-back buffer (recorded after the last pass).
    pub(crate) fn resolve(&self, ctx: &GpuContext, encoder: &mut wgpu::CommandEncoder) -> Option<(wgpu::Buffer, u32)> {
        if self.used == 0 {
            return None;
        }
        let bytes = 2 * self.used as u64 * wgpu::QUERY_SIZE as u64;
        let resolved = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("timestamps"),
            size: bytes,
            usage: wgpu::BufferUsages::QUERY_RESOLVE | wgpu::BufferUsages::COPY_SRC,
            mapped_at_creation: false,
        });
        let readback = ctx.device.create_buffer(&wgpu::BufferDescriptor {
            label: Some("timestamps readback"),
            size: bytes,
            usage: wgpu::BufferUsages::MAP_READ | wgpu::BufferUsages::COPY_DST,
            mapped_at_creation: false,
        });
        encoder.resolve_query_set(&self.set, 0..2 * self.used, &resolved, 0);
        encoder.copy_buffer_to_buffer(&resolved, 0, &readback, 0, bytes);
        Some((readback, self.used))
    }
}

/// Resolved timestamps of submitted work not yet read. Off until
/// [`GpuContext::set_gpu_timing`] turns it on, so that work nobody times (training,
/// benchmarks) does not pay for queries or pile up read-back buffers.
#[derive(Default)]
pub(crate) struct GpuTimer {
    enabled: AtomicBool,
    pending: Mutex<Vec<(wgpu::Buffer, u32)>>,
}

impl GpuTimer {
    pub(crate) fn enabled(&self) -> bool {
        self.enabled.load(Ordering::Relaxed)
    }

    pub(crate) fn push(&self, readback: (wgpu::Buffer, u32)) {
        self.pending.lock().expect("timer lock").push(readback);
    }
}

impl GpuContext {
    /// Turns pass timing on or off; returns whether the adapter can time at all.
    pub fn set_gpu_timing(&self, on: bool) -> bool {
        match &self.timer {
            Some(timer) => {
                timer.enabled.store(on, Ordering::Relaxed);
                if !on {
                    timer.pending.lock().expect("timer lock").clear();
                }
                true
            }
            None => false,
        }
    }

    /// Seconds of GPU compute since the last call (see the module doc); `None` when the
    /// adapter offers no timestamp queries.
    pub fn take_gpu_seconds(&self) -> Result<Option<f64>> {
        let Some(timer) = &self.timer else {
            return Ok(None);
        };
        let pending: Vec<_> = std::mem::take(&mut *timer.pending.lock().expect("timer lock"));
        if pending.is_empty() {
            return Ok(Some(0.0));
        }
        let (tx, rx) = std::sync::mpsc::channel();
        for (n, (buffer, _)) in pending.iter().enumerate() {
            let tx = tx.clone();
            buffer.slice(..).map_async(wgpu::MapMode::Read, move |r| {
                let _ = tx.send((n, r));
            });
        }
        drop(tx);
        self.wait()?;
        for (_, r) in rx.iter() {
            r.map_err(|e| anyhow!("mapping timestamps: {e}"))?;
        }
        let period_ns = self.queue.get_timestamp_period() as f64;
        let mut ticks = 0u64;
        for (buffer, passes) in &pending {
            let view = buffer.slice(..).get_mapped_range().map_err(|e| anyhow!("mapping timestamps: {e:?}"))?;
            let stamps: &[u64] = bytemuck::cast_slice(&view);
            for p in 0..*passes as usize {
                ticks += stamps[2 * p + 1].saturating_sub(stamps[2 * p]);
            }
        }
        Ok(Some(ticks as f64 * period_ns * 1e-9))
    }
}
