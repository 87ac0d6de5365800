//! The LLaMA decoder (HF LlamaForCausalLM) on the GPU, with a per-layer KV cache.
//!
//! Per layer, for T new tokens at positions pos0..pos0+T (shapes in f32 elements):
//!   h = rms_norm(x)                         [T, hidden]
//!   [q | k | v] = h [Wq; Wk; Wv]^T          one matmul over the stacked weights,
//!                                           [T, (heads + 2 kv_heads) * head_dim]
//!   rope(q) in place; K[pos0..] = rope(k), V[pos0..] = v
//!                                           one dispatch; the cache is [ctx, kv_heads * head_dim]
//!   a = attention(q, K[..pos0+T], V)        causal, grouped-query
//!   x += a Wo^T                             the add fused into the matmul's store
//!   h = rms_norm(x); [g | u] = h [Wg; Wu]^T; x += Wd^T (silu(g) * u)   (likewise)
//! then logits = rms_norm(x) Wlm^T for the rows that are asked for. Stacking the
//! projections that read the same input saves dispatches (what bounds decode on small
//! models and, per token, on fast GPUs) and computes exactly the same dot products.

use anyhow::{bail, Context, Result};

use super::config::LlamaConfig;
use crate::gpu::{GpuBuffer, GpuContext, Recorder};
use crate::kernels::attention::{attention, Attention, Strided};
use crate::kernels::elementwise::silu_mul_rows;
use crate::kernels::embedding::embedding;
use crate::kernels::matmul::{linear, linear_add};
use crate::kernels::norm::rms_norm;
use crate::kernels::rope::{rope_qkv, QkvLayout, RopeTable};
use crate::kernels::{Matrix, Rows};
use crate::models::var_builder::VarBuilder;
use crate::weights::WeightStore;

struct Layer {
    attn_norm: GpuBuffer,
    /// [Wq; Wk; Wv]: [(heads + 2 kv_heads) * head_dim, hidden].
    qkv: Matrix,
    o: Matrix,
    mlp_norm: GpuBuffer,
    /// [Wg; Wu]: [2 intermediate, hidden].
    gate_up: Matrix,
    down: Matrix,
}

impl Layer {
    fn matrix_bytes(&self) -> u64 {
        [&self.qkv, &self.o, &self.gate_up, &self.down].iter().map(|m| m.bytes()).sum()
    }
}

pub struct Llama {
    pub cfg: LlamaConfig,
    embed: Matrix,
    layers: Vec<Layer>,
    norm: GpuBuffer,
    /// None when the head is tied to the embedding table.
    lm_head: Option<Matrix>,
    /// At most this many rows go through the layers in one block (see
    /// [`Llama::record_layers`]); None: as many as the binding limit allows.
    pub block_rows: Option<usize>,
}

/// Keys and values of every layer for positions 0..len, capacity `context` positions, with
/// the RoPE table of those positions (sized by the context used, not by
/// max_position_embeddings).
pub struct KvCache {
    k: Vec<GpuBuffer>,
    v: Vec<GpuBuffer>,
    rope: RopeTable,
    pub len: usize,
    pub context: usize,
}

impl KvCache {
    /// Forgets positions from `len` on (they will be overwritten).
    pub fn truncate(&mut self, len: usize) {
        self.len = self.len.min(len);
    }
}

/// Scratch activations for a forward over up to `rows` tokens.
struct Scratch {
    h: GpuBuffer,
    /// [rows, q | k | v]
    qkv: GpuBuffer,
    attn: GpuBuffer,
    /// [rows, gate | up]
    gate_up: GpuBuffer,
    act: GpuBuffer,
}

impl Scratch {
    fn new(ctx: &GpuContext, cfg: &LlamaConfig, rows: usize) -> Result<Self> {
        let (qw, i) = (cfg.q_width(), cfg.intermediate_size);
        Ok(Self {
            h: ctx.scratch(rows * cfg.hidden_size)?,
            qkv: ctx.scratch(rows * cfg.qkv_width())?,
            attn: ctx.scratch(rows * qw)?,
            gate_up: ctx.scratch(rows * 2 * i)?,
            act: ctx.scratch(rows * i)?,
        })
    }
}

