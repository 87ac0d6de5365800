//! The CLIP ViT video tower on the GPU: HF `CLIPVisionModel`, optionally with LanguageBind's
//! temporal attention (`add_time_attn`), in the order of `tools/fixtures_vision/README.md`
//! ("Forward semantics").
//!
//! Notation: F frames in all (clips x T frames per clip, clip-major), N = 1 + grid^2 tokens
//! per frame (CLS first, patches row-major), D width, H heads, I MLP width. Activations are
//! [F, N, D] row-major throughout. [`VisionTower::record`] records the whole forward and
//! leaves the selected hidden state and the per-frame pooled rows on the GPU
//! ([`TowerStates`]), for the video rows and the projector to follow in the same submit;
//! [`VisionTower::forward_clips`] is the host-in, host-out form.

use anyhow::{bail, Result};

use super::config::VisionConfig;
use crate::gpu::{GpuBuffer, GpuContext, Recorder};
use crate::kernels::attention::{attention, Attention, Strided};
use crate::kernels::elementwise::{add_broadcast_inplace, add_inplace, unary};
use crate::kernels::im2col::{im2col, PatchGeometry};
use crate::kernels::{matmul, Activation, Matrix, Rows, Span};
use crate::models::layers::{LayerNorm, Linear};
use crate::models::var_builder::VarBuilder;

/// What one forward returns.
#[derive(Clone, Debug)]
pub struct VisionOutput {
    /// [frames, tokens, width]: `hidden_states[feature_index]`, all tokens, CLS first; no
    /// `post_layernorm` (as Video-LLaVA's features).
    pub hidden: Vec<f32>,
    /// [frames, width]: `post_layernorm` of each frame's CLS after the last layer
    /// (HF `pooler_output` for [frames, C, H, W] input).
    pub pooled_frames: Vec<f32>,
    /// [clips, width]: mean over each clip's frames of `pooled_frames` (LanguageBind's
    /// `pooler_output` for [clips, C, T, H, W] input; the retriever's video key).
    pub pooled: Vec<f32>,
    pub clips: usize,
    pub frames: usize,
    pub tokens: usize,
    pub width: usize,
}

/// Sizes of one forward.
#[derive(Clone, Copy)]
struct Shape {
    clips: usize,
    /// Frames per clip.
    frames_per_clip: usize,
    /// Tokens per frame.
    tokens: usize,
    width: usize,
    heads: usize,
}

impl Shape {
    fn frames(&self) -> usize {
        self.clips * self.frames_per_clip
    }

    fn rows(&self) -> usize {
        self.frames() * self.tokens
    }

    fn values(&self) -> usize {
        self.rows() * self.width
    }
}

/// Which sequences an attention runs over.
#[derive(Clone, Copy)]
enum Sequences {
    /// The N tokens of each frame (CLIP self-attention).
    TokensOfFrame,
    /// The T frames of each clip at one token position (LanguageBind temporal attention).
    FramesAtToken,
}

/// Scratch activations of one forward, all dense.
struct Scratch {
    /// [F*N, D] normalised input of the current block.
    normed: GpuBuffer,
    q: GpuBuffer,
    k: GpuBuffer,
    v: GpuBuffer,
    /// [F*N, D] attention output before `out_proj`.
    attended: GpuBuffer,
    /// [F*N, D] block output before the residual add.
    block_out: GpuBuffer,
    /// [F*N, I] MLP hidden before / after the activation.
    mlp_in: GpuBuffer,
    mlp_act: GpuBuffer,
}

impl Scratch {
    fn new(ctx: &GpuContext, s: &Shape, intermediate: usize) -> Result<Self> {
        let n = s.values();
        Ok(Self {
            normed: ctx.scratch(n)?,
            q: ctx.scratch(n)?,
            k: ctx.scratch(n)?,
            v: ctx.scratch(n)?,
            attended: ctx.scratch(n)?,
            block_out: ctx.scratch(n)?,
            mlp_in: ctx.scratch(s.rows() * intermediate)?,
            mlp_act: ctx.scratch(s.rows() * intermediate)?,
        })
    }
}

