// Query-tiled attention for head_dim <= 32 (composed in front of attention_tiled.wgsl).
const MAX_D: u32 = 32u;
const D4: u32 = 8u;
const BLOCK_KEYS: u32 = 64u;