/// Where the language-model tensors live: plain `model.*` + `lm_head`, the HF port's
/// `language_model.model.*` + `language_model.lm_head`, or transformers 5's
/// `model.language_model.*` + `lm_head` (docs/checkpoints.md).
struct TensorNames {
    /// Scope of `embed_tokens`, `layers.N.*` and `norm`.
    body: &'static str,
    /// Full name of the LM head weight.
    lm_head: &'static str,
}

/// The decoder's tensors in `store`: the scope of its body and the LM head's full name, for
/// the first layout whose embedding table `store` holds.
pub(crate) fn decoder_tensor_names(store: &WeightStore) -> Option<(&'static str, &'static str)> {
    TensorNames::LAYOUTS
        .iter()
        .find(|names| store.contains(&format!("{}.embed_tokens.weight", names.body)))
        .map(|names| (names.body, names.lm_head))
}

impl TensorNames {
    const LAYOUTS: [TensorNames; 3] = [
        TensorNames { body: "model", lm_head: "lm_head.weight" },
        TensorNames { body: "language_model.model", lm_head: "language_model.lm_head.weight" },
        TensorNames { body: "model.language_model", lm_head: "lm_head.weight" },
    ];

    /// The first layout whose embedding table `vb` holds.
    fn detect(vb: &VarBuilder) -> Result<&'static Self> {
        Self::LAYOUTS.iter().find(|names| vb.pp(names.body).contains("embed_tokens.weight")).with_context(|| {
            let looked: Vec<String> =
                Self::LAYOUTS.iter().map(|names| format!("{}.embed_tokens.weight", names.body)).collect();
            format!("no language-model tensors found (looked for {})", looked.join(", "))
        })
    }
}

impl Llama {
    /// Tensors a checkpoint of `cfg` holds (the LM head counted even when tied).
    pub fn tensor_count(cfg: &LlamaConfig) -> u64 {
        3 + 9 * cfg.num_layers as u64
    }

    /// Loads the language model from the root of a checkpoint (matrices in `vb`'s format).
    pub fn load(vb: &VarBuilder, cfg: LlamaConfig) -> Result<Self> {
        let names = TensorNames::detect(vb)?;
        let body = vb.pp(names.body);
        let (h, i, v) = (cfg.hidden_size, cfg.intermediate_size, cfg.vocab_size);
        body.check_no_layers_beyond("layers", cfg.num_layers, "num_hidden_layers")?;
        let embed = body.matrix("embed_tokens.weight", &[v, h])?;
        let mut layers = Vec::new();
        for l in 0..cfg.num_layers {
            let layer = body.pp(format!("layers.{l}"));
            let (attn, mlp) = (layer.pp("self_attn"), layer.pp("mlp"));
            layers.push(Layer {
                attn_norm: layer.tensor("input_layernorm.weight", &[h])?,
                qkv: attn.matrix_stacked(
                    &[
                        ("q_proj.weight", cfg.q_width()),
                        ("k_proj.weight", cfg.kv_width()),
                        ("v_proj.weight", cfg.kv_width()),
                    ],
                    h,
                )?,
                o: attn.matrix("o_proj.weight", &[h, cfg.q_width()])?,
                mlp_norm: layer.tensor("post_attention_layernorm.weight", &[h])?,
                gate_up: mlp.matrix_stacked(&[("gate_proj.weight", i), ("up_proj.weight", i)], h)?,
                down: mlp.matrix("down_proj.weight", &[h, i])?,
            });
        }
        let norm = body.tensor("norm.weight", &[h])?;
        let lm_head = if vb.contains(names.lm_head) {
            Some(vb.matrix(names.lm_head, &[v, h])?)
        } else if cfg.tie_word_embeddings {
            None
        } else {
            bail!("tensor `{}` is missing and `tie_word_embeddings` is false", names.lm_head);
        };
        Ok(Self { cfg, embed, layers, norm, lm_head, block_rows: None })
    }