/// `CLIPVisionEmbeddings`: patch conv (no bias), CLS, learned positions 0..N.
struct Embeddings {
    /// Conv weight [D, C, P, P] viewed as [D, C*P*P].
    patch: Matrix,
    /// [N, D]: `position_embedding.weight` with `class_embedding` added to row 0, so that
    /// one broadcast add over zero CLS rows and the patch rows finishes the embeddings.
    base: GpuBuffer,
}

/// `CLIPAttention`: q/k/v/out projections with bias, scale head_dim^-0.5, no mask.
struct SelfAttention {
    q: Linear,
    k: Linear,
    v: Linear,
    out: Linear,
}

/// `CLIPMLP`: fc1 -> activation -> fc2.
struct Mlp {
    fc1: Linear,
    fc2: Linear,
    act: Activation,
}

/// LanguageBind's per-layer temporal part.
struct Temporal {
    /// [T, N, D]: `temporal_embedding[0, t]` repeated for every token, so a broadcast add
    /// with period T*N*D adds frame t's row to every token of frame t of every clip.
    embedding: GpuBuffer,
    norm: LayerNorm,
    attn: SelfAttention,
}

struct EncoderLayer {
    temporal: Option<Temporal>,
    layer_norm1: LayerNorm,
    self_attn: SelfAttention,
    layer_norm2: LayerNorm,
    mlp: Mlp,
}

/// A loaded tower. `prefix` is the tensor-name prefix (`vision_model.`, `video_tower.`,
/// `video_tower.vision_model.`).
pub struct VisionTower {
    pub cfg: VisionConfig,
    embeddings: Embeddings,
    pre_layrnorm: LayerNorm,
    layers: Vec<EncoderLayer>,
    post_layernorm: LayerNorm,
}

impl SelfAttention {
    fn load(vb: &VarBuilder, d: usize) -> Result<Self> {
        let proj = |name: &str| vb.linear(name, d, d, true);
        Ok(Self { q: proj("q_proj")?, k: proj("k_proj")?, v: proj("v_proj")?, out: proj("out_proj")? })
    }

    /// Records out [F*N, D] = out_proj(attention(q(x), k(x), v(x))) over `seq` sequences.
    fn record(
        &self,
        rec: &mut Recorder,
        x: &GpuBuffer,
        s: &Shape,
        seq: Sequences,
        tmp: &Scratch,
        out: &GpuBuffer,
    ) -> Result<()> {
        let (rows, d) = (s.rows(), s.width);
        self.q.record(rec, Rows::dense(x, rows, d), Rows::dense(&tmp.q, rows, d))?;
        self.k.record(rec, Rows::dense(x, rows, d), Rows::dense(&tmp.k, rows, d))?;
        self.v.record(rec, Rows::dense(x, rows, d), Rows::dense(&tmp.v, rows, d))?;
        let head_dim = d / s.heads;
        let scale = (head_dim as f32).powf(-0.5);
        // One dispatch covers all frames; the temporal layout needs one per clip, since
        // (clip, token) sequences are not evenly strided.
        let (groups, group_stride, batches, seq_len, seq_stride, batch_stride) = match seq {
            Sequences::TokensOfFrame => (1, 0, s.frames(), s.tokens, d, s.tokens * d),
            Sequences::FramesAtToken => {
                (s.clips, s.frames_per_clip * s.tokens * d, s.tokens, s.frames_per_clip, s.tokens * d, d)
            }
        };
        for g in 0..groups {
            let view = |buf| Strided { buf, offset: g * group_stride, seq_stride, batch_stride };
            attention(
                rec,
                &Attention {
                    q: view(&tmp.q),
                    k: view(&tmp.k),
                    v: view(&tmp.v),
                    out: view(&tmp.attended),
                    n_q: seq_len,
                    n_kv: seq_len,
                    heads: s.heads,
                    kv_heads: s.heads,
                    head_dim,
                    batches,
                    causal: None,
                    scale,
                },
            )?;
        }
        self.out.record(rec, Rows::dense(&tmp.attended, rows, d), Rows::dense(out, rows, d))
    }
}

