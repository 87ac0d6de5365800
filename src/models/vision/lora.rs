//! peft LoRA adapters in a tower checkpoint, merged into the base weights at load.
//!
//! LanguageBind's video configs carry `lora_r` / `lora_alpha` / `lora_dropout` whether or not
//! the weights hold adapters (the released ones hold none). Where they do, peft names them
//! `{stem}.lora_A[.{adapter}].weight` [r, in] and `{stem}.lora_B[.{adapter}].weight`
//! [out, r], with the base layer's tensors at `{stem}.base_layer.{weight,bias}` (or still at
//! `{stem}.{weight,bias}`). The merged weight is peft's `merge_and_unload`:
//! `W + (lora_alpha / lora_r) B A`; dropout does not apply at inference.

use std::collections::BTreeMap;

use anyhow::{bail, Result};

use crate::weights::WeightStore;

/// The config's adapter settings (`lora_r` > 0).
#[derive(Clone, Copy, Debug, PartialEq)]
pub struct LoraConfig {
    pub r: usize,
    pub alpha: f32,
}

/// One adapted linear layer's tensors (full names).
#[derive(Debug)]
struct Adapter {
    a: String,
    b: String,
    base: String,
}

/// The adapters of a checkpoint, by the name the model reads (`{stem}.weight`), and the
/// base layers' tensors by the names the model reads (`{stem}.bias` -> `{stem}.base_layer.bias`).
#[derive(Debug)]
pub struct LoraMerge {
    scale: f32,
    adapters: BTreeMap<String, Adapter>,
    renamed: BTreeMap<String, String>,
}

/// The tensor names of one adapted stem, as found.
#[derive(Default)]
struct Found {
    a: Vec<String>,
    b: Vec<String>,
    base: Vec<String>,
}

/// What peft part `name` is: (stem, kind) with kind `lora_A`, `lora_B` or `base_layer`;
/// `Err` for another LoRA tensor (e.g. `lora_embedding_A`, DoRA's `lora_magnitude_vector`).
fn classify(name: &str) -> Option<std::result::Result<(&str, &str), ()>> {
    for kind in ["lora_A", "lora_B", "base_layer"] {
        if let Some(at) = name.find(&format!(".{kind}.")) {
            return Some(Ok((&name[..at], kind)));
        }
    }
    name.contains("lora_").then_some(Err(()))
}

impl LoraMerge {
    /// The adapters among the tensors `{prefix}*` of `store` (`None` when there are no
    /// LoRA tensors), checked against `config` (`field`: where the config says `lora_r`).
    /// Anything but complete A / B pairs of rank `r` over a base weight is an error naming
    /// the tensors.
    pub fn scan(store: &WeightStore, prefix: &str, config: Option<LoraConfig>, field: &str) -> Result<Option<Self>> {
        let mut found = BTreeMap::<String, Found>::new();
        let mut other = Vec::new();
        for name in store.names().filter(|n| n.starts_with(prefix)) {
            match classify(name) {
                None => {}
                Some(Err(())) => other.push(format!("`{name}`")),
                Some(Ok((stem, kind))) => {
                    let entry = found.entry(stem.to_string()).or_default();
                    let list = match kind {
                        "lora_A" => &mut entry.a,
                        "lora_B" => &mut entry.b,
                        _ => &mut entry.base,
                    };
                    list.push(name.to_string());
                }
            }
        }
        if found.is_empty() && other.is_empty() {
            return Ok(None);
        }
        if !other.is_empty() {
            other.sort();
            bail!("unsupported LoRA tensors (only peft lora_A / lora_B pairs are merged): {}", other.join(", "));
        }
        let Some(config) = config else {
            let names: Vec<String> =
                found.values().flat_map(|f| f.a.iter().chain(&f.b)).map(|n| format!("`{n}`")).collect();
            bail!("{field}: 0 or absent, but the checkpoint holds LoRA tensors {}", names.join(", "));
        };
        let mut adapters = BTreeMap::new();
        let mut renamed = BTreeMap::new();
        for (stem, f) in found {
            for base in &f.base {
                let tail = &base[stem.len() + ".base_layer.".len()..];
                renamed.insert(format!("{stem}.{tail}"), base.clone());
            }
            let weight = format!("{stem}.weight");
            let (a, b) = match (f.a.as_slice(), f.b.as_slice()) {
                ([a], [b]) => (a.clone(), b.clone()),
                _ => {
                    let names: Vec<String> = f.a.iter().chain(&f.b).chain(&f.base).map(|n| format!("`{n}`")).collect();
                    bail!("`{stem}`: LoRA tensors {} are not one lora_A / lora_B pair", names.join(", "));
                }
            };
            let base = renamed.get(&weight).cloned().unwrap_or_else(|| weight.clone());
            let shapes = [&a, &b, &base].map(|n| store.shape(n));
            let [Some(sa), Some(sb), Some(sw)] = shapes else {
                bail!("`{stem}`: LoRA tensors `{a}`, `{b}` adapt no base weight (`{stem}.base_layer.weight` or `{weight}`)");
            };
            let fits = matches!((sa.as_slice(), sb.as_slice(), sw.as_slice()),
                ([ra, i], [o, rb], [wo, wi]) if *ra == config.r && *rb == config.r && i == wi && o == wo);
            if !fits {
                bail!(
                    "`{stem}`: LoRA tensors `{a}` {sa:?} and `{b}` {sb:?} do not fit the base weight `{base}` {sw:?} at {field} = {}",
                    config.r
                );
            }
            adapters.insert(weight, Adapter { a, b, base });
        }
        Ok(Some(Self { scale: config.alpha / config.r as f32, adapters, renamed }))
    }

    /// How many linear layers are adapted.
    pub fn adapters(&self) -> usize {
        self.adapters.len()
    }

    /// `lora_alpha / lora_r`.
    pub fn scale(&self) -> f32 {
        self.scale
    }

    /// Whether `name` is a tensor the model reads through this merge.
    pub fn contains(&self, name: &str) -> bool {
        self.adapters.contains_key(name) || self.renamed.contains_key(name)
    }

    /// The tensor `name` of `shape` with its adapter merged in, or the base layer's tensor
    /// under its peft name; `None` when `name` is not adapted (read it as stored).
    pub fn read(&self, store: &WeightStore, name: &str, shape: &[usize]) -> Result<Option<Vec<f32>>> {
        let Some(adapter) = self.adapters.get(name) else {
            return self.renamed.get(name).map(|stored| store.f32(stored, shape)).transpose();
        };
        let mut w = store.f32(&adapter.base, shape)?;
        let (out, cols) = (shape[0], w.len() / shape[0].max(1));
        let r = store.shape(&adapter.a).map_or(0, |s| s[0]);
        let a = store.f32(&adapter.a, &[r, cols])?;
        let b = store.f32(&adapter.b, &[out, r])?;
        for (o, row) in w.chunks_exact_mut(cols).enumerate() {
            for k in 0..r {
                let coef = self.scale * b[o * r + k];
                for (x, av) in row.iter_mut().zip(&a[k * cols..(k + 1) * cols]) {
                    *x += coef * av;
                }
            }
        }
        Ok(Some(w))
    }
}