    /// An empty cache for up to `context` positions (at most max_position_embeddings). Each
    /// layer's keys and values are one buffer each, which must fit one binding.
    pub fn new_cache(&self, ctx: &GpuContext, context: usize) -> Result<KvCache> {
        let cfg = &self.cfg;
        if context == 0 || context > cfg.max_position_embeddings {
            bail!("context {context} must be 1..={} (max_position_embeddings)", cfg.max_position_embeddings);
        }
        let row_bytes = cfg.kv_width() as u64 * 4;
        let limit = ctx.max_binding_bytes();
        let per_layer = context as u128 * row_bytes as u128;
        if per_layer > limit as u128 {
            let total = per_layer * 2 * cfg.num_layers as u128;
            bail!(
                "the KV cache of {context} positions needs {per_layer} bytes per layer for the keys and as many for \
                 the values ({:.1} GiB over {} layers), more than this adapter's binding limit of {limit} bytes; \
                 pass --context N with N at most {}",
                total as f64 / (1u64 << 30) as f64,
                cfg.num_layers,
                limit / row_bytes
            );
        }
        let n = per_layer as usize / 4;
        let mut k = Vec::new();
        let mut v = Vec::new();
        for _ in 0..cfg.num_layers {
            k.push(ctx.zeros(n)?);
            v.push(ctx.zeros(n)?);
        }
        let rope = RopeTable::new(ctx, cfg.head_dim, cfg.rope_theta, context)?;
        Ok(KvCache { k, v, rope, len: 0, context })
    }

    /// Bytes of the weights one decode step reads (for bandwidth estimates): every layer's
    /// matrices and the head.
    pub fn weight_bytes(&self) -> u64 {
        self.layers.iter().map(Layer::matrix_bytes).sum::<u64>() + self.head().bytes()
    }

    /// Bytes of every weight the model holds on the GPU: [`Llama::weight_bytes`], the
    /// embedding table where the head is not tied to it, and the norm vectors.
    pub fn loaded_bytes(&self) -> u64 {
        let norms: u64 = self.layers.iter().map(|l| l.attn_norm.bytes() + l.mlp_norm.bytes()).sum();
        let embed = if self.lm_head.is_some() { self.embed.bytes() } else { 0 };
        self.weight_bytes() + embed + norms + self.norm.bytes()
    }

    fn head(&self) -> &Matrix {
        self.lm_head.as_ref().unwrap_or(&self.embed)
    }

    /// Records the embedding lookup of `n` token ids stored at `ids[offset..]` into `out`.
    pub fn record_embedding(
        &self,
        rec: &mut Recorder,
        ids: &GpuBuffer,
        offset: usize,
        n: usize,
        out: &GpuBuffer,
    ) -> Result<()> {
        embedding(rec, ids, offset, n, &self.embed, out)
    }

    /// Checks host-side token ids against the vocabulary.
    pub fn check_ids(&self, ids: &[u32]) -> Result<()> {
        if let Some(bad) = ids.iter().find(|&&t| t as usize >= self.cfg.vocab_size) {
            bail!("token id {bad} is outside the vocabulary of {}", self.cfg.vocab_size);
        }
        Ok(())
    }

    /// Records the decoder over `n` new rows of input embeddings `x` [n, hidden] (modified in
    /// place: on return it holds the final hidden states before the last norm), appending
    /// their keys and values to the cache. Errors if the cache would overflow.
    ///
    /// Rows go through in blocks small enough for every scratch activation to fit one
    /// binding (at 7B shapes 1,524 rows: [rows, 2 x 11008] f32 under 128 MiB); each block
    /// attends to the cache the blocks before it filled, so the result is the same as in
    /// one pass.
    pub fn record_layers(
        &self,
        ctx: &GpuContext,
        rec: &mut Recorder,
        x: &GpuBuffer,
        n: usize,
        cache: &mut KvCache,
    ) -> Result<()> {
        let cfg = &self.cfg;
        let pos0 = cache.len;
        if pos0 + n > cache.context {
            bail!("the prompt needs {} positions but the context holds {}", pos0 + n, cache.context);
        }
        let h = cfg.hidden_size;
        let widest = h.max(cfg.qkv_width()).max(2 * cfg.intermediate_size);
        let fits = (ctx.max_binding_bytes() / 4) as usize / widest;
        if fits == 0 {
            bail!("one row of {widest} activations exceeds the adapter's binding limit");
        }
        let block = self.block_rows.map_or(fits, |rows| rows.clamp(1, fits));
        let s = Scratch::new(ctx, cfg, n.min(block))?;
        for r0 in (0..n).step_by(block) {
            let rows = block.min(n - r0);
            self.record_block(rec, &s, Rows { buf: x, offset: r0 * h, rows, stride: h }, cache, pos0 + r0)?;
        }
        cache.len = pos0 + n;
        Ok(())
    }