impl Mlp {
    fn load(vb: &VarBuilder, cfg: &VisionConfig) -> Result<Self> {
        let (d, i) = (cfg.hidden_size, cfg.intermediate_size);
        Ok(Self { fc1: vb.linear("fc1", i, d, true)?, fc2: vb.linear("fc2", d, i, true)?, act: cfg.activation })
    }

    /// Records out [F*N, D] = fc2(act(fc1(x))).
    fn record(&self, rec: &mut Recorder, x: &GpuBuffer, s: &Shape, tmp: &Scratch, out: &GpuBuffer) -> Result<()> {
        let (rows, d, i) = (s.rows(), s.width, self.fc1.out_width());
        self.fc1.record(rec, Rows::dense(x, rows, d), Rows::dense(&tmp.mlp_in, rows, i))?;
        unary(rec, self.act, rows * i, Span::of(&tmp.mlp_in), Span::of(&tmp.mlp_act))?;
        self.fc2.record(rec, Rows::dense(&tmp.mlp_act, rows, i), Rows::dense(out, rows, d))
    }
}

impl EncoderLayer {
    /// Loads one `encoder.layers.N` scope.
    fn load(vb: &VarBuilder, cfg: &VisionConfig) -> Result<Self> {
        let (d, eps) = (cfg.hidden_size, cfg.layer_norm_eps);
        let temporal = match cfg.temporal_frames {
            Some(t) => Some(Temporal::load(vb, cfg, t)?),
            None if vb.contains("temporal_embedding") => bail!(
                "the checkpoint has `{}` but the config does not set add_time_attn: wrong config for these weights",
                vb.name("temporal_embedding")
            ),
            None => None,
        };
        Ok(Self {
            temporal,
            layer_norm1: vb.pp("layer_norm1").layer_norm(d, eps)?,
            self_attn: SelfAttention::load(&vb.pp("self_attn"), d)?,
            layer_norm2: vb.pp("layer_norm2").layer_norm(d, eps)?,
            mlp: Mlp::load(&vb.pp("mlp"), cfg)?,
        })
    }

    /// Records h [F, N, D] -> h, in place.
    fn record(&self, rec: &mut Recorder, h: &GpuBuffer, s: &Shape, tmp: &Scratch) -> Result<()> {
        if let Some(temporal) = &self.temporal {
            temporal.record(rec, h, s, tmp)?;
        }
        // h = h + self_attn(layer_norm1(h)) over the tokens of each frame
        self.layer_norm1.record(rec, Rows::dense(h, s.rows(), s.width), &tmp.normed)?;
        self.self_attn.record(rec, &tmp.normed, s, Sequences::TokensOfFrame, tmp, &tmp.block_out)?;
        add_inplace(rec, s.values(), Span::of(&tmp.block_out), Span::of(h))?;
        // h = h + mlp(layer_norm2(h))
        self.layer_norm2.record(rec, Rows::dense(h, s.rows(), s.width), &tmp.normed)?;
        self.mlp.record(rec, &tmp.normed, s, tmp, &tmp.block_out)?;
        add_inplace(rec, s.values(), Span::of(&tmp.block_out), Span::of(h))
    }
}

impl Temporal {
    /// Loads the temporal part of one `encoder.layers.N` scope, for `frames` frames.
    fn load(vb: &VarBuilder, cfg: &VisionConfig, frames: usize) -> Result<Self> {
        let (d, n) = (cfg.hidden_size, cfg.tokens());
        let table = vb.host("temporal_embedding", &[1, frames, d])?;
        let embedding: Vec<f32> =
            table.chunks_exact(d).flat_map(|row| row.iter().copied().cycle().take(n * d)).collect();
        Ok(Self {
            embedding: vb.ctx().upload(&embedding)?,
            norm: vb.pp("temporal_layer_norm1").layer_norm(d, cfg.layer_norm_eps)?,
            attn: SelfAttention::load(&vb.pp("temporal_attn"), d)?,
        })
    }

