// Query-tiled attention for head_dim <= 256 (composed in front of attention_tiled.wgsl).
const MAX_D: u32 = 256u;
const D4: u32 = 64u;
const BLOCK_KEYS: u32 = 8u;