    /// Records every layer over the rows `x` (at positions pos0..), whose keys and values
    /// go into the cache rows pos0..; `s` holds at least `x.rows` rows.
    fn record_block(&self, rec: &mut Recorder, s: &Scratch, x: Rows, cache: &KvCache, pos0: usize) -> Result<()> {
        let cfg = &self.cfg;
        let n = x.rows;
        let (h, qw, kvw, i) = (cfg.hidden_size, cfg.q_width(), cfg.kv_width(), cfg.intermediate_size);
        let qkv_width = cfg.qkv_width();
        let layout = QkvLayout { heads: cfg.num_heads, kv_heads: cfg.num_kv_heads };
        let hn = Rows::dense(&s.h, n, h);
        for (l, layer) in self.layers.iter().enumerate() {
            let (kc, vc) = (&cache.k[l], &cache.v[l]);
            rms_norm(rec, x, h, &layer.attn_norm, cfg.rms_norm_eps, &s.h)?;
            linear(rec, hn, &layer.qkv, None, Rows::dense(&s.qkv, n, qkv_width))?;
            rope_qkv(rec, &cache.rope, Rows::dense(&s.qkv, n, qkv_width), layout, kc, vc, pos0)?;
            let kv = |buf| Strided { buf, offset: 0, seq_stride: kvw, batch_stride: 0 };
            attention(
                rec,
                &Attention {
                    q: Strided { buf: &s.qkv, offset: 0, seq_stride: qkv_width, batch_stride: 0 },
                    k: kv(kc),
                    v: kv(vc),
                    out: Strided { buf: &s.attn, offset: 0, seq_stride: qw, batch_stride: 0 },
                    n_q: n,
                    n_kv: pos0 + n,
                    heads: cfg.num_heads,
                    kv_heads: cfg.num_kv_heads,
                    head_dim: cfg.head_dim,
                    batches: 1,
                    causal: Some(pos0),
                    scale: 1.0 / (cfg.head_dim as f32).sqrt(),
                },
            )?;
            linear_add(rec, Rows::dense(&s.attn, n, qw), &layer.o, None, x)?;
            rms_norm(rec, x, h, &layer.mlp_norm, cfg.rms_norm_eps, &s.h)?;
            linear(rec, hn, &layer.gate_up, None, Rows::dense(&s.gate_up, n, 2 * i))?;
            silu_mul_rows(rec, Rows::dense(&s.gate_up, n, 2 * i), i, Rows::dense(&s.act, n, i))?;
            linear_add(rec, Rows::dense(&s.act, n, i), &layer.down, None, x)?;
        }
        Ok(())
    }

    /// Records logits [rows, vocab] for `rows` rows of hidden states starting at row `first`
    /// of `x` (final norm + LM head) into `logits`.
    pub fn record_logits(
        &self,
        ctx: &GpuContext,
        rec: &mut Recorder,
        x: &GpuBuffer,
        first: usize,
        rows: usize,
        logits: &GpuBuffer,
    ) -> Result<()> {
        let h = self.cfg.hidden_size;
        let normed = ctx.scratch(rows * h)?;
        rms_norm(
            rec,
            Rows { buf: x, offset: first * h, rows, stride: h },
            h,
            &self.norm,
            self.cfg.rms_norm_eps,
            &normed,
        )?;
        linear(rec, Rows::dense(&normed, rows, h), self.head(), None, Rows::dense(logits, rows, self.cfg.vocab_size))
    }
}