    /// Records h [F, N, D] -> h, in place:
    /// h += temporal_embedding[t] (frame t, every token);
    /// h = h + temporal_attn(temporal_layer_norm1(h)) over the frames at each token position.
    fn record(&self, rec: &mut Recorder, h: &GpuBuffer, s: &Shape, tmp: &Scratch) -> Result<()> {
        add_broadcast_inplace(
            rec,
            s.values(),
            s.frames_per_clip * s.tokens * s.width,
            Span::of(&self.embedding),
            Span::of(h),
        )?;
        self.norm.record(rec, Rows::dense(h, s.rows(), s.width), &tmp.normed)?;
        self.attn.record(rec, &tmp.normed, s, Sequences::FramesAtToken, tmp, &tmp.block_out)?;
        add_inplace(rec, s.values(), Span::of(&tmp.block_out), Span::of(h))
    }
}

impl Embeddings {
    /// Loads the `embeddings` scope.
    fn load(vb: &VarBuilder, cfg: &VisionConfig) -> Result<Self> {
        let (d, c, p, n) = (cfg.hidden_size, cfg.num_channels, cfg.patch_size, cfg.tokens());
        let conv = vb.pp("patch_embedding");
        if conv.contains("bias") {
            bail!(
                "`{}` is present: CLIP's patch embedding has no bias and this engine does not apply one",
                conv.name("bias")
            );
        }
        let patch = conv.matrix("weight", &[d, c, p, p])?;
        let class = vb.host("class_embedding", &[d])?;
        let mut base = vb.host("position_embedding.weight", &[n, d])?;
        for (b, c) in base.iter_mut().zip(&class) {
            *b += c;
        }
        Ok(Self { patch, base: vb.ctx().upload(&base)? })
    }

    /// Records pixels [F, C, S, S] -> out [F, N, D], via `patches` [F * grid^2, C*P*P].
    /// `out` must be zero-filled: CLS rows stay zero until the base is added.
    fn record(
        &self,
        rec: &mut Recorder,
        g: PatchGeometry,
        pixels: &GpuBuffer,
        patches: &GpuBuffer,
        s: &Shape,
        out: &GpuBuffer,
    ) -> Result<()> {
        let (patches_per_frame, k, d) = (g.patches_per_frame(), g.row_len(), s.width);
        im2col(rec, g, pixels, patches)?;
        // Patch rows of frame f go to tokens 1..N of that frame.
        for f in 0..s.frames() {
            let x = Rows { buf: patches, offset: f * patches_per_frame * k, rows: patches_per_frame, stride: k };
            let y = Rows { buf: out, offset: (f * s.tokens + 1) * d, rows: patches_per_frame, stride: d };
            matmul::linear(rec, x, &self.patch, None, y)?;
        }
        add_broadcast_inplace(rec, s.values(), s.tokens * d, Span::of(&self.base), Span::of(out))
    }
}

/// What a recorded forward leaves on the GPU (valid once the recording is submitted).
pub struct TowerStates {
    /// [frames, tokens, width]: `hidden_states[feature_index]`, all tokens, CLS first; no
    /// `post_layernorm` (as Video-LLaVA's features).
    pub hidden: GpuBuffer,
    /// [frames, width]: `post_layernorm` of each frame's CLS after the last layer.
    pub pooled_frames: GpuBuffer,
    pub clips: usize,
    pub frames_per_clip: usize,
    pub tokens: usize,
    pub width: usize,
}

impl TowerStates {
    fn frames(&self) -> usize {
        self.clips * self.frames_per_clip
    }

    /// rows [clips * frames, width] -> [clips, width], the mean over each clip's frames
    /// (an f32 sum, then one division).
    fn mean_over_frames(&self, rows: &[f32]) -> Vec<f32> {
        let (frames, width) = (self.frames_per_clip, self.width);
        let mut out = vec![0.0f32; self.clips * width];
        for (c, clip) in rows.chunks_exact(frames * width).enumerate() {
            let acc = &mut out[c * width..(c + 1) * width];
            for frame in clip.chunks_exact(width) {
                for (a, v) in acc.iter_mut().zip(frame) {
                    *a += v;
                }
            }
            for a in acc.iter_mut() {
                *a /= frames as f32;
            }
        }
        out
    }

    /// [clips, width]: the pooled clip embeddings, read back.
    pub fn pooled(&self, ctx: &GpuContext) -> Result<Vec<f32>> {
        Ok(self.mean_over_frames(&ctx.read::<f32>(&self.pooled_frames, 0, self.frames() * self.width)?))
    }

    /// Everything, read back.
    pub fn read(&self, ctx: &GpuContext) -> Result<VisionOutput> {
        let pooled_frames = ctx.read::<f32>(&self.pooled_frames, 0, self.frames() * self.width)?;
        Ok(VisionOutput {
            hidden: ctx.read::<f32>(&self.hidden, 0, self.frames() * self.tokens * self.width)?,
            pooled: self.mean_over_frames(&pooled_frames),
            pooled_frames,
            clips: self.clips,
            frames: self.frames(),
            tokens: self.tokens,
            width: self.width,
        })
    }
}

impl VisionTower {
    /// Loads the tower from its scope (e.g. `vision_model`), checking every shape against
    /// `cfg`. Linear and conv weights are stored in `vb`'s format; norms, biases and
    /// embeddings stay f32.
    pub fn load(vb: &VarBuilder, cfg: VisionConfig) -> Result<Self> {
        cfg.feature_index()?;
        let (d, eps) = (cfg.hidden_size, cfg.layer_norm_eps);
        vb.check_no_layers_beyond("encoder.layers", cfg.num_layers, "num_hidden_layers")?;
        // The embeddings first: their shapes check the geometry (image and patch size) against
        // the checkpoint before any per-token buffer (the temporal embedding) is made.
        let embeddings = Embeddings::load(&vb.pp("embeddings"), &cfg)?;
        let layers = (0..cfg.num_layers)
            .map(|i| EncoderLayer::load(&vb.pp(format!("encoder.layers.{i}")), &cfg))
            .collect::<Result<_>>()?;
        Ok(Self {
            embeddings,
            pre_layrnorm: vb.pp("pre_layrnorm").layer_norm(d, eps)?,
            layers,
            post_layernorm: vb.pp("post_layernorm").layer_norm(d, eps)?,
            cfg,
        })
    }

    /// One video: pixels [frames, C, S, S] (normalised), read back. A temporal tower needs
    /// frames = `num_frames`.
    pub fn forward(&self, ctx: &GpuContext, pixels: &[f32], frames: usize) -> Result<VisionOutput> {
        self.forward_clips(ctx, pixels, 1, frames)
    }

    /// `clips` videos of `frames_per_clip` frames each: pixels [clips * frames, C, S, S],
    /// clip-major, uploaded, run in one submit and read back.
    pub fn forward_clips(
        &self,
        ctx: &GpuContext,
        pixels: &[f32],
        clips: usize,
        frames_per_clip: usize,
    ) -> Result<VisionOutput> {
        self.run(ctx, pixels, clips, frames_per_clip)?.read(ctx)
    }

    /// The pooled clip embeddings [clips, width] (the retrieval key's video half) of
    /// `clips` videos as for [`VisionTower::forward_clips`]; only they are read back.
    pub fn pooled_clips(
        &self,
        ctx: &GpuContext,
        pixels: &[f32],
        clips: usize,
        frames_per_clip: usize,
    ) -> Result<Vec<f32>> {
        self.run(ctx, pixels, clips, frames_per_clip)?.pooled(ctx)
    }

    /// Uploads the pixels and runs the tower in one submit; the states stay on the GPU.
    fn run(&self, ctx: &GpuContext, pixels: &[f32], clips: usize, frames_per_clip: usize) -> Result<TowerStates> {
        let pixels = self.upload_pixels(ctx, pixels, clips, frames_per_clip)?;
        let mut rec = Recorder::new(ctx);
        let states = self.record(ctx, &mut rec, &pixels, clips, frames_per_clip)?;
        rec.submit()?;
        Ok(states)
    }

    /// Uploads pixels [clips * frames_per_clip, C, S, S], checking their count.
    pub fn upload_pixels(
        &self,
        ctx: &GpuContext,
        pixels: &[f32],
        clips: usize,
        frames_per_clip: usize,
    ) -> Result<GpuBuffer> {
        self.check_clips(clips, frames_per_clip)?;
        let cfg = &self.cfg;
        let frames = clips * frames_per_clip;
        let frame_len = cfg.num_channels * cfg.image_size * cfg.image_size;
        if pixels.len() != frames * frame_len {
            bail!(
                "video tower: {} pixel values, expected {frames} frames x {} x {} x {} = {}",
                pixels.len(),
                cfg.num_channels,
                cfg.image_size,
                cfg.image_size,
                frames * frame_len
            );
        }
        ctx.upload(pixels)
    }

    fn check_clips(&self, clips: usize, frames_per_clip: usize) -> Result<()> {
        if clips == 0 || frames_per_clip == 0 {
            bail!("video tower: no frames given");
        }
        match self.cfg.temporal_frames {
            Some(t) if frames_per_clip != t => bail!(
                "video tower: {frames_per_clip} frames per video, but this tower's temporal attention is built for num_frames = {t}"
            ),
            _ => Ok(()),
        }
    }

    /// Records the forward of `clips` videos of `frames_per_clip` frames each (pixels as
    /// [`VisionTower::upload_pixels`] gives them). Frames of different clips never attend
    /// to each other.
    pub fn record(
        &self,
        ctx: &GpuContext,
        rec: &mut Recorder,
        pixels: &GpuBuffer,
        clips: usize,
        frames_per_clip: usize,
    ) -> Result<TowerStates> {
        self.check_clips(clips, frames_per_clip)?;
        let cfg = &self.cfg;
        let s = Shape { clips, frames_per_clip, tokens: cfg.tokens(), width: cfg.hidden_size, heads: cfg.num_heads };
        let geometry = PatchGeometry {
            frames: s.frames(),
            channels: cfg.num_channels,
            height: cfg.image_size,
            width: cfg.image_size,
            patch: cfg.patch_size,
        };
        if pixels.len != s.frames() * geometry.channels * geometry.height * geometry.width {
            bail!("video tower: a pixel buffer of {} values for {} frames", pixels.len, s.frames());
        }
        let feature_index = cfg.feature_index()?;
        let patches = ctx.scratch(s.frames() * geometry.patches_per_frame() * geometry.row_len())?;
        let embedded = ctx.zeros(s.values())?;
        let h = ctx.scratch(s.values())?;
        let selected = ctx.scratch(s.values())?;
        let pooled_frames = ctx.scratch(s.frames() * s.width)?;
        let tmp = Scratch::new(ctx, &s, cfg.intermediate_size)?;

        self.embeddings.record(rec, geometry, pixels, &patches, &s, &embedded)?;
        // hidden_states[0] = pre_layrnorm(embeddings)
        self.pre_layrnorm.record(rec, Rows::dense(&embedded, s.rows(), s.width), &h)?;
        if feature_index == 0 {
            rec.copy(&h, 0, &selected, 0, s.values());
        }
        for (i, layer) in self.layers.iter().enumerate() {
            layer.record(rec, &h, &s, &tmp)?;
            // hidden_states[i + 1] = output of layer i
            if feature_index == i + 1 {
                rec.copy(&h, 0, &selected, 0, s.values());
            }
        }
        // pooled per frame = post_layernorm(CLS of the last layer's output)
        let cls_rows = Rows { buf: &h, offset: 0, rows: s.frames(), stride: s.tokens * s.width };
        self.post_layernorm.record(rec, cls_rows, &pooled_frames)?;
        Ok(TowerStates { hidden: selected, pooled_frames, clips, frames_per_clip, tokens: s.tokens, width: s.width })
    }
}
